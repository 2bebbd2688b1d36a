# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""sim_node: the ROS adapter of the core's lockstep run (:mod:`core.lockstep`) and
live run (:mod:`core.live_world`), parameter ``timing``.

Publishes the clock, every active entity's state, the targets' goals, the world's
status, events and, at the end, the run's summary (topics: :mod:`topics`).

* ``lockstep``: each step waits until every active agent's command for that step has
  arrived (and the plan in force at that time), then steps the core's :class:`World`.
* ``live``: the world runs on the node's clock (the wall clock times
  ``real_time_factor``, or ``/clock`` under ``use_sim_time``) at a fine step, holds each
  agent's newest command, and publishes states at ``state_rate`` stamped on that clock;
  it holds still at t = 0 until the first plan. Optional ``state_jitter``,
  ``command_latency``, ``command_drop`` and ``state_drop`` make it a harder world.

The rules — the plan in force, switches, the loss rule, cost accounting — are the
core's (:mod:`dot_assign_ros.core.run`); this node only moves messages.
"""

from __future__ import annotations

import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String
import yaml

from . import msg_conversions as conv
from . import topics
from .core.kinds import EntityStatus, Timing, values
from .core.live_world import LiveRun
from .core.lockstep import LockstepRun, Refused
from .core.planning import PlanError
from .core.run import LossRule, positive_seconds_problem
from .node_common import (command_frame, declare_scenario, diagnostics_msg, DropCounter,
                          PublisherGate, read_only, run_nodes, StateChannel,
                          subscribe_attributed)

__all__ = ['SimNode', 'main']

RUN_TIME_PARAMETERS = ('real_time_factor', 'command_timeout')
"""The parameters that may change during a run (:meth:`SimNode._on_set_parameters`)."""


def _parameter(node, name, default, description):
    descriptor = (ParameterDescriptor(description=description)
                  if name in RUN_TIME_PARAMETERS else read_only(description))
    return node.declare_parameter(name, default, descriptor).value


class SimNode(Node):
    """The world simulator node (see module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('sim', **kwargs)
        self.scenario = sc = declare_scenario(self)
        self.real_time = _parameter(self, 'real_time', False, 'pace steps to the wall clock')
        self.real_time_factor = _parameter(self, 'real_time_factor', 1.0,
                                           'sim seconds per wall second in real-time mode '
                                           '(> 0; may change during a run)')
        command_timeout = _parameter(self, 'command_timeout', 5.0,
                                     "wall seconds to wait for a step's commands before "
                                     'marking agents lost (> 0; may change during a run)')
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
        self.timing = _parameter(self, 'timing', 'lockstep', f'{values(Timing)}: wait for '
                                 "every step's commands, or run on the node's clock")
        if self.timing not in values(Timing):
            raise ValueError(f'parameter timing must be one of {values(Timing)}, '
                             f'got {self.timing!r}')
        problem = positive_seconds_problem('real_time_factor', self.real_time_factor)
        if problem:
            raise ValueError(problem)
        loss_rule = LossRule(command_timeout, self.startup_timeout)
        self.origin = None              # live: clock s at run time 0 (the first plan)
        if self.timing == Timing.LIVE:
            self.run = self._live_run(sc, loss_rule)
        else:
            self.run = LockstepRun(sc, loss_rule)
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
        # Commands and plans are taken with their publisher's GID: only the agent's own
        # controller may command it, only the assignment node may plan (PublisherGate).
        namespace = topics.graph_namespace(self.get_namespace())
        self.command_gates = []
        for i, name in enumerate(sc.agent_names):
            model = sc.models[sc.agent_models[i]]
            subscribe_attributed(self, conv.command_message_type(model),
                                 topics.CMD.relative(agent=name),
                                 lambda msg, gid, i=i: self._on_command(i, msg, gid),
                                 topics.CMD.profile)
            self.command_gates.append(PublisherGate(
                self, topics.CMD.resolve(namespace, agent=name),
                f'{namespace}/{name}/controller'))
        subscribe_attributed(self, DiagnosticArray, topics.PLAN.name, self._on_plan,
                             topics.PLAN.profile, decoder='rclpy')
        self.plan_gate = PublisherGate(self, topics.PLAN.resolve(namespace),
                                       f'{namespace}/assignment')
        self.held_commands = {}     # agent → (gid, step, u) from a publisher not yet named
        self.held_plans = []        # [(gid, plan, msg)], likewise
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
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.create_timer(0.05, self._check_deadline)
        self.create_timer(1.0, self._publish_diagnostics)
        self.pace_timer = None
        if self.timing == Timing.LIVE:
            # Two ticks per state period: each due sample goes out, the world integrated
            # up to it (commands act from the fine step they arrived at, whenever that is).
            self.create_timer(min(self.state_period / 2, sc.control_period)
                              / self._clock_rate(), self._live_tick)
        elif self.real_time:
            self.pace_timer = self.create_timer(sc.control_period / self.real_time_factor,
                                                self._try_advance)
        self.get_logger().info(
            f'scenario {sc.name!r}: {sc.num_agents} agents, {sc.num_targets} targets, '
            f'{sc.num_steps} steps of {sc.control_period} s'
            + (f' (live, states at {1 / self.state_period:g} Hz)' if self.timing == Timing.LIVE
               else ' (real time)' if self.real_time else ' (lockstep)'))

    @property
    def finished(self) -> bool:
        return self.run.finished

    # ---------------------------------------------------------------- live mode
    def _live_run(self, sc, loss_rule) -> LiveRun:
        """Declare the live-mode parameters and build the core's :class:`LiveRun`."""
        state_rate = _parameter(self, 'state_rate', 0.0, 'live: states published per '
                                's (Hz, > 0; 0: the control rate)')
        if state_rate < 0 or not math.isfinite(state_rate):
            raise ValueError(f'parameter state_rate must be finite and >= 0 Hz, '
                             f'got {state_rate}')
        jitter = _parameter(self, 'state_jitter', 0.0, 'live: each state sample time is '
                            'off its grid by up to this (s, < half the state period)')
        run = LiveRun(
            sc, loss_rule,
            substeps=_parameter(self, 'substeps', 4, 'live: fine steps per control '
                                'period the world is integrated at (commands act at them)'),
            command_latency=_parameter(self, 'command_latency', 0.0, 'live: injected '
                                       'delay (s) from a command arriving to its effect'),
            command_drop=_parameter(self, 'command_drop', 0.0, 'live: probability that '
                                    'a command is lost'),
            state_period=1.0 / state_rate if state_rate > 0 else None,
            state_jitter=jitter,
            state_drop=_parameter(self, 'state_drop', 0.0, 'live: probability that a '
                                  'published state sample is lost'),
            seed=_parameter(self, 'drop_seed', 0, 'live: seed of the jitter and drops'))
        self.state_period = run.state_period
        self.sim_time = bool(self.get_parameter('use_sim_time').value)
        self.wall_origin = None         # time.monotonic() then
        self.next_frozen_sample = 0.0   # clock s of the next t = 0 sample before the start
        return run

    def _clock_rate(self) -> float:
        """Run seconds per second of the node's clock."""
        return 1.0 if self.sim_time else self.real_time_factor

    def _clock_now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _run_time(self) -> float:
        """Run time τ (s) now: 0 until the first plan."""
        if self.origin is None:
            return 0.0
        if self.sim_time:
            return self._clock_now() - self.origin
        return self.real_time_factor * (time.monotonic() - self.wall_origin)

    def _live_tick(self):
        if not self.started or self.finished:
            return
        run = self.run
        if not run.running:
            # Held still at t = 0 until the first plan: the initial states, stamped now.
            now = self._clock_now()
            if now >= self.next_frozen_sample:
                self.next_frozen_sample = now + self.state_period / self._clock_rate()
                self._publish_states(*run.states_at(0.0), now)
            return
        tau = self._run_time()
        sample = run.due_sample(tau)
        if sample is not None:
            self._live_advance(sample)
            self._publish_states(*run.states_at(sample), self.origin + sample)
            run.lags.append((self._run_time() - sample) / self._clock_rate())
        self._live_advance(tau)
        if not self.sim_time:
            clock = Clock()
            clock.clock = conv.to_stamp(self.origin + self.world.time)
            self.pub[topics.CLOCK].publish(clock)
        if self.finished:
            self._finish()

    def _live_advance(self, tau):
        events, adopted = self.run.advance_to(tau)
        self._publish_events(events)
        if events:
            self.pub[topics.SIM_STATUS].publish(conv.sim_status_to_msg(self.world.status()))
        self._publish_adopted(adopted)

    def _publish_states(self, x, y, stamp):
        sc = self.scenario
        agents = self.run.published(self.world.active_agents())
        targets = self.run.published(self.world.active_targets())
        for i in agents:
            self.state_pubs[i](x[i], stamp)
        for j in targets:
            self.state_pubs[sc.num_agents + j](y[j], stamp)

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

    # ------------------------------------------------------------- parameters
    def _on_set_parameters(self, parameters):
        """Validate and apply ``real_time_factor`` and ``command_timeout`` set at run
        time (``ros2 param set``); the others are read-only. All or none apply."""
        changes = {}
        for parameter in parameters:
            if parameter.name not in RUN_TIME_PARAMETERS:
                continue
            problem = positive_seconds_problem(parameter.name, parameter.value)
            if problem is None and parameter.name == 'real_time_factor' and not self.real_time:
                problem = ('real_time_factor has no effect: this sim steps in lockstep '
                           '(real_time is false)' if self.timing == Timing.LOCKSTEP else
                           'real_time_factor of a live sim is read at start-up')
            if problem:
                self.get_logger().warning(f'refused parameter change: {problem}')
                return SetParametersResult(successful=False, reason=problem)
            changes[parameter.name] = float(parameter.value)
        if 'real_time_factor' in changes:
            self._set_real_time_factor(changes['real_time_factor'])
        if 'command_timeout' in changes:
            self.run.loss_rule.set('command_timeout', changes['command_timeout'])
        if changes:
            self.get_logger().info(f'parameters changed: {changes}')
        return SetParametersResult(successful=True)

    def _set_real_time_factor(self, factor: float):
        """Pace from now on at ``factor``: the wall anchor moves so that the current
        sim time is due now, and the pacing timer ticks at the new step period."""
        now = time.monotonic()
        run = self.run
        if run.wall_start is not None:
            due = run.wall_start + self.world.time / self.real_time_factor
            run.wall_start = min(now, due) - self.world.time / factor
        self.real_time_factor = factor
        self.pace_timer.timer_period_ns = int(round(1e9 * self.scenario.control_period
                                                    / factor))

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
        if self.timing == Timing.LIVE:
            self.pub[topics.SIM_STATUS].publish(conv.sim_status_to_msg(self.world.status()))
        else:
            self._begin_step()

    def _on_command(self, agent, msg, gid):
        sc = self.scenario
        model = sc.models[sc.agent_models[agent]]
        try:
            if isinstance(msg, conv.ConversionError):      # undecodable bytes
                raise msg
            u = conv.msg_to_command(msg, model)
            # Lockstep: the step the command is for; live: its stamp (s on the clock).
            step = (conv.stamp_to_seconds(msg.header.stamp) if self.timing == Timing.LIVE
                    else conv.stamp_to_step(msg.header.stamp, sc.control_period))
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
        arrived = None
        if self.timing == Timing.LIVE:
            arrived = self._run_time()
        else:
            try:
                self.run.check_command(agent, step)
            except Refused as refused:
                self.drops.drop(refused.reason, str(refused))
                return
        verdict = self.command_gates[agent].verdict(gid)
        if verdict is None:
            self.held_commands[agent] = (gid, step, u, arrived)
            return
        if not verdict:
            self._drop_foreign(self.command_gates[agent], gid, f'command for agent_{agent}')
            return
        self._accept_command(agent, step, u, arrived)

    def _accept_command(self, agent, step, u, arrived=None):
        if self.timing == Timing.LIVE:
            origin = self.origin if self.origin is not None else self._clock_now()
            try:
                self.run.take_command(agent, u, step - origin, arrived)
            except Refused as refused:
                self.drops.drop(refused.reason, str(refused))
            return
        self.run.take_command(agent, step, u)
        if not self.real_time:
            self._try_advance()

    def _drop_foreign(self, gate, gid, what):
        self.drops.drop('foreign_publisher', f'{what} on {gate.topic} from '
                                             f'{gate.foreign[gid]}, not {gate.expected}')

    def _release_held(self):
        """Decide the held messages whose publishers the graph now names."""
        for agent, (gid, step, u, arrived) in list(self.held_commands.items()):
            gate = self.command_gates[agent]
            verdict = gate.verdict(gid)
            if verdict is None:
                continue
            del self.held_commands[agent]
            if not verdict:
                self._drop_foreign(gate, gid, f'command for agent_{agent}')
            elif self.timing == Timing.LIVE and not self.finished:
                self._accept_command(agent, step, u, arrived)
            elif (step == self.world.step_index and not self.finished
                  and self.world.agent_status[agent] == EntityStatus.ACTIVE):
                self._accept_command(agent, step, u)
        for held in list(self.held_plans):
            gid, plan, msg = held
            verdict = self.plan_gate.verdict(gid)
            if verdict is None:
                continue
            self.held_plans.remove(held)
            if not verdict:
                self._drop_foreign(self.plan_gate, gid, f'plan {plan.plan_id}')
            else:
                self._take_plan(plan, msg)

    def _on_plan(self, msg, gid):
        try:
            if isinstance(msg, conv.ConversionError):      # undecodable bytes
                raise msg
            plan, _ = conv.msg_to_plan(msg)
        except conv.ConversionError as err:
            self.drops.drop('bad_plan', str(err))
            return
        try:
            self.run.check_plan(plan)
        except PlanError as err:
            self.drops.drop(err.reason, str(err))
            return
        verdict = self.plan_gate.verdict(gid)
        if verdict is None:
            self.held_plans = self.held_plans[-3:] + [(gid, plan, msg)]
            return
        if not verdict:
            self._drop_foreign(self.plan_gate, gid, f'plan {plan.plan_id}')
            return
        self._take_plan(plan, msg)

    def _take_plan(self, plan, msg):
        if self.timing == Timing.LIVE:
            if self.run.take_plan(plan, self._run_time(), msg):     # the world starts now
                self.origin, self.wall_origin = self._clock_now(), time.monotonic()
            return
        self._publish_adopted(self.run.take_plan(plan, msg))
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
        if self.held_commands or self.held_plans:
            self._release_held()
        lost = (self.run.overdue(self._run_time()) if self.timing == Timing.LIVE
                else self.run.overdue())
        if lost:
            self.get_logger().error(
                f'no command for step {self.world.step_index} from '
                f'{[self.scenario.agent_names[e.agent] for e in lost]} within '
                f'{self.run.loss_rule.limit(self.world.step_index)} s: marking them lost')
            self._publish_events(lost)
            if self.timing == Timing.LIVE:
                self.pub[topics.SIM_STATUS].publish(conv.sim_status_to_msg(self.world.status()))
            else:
                self._try_advance()

    # ------------------------------------------------------------------ the end
    def _finish(self):
        if self.timing == Timing.LIVE:
            summary = self.run.summary(time.monotonic() - self.wall_origin, self.drops.total)
        else:
            summary = self.run.summary(self.drops.total)
        # Logged before the summary goes out: a runner that hears it stops the graph at
        # once, and a log call after that would fail on the shut-down context.
        self.get_logger().info(
            f'done: {summary.steps} steps, total cost {summary.total_cost:.6g}, '
            f'{summary.switches} switches, {len(summary.captures)} captures, wall '
            f'{summary.wall_time:.2f} s ({summary.real_time_factor:.2f}× real time)')
        clock = Clock()
        clock.clock = conv.to_stamp(self.world.time + (self.origin or 0.0))
        self.pub[topics.CLOCK].publish(clock)
        # The summary tells the runner to stop the graph: the final clock must be
        # delivered before it, or a subscriber may never see the run's last time.
        self.pub[topics.CLOCK].wait_for_all_acked(Duration(seconds=2.0))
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
        counts = {'step': self.world.step_index, 'lost_agents': len(self.run.lost),
                  'clamped_commands': self.world.clamped_commands}
        counts.update(self.drops.as_values())
        if self.timing == Timing.LIVE:
            counts.update(injected_command_drops=self.run.dropped['command'],
                          injected_state_drops=self.run.dropped['state'],
                          skipped_state_samples=self.run.skipped_samples)
        name = self.get_fully_qualified_name()
        entries = [(name, f'step {self.world.step_index}', counts)]
        # A second publisher on a command topic or plan gets a status of its own.
        for gate in self.command_gates + [self.plan_gate]:
            entry = gate.diagnostics_entry(name)
            if entry is not None:
                entries.append(entry)
        self.pub[topics.DIAGNOSTICS].publish(diagnostics_msg(
            self.get_clock().now().to_msg(), entries))


def main(args=None):
    return run_nodes('sim_node', lambda nodes: nodes.append(SimNode()), args,
                     done=lambda nodes: nodes[0].finished and nodes[0].exit_when_done)


if __name__ == '__main__':
    sys.exit(main())
