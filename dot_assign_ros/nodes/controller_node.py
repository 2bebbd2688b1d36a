# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""controller_node: one agent's digital LQT policy.

Runs in the agent's namespace (``<graph>/agent_<i>``, the graph namespace being its
parent): subscribes to its own state, its ``assigned_target`` (taken only from the
graph's assignment node: :class:`ros.gated_intake.PublisherGate`) and that target's state
and goal, and publishes its command on ``cmd``. What it commands is the core's
(:func:`core.commanding.decide_command`: the LQT policy on its target; no target, the
model's safe command, zero), filtered with a ``safety_radius``
(:func:`core.safety.safe_command`).

When it commands is its timing (parameter ``timing``), a strategy injected from
:data:`TIMINGS`: :class:`controller_lockstep.LockstepControl` commands each step of
sim_node's lockstep world once its inputs for that step are in;
:class:`controller_live.LiveControl` tasks any world (the agent a fleet member,
``<graph>/cf3``) from a timer that ticks all the controllers of a process
(:func:`tick_together`), carrying the newest states to when its command acts.

``controller_node`` runs one agent per process (with parameter services, so
``ros2 param`` reaches it); ``controllers --agents 0 1 …`` hosts many in one
process and executor, without parameter services or rosout (5× faster to
create, and there may be hundreds).
"""

from __future__ import annotations

import argparse
import sys

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.utilities import remove_ros_args

from .controller_live import LiveControl, log_delay_margins, tick_together
from .controller_lockstep import LockstepControl
from .. import msg_conversions as conv
from ..core.kinds import Executor, Mode, Timing, values
from ..core.live import Exponentials
from ..core.planning import check_plan, PlanError, Pricing
from ..core.safety import BarrierModel, FilterCounts, SafetySettings
from ..ros import parameter_schema, topics
from ..ros.diagnostics import diagnostics_msg, DropCounter
from ..ros.gated_intake import PublisherGate
from ..ros.parameters import declare
from ..ros.process import run_nodes, RunEnd
from ..ros.publisher_identity import subscribe_attributed

__all__ = ['ControllerNode', 'TIMINGS', 'main', 'main_many', 'tick_together',
           'log_delay_margins']

#: The timing strategy of each ``timing`` (a strategy names its own).
TIMINGS = {strategy.timing: strategy for strategy in (LockstepControl, LiveControl)}


class ControllerNode(Node):
    """One agent's controller (see module docstring).

    Parameters
    ----------
    pricing : Pricing, optional
        Shared LQT designs, so controllers in one process solve each model
        pair's Riccati equation once.
    targets : LiveTargets, optional
        Live timing: the targets' states as another controller of this process hears
        them (one subscription per target a process).
    exponentials : core.live.Exponentials, optional
        Live timing: the propagation's exponentials, shared by the controllers of a
        process (they tick together: :func:`tick_together`).
    swarm : LockstepSwarm or LiveSwarm, optional
        With a safety filter: every agent's state as another controller of this process
        hears it (one subscription per agent a process).

    Attributes
    ----------
    mode : LockstepControl or LiveControl
        The timing strategy: its publishers, subscriptions and when it commands.
    roster : Scenario or Fleet
        What the timing tasks (:meth:`roster_of` of the strategy).
    """

    def __init__(self, pricing: Pricing | None = None, targets=None, exponentials=None,
                 swarm=None, **kwargs):
        super().__init__('controller', **kwargs)
        self.parameters = parameters = declare(self, parameter_schema.CONTROLLER)
        self.timing = Timing(parameters['timing'])
        self.world_frame = parameters['world_frame']
        strategy = TIMINGS[self.timing]
        self.roster = roster = strategy.roster_of(parameters)
        self.agent, self.name = strategy.agent_of(self, roster)
        self.graph_namespace = topics.graph_namespace(self.get_namespace(), 1)
        agent_model = roster.agent_models[self.agent]
        self.model = roster.models[agent_model]
        if pricing is None:
            pricing = Pricing(roster.models, Mode.DIGITAL, roster.control_period)
        self.pricing = pricing
        self.pricing.prepare([agent_model], roster.target_models)
        self.period = roster.control_period
        self.drops = DropCounter(self.get_logger())
        self.plan = None                      # newest core Plan for this agent
        self.held_plan = None         # (msg, gid) from a publisher the graph has not named
        self.last_step = -1
        self.commands_sent = 0
        self.mode = strategy(self, targets=targets, exponentials=exponentials)
        # Only the assignment node may assign this agent (see sim_node's PublisherGate).
        assigned = self.topic(topics.ASSIGNED_TARGET, agent=self.name)
        subscribe_attributed(self, DiagnosticArray, assigned, self._on_plan,
                             topics.ASSIGNED_TARGET.profile, decoder='rclpy')
        self.plan_gate = PublisherGate(self, assigned, f'{self.graph_namespace}/assignment')
        self._init_safety(swarm)

    def _init_safety(self, swarm):
        """The safety filter, when the scenario or fleet has a ``safety_radius`` > 0."""
        self.safety = self.swarm = None
        self.filter_counts = FilterCounts()
        p = self.parameters
        if self.roster.safety_radius <= 0 or not p['safety_filter']:
            return
        self.safety = SafetySettings(self.roster.safety_radius, p['barrier_alpha1'],
                                     p['barrier_alpha2'], sensing_radius=p['sensing_radius']
                                     or None)
        self.barrier = BarrierModel.of(self.model)
        self.swarm = swarm if swarm is not None else self.mode.swarm_intake()
        self.swarm.nodes.append(self)

    def shared(self) -> dict:
        """What the next controller of this process shares with this one (keywords)."""
        return {'pricing': self.pricing, 'swarm': self.swarm, **self.mode.shared()}

    def topic(self, topic, **names) -> str:
        """A table topic's name in this controller's graph namespace."""
        return topic.resolve(self.graph_namespace, **names)

    def now(self) -> float:
        """The node's clock (s)."""
        return self.get_clock().now().nanoseconds * 1e-9

    # ------------------------------------------------------------------ plans
    def _on_plan(self, msg, gid):
        try:
            if isinstance(msg, conv.ConversionError):      # undecodable bytes
                raise msg
            plan, _ = conv.msg_to_plan(msg)
        except conv.ConversionError as err:
            self.drops.drop('bad_plan', str(err))
            return
        sc = self.roster
        try:
            # Checked before adopting it: a plan naming a target that does not exist
            # would leave this agent without a command and the sim would mark it lost.
            check_plan(plan, sc.num_agents, sc.num_targets, sc.control_period,
                       only_agent=self.agent)
        except PlanError as err:
            self.drops.drop(err.reason, str(err))
            return
        verdict = self.plan_gate.verdict(gid)
        if verdict is None:
            self.held_plan = (msg, gid)
            return
        self.held_plan = None
        if not verdict:
            self.drops.drop('foreign_publisher', f'plan {plan.plan_id} on {self.plan_gate.topic} '
                                                 f'from {self.plan_gate.foreign[gid]}, not '
                                                 f'{self.plan_gate.expected}')
            return
        current = self.plan
        if current is not None and (plan.time, plan.plan_id) < (current.time, current.plan_id):
            return
        self.plan = plan
        self.mode.adopted(plan)

    def release_held_plan(self):
        """Decide a held plan once the graph names its publisher (timer, 0.05 s)."""
        if self.held_plan is not None:
            self._on_plan(*self.held_plan)

    def diagnostics_entry(self):
        counts = {'commands_sent': self.commands_sent, 'last_step': self.last_step}
        counts.update(self.mode.diagnostic_counts())
        if self.safety is not None:
            counts.update(self.filter_counts.as_values())
        counts.update(self.drops.as_values())
        return (self.get_fully_qualified_name(), f'{self.commands_sent} commands', counts)


def _serve(nodes):
    """The process-wide part of the nodes' timing (live: one timer ticks them all)."""
    nodes[0].mode.serve(nodes)


def _publish_diagnostics(publisher, nodes):
    # Stamped as the timing stamps (lockstep: the newest step commanded, in sim time).
    stamp = nodes[0].mode.diagnostics_stamp(max(0, max(n.last_step for n in nodes)))
    entries = [n.diagnostics_entry() for n in nodes]
    for n in nodes:
        entries += n.mode.intake_entries()
    publisher.publish(diagnostics_msg(stamp, entries))


def main(args=None):
    """One controller; set its agent with the namespace: ``-r __ns:=/agent_3``."""
    run_end = []

    def build(nodes):
        node = ControllerNode()
        nodes.append(node)
        _serve(nodes)
        _publish_diagnostics_every_second(nodes)
        run_end.append(RunEnd(node, node.graph_namespace))
        node.get_logger().info(f'controller of {node.name} ({node.model.name}, '
                               f'{node.timing})')
    return run_nodes('controller_node', build, args, done=lambda nodes: any(run_end))


def main_many(args=None):
    """Many controllers in one process: ``controllers --agents 0 1 2 [--executor events]``."""
    argv = sys.argv if args is None else args
    parser = argparse.ArgumentParser(prog='controllers', description=main_many.__doc__)
    parser.add_argument('--agents', type=_agent_name, nargs='+', required=True,
                        help='agents to host: indices (agent_<i>) or fleet names')
    parser.add_argument('--executor', choices=values(Executor), default=Executor.EVENTS,
                        help='rclpy executor (default: events, rclpy.experimental.'
                             'EventsExecutor)')
    parser.add_argument('--namespace', default='',
                        help="the graph's namespace (default: the root); each controller "
                             'runs in <namespace>/agent_<i>')
    options = parser.parse_args(remove_ros_args(argv)[1:])

    def build(nodes):
        # Shared by all: one Pricing (one Riccati solve per model pair); live: the tick's
        # intervals' exponentials, one subscription per target; with a safety filter, one
        # subscription per agent (ControllerNode.shared).
        shared = {'exponentials': Exponentials()}
        for i in options.agents:
            # Parameter services and /rosout on every one of many nodes would multiply
            # start-up time (about 5x); the process's nodes share one set of parameters.
            node = ControllerNode(**shared,
                                  namespace=f'{topics.graph_namespace(options.namespace)}'
                                            f'/{i}',
                                  start_parameter_services=False, enable_rosout=False)
            shared.update(node.shared())
            nodes.append(node)
        _serve(nodes)
        _publish_diagnostics_every_second(nodes)
        run_end.append(RunEnd(nodes[0], nodes[0].graph_namespace))
        nodes[0].get_logger().info(f'hosting {len(nodes)} controllers: agents '
                                   f'{options.agents} ({options.executor} executor)')
    run_end = []
    return run_nodes('controllers', build, argv, executor=options.executor,
                     done=lambda nodes: any(run_end))


def _agent_name(text: str) -> str:
    """``3`` → ``agent_3`` (a scenario's agent); any other ROS name token as it is."""
    return f'agent_{int(text)}' if text.isdigit() else text


def _publish_diagnostics_every_second(nodes):
    diagnostics = nodes[0].create_publisher(DiagnosticArray, topics.DIAGNOSTICS.name,
                                            topics.DIAGNOSTICS.profile)
    nodes[0].create_timer(1.0, lambda: _publish_diagnostics(diagnostics, nodes))
    nodes[0].create_timer(0.05, lambda: _release_held_plans(nodes))


def _release_held_plans(nodes):
    for node in nodes:
        node.release_held_plan()


if __name__ == '__main__':
    sys.exit(main_many() if '--agents' in sys.argv else main())
