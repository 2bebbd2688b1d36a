# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""assignment_node: the centralized planner.

Waits for every active entity's state at the current step, then computes the
plan with the core: policy ``dyn`` (exact LQT costs, solved once, re-solved
only at events: an agent lost or removed, a target appearing, an agent whose
shared target was captured) or ``emd`` (the distance baseline, re-solved every
``replan_period``). Publishes each agent's target on
``/<agent>/assigned_target`` and the whole plan on ``/plan``, both latched.

A restarted instance recovers the plan in force from the simulator's latched
``/sim/active_plan`` and republishes it unchanged: nobody is re-assigned.

In ``live`` timing (parameter ``timing``) it tasks a fleet (:mod:`core.fleet`) in any
world and never waits on ``/sim/status``: it hears every member's state at any stamp
(:data:`qos.STATE_LIVE`) and the agents' commands, and plans once every member has been
heard within ``agent_timeout`` and every agent's controller has commanded (or at
``plan_deadline`` over those heard, naming the others), with every state carried
exactly to one plan time (:mod:`core.live`). It re-plans at live events
(:class:`core.run.LiveRoster`): an agent silent for ``agent_timeout`` is lost, a target
first heard appears, a returning agent rejoins; the service ``~/replan``
(``std_srvs/Trigger``) forces a plan. ``emd`` also re-plans every ``replan_period``.
"""

from __future__ import annotations

import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from .. import msg_conversions as conv
from ..command_adapters import adapter_for, AdapterError
from ..core import command_types
from ..core.estimation import agent_filter, EstimatedStates, target_filter
from ..core.fleet import POSE_STAMPED
from ..core.kinds import Mode, PlanBackend, Policy, Timing
from ..core.live import CommandHistory, NewestStates, propagate_agent, propagate_target
from ..core.planning import check_plan, make_plan, PlanError, PlanOptions, PlanSide, Pricing
from ..core.run import LiveRoster, ReplanSchedule
from ..core.scenario_data import stack_padded
from ..ros import parameter_schema, qos, topics
from ..ros.channels import (goal_channel, live_state_channel, LiveStateIntake,
                            offer_live_state, StateChannel, StepBuffer)
from ..ros.diagnostics import diagnostics_msg, DropCounter
from ..ros.executors import STALL_LOOKS
from ..ros.parameters import command_delay_of, declare, fleet_of_values, scenario_of
from ..ros.process import run_nodes, RunEnd
from ..ros.topics import resolve_topic

__all__ = ['AssignmentNode', 'main']


class AssignmentNode(Node):
    """The planner node (see module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('assignment', **kwargs)
        self.parameters = parameters = declare(self, parameter_schema.ASSIGNMENT)
        self.timing = Timing(parameters['timing'])
        self.scenario = None if self.timing == Timing.LIVE else scenario_of(parameters)
        self.policy = Policy(parameters['policy'])
        self.backend = parameters['backend']
        self.recovery_timeout = parameters['recovery_timeout']
        self.world_frame = parameters['world_frame']
        if self.timing == Timing.LIVE:
            self._init_live()
            return
        sc = self.scenario
        self.pricing = Pricing(sc.models, Mode.DIGITAL, sc.control_period)
        self.pricing.prepare(sc.agent_models, sc.target_models,
                             sparse=True if self.backend == PlanBackend.SPARSE else None)
        self.schedule = ReplanSchedule(self.policy, sc.step_of(sc.replan_period))
        self.drops = DropCounter(self.get_logger())
        self.agent_states = {}
        self.target_states = {}
        self.goals = {}
        self.status = None
        self.handled_step = -1
        self.current = None           # the plan in force (core Plan)
        self.plans_made = 0
        self.next_plan_id = 0
        self.first_status_wall = None

        self._create_outputs(sc.agent_names)
        self.state_subscriptions = []
        self._subscribe_states()
        for j, name in enumerate(sc.target_names):
            channel = StateChannel(sc.models[sc.target_models[j]])
            self.create_subscription(channel.msg_type, topics.GOAL.relative(target=name),
                                     lambda m, j=j, c=channel: self._on_goal(j, c, m),
                                     topics.GOAL.profile)
        self.create_subscription(DiagnosticArray, topics.SIM_STATUS.name, self._on_status,
                                 topics.SIM_STATUS.profile)
        self.create_subscription(DiagnosticArray, topics.ACTIVE_PLAN.name,
                                 self._on_active_plan, topics.ACTIVE_PLAN.profile)
        # Wall-clock (steady) timers, though the node runs on sim time: under the
        # EventsExecutor, a node with sim-time timers now and then ignored SIGINT and
        # SIGTERM once the clock had stopped (it had to be SIGKILLed, in CI runs).
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.1, self._try_plan, clock=steady)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        self.get_logger().info(f'policy {self.policy} ({self.backend}) over '
                               f'{sc.num_agents} agents, {sc.num_targets} targets')

    # ----------------------------------------------------------------- inputs
    def _create_outputs(self, agent_names):
        """The plan, each agent's assigned target, diagnostics and the run's end (both timings)."""
        self.plan_pub = self.create_publisher(DiagnosticArray, topics.PLAN.name,
                                              topics.PLAN.profile)
        self.target_pubs = [self.create_publisher(
            DiagnosticArray, topics.ASSIGNED_TARGET.relative(agent=n),
            topics.ASSIGNED_TARGET.profile) for n in agent_names]
        self.run_end = RunEnd(self)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS.name,
                                                     topics.DIAGNOSTICS.profile)

    def _subscribe_states(self):
        """Subscribe to every entity's state (latched: the current one arrives at once)."""
        if self.state_subscriptions:
            return
        sc = self.scenario
        for kind, names, models, table in (
                ('agent', sc.agent_names, sc.agent_models, self.agent_states),
                ('target', sc.target_names, sc.target_models, self.target_states)):
            for index, name in enumerate(names):
                channel = StateChannel(sc.models[models[index]])
                self.state_subscriptions.append(channel.subscribe(
                    self, channel.topic.relative(entity=name),
                    lambda m, t=table, k=kind, i=index, c=channel: self._on_state(t, k, i, c, m),
                    qos.STATE_IN))

    def _unsubscribe_states(self):
        """Under dyn nothing is planned until an event: stop taking n + m states a step."""
        for subscription in self.state_subscriptions:
            self.destroy_subscription(subscription)
        self.state_subscriptions = []
        self.agent_states.clear()
        self.target_states.clear()

    def _on_state(self, table, kind, index, channel, msg):
        try:
            state, stamp = channel.to_state(msg, self.world_frame, f'{kind}_{index}/base_link')
            step = conv.stamp_to_step(stamp, self.scenario.control_period)
        except conv.ConversionError as err:
            self.drops.drop('bad_state', f'{kind}_{index}: {err}')
            return
        # States and status travel on different topics, so a state may trail the
        # status by a step; only older ones are stale.
        if self.status is not None and step < self.status.step - 2:
            self.drops.drop('stale_stamp', f'{kind}_{index} state for step {step} at step '
                                           f'{self.status.step}')
            return
        # Likewise a state may overtake its step's status; a state further ahead is
        # none the sim has published, and it would sit in the step buffer for good.
        if self.status is not None and step > self.status.step + 2:
            self.drops.drop('future_stamp', f'{kind}_{index} state for step {step} at step '
                                            f'{self.status.step}')
            return
        table.setdefault(index, StepBuffer()).put(step, state)
        self._try_plan()

    def _on_goal(self, j, channel, msg):
        try:
            self.goals[j], _ = channel.to_state(msg, self.world_frame, f'target_{j}/goal')
        except conv.ConversionError as err:
            self.drops.drop('bad_goal', f'target_{j}: {err}')
            return
        self._try_plan()

    def _on_status(self, msg):
        try:
            status = conv.msg_to_sim_status(msg)
        except conv.ConversionError as err:
            self.drops.drop('bad_status', str(err))
            return
        if status.step <= self.handled_step:
            return
        if self.first_status_wall is None:
            self.first_status_wall = time.monotonic()
        self.status = status
        self._try_plan()

    def _on_active_plan(self, msg):
        if self.current is not None:
            return
        try:
            plan, _ = conv.msg_to_plan(msg)
        except conv.ConversionError as err:
            self.drops.drop('bad_plan', str(err))
            return
        sc = self.scenario
        try:
            check_plan(plan, sc.num_agents, sc.num_targets, sc.control_period)
        except PlanError as err:
            self.drops.drop(err.reason, str(err))
            return
        self._adopt(plan, recovered=True)

    # --------------------------------------------------------------- planning
    def _try_plan(self):
        status = self.status
        if status is None or status.step <= self.handled_step:
            return
        step, t = status.step, status.time
        if self.current is None and step > 0:
            # Started mid-run: give the simulator's latched plan a chance to arrive.
            if time.monotonic() - self.first_status_wall < self.recovery_timeout:
                return
        reason = self.schedule.reason(step, t, self.current, status.agent_status,
                                      status.target_status)
        if not reason:
            self.handled_step = step
            return
        agents, targets = status.active_agents(), status.active_targets()
        if not self._have_states(step, agents, targets):
            self._subscribe_states()
            return
        sc = self.scenario
        plan = make_plan(
            self.pricing, self.policy, t,
            agents=PlanSide(agents, [sc.agent_models[i] for i in agents],
                            self._stack(self.agent_states, agents)),
            targets=PlanSide(targets, [sc.target_models[j] for j in targets],
                             self._stack(self.target_states, targets),
                             self._stack_goals(targets)),
            options=PlanOptions(self.backend, sc.emd_exponent, self.next_plan_id))
        plan.valid_until = self.schedule.valid_until(t, sc.control_period,
                                                     status.next_event_time)
        self.handled_step = step
        self.plans_made += 1
        self.get_logger().info(
            f'plan {plan.plan_id} at t = {t:.3f} s over {len(agents)} agents, '
            f'{len(targets)} targets: predicted cost {plan.predicted_cost:.6g}, '
            f'{1e3 * plan.compute_time:.2f} ms, {plan.solver}'
            + (f' (gap ≤ {plan.certificate["gap_bound"]:.3g})' if plan.certificate else '')
            + f' ({reason})')
        self._adopt(plan, recovered=False)
        if self.policy == Policy.DYN:
            self._unsubscribe_states()

    def _have_states(self, step, agents, targets) -> bool:
        def has(table, k):
            return k in table and table[k].get(step) is not None
        return (all(has(self.agent_states, i) for i in agents)
                and all(has(self.target_states, j) for j in targets)
                and all(j in self.goals for j in targets))

    def _stack(self, table, indices):
        step = self.status.step
        return stack_padded([table[k].get(step) for k in indices])

    def _stack_goals(self, targets):
        return stack_padded([self.goals[j] for j in targets])

    def _adopt(self, plan, recovered: bool):
        self.current = plan
        self.next_plan_id = plan.plan_id + 1
        if recovered:
            self.get_logger().info(f'recovered plan {plan.plan_id} (made at t = '
                                   f'{plan.time:.3f} s) from /sim/active_plan')
            if self.policy == Policy.DYN:
                self._unsubscribe_states()
        models = self.scenario.target_models
        for i in plan.agents:
            self.target_pubs[i].publish(conv.plan_to_msg(plan, models, only_agent=i))
        self.plan_pub.publish(conv.plan_to_msg(plan, models))

    def _publish_diagnostics(self):
        counts = {'plans_made': self.plans_made}
        text = f'{self.plans_made} plans'
        if self.timing == Timing.LIVE and self.roster is not None:
            missing = self._missing_names()
            counts.update({'active_agents': len(self.roster.active('agent')),
                           'active_targets': len(self.roster.active('target')),
                           'missing': ' '.join(missing)})
            if missing:
                text += f'; not heard: {" ".join(missing)}'
        counts.update(self.drops.as_values())
        name = self.get_fully_qualified_name()
        entries = [(name, text, counts)]
        if self.timing == Timing.LIVE:
            # A second publisher on a state topic gets a status of its own.
            entries += self.state_intake.diagnostics_entries(name)
        self.diagnostics_pub.publish(diagnostics_msg(self.get_clock().now().to_msg(),
                                                     entries))

    # ------------------------------------------------------------- live timing
    def _init_live(self):
        self.fleet = fleet = fleet_of_values(self.parameters)
        self.agent_timeout = self.parameters['agent_timeout']
        self.plan_deadline = self.parameters['plan_deadline']
        self.period = fleet.control_period
        self.command_delay = command_delay_of(self.parameters, self.period)
        self.pricing = Pricing(fleet.models, Mode.DIGITAL, self.period)
        self.pricing.prepare(fleet.agent_models, fleet.target_models,
                             sparse=True if self.backend == PlanBackend.SPARSE else None)
        self.schedule = ReplanSchedule(self.policy, fleet.step_of(fleet.replan_period))
        self.drops = DropCounter(self.get_logger())
        self.roster = None                    # LiveRoster, from the first tick with a clock
        self.newest = NewestStates()          # ('agent' | 'target', index) → (stamp, state)
        self.histories = [CommandHistory(fleet.models[a.model].safe_input())
                          for a in fleet.agents]
        self.goals = {j: t.goal for j, t in enumerate(fleet.targets) if t.goal is not None}
        # Pose-only members: the states are their filters' (the same models as the
        # controllers'): an agent under the commands heard on its command topic, held
        # from when they act (self.histories), a target under its regulator to its goal.
        self.state_intake = LiveStateIntake(self, self.drops)
        self.estimates = EstimatedStates(self.newest)
        for i, member in enumerate(fleet.agents):
            if member.state_type == POSE_STAMPED:
                self.estimates.track(('agent', i), agent_filter(
                    member, fleet.models[member.model], self.histories[i]))
        for j in self.goals:
            self._track_target(j)
        self.current = None
        self.plans_made = 0
        self.next_plan_id = 0
        self.missing_logged = False
        self.quiet_until = -math.inf           # time.monotonic() of the next "no plan" warning
        self._create_outputs(fleet.agent_names)
        namespace = self.get_namespace()
        for kind, members in (('agent', fleet.agents), ('target', fleet.targets)):
            for k, member in enumerate(members):
                model = fleet.models[member.model]
                channel = live_state_channel(model, member.state_type, fleet.frame)
                self.state_intake.subscribe(
                    member, channel, resolve_topic(member.state_topic, namespace),
                    lambda m, key=(kind, k), n=member.name, c=channel:
                    self._on_live_state(key, n, c, m), qos.STATE_LIVE)
                if kind == 'agent':
                    # The command type the controller sends (command_adapters): its
                    # from_msg gives the input the agent's state is carried under.
                    try:
                        adapter = adapter_for(member.command_type or
                                              command_types.default_command_type(model), model)
                    except AdapterError as err:
                        raise ValueError(f'agents[{member.name}].command_type: {err}') from None
                    self.create_subscription(
                        adapter.message_type, resolve_topic(member.command_topic, namespace),
                        lambda m, i=k, n=member.name, mod=model, a=adapter:
                        self._on_command(i, n, mod, a, m),
                        topics.CMD.profile)
                elif member.goal is None:
                    goals = goal_channel(model, member.state_type, fleet.frame)
                    self.create_subscription(
                        goals.msg_type, resolve_topic(member.goal_topic, namespace),
                        lambda m, j=k, n=member.name, c=goals: self._on_live_goal(j, n, c, m),
                        topics.GOAL.profile)
        from std_srvs.srv import Trigger
        self.create_service(Trigger, '~/replan', self._on_replan)
        # Steady timers (see the lockstep note above); the times they use are the node
        # clock's, so use_sim_time with the world's /clock works.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.tick_period = min(0.05, self.period)
        self.create_timer(self.tick_period, self._live_tick, clock=steady)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        self.get_logger().info(f'live: policy {self.policy} ({self.backend}) over fleet '
                               f'{fleet.name!r}: {fleet.num_agents} agents, '
                               f'{fleet.num_targets} targets; command_delay '
                               f'{self.command_delay:g} s')

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_live_state(self, key, name, channel, msg):
        t = offer_live_state(self.newest, key, name, channel, msg, self.world_frame,
                             self._now(), self.agent_timeout, self.drops, self.estimates)
        if t is None:
            return
        kind, index = key
        # A target without a goal yet cannot be planned: heard once the goal is known; a
        # pose-only member once its filter has settled.
        if self.roster is not None and (kind == 'agent' or index in self.goals) \
                and self.estimates.settled(key):
            self.roster.heard(kind, index, t)

    def _on_command(self, agent, name, model, adapter, msg):
        from_msg = getattr(adapter, 'from_msg', None)
        try:
            u = None if from_msg is None else from_msg(msg, model, self.fleet.frame)
            t = conv.stamp_to_seconds(msg.header.stamp)
        except (conv.ConversionError, ValueError) as err:
            self.drops.drop('bad_command', f'{name}: {err}')
            return
        if u is None:
            # A command that does not determine the input (a user type without from_msg,
            # a setpoint of a model whose acceleration does not give it): heard, and the
            # agent carried under its safe input.
            u = model.safe_input()
        # Held from when it acts, as the controller that sent it assumes.
        self.histories[agent].hold(t + self.command_delay, u)

    def _on_live_goal(self, target, name, channel, msg):
        try:
            goal, _ = channel.to_state(msg, self.world_frame)
        except conv.ConversionError as err:
            self.drops.drop('bad_goal', f'{name}: {err}')
            return
        old = self.goals.get(target)
        self.goals[target] = goal
        if old is None or not np.array_equal(old, goal):
            self._track_target(target)
        stamp = self.newest.stamp(('target', target))
        if self.roster is not None and stamp is not None and \
                self.estimates.settled(('target', target)):
            self.roster.heard('target', target, stamp)

    def _track_target(self, j: int):
        """A pose-only target's filter, for its goal (a new one for a new goal)."""
        member = self.fleet.targets[j]
        if member.state_type == POSE_STAMPED:
            self.estimates.track(('target', j), target_filter(
                member, self.pricing.regulator(member.model), self.goals[j]))

    def _on_replan(self, request, response):
        plan = self._live_tick(forced=True)
        response.success = plan is not None
        response.message = (f'plan {plan.plan_id} at t = {plan.time:.3f} s' if plan else
                            'no plan: no agent and target heard within agent_timeout')
        return response

    def _live_tick(self, forced: bool = False):
        """Plan if one is due (or ``forced``); the plan made, or None."""
        now = self._now()
        if now <= 0:                          # use_sim_time, and no /clock yet
            return None
        if self.roster is None:
            self.roster = LiveRoster(self.fleet.num_agents, self.fleet.num_targets,
                                     self.agent_timeout, self.plan_deadline, now,
                                     max_check_gap=STALL_LOOKS * self.tick_period)
            for (kind, index), (stamp, _) in self.newest.states.items():
                if (kind == 'agent' or index in self.goals) and \
                        self.estimates.settled((kind, index)):
                    self.roster.heard(kind, index, stamp)
        for event in self.roster.update(now, time.monotonic()):
            kind = 'agent' if event.agent is not None else 'target'
            index = event.agent if event.agent is not None else event.target
            names = self.fleet.agent_names if kind == 'agent' else self.fleet.target_names
            self.get_logger().info(f'{kind} {names[index]} {event.kind} at t = {now:.3f} s'
                                   + (f' (silent > agent_timeout {self.agent_timeout} s)'
                                      if event.kind == 'lost' else ''))
        roster = self.roster
        if self.current is None and not forced:
            ready = roster.ready(now)
            if not ready:
                if now >= roster.deadline:
                    self._warn_nothing_to_plan(now)
                return None
            # The first plan also waits (up to plan_deadline) for every agent's controller:
            # a world that starts at its first plan would otherwise run its agents
            # uncommanded while a slow controllers process is still starting.
            uncommanded = [i for i in roster.active('agent') if not self.histories[i].times]
            if uncommanded and now < roster.deadline:
                return None
            if ready == 'deadline' and not self.missing_logged:
                self.missing_logged = True
                self.get_logger().warning(
                    f'plan_deadline {self.plan_deadline} s: planning without '
                    f'{self._missing_names()} (not heard within agent_timeout '
                    f'{self.agent_timeout} s)')
        reason = 'requested' if forced else self.schedule.live_reason(
            now, self.period, self.current, roster.agent_status, roster.target_status)
        if not reason:
            return None
        agents, targets = roster.active('agent'), roster.active('target')
        if not agents or not targets:
            return None
        return self._live_plan(now, agents, targets, reason)

    def _warn_nothing_to_plan(self, now: float):
        """Past plan_deadline with no agent or no target fresh: say why, every 5 s."""
        if time.monotonic() < self.quiet_until:
            return
        self.quiet_until = time.monotonic() + 5.0
        roster, fleet = self.roster, self.fleet
        stamps = [stamp for stamp, _ in self.newest.states.values()]
        newest = (f'the newest state is {now - max(stamps):.3f} s old' if stamps
                  else 'no state heard at all')
        self.get_logger().warning(
            f'no plan past plan_deadline: {len(roster.active("agent"))}/{fleet.num_agents} '
            f'agents and {len(roster.active("target"))}/{fleet.num_targets} targets heard '
            f'within agent_timeout {self.agent_timeout} s ({newest})')

    def _missing_names(self) -> list:
        fleet, roster = self.fleet, self.roster
        return ([fleet.agent_names[i] for i in roster.missing('agent')]
                + [fleet.target_names[j] for j in roster.missing('target')])

    def _live_plan(self, now, agents, targets, reason):
        """Plan at the grid time t ≤ now, every state carried exactly to t."""
        fleet = self.fleet
        t = np.floor(now / self.period + 1e-9) * self.period
        agent_models = [fleet.agents[i].model for i in agents]
        target_models = [fleet.targets[j].model for j in targets]
        # A mixed fleet's rows have their own models' lengths: padded with zeros, as the
        # world's are (core.scenario_data.stack_padded).
        x = stack_padded([propagate_agent(fleet.models[fleet.agents[i].model],
                                          self.newest.newest(('agent', i))[1],
                                          self.newest.newest(('agent', i))[0], t,
                                          self.histories[i]) for i in agents])
        y = stack_padded([propagate_target(self.pricing.regulator(target_models[k]),
                                           self.newest.newest(('target', j))[1],
                                           self.goals[j], self.newest.newest(('target', j))[0],
                                           t)
                          for k, j in enumerate(targets)])
        goals = stack_padded([self.goals[j] for j in targets], y.shape[1])
        plan = make_plan(self.pricing, self.policy, float(t),
                         agents=PlanSide(agents, agent_models, x),
                         targets=PlanSide(targets, target_models, y, goals),
                         options=PlanOptions(self.backend, fleet.emd_exponent,
                                             self.next_plan_id))
        self.plans_made += 1
        missing = self._missing_names()
        self.get_logger().info(
            f'plan {plan.plan_id} at t = {plan.time:.3f} s over {len(agents)} agents, '
            f'{len(targets)} targets: predicted cost {plan.predicted_cost:.6g}, '
            f'{1e3 * plan.compute_time:.2f} ms, {plan.solver} ({reason})'
            + (f'; without {missing}' if missing else ''))
        self.current = plan
        self.next_plan_id = plan.plan_id + 1
        models = fleet.target_models
        for i in plan.agents:
            self.target_pubs[i].publish(conv.plan_to_msg(plan, models, only_agent=i))
        self.plan_pub.publish(conv.plan_to_msg(plan, models))
        return plan


def main(args=None):
    return run_nodes('assignment_node', lambda nodes: nodes.append(AssignmentNode()), args,
                     done=lambda nodes: bool(nodes[0].run_end))


if __name__ == '__main__':
    sys.exit(main())
