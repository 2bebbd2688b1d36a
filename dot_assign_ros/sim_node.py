"""sim_node: owns the world and steps it in lockstep with the controllers.

Publishes ``/clock``, every active entity's state, the targets' goals, the
world's status, capture/loss events and, at the end, the run's summary.
Each step waits until every active agent's command for that step has
arrived (and the plan in force at that time), then applies the commands with
zero-order hold and steps exactly with the core's :class:`World`.

Missing-command rule: an active agent whose command for a step has not
arrived ``command_timeout`` wall seconds after the step became commandable
(``startup_timeout`` for the first step) is marked *lost*: it leaves the
world, its target is freed, and the assignment node re-plans.
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from . import msg_conversions as conv
from . import qos
from .core.planning import check_plan, count_switches, PlanError, Pricing
from .core.world import World
from .node_common import (command_frame, declare_scenario, diagnostics_msg, DropCounter,
                          read_only, run_nodes, StateChannel, subscribe_decoded)

__all__ = ['SimNode', 'main']


class SimNode(Node):
    """The world simulator node (see module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('sim', **kwargs)
        self.scenario = declare_scenario(self)
        self.real_time = self.declare_parameter(
            'real_time', False,
            read_only(description='pace steps to the wall clock')).value
        # The two parameters that may change during a run (see _on_set_parameters).
        self.real_time_factor = self.declare_parameter(
            'real_time_factor', 1.0,
            ParameterDescriptor(description='sim seconds per wall second in real-time '
                                            'mode (> 0; may change during a run)')).value
        self.command_timeout = self.declare_parameter(
            'command_timeout', 5.0,
            ParameterDescriptor(description='wall seconds to wait for a step\'s commands '
                                            'before marking agents lost (> 0; may change '
                                            'during a run)')).value
        self.startup_timeout = self.declare_parameter(
            'startup_timeout', 120.0,
            read_only(description='wall seconds to wait for the first step\'s '
                                  'commands (graph start-up)')).value
        self.world_frame = self.declare_parameter(
            'world_frame', 'map',
            read_only(description='REP-105 world-fixed frame of all states')).value
        self.exit_when_done = self.declare_parameter(
            'exit_when_done', True,
            read_only(description='stop spinning once the summary is '
                                  'delivered')).value
        self.wait_for = list(self.declare_parameter(
            'wait_for', [''],
            read_only(description='names that must report on /sim/ready before '
                                  'the first step (a recorder, the runner); '
                                  'bounded by startup_timeout')).value)
        self.wait_for = [name for name in self.wait_for if name]
        for name, value in (('real_time_factor', self.real_time_factor),
                            ('command_timeout', self.command_timeout),
                            ('startup_timeout', self.startup_timeout)):
            problem = _positive_seconds_problem(name, value)
            if problem:
                raise ValueError(problem)

        sc = self.scenario
        self.pricing = Pricing(sc.models, 'digital', sc.control_period)
        self.world = World(sc, self.pricing)
        self.drops = DropCounter(self.get_logger())
        self.agent_channels = [StateChannel(sc.models[m]) for m in sc.agent_models]
        self.target_channels = [StateChannel(sc.models[m]) for m in sc.target_models]

        self.clock_pub = self.create_publisher(Clock, '/clock', qos.CLOCK)
        self.status_pub = self.create_publisher(DiagnosticArray, '/sim/status', qos.LATCHED)
        self.active_plan_pub = self.create_publisher(DiagnosticArray, '/sim/active_plan',
                                                     qos.LATCHED)
        self.event_pub = self.create_publisher(DiagnosticArray, '/sim/captures', qos.EVENTS)
        self.summary_pub = self.create_publisher(DiagnosticArray, '/sim/summary',
                                                 qos.LATCHED)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # The scenario (YAML), latched: a bag of the run holds the models it was run with.
        self.scenario_pub = self.create_publisher(String, '/sim/scenario', qos.LATCHED)
        self.agent_pubs = [self._state_publishers(name, ch)
                           for name, ch in zip(sc.agent_names, self.agent_channels)]
        self.target_pubs = [self._state_publishers(name, ch)
                            for name, ch in zip(sc.target_names, self.target_channels)]
        self.goal_pubs = [self.create_publisher(ch.msg_type, f'/{name}/goal', qos.LATCHED)
                          for name, ch in zip(sc.target_names, self.target_channels)]
        for i, name in enumerate(sc.agent_names):
            model = sc.models[sc.agent_models[i]]
            subscribe_decoded(self, conv.command_message_type(model), f'/{name}/cmd',
                              lambda msg, i=i: self._on_command(i, msg), qos.COMMAND)
        self.create_subscription(DiagnosticArray, '/plan', self._on_plan, qos.PLANS)
        self.ready = set()
        self.create_subscription(String, '/sim/ready', self._on_ready, qos.EVENTS)

        self.commands = {}
        self.plans = {}
        self.current_plan = None
        self.current_plan_msg = None
        self.switches = 0
        self.adopted_plans = 0
        self.assignment_time = 0.0
        self.lost = []
        self.removed = []
        self.finished = False
        self.summary = None
        self.wall_start = None
        self.commandable_since = None
        self.last_step_wall = None
        self.first_step_wall = None      # when step 0's commands were all in (plan made)

        self.started = False
        self.created_at = time.monotonic()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.scenario_pub.publish(String(data=yaml.safe_dump(sc.to_dict(), sort_keys=False)))
        self._publish_goals()
        self.create_timer(0.05, self._check_deadline)
        self.create_timer(1.0, self._publish_diagnostics)
        self.pace_timer = None
        if self.real_time:
            period = sc.control_period / self.real_time_factor
            self.pace_timer = self.create_timer(period, self._try_advance)
        self.get_logger().info(
            f'scenario {sc.name!r}: {sc.num_agents} agents, {sc.num_targets} targets, '
            f'{sc.num_steps} steps of {sc.control_period} s'
            + (' (real time)' if self.real_time else ' (lockstep)'))

    # ---------------------------------------------------------------- publishing
    def _state_publishers(self, name, channel):
        """[(publisher, message reused every step)] for an entity's state topics."""
        from nav_msgs.msg import Odometry
        from sensor_msgs.msg import JointState
        pubs = [(self.create_publisher(Odometry, f'/{name}/odom', qos.STATE), Odometry())]
        if not channel.exact_odometry:
            pubs.append((self.create_publisher(JointState, f'/{name}/state', qos.STATE),
                         None))
        return pubs

    def _publish_state(self, pubs, name, model, state, t):
        # rclpy serializes in publish(), so one message per topic can be refilled each step.
        publisher, odometry = pubs[0]
        publisher.publish(conv.state_to_odometry(state, model, t, self.world_frame,
                                                 f'{name}/base_link', out=odometry))
        if len(pubs) > 1:
            publisher, joint_state = pubs[1]
            joint_state = conv.state_to_joint_state(state, model, t, self.world_frame,
                                                    out=joint_state)
            pubs[1] = (publisher, joint_state)
            publisher.publish(joint_state)

    def _publish_goals(self):
        sc = self.scenario
        for j, pub in enumerate(self.goal_pubs):
            pub.publish(self.target_channels[j].to_msg(
                sc.target_goals[j], 0.0, self.world_frame, f'{sc.target_names[j]}/goal'))

    def _begin_step(self):
        """Apply the step's events, then publish the world at the current time."""
        world, sc = self.world, self.scenario
        for event in world.apply_due_events():
            kind = 'removed' if event.type == 'agent_removed' else 'appeared'
            if event.type == 'agent_removed':
                self.removed.append(event.index)
                self.event_pub.publish(conv.event_to_msg(world.time, kind, agent=event.index))
            else:
                self.event_pub.publish(conv.event_to_msg(world.time, kind, target=event.index))
        t = world.time
        clock = Clock()
        clock.clock = conv.to_stamp(t)
        self.clock_pub.publish(clock)
        self.status_pub.publish(conv.sim_status_to_msg(
            t, world.step_index, world.next_event_time(), world.agent_status,
            world.target_status))
        for i in world.active_agents():
            self._publish_state(self.agent_pubs[i], sc.agent_names[i],
                                sc.models[sc.agent_models[i]], world.x[i], t)
        for j in world.active_targets():
            self._publish_state(self.target_pubs[j], sc.target_names[j],
                                sc.models[sc.target_models[j]], world.y[j], t)
        self.commands = {i: u for i, u in self.commands.items()
                         if u[0] == world.step_index}
        self.commandable_since = None
        if self.wall_start is None:
            self.wall_start = time.monotonic()
        self._adopt_plan()

    # ------------------------------------------------------------- parameters
    def _on_set_parameters(self, parameters):
        """Validate and apply ``real_time_factor`` and ``command_timeout`` set at run
        time (``ros2 param set``); the others are read-only. All or none apply."""
        from rcl_interfaces.msg import SetParametersResult
        changes = {}
        for parameter in parameters:
            if parameter.name not in ('real_time_factor', 'command_timeout'):
                continue
            problem = _positive_seconds_problem(parameter.name, parameter.value)
            if problem is None and parameter.name == 'real_time_factor' and not self.real_time:
                problem = ('real_time_factor has no effect: this sim steps in lockstep '
                           '(real_time is false)')
            if problem:
                self.get_logger().warning(f'refused parameter change: {problem}')
                return SetParametersResult(successful=False, reason=problem)
            changes[parameter.name] = float(parameter.value)
        if 'real_time_factor' in changes:
            self._set_real_time_factor(changes['real_time_factor'])
        if 'command_timeout' in changes:
            self.command_timeout = changes['command_timeout']
        if changes:
            self.get_logger().info(f'parameters changed: {changes}')
        return SetParametersResult(successful=True)

    def _set_real_time_factor(self, factor: float):
        """Pace from now on at ``factor``: the wall anchor moves so that the current
        sim time is due now, and the pacing timer ticks at the new step period."""
        now = time.monotonic()
        if self.wall_start is not None:
            due = self.wall_start + self.world.time / self.real_time_factor
            self.wall_start = min(now, due) - self.world.time / factor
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
        self._begin_step()

    def _on_command(self, agent, msg):
        model = self.scenario.models[self.scenario.agent_models[agent]]
        try:
            if isinstance(msg, conv.ConversionError):      # undecodable bytes
                raise msg
            u = conv.msg_to_command(msg, model)
            step = conv.stamp_to_step(msg.header.stamp, self.scenario.control_period)
            frame = command_frame(model, self.scenario.agent_names[agent], self.world_frame)
            if msg.header.frame_id != frame:
                raise conv.ConversionError(f'{conv.command_message_type(model).__name__}'
                                           '.header.frame_id is '
                                           f'{msg.header.frame_id!r}, expected {frame!r}')
        except conv.ConversionError as err:
            self.drops.drop('bad_command', f'agent_{agent}: {err}')
            return
        if self.finished:
            return
        if self.world.agent_status[agent] != 'active':
            self.drops.drop('inactive_agent', f'command from agent_{agent} '
                                              f'({self.world.agent_status[agent]})')
            return
        if step != self.world.step_index:
            self.drops.drop('stale_or_future_stamp',
                            f'agent_{agent} command for step {step} at step '
                            f'{self.world.step_index}')
            return
        self.commands[agent] = (step, u)
        if not self.real_time:
            self._try_advance()

    def _on_plan(self, msg):
        try:
            plan, _ = conv.msg_to_plan(msg)
        except conv.ConversionError as err:
            self.drops.drop('bad_plan', str(err))
            return
        sc = self.scenario
        try:
            check_plan(plan, sc.num_agents, sc.num_targets, sc.control_period,
                       active_agents=self.world.active_agents(), now=self.world.time)
        except PlanError as err:
            self.drops.drop(err.reason, str(err))
            return
        self.plans[plan.plan_id] = (plan, msg)
        if self._adopt_plan() and not self.real_time:
            self._try_advance()

    def _plan_in_force(self):
        """The newest received plan made at or before now and still valid now."""
        t = self.world.time
        eps = 1e-9 * max(1.0, t)
        best = None
        for plan, msg in self.plans.values():
            if plan.time <= t + eps and t < plan.valid_until - eps:
                if best is None or (plan.time, plan.plan_id) > (best[0].time, best[0].plan_id):
                    best = (plan, msg)
        return best

    def _adopt_plan(self) -> bool:
        """Switch the world to the plan in force; True if one is in force."""
        found = self._plan_in_force()
        if found is None:
            return False
        plan, msg = found
        if self.current_plan is None or plan.plan_id != self.current_plan.plan_id:
            if self.current_plan is not None:
                active = set(self.world.active_agents())
                previous = {a: t for a, t in self.current_plan.assignment.items() if a in active}
                self.switches += count_switches(previous, plan.assignment)
            self.current_plan = plan
            self.adopted_plans += 1
            self.assignment_time += plan.compute_time
            self.world.set_assignment({a: t for a, t in plan.assignment.items()
                                       if self.world.agent_status[a] == 'active'})
            msg.header.stamp = conv.to_stamp(self.world.time)   # when the world adopted it
            self.active_plan_pub.publish(msg)
            # Keep only plans that can still come into force.
            self.plans = {k: v for k, v in self.plans.items() if v[0].time >= plan.time}
        if self.commandable_since is None:
            self.commandable_since = time.monotonic()
        return True

    # ------------------------------------------------------------------ stepping
    def _step_ready(self) -> bool:
        if self.finished or self.commandable_since is None:
            return False
        return all(i in self.commands for i in self.world.active_agents())

    def _try_advance(self):
        if not self._step_ready():
            return
        if self.real_time:
            # Pace: at most one step per timer tick, never ahead of the wall clock.
            due = self.wall_start + self.world.time / self.real_time_factor
            if time.monotonic() < due:
                return
        world = self.world
        if self.first_step_wall is None:
            self.first_step_wall = time.monotonic()
        u = np.zeros((len(world.agent_status), world.input_dim))
        for i, (_, command) in self.commands.items():
            u[i] = command
        captures = world.step(u)
        for capture in captures:
            self.event_pub.publish(conv.event_to_msg(capture.time, 'captured',
                                                     agent=capture.agent,
                                                     target=capture.target))
        if world.done:
            self._finish()
            return
        self._begin_step()
        if not self.real_time:
            self._try_advance()

    def _check_deadline(self):
        self._maybe_start()
        if self.finished or self.commandable_since is None:
            return
        limit = self.startup_timeout if self.world.step_index == 0 else self.command_timeout
        if time.monotonic() - self.commandable_since < limit:
            return
        missing = [i for i in self.world.active_agents() if i not in self.commands]
        if not missing:
            return
        names = [self.scenario.agent_names[i] for i in missing]
        self.get_logger().error(
            f'no command for step {self.world.step_index} from {names} within {limit} s: '
            'marking them lost')
        self.world.mark_lost(missing)
        self.lost.extend(missing)
        for i in missing:
            self.event_pub.publish(conv.event_to_msg(self.world.time, 'lost', agent=i))
        self._try_advance()

    # ------------------------------------------------------------------ the end
    def _finish(self):
        world, sc = self.world, self.scenario
        self.finished = True
        now = time.monotonic()
        wall = now - self.wall_start
        stepping = now - self.first_step_wall if self.first_step_wall is not None else 0.0
        summary = {
            'scenario': sc.name, 'agents': sc.num_agents, 'targets': sc.num_targets,
            'steps': world.step_index, 'sim_time': float(world.time),
            'total_cost': float(world.cumulative_cost.sum()),
            'remaining_cost': float(world.remaining_cost()),
            'switches': self.switches, 'plans': self.adopted_plans,
            'assignment_time': float(self.assignment_time),
            'captures': len(world.captures),
            'capture_list': [f'{c.time!r}:{c.agent}:{c.target}' for c in world.captures],
            'lost_agents': [sc.agent_names[i] for i in self.lost],
            'removed_agents': [sc.agent_names[i] for i in self.removed],
            'final_assignment': [f'{i}:{world.assigned[i]}' for i in world.active_agents()
                                 if world.assigned[i] >= 0],
            'wall_time': float(wall),
            'real_time_factor': float(world.time / wall) if wall > 0 else float('inf'),
            # Lockstep speed once the first plan is in: the benchmarks' steps per second.
            'stepping_wall_time': float(stepping),
            'steps_per_second': (float((world.step_index - 1) / stepping) if stepping > 0
                                 else float('inf')),
            'dropped_messages': self.drops.total,
        }
        self.summary = summary
        # Logged before the summary goes out: a runner that hears it stops the graph at
        # once, and a log call after that would fail on the shut-down context.
        self.get_logger().info(
            f'done: {world.step_index} steps, total cost {summary["total_cost"]:.6g}, '
            f'{summary["switches"]} switches, {len(world.captures)} captures, '
            f'wall {wall:.2f} s ({summary["real_time_factor"]:.2f}× real time)')
        clock = Clock()
        clock.clock = conv.to_stamp(world.time)
        self.clock_pub.publish(clock)
        try:
            self.summary_pub.publish(conv.summary_to_msg(world.time, summary,
                                                         world.cumulative_cost))
        except Exception:   # rclpy's RCLError
            # The summary was written, and a runner that heard it stopped the graph while
            # publish() was returning: the context is gone. Anything else is a real error.
            if self.context.ok():
                raise
            return
        if self.exit_when_done:
            # Give subscribers the summary before this process (and its latch) goes.
            self.summary_pub.wait_for_all_acked(Duration(seconds=5.0))

    def _publish_diagnostics(self):
        counts = {'step': self.world.step_index, 'lost_agents': len(self.lost)}
        counts.update(self.drops.as_values())
        self.diagnostics_pub.publish(diagnostics_msg(
            self.get_clock().now().to_msg(),
            [(self.get_fully_qualified_name(), f'step {self.world.step_index}', counts)]))


def _positive_seconds_problem(name: str, value) -> str | None:
    """Why ``value`` is no good for parameter ``name`` (finite, > 0), or None."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return f'parameter {name} must be a number, got {value!r}'
    if not (math.isfinite(value) and value > 0):
        return f'parameter {name} must be finite and > 0, got {value}'
    return None


def main(args=None):
    return run_nodes('sim_node', lambda nodes: nodes.append(SimNode()), args,
                     done=lambda nodes: nodes[0].finished and nodes[0].exit_when_done)

if __name__ == '__main__':
    sys.exit(main())
