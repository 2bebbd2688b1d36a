"""sim_node: the ROS adapter of the core's lockstep run (:mod:`core.lockstep`).

Publishes the clock, every active entity's state, the targets' goals, the world's
status, events and, at the end, the run's summary (topics: :mod:`topics`). Each
step waits until every active agent's command for that step has arrived (and the
plan in force at that time), then steps the core's :class:`World` exactly. The
rules — the plan in force, switches, the loss rule, cost accounting — are the
core's (:mod:`dot_assign_ros.core.run`); this node only moves messages.
"""

from __future__ import annotations

import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String
import yaml

from . import msg_conversions as conv
from . import topics
from .core.lockstep import LockstepRun, Refused
from .core.run import LossRule
from .node_common import (command_frame, declare_scenario, diagnostics_msg, DropCounter,
                          run_nodes, StateChannel, subscribe_decoded)

__all__ = ['SimNode', 'main']


def _parameter(node, name, default, description):
    return node.declare_parameter(name, default, ParameterDescriptor(
        description=description, read_only=True)).value


class SimNode(Node):
    """The world simulator node (see module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('sim', **kwargs)
        self.scenario = sc = declare_scenario(self)
        self.real_time = _parameter(self, 'real_time', False, 'pace steps to the wall clock')
        self.real_time_factor = _parameter(self, 'real_time_factor', 1.0,
                                           'sim seconds per wall second in real-time mode')
        command_timeout = _parameter(self, 'command_timeout', 5.0,
                                     "wall seconds to wait for a step's commands before "
                                     'marking agents lost')
        self.startup_timeout = _parameter(self, 'startup_timeout', 120.0,
                                          "wall seconds to wait for the first step's "
                                          'commands (graph start-up)')
        self.world_frame = _parameter(self, 'world_frame', 'map',
                                      'REP-105 world-fixed frame of all states')
        self.exit_when_done = _parameter(self, 'exit_when_done', True,
                                         'stop spinning once the summary is delivered')
        self.wait_for = [name for name in _parameter(
            self, 'wait_for', [''], 'names that must report on sim/ready before the first '
            'step (a recorder, the runner); bounded by startup_timeout') if name]
        if not self.real_time_factor > 0:
            raise ValueError(f'parameter real_time_factor must be > 0, got '
                             f'{self.real_time_factor}')
        self.run = LockstepRun(sc, LossRule(command_timeout, self.startup_timeout))
        self.world = self.run.world
        self.drops = DropCounter(self.get_logger())
        channels = [StateChannel(sc.models[m]) for m in sc.agent_models + sc.target_models]
        self.state_pubs = [self._state_publishers(name, channel) for name, channel in
                           zip(sc.agent_names + sc.target_names, channels)]
        self.goal_pubs = [self.create_publisher(c.msg_type, topics.GOAL.relative(target=name),
                                                topics.GOAL.profile)
                          for name, c in zip(sc.target_names, channels[sc.num_agents:])]
        self.target_channels = channels[sc.num_agents:]
        publish = {t: self.create_publisher(msg_type, t.name, t.profile) for t, msg_type in (
            (topics.CLOCK, Clock), (topics.SIM_STATUS, DiagnosticArray),
            (topics.ACTIVE_PLAN, DiagnosticArray), (topics.EVENTS, DiagnosticArray),
            (topics.SUMMARY, DiagnosticArray), (topics.DIAGNOSTICS, DiagnosticArray),
            (topics.SCENARIO, String))}
        self.pub = publish
        for i, name in enumerate(sc.agent_names):
            model = sc.models[sc.agent_models[i]]
            subscribe_decoded(self, conv.command_message_type(model),
                              topics.CMD.relative(agent=name),
                              lambda msg, i=i: self._on_command(i, msg), topics.CMD.profile)
        self.create_subscription(DiagnosticArray, topics.PLAN.name, self._on_plan,
                                 topics.PLAN.profile)
        self.create_subscription(String, topics.READY.name, self._on_ready,
                                 topics.READY.profile)
        self.ready = set()
        self.started = False
        self.created_at = time.monotonic()
        # The scenario (YAML), latched: a bag of the run holds the models it was run with.
        publish[topics.SCENARIO].publish(String(data=yaml.safe_dump(sc.to_dict(),
                                                                    sort_keys=False)))
        for j, pub in enumerate(self.goal_pubs):
            pub.publish(self.target_channels[j].to_msg(
                sc.target_goals[j], 0.0, self.world_frame, f'{sc.target_names[j]}/goal'))
        self.create_timer(0.05, self._check_deadline)
        self.create_timer(1.0, self._publish_diagnostics)
        if self.real_time:
            self.create_timer(sc.control_period / self.real_time_factor, self._try_advance)
        self.get_logger().info(
            f'scenario {sc.name!r}: {sc.num_agents} agents, {sc.num_targets} targets, '
            f'{sc.num_steps} steps of {sc.control_period} s'
            + (' (real time)' if self.real_time else ' (lockstep)'))

    @property
    def finished(self) -> bool:
        return self.run.finished

    # ---------------------------------------------------------------- publishing
    def _state_publishers(self, name, channel):
        """publish(state, t) for an entity's state topics (odom, and state if needed)."""
        from nav_msgs.msg import Odometry
        from sensor_msgs.msg import JointState
        model, frame, body = channel.model, self.world_frame, f'{name}/base_link'
        odom_pub = self.create_publisher(Odometry, topics.ODOM.relative(entity=name),
                                         topics.ODOM.profile)
        state_pub = (None if channel.exact_odometry else self.create_publisher(
            JointState, topics.STATE.relative(entity=name), topics.STATE.profile))
        # rclpy serializes in publish(), so one message per topic is refilled each step.
        odometry, joint_state = Odometry(), JointState()

        def publish(state, t):
            odom_pub.publish(conv.state_to_odometry(state, model, t, frame, body,
                                                    out=odometry))
            if state_pub is not None:
                state_pub.publish(conv.state_to_joint_state(state, model, t, frame,
                                                            out=joint_state))
        return publish

    def _publish_world(self):
        world, sc, t = self.world, self.scenario, self.world.time
        clock = Clock()
        clock.clock = conv.to_stamp(t)
        self.pub[topics.CLOCK].publish(clock)
        self.pub[topics.SIM_STATUS].publish(conv.sim_status_to_msg(world.status()))
        for i in world.active_agents():
            self.state_pubs[i](world.x[i], t)
        for j in world.active_targets():
            self.state_pubs[sc.num_agents + j](world.y[j], t)

    def _publish_events(self, events):
        for event in events:
            self.pub[topics.EVENTS].publish(conv.event_to_msg(event))

    def _begin_step(self):
        self._publish_events(self.run.begin_step())
        self._publish_world()
        self._publish_adopted(self.run.adopt())

    def _publish_adopted(self, adopted):
        if adopted is not None:
            _, msg = adopted
            msg.header.stamp = conv.to_stamp(self.world.time)   # when the world adopted it
            self.pub[topics.ACTIVE_PLAN].publish(msg)

    # ----------------------------------------------------------------- inputs
    def _on_ready(self, msg):
        self.ready.add(msg.data)
        self._maybe_start()

    def _maybe_start(self):
        """Publish the first step once everyone in ``wait_for`` is listening."""
        if self.started:
            return
        waiting = [name for name in self.wait_for if name not in self.ready]
        if waiting:
            if time.monotonic() - self.created_at < self.startup_timeout:
                return
            self.get_logger().error(f'{waiting} did not report ready within '
                                    f'{self.startup_timeout} s; starting without them')
        self.started = True
        self._begin_step()

    def _on_command(self, agent, msg):
        sc = self.scenario
        model = sc.models[sc.agent_models[agent]]
        try:
            if isinstance(msg, conv.ConversionError):      # undecodable bytes
                raise msg
            u = conv.msg_to_command(msg, model)
            step = conv.stamp_to_step(msg.header.stamp, sc.control_period)
            frame = command_frame(model, sc.agent_names[agent], self.world_frame)
            if msg.header.frame_id != frame:
                raise conv.ConversionError(f'{conv.command_message_type(model).__name__}'
                                           '.header.frame_id is '
                                           f'{msg.header.frame_id!r}, expected {frame!r}')
        except conv.ConversionError as err:
            self.drops.drop('bad_command', f'agent_{agent}: {err}')
            return
        if self.finished:
            return
        try:
            self.run.take_command(agent, step, u)
        except Refused as refused:
            self.drops.drop(refused.reason, str(refused))
            return
        if not self.real_time:
            self._try_advance()

    def _on_plan(self, msg):
        try:
            plan, _ = conv.msg_to_plan(msg)
            self._publish_adopted(self.run.take_plan(plan, msg))
        except conv.ConversionError as err:
            self.drops.drop('bad_plan', str(err))
            return
        except Refused as refused:
            self.drops.drop(refused.reason, str(refused))
            return
        if not self.real_time:
            self._try_advance()

    # ------------------------------------------------------------------ stepping
    def _try_advance(self):
        while self.run.ready():
            if self.real_time:
                # Pace: at most one step per timer tick, never ahead of the wall clock.
                if time.monotonic() < self.run.wall_start + self.world.time / \
                        self.real_time_factor:
                    return
            self._publish_events(self.run.advance())
            if self.finished:
                self._finish()
                return
            self._begin_step()
            if self.real_time:
                return

    def _check_deadline(self):
        self._maybe_start()
        lost = self.run.overdue()
        if lost:
            self.get_logger().error(
                f'no command for step {self.world.step_index} from '
                f'{[self.scenario.agent_names[e.agent] for e in lost]} within '
                f'{self.run.loss_rule.limit(self.world.step_index)} s: marking them lost')
            self._publish_events(lost)
            self._try_advance()

    # ------------------------------------------------------------------ the end
    def _finish(self):
        summary = self.run.summary(self.drops.total)
        # Logged before the summary goes out: a runner that hears it stops the graph at
        # once, and a log call after that would fail on the shut-down context.
        self.get_logger().info(
            f'done: {summary.steps} steps, total cost {summary.total_cost:.6g}, '
            f'{summary.switches} switches, {len(summary.captures)} captures, wall '
            f'{summary.wall_time:.2f} s ({summary.real_time_factor:.2f}× real time)')
        clock = Clock()
        clock.clock = conv.to_stamp(self.world.time)
        self.pub[topics.CLOCK].publish(clock)
        try:
            self.pub[topics.SUMMARY].publish(conv.summary_to_msg(summary))
        except Exception:   # rclpy's RCLError
            # The summary was written, and a runner that heard it stopped the graph while
            # publish() was returning: the context is gone. Anything else is a real error.
            if self.context.ok():
                raise
            return
        if self.exit_when_done:
            # Give subscribers the summary before this process (and its latch) goes.
            self.pub[topics.SUMMARY].wait_for_all_acked(Duration(seconds=5.0))

    def _publish_diagnostics(self):
        counts = {'step': self.world.step_index, 'lost_agents': len(self.run.lost)}
        counts.update(self.drops.as_values())
        self.pub[topics.DIAGNOSTICS].publish(diagnostics_msg(
            self.get_clock().now().to_msg(),
            [(self.get_fully_qualified_name(), f'step {self.world.step_index}', counts)]))


def main(args=None):
    return run_nodes('sim_node', lambda nodes: nodes.append(SimNode()), args,
                     done=lambda nodes: nodes[0].finished and nodes[0].exit_when_done)


if __name__ == '__main__':
    sys.exit(main())
