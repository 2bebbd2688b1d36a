# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""assignment_node's live timing: tasks a fleet in any world, on the node's clock.

It hears every member's state at any stamp (:data:`qos.STATE_LIVE`, each topic from one
publisher) and the agents' commands, keeps who is in the world in a
:class:`core.run.LiveRoster` (the first plan once :meth:`~core.run.LiveRoster.first_plan`
allows it; lost, rejoining and appearing members), asks
:meth:`core.run.ReplanSchedule.live_reason` whether a plan is due, and plans at the grid
time at or before now with every state carried exactly to it (:mod:`core.live`). The
service ``~/replan`` (``std_srvs/Trigger``) forces a plan.
"""

from __future__ import annotations

import math
import time

import numpy as np
from rclpy.clock import Clock, ClockType

from .. import msg_conversions as conv
from ..command_adapters import adapter_for, AdapterError
from ..core import command_types
from ..core.estimation import agent_filter, EstimatedStates, target_filter
from ..core.fleet import POSE_STAMPED
from ..core.kinds import Timing
from ..core.live import CommandHistory, NewestStates, propagate_agent, propagate_target
from ..core.planning import PlanSide
from ..core.run import LiveRoster
from ..core.scenario_data import stack_padded
from ..ros import qos, topics
from ..ros.channels import goal_channel, live_state_channel, LiveStateIntake, offer_live_state
from ..ros.executors import STALL_LOOKS
from ..ros.parameters import command_delay_of, fleet_of_values
from ..ros.topics import resolve_topic

__all__ = ['LivePlanning']


class LivePlanning:
    """The live timing of ``node`` (an :class:`assignment_node.AssignmentNode`)."""

    timing = Timing.LIVE

    @staticmethod
    def fleet_of(parameters: dict):
        """Who is tasked: the ``fleet`` file's, else the one the scenario implies."""
        return fleet_of_values(parameters)

    def __init__(self, node):
        self.node = node
        self.fleet = fleet = node.fleet
        parameters = node.parameters
        self.agent_timeout = parameters['agent_timeout']
        self.plan_deadline = parameters['plan_deadline']
        self.period = fleet.control_period
        self.command_delay = command_delay_of(parameters, self.period)
        self.roster = None                    # LiveRoster, from the first tick with a clock
        self.newest = NewestStates()          # ('agent' | 'target', index) → (stamp, state)
        self.histories = [CommandHistory(fleet.models[a.model].safe_input())
                          for a in fleet.agents]
        self.goals = {j: t.goal for j, t in enumerate(fleet.targets) if t.goal is not None}
        # Pose-only members: the states are their filters' (the same models as the
        # controllers'): an agent under the commands heard on its command topic, held
        # from when they act (self.histories), a target under its regulator to its goal.
        self.state_intake = LiveStateIntake(node, node.drops)
        self.estimates = EstimatedStates(self.newest)
        for i, member in enumerate(fleet.agents):
            if member.state_type == POSE_STAMPED:
                self.estimates.track(('agent', i), agent_filter(
                    member, fleet.models[member.model], self.histories[i]))
        for j in self.goals:
            self._track_target(j)
        self.missing_logged = False
        self.quiet_until = -math.inf           # time.monotonic() of the next "no plan" warning
        namespace = node.get_namespace()
        for kind, members in (('agent', fleet.agents), ('target', fleet.targets)):
            for k, member in enumerate(members):
                model = fleet.models[member.model]
                channel = live_state_channel(model, member.state_type, fleet.frame)
                self.state_intake.subscribe(
                    member, channel, resolve_topic(member.state_topic, namespace),
                    lambda m, key=(kind, k), n=member.name, c=channel:
                    self._on_state(key, n, c, m), qos.STATE_LIVE)
                if kind == 'agent':
                    # The command type the controller sends (command_adapters): its
                    # from_msg gives the input the agent's state is carried under.
                    try:
                        adapter = adapter_for(member.command_type or
                                              command_types.default_command_type(model), model)
                    except AdapterError as err:
                        raise ValueError(f'agents[{member.name}].command_type: {err}') from None
                    node.create_subscription(
                        adapter.message_type, resolve_topic(member.command_topic, namespace),
                        lambda m, i=k, n=member.name, mod=model, a=adapter:
                        self._on_command(i, n, mod, a, m),
                        topics.CMD.profile)
                elif member.goal is None:
                    goals = goal_channel(model, member.state_type, fleet.frame)
                    node.create_subscription(
                        goals.msg_type, resolve_topic(member.goal_topic, namespace),
                        lambda m, j=k, n=member.name, c=goals: self._on_goal(j, n, c, m),
                        topics.GOAL.profile)
        from std_srvs.srv import Trigger
        node.create_service(Trigger, '~/replan', self._on_replan)
        # The times the tick uses are the node clock's, so use_sim_time with the world's
        # /clock works (the timer itself is steady: see AssignmentNode).
        self.tick_period = min(0.05, self.period)
        node.create_timer(self.tick_period, self._tick,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.description = (f'live: policy {node.policy} ({node.backend}) over fleet '
                            f'{fleet.name!r}: {fleet.num_agents} agents, '
                            f'{fleet.num_targets} targets; command_delay '
                            f'{self.command_delay:g} s')

    def _now(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    # ----------------------------------------------------------------- inputs
    def _on_state(self, key, name, channel, msg):
        node = self.node
        t = offer_live_state(self.newest, key, name, channel, msg, node.world_frame,
                             self._now(), self.agent_timeout, node.drops, self.estimates)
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
            self.node.drops.drop('bad_command', f'{name}: {err}')
            return
        if u is None:
            # A command that does not determine the input (a user type without from_msg,
            # a setpoint of a model whose acceleration does not give it): heard, and the
            # agent carried under its safe input.
            u = model.safe_input()
        # Held from when it acts, as the controller that sent it assumes.
        self.histories[agent].hold(t + self.command_delay, u)

    def _on_goal(self, target, name, channel, msg):
        try:
            goal, _ = channel.to_state(msg, self.node.world_frame)
        except conv.ConversionError as err:
            self.node.drops.drop('bad_goal', f'{name}: {err}')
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
                member, self.node.pricing.regulator(member.model), self.goals[j]))

    def _on_replan(self, request, response):
        plan = self._tick(forced=True)
        response.success = plan is not None
        response.message = (f'plan {plan.plan_id} at t = {plan.time:.3f} s' if plan else
                            'no plan: no agent and target heard within agent_timeout')
        return response

    # --------------------------------------------------------------- planning
    def _tick(self, forced: bool = False):
        """Plan if one is due (or ``forced``); the plan made, or None."""
        node = self.node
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
            node.get_logger().info(f'{kind} {names[index]} {event.kind} at t = {now:.3f} s'
                                   + (f' (silent > agent_timeout {self.agent_timeout} s)'
                                      if event.kind == 'lost' else ''))
        roster = self.roster
        if node.current is None and not forced:
            ready = roster.first_plan(now, {i for i, history in enumerate(self.histories)
                                            if history.times})
            if not ready:
                if now >= roster.deadline:
                    self._warn_nothing_to_plan(now)
                return None
            if ready == 'deadline' and not self.missing_logged:
                self.missing_logged = True
                node.get_logger().warning(
                    f'plan_deadline {self.plan_deadline} s: planning without '
                    f'{self._missing_names()} (not heard within agent_timeout '
                    f'{self.agent_timeout} s)')
        reason = 'requested' if forced else node.schedule.live_reason(
            now, self.period, node.current, roster.agent_status, roster.target_status)
        if not reason:
            return None
        agents, targets = roster.active('agent'), roster.active('target')
        if not agents or not targets:
            return None
        return self._plan(now, agents, targets, reason)

    def _warn_nothing_to_plan(self, now: float):
        """Past plan_deadline with no agent or no target fresh: say why, every 5 s."""
        if time.monotonic() < self.quiet_until:
            return
        self.quiet_until = time.monotonic() + 5.0
        roster, fleet = self.roster, self.fleet
        stamps = [stamp for stamp, _ in self.newest.states.values()]
        newest = (f'the newest state is {now - max(stamps):.3f} s old' if stamps
                  else 'no state heard at all')
        self.node.get_logger().warning(
            f'no plan past plan_deadline: {len(roster.active("agent"))}/{fleet.num_agents} '
            f'agents and {len(roster.active("target"))}/{fleet.num_targets} targets heard '
            f'within agent_timeout {self.agent_timeout} s ({newest})')

    def _missing_names(self) -> list:
        fleet, roster = self.fleet, self.roster
        return ([fleet.agent_names[i] for i in roster.missing('agent')]
                + [fleet.target_names[j] for j in roster.missing('target')])

    def _plan(self, now, agents, targets, reason):
        """Plan at the grid time t ≤ now, every state carried exactly to t."""
        node, fleet = self.node, self.fleet
        t = np.floor(now / self.period + 1e-9) * self.period
        agent_models = [fleet.agents[i].model for i in agents]
        target_models = [fleet.targets[j].model for j in targets]
        # A mixed fleet's rows have their own models' lengths: padded with zeros, as the
        # world's are (core.scenario_data.stack_padded).
        x = stack_padded([propagate_agent(fleet.models[fleet.agents[i].model],
                                          self.newest.newest(('agent', i))[1],
                                          self.newest.newest(('agent', i))[0], t,
                                          self.histories[i]) for i in agents])
        y = stack_padded([propagate_target(node.pricing.regulator(target_models[k]),
                                           self.newest.newest(('target', j))[1],
                                           self.goals[j], self.newest.newest(('target', j))[0],
                                           t)
                          for k, j in enumerate(targets)])
        goals = stack_padded([self.goals[j] for j in targets], y.shape[1])
        plan = node.make_plan(float(t), agents=PlanSide(agents, agent_models, x),
                              targets=PlanSide(targets, target_models, y, goals))
        missing = self._missing_names()
        node.get_logger().info(
            f'plan {plan.plan_id} at t = {plan.time:.3f} s over {len(agents)} agents, '
            f'{len(targets)} targets: predicted cost {plan.predicted_cost:.6g}, '
            f'{1e3 * plan.compute_time:.2f} ms, {plan.solver} ({reason})'
            + (f'; without {missing}' if missing else ''))
        node.publish_plan(plan)
        return plan

    # ------------------------------------------------------------ diagnostics
    def roster_report(self):
        """(counts, text) of who is in the world, once the roster is."""
        if self.roster is None:
            return {}, ''
        missing = self._missing_names()
        counts = {'active_agents': len(self.roster.active('agent')),
                  'active_targets': len(self.roster.active('target')),
                  'missing': ' '.join(missing)}
        return counts, (f'; not heard: {" ".join(missing)}' if missing else '')

    def diagnostics_entries(self, owner: str) -> list:
        """A second publisher on a state topic gets a status of its own."""
        return self.state_intake.diagnostics_entries(owner)
