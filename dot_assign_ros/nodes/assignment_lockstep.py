# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""assignment_node's lockstep timing: plans at the sim's steps.

On each new ``/sim/status`` step it asks :meth:`core.run.ReplanSchedule.reason` whether a
plan is due; if one is, it waits for every active entity's state at that step (latched:
the current one arrives at once) and every active target's goal, and plans. Under ``dyn``
it takes no states between plans. A restarted instance waits ``recovery_timeout`` wall s
for the simulator's latched ``/sim/active_plan`` and republishes it unchanged.
"""

from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType

from .. import msg_conversions as conv
from ..core.kinds import Policy, Timing
from ..core.planning import check_plan, PlanError, PlanSide
from ..core.scenario_data import stack_padded
from ..ros import qos, topics
from ..ros.channels import StateChannel, StepBuffer
from ..ros.parameters import scenario_of

__all__ = ['LockstepPlanning']


class LockstepPlanning:
    """The lockstep timing of ``node`` (an :class:`assignment_node.AssignmentNode`)."""

    timing = Timing.LOCKSTEP

    @staticmethod
    def fleet_of(parameters: dict):
        """Who is tasked: the scenario the parameters name."""
        return scenario_of(parameters)

    def __init__(self, node):
        self.node = node
        self.scenario = sc = node.fleet
        self.recovery_timeout = node.parameters['recovery_timeout']
        self.agent_states = {}
        self.target_states = {}
        self.goals = {}
        self.status = None
        self.handled_step = -1
        self.first_status_wall = None
        self.state_subscriptions = []
        self._subscribe_states()
        for j, name in enumerate(sc.target_names):
            channel = StateChannel(sc.models[sc.target_models[j]])
            node.create_subscription(channel.msg_type, topics.GOAL.relative(target=name),
                                     lambda m, j=j, c=channel: self._on_goal(j, c, m),
                                     topics.GOAL.profile)
        node.create_subscription(DiagnosticArray, topics.SIM_STATUS.name, self._on_status,
                                 topics.SIM_STATUS.profile)
        node.create_subscription(DiagnosticArray, topics.ACTIVE_PLAN.name,
                                 self._on_active_plan, topics.ACTIVE_PLAN.profile)
        node.create_timer(0.1, self._try_plan, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.description = (f'policy {node.policy} ({node.backend}) over '
                            f'{sc.num_agents} agents, {sc.num_targets} targets')

    # ----------------------------------------------------------------- inputs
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
                    self.node, channel.topic.relative(entity=name),
                    lambda m, t=table, k=kind, i=index, c=channel: self._on_state(t, k, i, c, m),
                    qos.STATE_IN))

    def _unsubscribe_states(self):
        """Under dyn nothing is planned until an event: stop taking n + m states a step."""
        for subscription in self.state_subscriptions:
            self.node.destroy_subscription(subscription)
        self.state_subscriptions = []
        self.agent_states.clear()
        self.target_states.clear()

    def _on_state(self, table, kind, index, channel, msg):
        node = self.node
        try:
            state, stamp = channel.to_state(msg, node.world_frame, f'{kind}_{index}/base_link')
            step = conv.stamp_to_step(stamp, self.scenario.control_period)
        except conv.ConversionError as err:
            node.drops.drop('bad_state', f'{kind}_{index}: {err}')
            return
        # States and status travel on different topics, so a state may trail the
        # status by a step; only older ones are stale.
        if self.status is not None and step < self.status.step - 2:
            node.drops.drop('stale_stamp', f'{kind}_{index} state for step {step} at step '
                                           f'{self.status.step}')
            return
        # Likewise a state may overtake its step's status; a state further ahead is
        # none the sim has published, and it would sit in the step buffer for good.
        if self.status is not None and step > self.status.step + 2:
            node.drops.drop('future_stamp', f'{kind}_{index} state for step {step} at step '
                                            f'{self.status.step}')
            return
        table.setdefault(index, StepBuffer()).put(step, state)
        self._try_plan()

    def _on_goal(self, j, channel, msg):
        try:
            self.goals[j], _ = channel.to_state(msg, self.node.world_frame, f'target_{j}/goal')
        except conv.ConversionError as err:
            self.node.drops.drop('bad_goal', f'target_{j}: {err}')
            return
        self._try_plan()

    def _on_status(self, msg):
        try:
            status = conv.msg_to_sim_status(msg)
        except conv.ConversionError as err:
            self.node.drops.drop('bad_status', str(err))
            return
        if status.step <= self.handled_step:
            return
        if self.first_status_wall is None:
            self.first_status_wall = time.monotonic()
        self.status = status
        self._try_plan()

    def _on_active_plan(self, msg):
        node = self.node
        if node.current is not None:
            return
        try:
            plan, _ = conv.msg_to_plan(msg)
        except conv.ConversionError as err:
            node.drops.drop('bad_plan', str(err))
            return
        sc = self.scenario
        try:
            check_plan(plan, sc.num_agents, sc.num_targets, sc.control_period)
        except PlanError as err:
            node.drops.drop(err.reason, str(err))
            return
        node.get_logger().info(f'recovered plan {plan.plan_id} (made at t = '
                               f'{plan.time:.3f} s) from /sim/active_plan')
        if node.policy == Policy.DYN:
            self._unsubscribe_states()
        node.publish_plan(plan)

    # --------------------------------------------------------------- planning
    def _try_plan(self):
        node, status = self.node, self.status
        if status is None or status.step <= self.handled_step:
            return
        step, t = status.step, status.time
        if node.schedule.awaits_recovery(step, node.current,
                                         time.monotonic() - self.first_status_wall,
                                         self.recovery_timeout):
            return
        reason = node.schedule.reason(step, t, node.current, status.agent_status,
                                      status.target_status)
        if not reason:
            self.handled_step = step
            return
        agents, targets = status.active_agents(), status.active_targets()
        if not self._have_states(step, agents, targets):
            self._subscribe_states()
            return
        sc = self.scenario
        plan = node.make_plan(
            t,
            agents=PlanSide(agents, [sc.agent_models[i] for i in agents],
                            self._stack(self.agent_states, agents)),
            targets=PlanSide(targets, [sc.target_models[j] for j in targets],
                             self._stack(self.target_states, targets),
                             self._stack_goals(targets)))
        plan.valid_until = node.schedule.valid_until(t, sc.control_period,
                                                     status.next_event_time)
        self.handled_step = step
        node.get_logger().info(
            f'plan {plan.plan_id} at t = {t:.3f} s over {len(agents)} agents, '
            f'{len(targets)} targets: predicted cost {plan.predicted_cost:.6g}, '
            f'{1e3 * plan.compute_time:.2f} ms, {plan.solver}'
            + (f' (gap ≤ {plan.certificate["gap_bound"]:.3g})' if plan.certificate else '')
            + f' ({reason})')
        node.publish_plan(plan)
        if node.policy == Policy.DYN:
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

    # ------------------------------------------------------------ diagnostics
    def roster_report(self):
        """(counts, text) of who is in the world: the sim's status says, nothing here."""
        return {}, ''

    def diagnostics_entries(self, owner: str) -> list:
        return []
