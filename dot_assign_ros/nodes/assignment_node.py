# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""assignment_node: the centralized planner.

Computes the plan with the core: policy ``dyn`` (exact LQT costs, solved once, re-solved
only at events: an agent lost or removed, a target appearing, an agent whose shared
target was captured) or ``emd`` (the distance baseline, re-solved every
``replan_period``); when a plan is due is :class:`core.run.ReplanSchedule`'s. Publishes
each agent's target on ``/<agent>/assigned_target`` and the whole plan on ``/plan``,
both latched.

This module wires what both timings share (parameters, the pricing, the outputs, the
diagnostics); the timing (parameter ``timing``) is a strategy it is built with:

* ``lockstep`` (:mod:`assignment_lockstep`): waits for every active entity's state at the
  sim's current step (``/sim/status``); a restarted instance recovers the plan in force
  from the simulator's latched ``/sim/active_plan`` and republishes it unchanged, so
  nobody is re-assigned;
* ``live`` (:mod:`assignment_live`): tasks a fleet (:mod:`core.fleet`) in any world and
  never waits on ``/sim/status``: it hears every member's state at any stamp
  (:data:`qos.STATE_LIVE`) and the agents' commands, and plans once every member has been
  heard within ``agent_timeout`` and every agent's controller has commanded (or at
  ``plan_deadline`` over those heard, naming the others:
  :meth:`core.run.LiveRoster.first_plan`), with every state carried exactly to one plan
  time (:mod:`core.live`). It re-plans at live events (:class:`core.run.LiveRoster`): an
  agent silent for ``agent_timeout`` is lost, a target first heard appears, a returning
  agent rejoins; the service ``~/replan`` (``std_srvs/Trigger``) forces a plan. ``emd``
  also re-plans every ``replan_period``.
"""

from __future__ import annotations

import sys

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from .assignment_live import LivePlanning
from .assignment_lockstep import LockstepPlanning
from .. import msg_conversions as conv
from ..core.kinds import Mode, PlanBackend, Policy, Timing
from ..core.planning import make_plan, PlanOptions, PlanSide, Pricing
from ..core.run import ReplanSchedule
from ..ros import parameter_schema, topics
from ..ros.diagnostics import diagnostics_msg, DropCounter
from ..ros.parameters import declare
from ..ros.process import run_nodes, RunEnd

__all__ = ['AssignmentNode', 'TIMINGS', 'main']

#: The timing strategy of each value of parameter ``timing`` (each names its own).
TIMINGS = {strategy.timing: strategy for strategy in (LockstepPlanning, LivePlanning)}


class AssignmentNode(Node):
    """The planner node (see module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('assignment', **kwargs)
        self.parameters = parameters = declare(self, parameter_schema.ASSIGNMENT)
        timing = TIMINGS[Timing(parameters['timing'])]
        # Who is tasked, read as a fleet: the scenario (lockstep) or the fleet (live).
        self.fleet = fleet = timing.fleet_of(parameters)
        self.policy = Policy(parameters['policy'])
        self.backend = parameters['backend']
        self.world_frame = parameters['world_frame']
        self.pricing = Pricing(fleet.models, Mode.DIGITAL, fleet.control_period)
        self.pricing.prepare(fleet.agent_models, fleet.target_models,
                             sparse=True if self.backend == PlanBackend.SPARSE else None)
        self.schedule = ReplanSchedule(self.policy, fleet.step_of(fleet.replan_period))
        self.drops = DropCounter(self.get_logger())
        self.current = None           # the plan in force (core Plan)
        self.plans_made = 0
        self.next_plan_id = 0

        self.plan_pub = self.create_publisher(DiagnosticArray, topics.PLAN.name,
                                              topics.PLAN.profile)
        self.target_pubs = [self.create_publisher(
            DiagnosticArray, topics.ASSIGNED_TARGET.relative(agent=n),
            topics.ASSIGNED_TARGET.profile) for n in fleet.agent_names]
        self.run_end = RunEnd(self)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS.name,
                                                     topics.DIAGNOSTICS.profile)
        # The timing's inputs and its planning timer. Its timers, and this one, run on the
        # wall (steady) clock, though the node may run on sim time: under the
        # EventsExecutor, a node with sim-time timers now and then ignored SIGINT and
        # SIGTERM once the clock had stopped (it had to be SIGKILLed, in CI runs).
        self.timing = timing(self)
        self.create_timer(1.0, self._publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(self.timing.description)

    # --------------------------------------------------------------- planning
    def make_plan(self, t: float, agents: PlanSide, targets: PlanSide):
        """The plan of the node's policy at ``t`` over ``agents`` and ``targets``."""
        plan = make_plan(self.pricing, self.policy, t, agents=agents, targets=targets,
                         options=PlanOptions(self.backend, self.fleet.emd_exponent,
                                             self.next_plan_id))
        self.plans_made += 1
        return plan

    def publish_plan(self, plan):
        """Put ``plan`` in force: each agent's target, then the whole plan (latched)."""
        self.current = plan
        self.next_plan_id = plan.plan_id + 1
        models = self.fleet.target_models
        for i in plan.agents:
            self.target_pubs[i].publish(conv.plan_to_msg(plan, models, only_agent=i))
        self.plan_pub.publish(conv.plan_to_msg(plan, models))

    def _publish_diagnostics(self):
        counts = {'plans_made': self.plans_made}
        text = f'{self.plans_made} plans'
        roster_counts, roster_text = self.timing.roster_report()
        counts.update(roster_counts)
        text += roster_text
        counts.update(self.drops.as_values())
        name = self.get_fully_qualified_name()
        entries = [(name, text, counts)] + self.timing.diagnostics_entries(name)
        self.diagnostics_pub.publish(diagnostics_msg(self.get_clock().now().to_msg(),
                                                     entries))


def main(args=None):
    return run_nodes('assignment_node', lambda nodes: nodes.append(AssignmentNode()), args,
                     done=lambda nodes: bool(nodes[0].run_end))


if __name__ == '__main__':
    sys.exit(main())
