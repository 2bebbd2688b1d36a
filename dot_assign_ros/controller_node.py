"""controller_node: one agent's digital LQT policy.

Runs in the agent's namespace (``/agent_<i>``): subscribes to its own state,
its ``assigned_target`` and that target's state and goal; once it holds its
state and its target's state for the same step, and a plan in force at that
time, it publishes ``u_k = −K [x − g; y − g]`` on ``cmd`` stamped with the
step's time. An agent with no target commands zero.

``controller_node`` runs one agent per process (with parameter services, so
``ros2 param`` reaches it); ``controllers --agents 0 1 …`` hosts many in one
process and executor, without parameter services or rosout (5× faster to
create, and there may be hundreds).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.utilities import remove_ros_args

from . import msg_conversions as conv
from . import qos
from .core.planning import check_plan, PlanError, Pricing
from .node_common import (command_frame, declare_scenario, diagnostics_msg, DropCounter,
                          EXECUTORS, read_only, run_nodes, StateChannel, StepBuffer)

__all__ = ['ControllerNode', 'main', 'main_many']


class ControllerNode(Node):
    """One agent's controller (see module docstring).

    Parameters
    ----------
    pricing : Pricing, optional
        Shared LQT designs, so controllers in one process solve each model
        pair's Riccati equation once.
    """

    def __init__(self, pricing: Pricing | None = None, **kwargs):
        super().__init__('controller', **kwargs)
        self.scenario = sc = declare_scenario(self)
        namespace = self.get_namespace().rstrip('/').rpartition('/')[2]
        try:
            self.agent = conv.entity_index(namespace, 'agent')
        except conv.ConversionError:
            raise ValueError(f'controller namespace {self.get_namespace()!r} must be '
                             '/agent_<index>') from None
        if not 0 <= self.agent < sc.num_agents:
            raise ValueError(f'controller namespace {self.get_namespace()!r}: scenario '
                             f'{sc.name!r} has agents 0..{sc.num_agents - 1}')
        self.model = sc.models[sc.agent_models[self.agent]]
        if pricing is None:
            pricing = Pricing(sc.models, 'digital', sc.control_period)
        self.pricing = pricing
        self.pricing.prepare([sc.agent_models[self.agent]], sc.target_models)
        self.world_frame = self.declare_parameter(
            'world_frame', 'map',
            read_only(description='REP-105 world-fixed frame of all states')).value
        self.period = sc.control_period
        self.name = sc.agent_names[self.agent]
        self.drops = DropCounter(self.get_logger())
        self.channel = StateChannel(self.model)
        self.own = StepBuffer()
        self.plan = None                      # newest core Plan for this agent
        self.plan_target_models = {}
        self.target_states = {}               # target → StepBuffer
        self.goals = {}
        self.target_subscriptions = {}
        self.last_step = -1
        self.commands_sent = 0

        self.cmd_msg = None
        self.cmd_pub = self.create_publisher(conv.command_message_type(self.model), 'cmd',
                                             qos.COMMAND)
        self.channel.subscribe(self, self.channel.topic, self._on_own, qos.STATE_IN)
        self.create_subscription(DiagnosticArray, 'assigned_target', self._on_plan,
                                 qos.LATCHED)

    # ----------------------------------------------------------------- inputs
    def _on_own(self, msg):
        try:
            state, stamp = self.channel.to_state(msg, self.world_frame,
                                                 f'{self.name}/base_link')
            step = conv.stamp_to_step(stamp, self.period)
        except conv.ConversionError as err:
            self.drops.drop('bad_state', str(err))
            return
        if step <= self.last_step:
            self.drops.drop('stale_stamp', f'own state for step {step}, already commanded '
                                           f'step {self.last_step}')
            return
        if self.last_step >= 0 and step > self.last_step + 1:
            self.drops.drop('future_stamp', f'own state for step {step}, next step is '
                                            f'{self.last_step + 1}')
            return
        self.own.put(step, state)
        self._try_command()

    def _on_plan(self, msg):
        try:
            plan, target_models = conv.msg_to_plan(msg)
        except conv.ConversionError as err:
            self.drops.drop('bad_plan', str(err))
            return
        sc = self.scenario
        try:
            # Checked before adopting it: a plan naming a target that does not exist
            # would leave this agent without a command and the sim would mark it lost.
            check_plan(plan, sc.num_agents, sc.num_targets, sc.control_period,
                       only_agent=self.agent)
        except PlanError as err:
            self.drops.drop(err.reason, str(err))
            return
        if self.plan is not None and (plan.time, plan.plan_id) < (self.plan.time,
                                                                   self.plan.plan_id):
            return
        self.plan = plan
        self.plan_target_models = target_models
        target = plan.assignment.get(self.agent)
        if target is not None:
            self._subscribe_target(target, target_models.get(target, ''))
        self._try_command()

    def _subscribe_target(self, target: int, model_name: str):
        if target in self.target_subscriptions:
            return
        sc = self.scenario
        model = sc.models[sc.target_models[target]]
        channel = StateChannel(model)
        name = sc.target_names[target]
        self.target_subscriptions[target] = (
            channel.subscribe(self, f'/{name}/{channel.topic}',
                              lambda m: self._on_target(target, channel, m), qos.STATE_IN),
            self.create_subscription(channel.msg_type, f'/{name}/goal',
                                     lambda m: self._on_goal(target, channel, m),
                                     qos.LATCHED))

    def _on_target(self, target, channel, msg):
        try:
            state, stamp = channel.to_state(msg, self.world_frame, f'target_{target}/base_link')
            step = conv.stamp_to_step(stamp, self.period)
        except conv.ConversionError as err:
            self.drops.drop('bad_target_state', f'target_{target}: {err}')
            return
        self.target_states.setdefault(target, StepBuffer()).put(step, state)
        self._try_command()

    def _on_goal(self, target, channel, msg):
        try:
            self.goals[target], _ = channel.to_state(msg, self.world_frame,
                                                     f'target_{target}/goal')
        except conv.ConversionError as err:
            self.drops.drop('bad_goal', f'target_{target}: {err}')
            return
        self._try_command()

    # ---------------------------------------------------------------- command
    def _try_command(self):
        if self.plan is None:
            return
        pending = [k for k in self.own.states if k > self.last_step]
        if not pending:
            return
        step = min(pending)
        x = self.own.get(step)
        t = step * self.period
        eps = 1e-9 * max(1.0, t)
        if not (self.plan.time <= t + eps and t < self.plan.valid_until - eps):
            return
        target = self.plan.assignment.get(self.agent)
        if target is None:
            u = np.zeros(self.model.input_dim)
        else:
            buffer = self.target_states.get(target)
            y = None if buffer is None else buffer.get(step)
            if y is None or target not in self.goals:
                return
            lqt = self.pricing.pair(self.scenario.agent_models[self.agent],
                                    self.scenario.target_models[target])
            u = lqt.control(x[None], y[None], self.goals[target][None])[0]
        # Refilled each step: rclpy serializes in publish().
        self.cmd_msg = conv.command_to_msg(u, self.model, t, self._command_frame(),
                                           out=self.cmd_msg)
        self.cmd_pub.publish(self.cmd_msg)
        self.last_step = step
        self.commands_sent += 1
        for old in [k for k in self.own.states if k <= step]:
            del self.own.states[old]

    def _command_frame(self) -> str:
        return command_frame(self.model, self.name, self.world_frame)

    def diagnostics_entry(self):
        counts = {'commands_sent': self.commands_sent, 'last_step': self.last_step}
        counts.update(self.drops.as_values())
        return (self.get_fully_qualified_name(), f'{self.commands_sent} commands', counts)


def _publish_diagnostics(publisher, nodes):
    stamp = nodes[0].get_clock().now().to_msg()
    publisher.publish(diagnostics_msg(stamp, [n.diagnostics_entry() for n in nodes]))


def main(args=None):
    """One controller; set its agent with the namespace: ``-r __ns:=/agent_3``."""
    def build(nodes):
        node = ControllerNode()
        nodes.append(node)
        _publish_diagnostics_every_second(nodes)
        node.get_logger().info(f'controller of {node.name} ({node.model.name})')
    return run_nodes('controller_node', build, args)


def main_many(args=None):
    """Many controllers in one process: ``controllers --agents 0 1 2 [--executor events]``."""
    argv = sys.argv if args is None else args
    parser = argparse.ArgumentParser(prog='controllers', description=main_many.__doc__)
    parser.add_argument('--agents', type=int, nargs='+', required=True,
                        help='agent indices to host')
    parser.add_argument('--executor', choices=EXECUTORS, default='events',
                        help='rclpy executor (default: events, rclpy.experimental.'
                             'EventsExecutor)')
    options = parser.parse_args(remove_ros_args(argv)[1:])

    def build(nodes):
        pricing = None       # one Pricing (one Riccati solve per model pair) for all
        for i in options.agents:
            # Parameter services and /rosout on every one of many nodes would multiply
            # start-up time (about 5x); the process's nodes share one set of parameters.
            node = ControllerNode(pricing=pricing, namespace=f'/agent_{i}',
                                  start_parameter_services=False, enable_rosout=False)
            pricing = node.pricing
            nodes.append(node)
        _publish_diagnostics_every_second(nodes)
        nodes[0].get_logger().info(f'hosting {len(nodes)} controllers: agents '
                                   f'{options.agents} ({options.executor} executor)')
    return run_nodes('controllers', build, argv, executor=options.executor)


def _publish_diagnostics_every_second(nodes):
    diagnostics = nodes[0].create_publisher(DiagnosticArray, '/diagnostics', 10)
    nodes[0].create_timer(1.0, lambda: _publish_diagnostics(diagnostics, nodes))

if __name__ == '__main__':
    sys.exit(main_many() if '--agents' in sys.argv else main())
