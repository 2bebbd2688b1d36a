# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The serialized state and command path over Fast DDS: a plain publisher and ours read alike.

A state published by an ordinary rclpy publisher (a message object, as any robot's driver
sends it) and the same state published by :class:`StatePublisher` (the codec's bytes) reach a
:meth:`StateChannel.subscribe` intake as the same bytes and read as the same state, bit for
bit, with the lockstep QoS and with a default-QoS publisher into the live intake; likewise a
command from :class:`CommandPublisher` and from a plain publisher, at the sim's attributed
intake (:class:`CommandChannel`).
"""

import time

from dot_assign_ros import msg_conversions as conv
from dot_assign_ros.core.models import get_model
from dot_assign_ros.ros import qos, topics
from dot_assign_ros.ros.channels import (CommandChannel, CommandPublisher, StateChannel,
                                         StatePublisher)
from geometry_msgs.msg import AccelStamped, WrenchStamped
import numpy as np
import pytest

from ..unit.test_msg_conversions import di_states, quad_states

DEADLINE = 60.0            # s, per message; generous for a loaded 2-core machine


class _Graph:
    """One context, an executor, and nodes in namespaces ``/plain`` and ``/codec``."""

    def __init__(self, domain_id):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes = {}
        for name in ('plain', 'codec', 'intake'):
            node = rclpy.create_node(name, namespace=f'/{name}', context=self.context)
            self.executor.add_node(node)
            self.nodes[name] = node

    def spin_until(self, predicate, timeout: float = DEADLINE, each=None) -> bool:
        deadline = time.monotonic() + timeout
        while not predicate() and time.monotonic() < deadline:
            if each is not None:
                each()
            self.executor.spin_once(timeout_sec=0.02)
        return predicate()

    def close(self):
        import rclpy
        self.executor.shutdown()
        for node in self.nodes.values():
            node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.mark.parametrize('model_name, plain_qos, intake_qos', [
    ('double_integrator', qos.STATE, qos.STATE_IN),      # the lockstep graph's profiles
    ('double_integrator', 10, qos.STATE_LIVE),           # a default-QoS robot, live intake
    ('quadcopter', qos.STATE, qos.STATE_IN),
], ids=['di-lockstep', 'di-default-qos-live', 'quad-lockstep'])
def test_plain_and_codec_states_reach_the_intake_identically(domain_id, model_name,
                                                             plain_qos, intake_qos):
    model = get_model(model_name)
    rng = np.random.default_rng(8)
    states = di_states(rng, 8) if model_name == 'double_integrator' else \
        quad_states(rng, 8, attitudes='paper')
    channel = StateChannel(model)
    graph = _Graph(domain_id)
    try:
        plain, codec, intake = (graph.nodes[k] for k in ('plain', 'codec', 'intake'))
        ours = StatePublisher(codec, 'agent_0', channel, 'map')
        theirs = plain.create_publisher(channel.msg_type,
                                        channel.topic.relative(entity='agent_0'), plain_qos)
        heard = {'plain': {}, 'codec': {}}

        def take(source, data):
            assert isinstance(data, bytes)
            child = 'agent_0/base_link' if channel.exact_odometry else None
            state, stamp = channel.to_state(data, 'map', child)
            heard[source].setdefault(conv.stamp_to_seconds(stamp), (data, state))
        for source in heard:
            channel.subscribe(intake, channel.topic.resolve(f'/{source}', entity='agent_0'),
                              lambda data, s=source: take(s, data), intake_qos)
        ours_pub = ours.odom if channel.exact_odometry else ours.state
        assert graph.spin_until(lambda: theirs.get_subscription_count() > 0
                                and ours_pub.get_subscription_count() > 0)
        for k, x in enumerate(states):
            t = conv.stamp_to_seconds(conv.to_stamp(0.02 * (k + 1)))   # as heard

            def publish(x=x, t=t):
                theirs.publish(channel.to_msg(x, t, 'map', 'agent_0/base_link'))
                ours.publish(x, t)
            publish()
            assert graph.spin_until(lambda t=t: all(t in h for h in heard.values()),
                                    each=None if intake_qos is qos.STATE_IN else publish), \
                (k, {s: sorted(h) for s, h in heard.items()})
            (plain_bytes, plain_state), (codec_bytes, codec_state) = (
                heard['plain'][t], heard['codec'][t])
            # The bytes on the wire are the same, and so is the state, bit for bit.
            assert plain_bytes == codec_bytes
            assert plain_state.tobytes() == codec_state.tobytes()
            if channel.exact_odometry or model_name == 'quadcopter':
                np.testing.assert_array_equal(codec_state, x)
    finally:
        graph.close()


@pytest.mark.parametrize('model_name, kind', [('double_integrator', AccelStamped),
                                              ('quadcopter', WrenchStamped)])
def test_plain_and_codec_commands_reach_the_sims_intake_identically(domain_id, model_name,
                                                                    kind):
    model = get_model(model_name)
    frame = 'map' if kind is AccelStamped else 'agent_0/base_link'
    rng = np.random.default_rng(2)
    graph = _Graph(domain_id)
    try:
        plain, codec, intake = (graph.nodes[k] for k in ('plain', 'codec', 'intake'))
        topic = topics.CMD.relative(agent='agent_0')
        ours = CommandPublisher(codec, model, topic, topics.CMD.profile)
        theirs = plain.create_publisher(kind, topic, topics.CMD.profile)
        heard = {'plain': {}, 'codec': {}}

        channel = CommandChannel(model, 'agent_0')

        def take(source, data, gid):
            u, stamp = channel.to_command(data)
            heard[source][conv.stamp_to_seconds(stamp)] = u
        for source in heard:       # the sim's intake: the bytes with the publisher, the codec
            channel.subscribe(intake, topics.CMD.resolve(f'/{source}', agent='agent_0'),
                              lambda data, gid, s=source: take(s, data, gid), topics.CMD.profile)
        assert graph.spin_until(lambda: theirs.get_subscription_count() > 0
                                and ours.publisher.get_subscription_count() > 0)
        sent = []
        for k in range(6):
            u = rng.uniform(-20, 20, model.input_dim)
            t = conv.stamp_to_seconds(conv.to_stamp(0.02 * k))
            theirs.publish(conv.command_to_msg(u, model, t, frame))
            ours.publish(u, t, frame)
            sent.append((t, u))
        assert graph.spin_until(lambda: all(len(h) == len(sent) for h in heard.values())), \
            {s: sorted(h) for s, h in heard.items()}
        for t, u in sent:
            assert heard['plain'][t].tobytes() == heard['codec'][t].tobytes()
            np.testing.assert_array_equal(heard['codec'][t], u)
    finally:
        graph.close()
