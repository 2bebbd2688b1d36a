# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""recorder_node: record every topic of the graph into a rosbag2 directory.

``recorder BAG [--storage mcap|sqlite3] [--topics REGEX] [--exclude REGEX] [--all]``
(``ros2 run dot_assign_ros recorder …``; ``dot-assign run --bag BAG`` starts one).

* Discovery: every ``discovery_period`` s the node lists the graph's topics
  and subscribes to each new one that has a publisher, with the publishers'
  offered QoS (RELIABLE if they all are, TRANSIENT_LOCAL if they all are, so a
  late subscription still gets the latched plan, goals and current states),
  depth 1000. ``/rosout`` and ``/parameter_events`` are left out unless
  ``--all``; types rosbags' Jazzy store does not know are skipped (their
  definitions could not be stored).
* Start-up: given the ``scenario`` parameter (a ``dot-assign run`` passes every
  node the run's params file, which names it), the node also subscribes at
  once to every topic that scenario's graph uses (:func:`graph_topics`), and
  reports ``ready_name`` on ``/sim/ready`` when each of them has a matched
  publisher. The sim (``wait_for: [runner, recorder]``) publishes its first
  step only then, so nothing volatile (the first ``/clock``, the first
  commands) goes by before the recorder listens.
* Messages are taken raw (``raw=True``: the CDR bytes exactly as rclpy
  delivered them) and written with rosbags with the Jazzy message definition
  and type hash, so any rosbag2 or MCAP reader decodes them.
* Bag timestamps are sim time: the message's own stamp when its type starts
  with one (every ``header.stamp``; ``/clock``'s ``clock``), else the sim
  clock: the newest ``/clock`` received or, under ``use_sim_time`` before the
  first one, the node's clock (0). Once there is a sim clock, a stamp further
  than ``max_stamp_skew`` from it is on another clock (nodes that stamp
  ``/diagnostics`` with wall time) and the sim clock replaces it. Without any
  sim clock (a graph with no ``/clock``) stamps are kept and header-less
  messages get the node's (wall) clock. Messages are written in the order
  they are received; readers order them by timestamp.
* Crash safety: every ``checkpoint_period`` s of wall time, and before 1 MiB
  is pending, the bag on disk is made complete (:class:`bag_io.BagWriter`),
  so a recorder that is killed leaves a bag that opens, holding everything up
  to its last checkpoint. SIGINT / SIGTERM close the bag cleanly after
  draining what the middleware already holds: the recorder may trail a
  lockstep sim by a few hundred messages, so it keeps taking messages until
  ``drain_quiet`` s pass without one, at most ``drain_timeout`` s.
"""

from __future__ import annotations

import argparse
import importlib
import re
import sys
import time

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args
from std_msgs.msg import String

from .. import bag_io
from ..core.kinds import Storage, values
from ..msg_conversions import ros_type_name
from ..ros import parameter_schema
from ..ros import topics as topic_table
from ..ros.parameters import declare, scenario_of
from ..ros.process import run_nodes

__all__ = ['RecorderNode', 'graph_topics', 'main']

HIDDEN_TOPICS = ('/rosout', '/parameter_events')
"""Left out unless ``--all`` (rosbag2 records them only when asked, too)."""

SUBSCRIPTION_DEPTH = 1000
"""History of each recorder subscription: samples the middleware keeps while the
executor is busy (a writer's reliability holds only within this)."""


def _message_class(type_name: str):
    package, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


def graph_topics(scenario, namespace: str = '') -> dict:
    """Topic → (message class, QoS) of every topic the graph of ``scenario`` uses.

    In graph ``namespace``: the rows of :data:`topics.TABLE`, filled in for each entity.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String

    from .. import msg_conversions as conv
    from ..ros.channels import StateChannel
    types = {topic_table.CLOCK: Clock, topic_table.PLAN: DiagnosticArray,
             topic_table.SIM_STATUS: DiagnosticArray, topic_table.ACTIVE_PLAN: DiagnosticArray,
             topic_table.EVENTS: DiagnosticArray, topic_table.SUMMARY: DiagnosticArray,
             topic_table.SCENARIO: String}
    found = {topic.resolve(namespace): (msg_type, topic.profile)
             for topic, msg_type in types.items()}

    def add(topic, msg_type, **names):
        found[topic.resolve(namespace, **names)] = (msg_type, topic.profile)
    from nav_msgs.msg import Odometry
    for kind, names, models in (('agent', scenario.agent_names, scenario.agent_models),
                                ('target', scenario.target_names, scenario.target_models)):
        for name, model_name in zip(names, models):
            model = scenario.models[model_name]
            channel = StateChannel(model)
            add(topic_table.ODOM, Odometry, entity=name)
            if not channel.exact_odometry:
                add(topic_table.STATE, channel.msg_type, entity=name)
            if kind == 'agent':
                add(topic_table.CMD, conv.command_message_type(model), agent=name)
                add(topic_table.ASSIGNED_TARGET, DiagnosticArray, agent=name)
            else:
                add(topic_table.GOAL, channel.msg_type, target=name)
    return found


def _offered_qos(infos):
    """(subscription QoS, rosbags Qos list) for the publishers' endpoint infos."""
    profiles = [info.qos_profile for info in infos]
    reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
    latched = all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
    subscription = QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=SUBSCRIPTION_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
    offered = [bag_io.qos_from_rmw(
        p.history, p.depth, p.reliability, p.durability, p.deadline.nanoseconds,
        p.lifespan.nanoseconds, p.liveliness, p.liveliness_lease_duration.nanoseconds,
        p.avoid_ros_namespace_conventions) for p in profiles]
    return subscription, offered


class RecorderNode(Node):
    """Records the graph into ``bag`` (see module docstring).

    Parameters
    ----------
    bag : str or Path
        Bag directory to create; must not exist.
    storage : {'mcap', 'sqlite3'}
    topics, exclude : str, optional
        Regular expressions (``re.search``) a topic must match / must not match.
    include_hidden : bool
        Also record ``/rosout`` and ``/parameter_events``.
    """

    def __init__(self, bag, storage: str = 'mcap', topics: str | None = None,
                 exclude: str | None = None, include_hidden: bool = False, **kwargs):
        super().__init__('recorder', **kwargs)
        self.parameters = parameters = declare(self, parameter_schema.RECORDER)
        for name in ('discovery_period', 'checkpoint_period', 'drain_quiet', 'drain_timeout',
                     'max_stamp_skew', 'ready_timeout', 'ready_settle', 'ready_name'):
            setattr(self, name, parameters[name])
        graph = scenario_of(parameters)
        scenario = parameters['scenario']
        self.include = re.compile(topics) if topics else None
        self.exclude = re.compile(exclude) if exclude else None
        self.include_hidden = include_hidden

        self.writer = bag_io.BagWriter(bag, storage)
        self.recorded: dict = {}        # topic → (type name, subscription)
        self.skipped: set = set()
        self.latest_clock_ns = None
        self.last_message_wall = time.monotonic()
        self.foreign_stamps = 0
        self.sim_time = bool(self.get_parameter('use_sim_time').value)
        self.expected: list = []        # topics to see a publisher on before ready
        self.created_at = time.monotonic()
        self.reported_ready = not scenario     # only a graph's recorder reports ready
        self.matched_at = None
        self.ready_pub = (self.create_publisher(String, topic_table.READY.name,
                                                topic_table.READY.profile) if scenario else None)

        if graph is not None:
            namespace = topic_table.graph_namespace(self.get_namespace())
            for topic, (msg_class, profile) in graph_topics(graph, namespace).items():
                if self._wanted(topic):
                    depth = max(profile.depth, SUBSCRIPTION_DEPTH)
                    self._subscribe(topic, ros_type_name(msg_class), QoSProfile(
                        history=HistoryPolicy.KEEP_LAST, depth=depth,
                        reliability=profile.reliability, durability=profile.durability))
                    self.expected.append(topic)
        # Wall-clock timers: under use_sim_time node timers run on /clock, which does not
        # advance before the sim starts (and the sim waits for this node to be ready).
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._discover()
        self.create_timer(self.discovery_period, self._discover, clock=wall)
        self.create_timer(0.05, self._report_ready, clock=wall)
        self.create_timer(self.checkpoint_period, self._checkpoint, clock=wall)
        self.get_logger().info(
            f'recording into {self.writer.path} ({storage}), checkpoint every '
            f'{self.checkpoint_period} s' + (f', {len(self.recorded)} topics of scenario '
                                             f'{scenario!r} subscribed up front'
                                             if scenario else ''))

    # ----------------------------------------------------------------- topics
    def _wanted(self, topic: str) -> bool:
        if topic in HIDDEN_TOPICS and not self.include_hidden:
            return False
        if self.include is not None and not self.include.search(topic):
            return False
        return not (self.exclude is not None and self.exclude.search(topic))

    def _discover(self):
        for topic, types in self.get_topic_names_and_types():
            if topic in self.recorded or topic in self.skipped or not self._wanted(topic):
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue      # subscribers only so far: wait for a publisher's QoS
            if len(types) != 1:
                self._skip(topic, f'published with several types {types}')
                continue
            if types[0] not in bag_io.typestore().fielddefs:
                self._skip(topic, f'type {types[0]} is not a ROS 2 Jazzy interface rosbags '
                                  'knows, so its definition cannot be stored')
                continue
            subscription_qos, _ = _offered_qos(infos)
            self._subscribe(topic, types[0], subscription_qos)

    def _skip(self, topic, why):
        self.skipped.add(topic)
        self.get_logger().warning(f'not recording {topic}: {why}')

    def _subscribe(self, topic: str, type_name: str, profile: QoSProfile):
        subscription = self.create_subscription(
            _message_class(type_name), topic,
            lambda data, t=topic: self._on_message(t, data), profile, raw=True)
        self.recorded[topic] = (type_name, subscription)

    def _report_ready(self):
        """Report on /sim/ready once every expected topic has a matched publisher.

        The sim (``wait_for: [..., recorder]``) publishes its first step only
        then, so nothing volatile (``/clock``, the first commands) goes by
        before the recorder listens.
        """
        if self.reported_ready:
            return
        now = time.monotonic()
        missing = [t for t in self.expected if self.recorded[t][1].get_publisher_count() == 0]
        if missing:
            if now - self.created_at < self.ready_timeout:
                self.get_logger().info(f'waiting for publishers on {missing}',
                                       throttle_duration_sec=2.0)
                return
            self.get_logger().warning(f'no publisher within {self.ready_timeout} s on '
                                      f'{missing}; reporting ready anyway')
        else:
            # Matching is per side: this node's readers have matched, the publishers'
            # writers match them a moment later (a volatile first command sent before
            # that would be lost). Give them that moment.
            if self.matched_at is None:
                self.matched_at = now
            if now - self.matched_at < self.ready_settle:
                return
        self.ready_pub.publish(String(data=self.ready_name))
        self.reported_ready = True

    def _register(self, topic: str, type_name: str):
        infos = [i for i in self.get_publishers_info_by_topic(topic)
                 if i.topic_type == type_name]
        _, offered = _offered_qos(infos)
        self.writer.add_topic(topic, type_name, offered)
        _, digest = bag_io.message_definition(type_name)
        for info in infos:
            published = str(getattr(info, 'topic_type_hash', ''))
            if published.startswith('RIHS01_') and published != digest:
                self.get_logger().warning(
                    f"{topic}: the publisher's type hash {published} differs from the "
                    f'Jazzy definition stored ({digest})')
                break

    # --------------------------------------------------------------- messages
    def _on_message(self, topic: str, data: bytes):
        type_name = self.recorded[topic][0]
        if not self.writer.has_topic(topic):
            self._register(topic, type_name)
        stamp = bag_io.message_stamp_ns(type_name, data)
        if topic == '/clock' and stamp is not None:
            self.latest_clock_ns = stamp
        # The sim clock: the newest /clock, or (use_sim_time, none yet) the node's, at 0.
        if self.latest_clock_ns is not None:
            sim_now = self.latest_clock_ns
        elif self.sim_time:
            sim_now = self.get_clock().now().nanoseconds
        else:
            sim_now = None
        if stamp is not None and sim_now is not None \
                and abs(stamp - sim_now) > self.max_stamp_skew * 1e9:
            self.foreign_stamps += 1
            stamp = None
        if stamp is None:
            stamp = sim_now if sim_now is not None else self.get_clock().now().nanoseconds
        self.writer.write(topic, data, stamp)
        self.last_message_wall = time.monotonic()

    def _checkpoint(self):
        if self.writer.pending:
            self.writer.checkpoint()

    # ---------------------------------------------------------------- the end
    def drain(self, executor):
        """Take what is already queued: spin until quiet for drain_quiet s (bounded)."""
        start = time.monotonic()
        before = self.writer.stats.messages
        self.last_message_wall = start
        while time.monotonic() - start < self.drain_timeout:
            executor.spin_once(timeout_sec=0.02)
            if time.monotonic() - self.last_message_wall >= self.drain_quiet:
                break
        self.get_logger().info(f'drained {self.writer.stats.messages - before} messages in '
                               f'{time.monotonic() - start:.2f} s')

    def close(self):
        self.writer.close()
        stats = self.writer.stats
        self.get_logger().info(
            f'closed {self.writer.path}: {stats.messages} messages on '
            f'{len(stats.per_topic)} topics, {stats.bytes} bytes of CDR, '
            f'{stats.checkpoints} checkpoints, {self.foreign_stamps} stamps on another '
            "clock replaced by the recorder's")


def main(args=None):
    """``recorder BAG [--storage mcap|sqlite3] [--topics RE] [--exclude RE] [--all]``."""
    argv = sys.argv if args is None else list(args)
    parser = argparse.ArgumentParser(prog='recorder', description=__doc__.split('\n\n')[0])
    parser.add_argument('bag', metavar='BAG', help='bag directory to create')
    parser.add_argument('--storage', choices=values(Storage), default=Storage.MCAP,
                        help='storage plugin (default: mcap, as Jazzy)')
    parser.add_argument('--topics', metavar='REGEX', help='record only matching topics')
    parser.add_argument('--exclude', metavar='REGEX', help='leave matching topics out')
    parser.add_argument('--all', action='store_true',
                        help='also record /rosout and /parameter_events')
    options = parser.parse_args(remove_ros_args(argv)[1:])

    def build(nodes):
        try:
            nodes.append(RecorderNode(options.bag, options.storage, options.topics,
                                      options.exclude, options.all))
        except (re.error, bag_io.BagError) as err:
            raise ValueError(str(err)) from None

    def finish(nodes, executor):
        # SIGINT / SIGTERM: take what the middleware already holds (the run's summary,
        # typically) before the bag closes.
        nodes[0].drain(executor)

    # Not rclpy.experimental.EventsExecutor: it misses transient-local samples for late
    # subscriptions on this rmw (README). run_nodes takes SIGINT/SIGTERM as a stop request
    # and keeps the context up, so finish can still write what is queued.
    return run_nodes('recorder', build, argv, executor='single',
                     finish=finish, close=lambda node: node.close())


if __name__ == '__main__':
    sys.exit(main())
