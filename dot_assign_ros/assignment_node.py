"""assignment_node: the centralized planner.

Waits for every active entity's state at the current step, then computes the
plan with the core: policy ``dyn`` (exact LQT costs, solved once, re-solved
only at events: an agent lost or removed, a target appearing, an agent whose
shared target was captured) or ``emd`` (the distance baseline, re-solved every
``replan_period``). Publishes each agent's target on
``/<agent>/assigned_target`` and the whole plan on ``/plan``, both latched.

A restarted instance recovers the plan in force from the simulator's latched
``/sim/active_plan`` and republishes it unchanged: nobody is re-assigned.
"""

from __future__ import annotations

import sys
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from . import msg_conversions as conv
from . import qos
from .core.assignment import PLAN_BACKENDS
from .core.planning import check_plan, make_plan, PlanError, POLICIES, Pricing
from .core.world import ReplanSchedule
from .node_common import (declare_scenario, diagnostics_msg, DropCounter, read_only,
                          run_nodes, StateChannel, StepBuffer)

__all__ = ['AssignmentNode', 'main']


class AssignmentNode(Node):
    """The planner node (see module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('assignment', **kwargs)
        self.scenario = declare_scenario(self)
        self.policy = self.declare_parameter(
            'policy', 'dyn',
            read_only(description=f'assignment policy {POLICIES}: dyn = exact LQT '
                                  'cost, planned once; emd = distance, re-planned '
                                  'every replan_period')).value
        self.backend = self.declare_parameter(
            'backend', 'auto',
            read_only(description=f'assignment solver {PLAN_BACKENDS}: auto = the '
                                  'certified sparse solver for large swarms, '
                                  'else pot')).value
        self.recovery_timeout = self.declare_parameter(
            'recovery_timeout', 2.0,
            read_only(description='wall seconds a late-started instance waits for '
                                  'the plan in force before planning anew')).value
        if self.policy not in POLICIES:
            raise ValueError(f'parameter policy must be one of {POLICIES}, got '
                             f'{self.policy!r}')
        self.world_frame = self.declare_parameter(
            'world_frame', 'map',
            read_only(description='REP-105 world-fixed frame of all states')).value
        if self.backend not in PLAN_BACKENDS:
            raise ValueError(f'parameter backend must be one of {PLAN_BACKENDS}, got '
                             f'{self.backend!r}')
        sc = self.scenario
        self.pricing = Pricing(sc.models, 'digital', sc.control_period)
        self.pricing.prepare(sc.agent_models, sc.target_models,
                             sparse=True if self.backend == 'sparse' else None)
        self.schedule = ReplanSchedule(self.policy, sc.step_of(sc.replan_period))
        self.drops = DropCounter(self.get_logger())
        self.agent_states = {}
        self.target_states = {}
        self.goals = {}
        self.status = None
        self.handled_step = -1
        self.current = None           # the plan in force (core Plan)
        self.planned_sets = None      # (agents, targets) the current plan covered
        self.plans_made = 0
        self.next_plan_id = 0
        self.first_status_wall = None

        self.plan_pub = self.create_publisher(DiagnosticArray, '/plan', qos.PLANS)
        self.target_pubs = [self.create_publisher(DiagnosticArray, f'/{n}/assigned_target',
                                                  qos.LATCHED) for n in sc.agent_names]
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.state_subscriptions = []
        self._subscribe_states()
        for j, name in enumerate(sc.target_names):
            channel = StateChannel(sc.models[sc.target_models[j]])
            self.create_subscription(channel.msg_type, f'/{name}/goal',
                                     lambda m, j=j, c=channel: self._on_goal(j, c, m),
                                     qos.LATCHED)
        self.create_subscription(DiagnosticArray, '/sim/status', self._on_status, qos.LATCHED)
        self.create_subscription(DiagnosticArray, '/sim/active_plan', self._on_active_plan,
                                 qos.LATCHED)
        # Wall-clock (steady) timers, though the node runs on sim time: under the
        # EventsExecutor, a node with sim-time timers now and then ignored SIGINT and
        # SIGTERM once the clock had stopped (it had to be SIGKILLed, in CI runs).
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.1, self._try_plan, clock=steady)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        self.get_logger().info(f'policy {self.policy} ({self.backend}) over '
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
                self.state_subscriptions.append(self.create_subscription(
                    channel.msg_type, f'/{name}/{channel.topic}',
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
        if self.status is not None and step < self.status['step'] - 2:
            self.drops.drop('stale_stamp', f'{kind}_{index} state for step {step} at step '
                                           f'{self.status["step"]}')
            return
        # Likewise a state may overtake its step's status; a state further ahead is
        # none the sim has published, and it would sit in the step buffer for good.
        if self.status is not None and step > self.status['step'] + 2:
            self.drops.drop('future_stamp', f'{kind}_{index} state for step {step} at step '
                                            f'{self.status["step"]}')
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
        if status['step'] <= self.handled_step:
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
    def _active_sets(self):
        status = self.status
        agents = [i for i, s in enumerate(status['agent_status']) if s == 'active']
        targets = [j for j, s in enumerate(status['target_status']) if s == 'active']
        return agents, targets

    def _event_since_plan(self, agents, targets) -> bool:
        """A change the plan did not foresee: not a capture of an agent's own target."""
        if self.current is None:
            return False
        planned_agents, planned_targets = self.planned_sets
        status = self.status
        if any(status['agent_status'][i] in ('lost', 'removed') for i in planned_agents):
            return True
        if set(targets) - set(planned_targets):
            return True
        return any(self.current.assignment.get(i) is not None
                   and status['target_status'][self.current.assignment[i]] != 'active'
                   for i in agents)

    def _try_plan(self):
        status = self.status
        if status is None or status['step'] <= self.handled_step:
            return
        step, t = status['step'], status['time']
        if self.current is None and step > 0:
            # Started mid-run: give the simulator's latched plan a chance to arrive.
            if time.monotonic() - self.first_status_wall < self.recovery_timeout:
                return
        agents, targets = self._active_sets()
        event = self._event_since_plan(agents, targets)
        expired = self.current is not None and t >= self.current.valid_until - 1e-9
        if not (self.current is None or event or expired or self.schedule.due(step, False)):
            self.handled_step = step
            return
        if not self._have_states(step, agents, targets):
            self._subscribe_states()
            return
        sc = self.scenario
        plan = make_plan(
            self.pricing, self.policy, t, agents=agents,
            agent_models=[sc.agent_models[i] for i in agents],
            agent_states=self._stack(self.agent_states, agents),
            targets=targets, target_models=[sc.target_models[j] for j in targets],
            target_states=self._stack(self.target_states, targets),
            goals=self._stack_goals(targets), backend=self.backend, emd_exponent=sc.emd_exponent,
            plan_id=self.next_plan_id)
        plan.valid_until = min(self.schedule.valid_until(t, sc.control_period),
                               status['next_event_time'])
        self.handled_step = step
        self.plans_made += 1
        self.get_logger().info(
            f'plan {plan.plan_id} at t = {t:.3f} s over {len(agents)} agents, '
            f'{len(targets)} targets: predicted cost {plan.predicted_cost:.6g}, '
            f'{1e3 * plan.compute_time:.2f} ms, {plan.solver}'
            + (f' (gap ≤ {plan.certificate["gap_bound"]:.3g})' if plan.certificate else '')
            + (' (event)' if event else ''))
        self._adopt(plan, recovered=False)
        if self.policy == 'dyn':
            self._unsubscribe_states()

    def _have_states(self, step, agents, targets) -> bool:
        def has(table, k):
            return k in table and table[k].get(step) is not None
        return (all(has(self.agent_states, i) for i in agents)
                and all(has(self.target_states, j) for j in targets)
                and all(j in self.goals for j in targets))

    def _stack(self, table, indices):
        step = self.status['step']
        return np.array([table[k].get(step) for k in indices])

    def _stack_goals(self, targets):
        return np.array([self.goals[j] for j in targets])

    def _adopt(self, plan, recovered: bool):
        self.current = plan
        self.planned_sets = (list(plan.agents), list(plan.targets))
        self.next_plan_id = plan.plan_id + 1
        if recovered:
            self.get_logger().info(f'recovered plan {plan.plan_id} (made at t = '
                                   f'{plan.time:.3f} s) from /sim/active_plan')
            if self.policy == 'dyn':
                self._unsubscribe_states()
        models = self.scenario.target_models
        for i in plan.agents:
            self.target_pubs[i].publish(conv.plan_to_msg(plan, models, only_agent=i))
        self.plan_pub.publish(conv.plan_to_msg(plan, models))

    def _publish_diagnostics(self):
        counts = {'plans_made': self.plans_made}
        counts.update(self.drops.as_values())
        self.diagnostics_pub.publish(diagnostics_msg(
            self.get_clock().now().to_msg(),
            [(self.get_fully_qualified_name(), f'{self.plans_made} plans', counts)]))


def main(args=None):
    return run_nodes('assignment_node', lambda nodes: nodes.append(AssignmentNode()), args)

if __name__ == '__main__':
    sys.exit(main())
