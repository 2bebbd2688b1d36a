# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""What sim_node publishes (topics: :mod:`topics`), for both timings.

The scenario (YAML) and the targets' goals once, latched; then the clock, the states
of the active entities, the world's status, its events, each plan the world adopts,
and at the end the run's summary. On ``/diagnostics``, besides sim_node's 1 Hz report,
the separation status at once whenever the pairs closer than the safety radius change.
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.duration import Duration
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String
import yaml

from .. import msg_codec
from .. import msg_conversions as conv
from ..ros import topics
from ..ros.channels import StatePublisher
from ..ros.diagnostics import diagnostics_msg, SeparationReport

__all__ = ['SimOutputs']


class SimOutputs:
    """The publishers of ``node`` for ``scenario``'s ``world``; states in ``world_frame``.

    ``channels`` are the entities' :class:`channels.StateChannel` s, agents first.
    """

    def __init__(self, node, scenario, world, channels, world_frame: str):
        self.node, self.scenario, self.world = node, scenario, world
        self.unpublishable_states = 0
        self.pub = {t: node.create_publisher(msg_type, t.name, t.profile) for t, msg_type in (
            (topics.CLOCK, Clock), (topics.SIM_STATUS, DiagnosticArray),
            (topics.ACTIVE_PLAN, DiagnosticArray), (topics.EVENTS, DiagnosticArray),
            (topics.SUMMARY, DiagnosticArray), (topics.DIAGNOSTICS, DiagnosticArray),
            (topics.SCENARIO, String))}
        names = scenario.agent_names + scenario.target_names
        # The states and the clock go out as serialized bytes (ros.channels, msg_codec).
        self.state_pubs = [StatePublisher(node, name, channel, world_frame).publish
                           for name, channel in zip(names, channels)]
        self._clock = msg_codec.layout('rosgraph_msgs/msg/Clock').encoder()
        # The scenario, latched: a bag of the run holds the models it was run with.
        self.pub[topics.SCENARIO].publish(String(data=yaml.safe_dump(scenario.to_dict(),
                                                                     sort_keys=False)))
        self.goal_pubs = []
        for j, name in enumerate(scenario.target_names):
            channel = channels[scenario.num_agents + j]
            self.goal_pubs.append(node.create_publisher(
                channel.msg_type, topics.GOAL.relative(target=name), topics.GOAL.profile))
            goal = scenario.target_goals[j, :channel.model.state_dim]
            self.goal_pubs[j].publish(channel.to_msg(goal, 0.0, world_frame, f'{name}/goal'))
        self.separation_report = SeparationReport(node.get_fully_qualified_name(),
                                                  world.separation, scenario.agent_names)

    def states(self, x, y, stamp: float, agents, targets):
        """Agents' states x[i] and targets' y[j] (of the given indices), stamped s.

        A state that no message can hold (the world diverged to inf or nan) is not
        published, and is logged and counted (``unpublishable_states``): the run goes on
        to its end and its summary reports the diverged cost.
        """
        sc = self.scenario
        for k, state in [(i, x[i]) for i in agents] + [(sc.num_agents + j, y[j])
                                                       for j in targets]:
            try:
                self.state_pubs[k](state, stamp)
            except conv.ConversionError as err:
                self.unpublishable_states += 1
                name = (sc.agent_names + sc.target_names)[k]
                text = (f'state of {name} not published (#{self.unpublishable_states}): '
                        f'{err}; the world diverged')
                if self.unpublishable_states == 1:
                    self.node.get_logger().error(text)
                else:
                    self.node.get_logger().error(text, throttle_duration_sec=1.0)

    def clock(self, t: float):
        self.pub[topics.CLOCK].publish(self._clock.encode(conv.stamp_parts(t)))

    def status(self):
        self.pub[topics.SIM_STATUS].publish(conv.sim_status_to_msg(self.world.status()))

    def events(self, events):
        for event in events:
            self.pub[topics.EVENTS].publish(conv.event_to_msg(event))

    def adopted(self, adopted):
        """Publish a new plan's msg (the pair's second item) on sim/active_plan, stamped now."""
        if adopted is not None:
            _, msg = adopted
            msg.header.stamp = conv.to_stamp(self.world.time)
            self.pub[topics.ACTIVE_PLAN].publish(msg)

    def diagnostics(self, msg):
        self.pub[topics.DIAGNOSTICS].publish(msg)

    def separation(self):
        """After world steps: the separation status at once if the pairs inside changed.

        A pair inside the safety radius for a single step between two 1 Hz reports is
        still reported (WARN), and so is the radius clearing again (OK).
        """
        status = self.separation_report.changes()
        if status is not None:
            self.diagnostics(diagnostics_msg(self.node.get_clock().now().to_msg(), [status]))

    def summary(self, summary, final_clock: float, wait: bool):
        """The final clock, then ``summary``; ``wait`` until subscribers have it."""
        # Logged before the summary goes out: a runner that hears it stops the graph at
        # once, and a log call after that would fail on the shut-down context.
        self.node.get_logger().info(
            f'done: {summary.steps} steps, total cost {summary.total_cost:.6g}, '
            f'{summary.switches} switches, {len(summary.captures)} captures, wall '
            f'{summary.wall_time:.2f} s ({summary.real_time_factor:.2f}× real time)')
        self.clock(final_clock)
        # The summary tells the runner to stop the graph: the final clock must be
        # delivered before it, or a subscriber may never see the run's last time.
        self.pub[topics.CLOCK].wait_for_all_acked(Duration(seconds=2.0))
        try:
            self.pub[topics.SUMMARY].publish(conv.summary_to_msg(summary))
        except Exception:   # rclpy's RCLError
            # The summary was written, and a runner that heard it stopped the graph while
            # publish() was returning: the context is gone. Anything else is a real error.
            if self.node.context.ok():
                raise
            return
        if wait:
            # Give subscribers the summary before this process (and its latch) goes.
            self.pub[topics.SUMMARY].wait_for_all_acked(Duration(seconds=5.0))
