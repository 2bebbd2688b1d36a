# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""sim_node: the ROS adapter of the core's simulators, parameter ``timing``.

Publishes the clock, every active entity's state, the targets' goals, the world's
status, events and, at the end, the run's summary (topics: :mod:`topics`). This module
wires what both timings share (parameters, publishers, the command and plan gates,
diagnostics, the summary); the timing itself is a small adapter over the core:

* ``lockstep`` (:mod:`sim_lockstep`, :class:`core.lockstep.LockstepWorld`): each step
  waits for every active agent's command and the plan in force, optionally paced to
  the wall clock (``real_time``);
* ``live`` (:mod:`sim_live`, :class:`core.live_world.LiveWorld`): the world runs on the
  node's clock and publishes states at ``state_rate``.

The rules (the plan in force, switches, the loss rule, cost accounting, the start
barrier) are the core's; this node only moves messages.
"""

from __future__ import annotations

import sys

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from std_msgs.msg import String

from . import msg_conversions as conv
from .core.kinds import Timing
from .core.lockstep import Refused
from .core.planning import PlanError
from .core.run import LossRule
from .core.sim_timing import parameter_change_problem, StartBarrier
from .nodes.sim_live import LiveTiming
from .nodes.sim_lockstep import LockstepTiming
from .nodes.sim_outputs import SimOutputs
from .ros import parameter_schema, qos, topics
from .ros.channels import CommandChannel, StateChannel
from .ros.diagnostics import diagnostics_msg, DropCounter
from .ros.executors import STALL_LOOKS
from .ros.gated_intake import GatedIntake, PublisherGate
from .ros.parameters import declare, on_set_parameters, scenario_of
from .ros.process import run_nodes
from .ros.publisher_identity import subscribe_attributed

__all__ = ['SimNode', 'TIMINGS', 'main']

#: The timing strategy of each value of parameter ``timing`` (each names its own).
TIMINGS = {strategy.timing: strategy for strategy in (LockstepTiming, LiveTiming)}

DEADLINE_CHECK_PERIOD = 0.05     # s between the loss rule's looks at the clock


class SimNode(Node):
    """The world simulator node (see module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('sim', **kwargs)
        self.parameters = parameters = declare(self, parameter_schema.SIM)
        self.scenario = sc = scenario_of(parameters)
        self.timing = Timing(parameters['timing'])
        self.real_time = parameters['real_time']
        self.real_time_factor = parameters['real_time_factor']
        self.world_frame = parameters['world_frame']
        self.exit_when_done = parameters['exit_when_done']
        command_timeout, startup_timeout = (parameters['command_timeout'],
                                            parameters['startup_timeout'])
        self.barrier = StartBarrier(parameters['wait_for'], startup_timeout)
        # The deadline check looks every DEADLINE_CHECK_PERIOD; a gap of several looks is
        # the sim's own stall, which must not lose the agents whose commands wait queued.
        loss_rule = LossRule(command_timeout, startup_timeout,
                             max_check_gap=STALL_LOOKS * DEADLINE_CHECK_PERIOD)
        self.mode = TIMINGS[self.timing](self, loss_rule)
        self.run, self.world = self.mode.run, self.mode.run.world
        self.drops = DropCounter(self.get_logger())
        self.out = SimOutputs(self, sc, self.world, [
            StateChannel(sc.models[m]) for m in sc.agent_models + sc.target_models],
            self.world_frame)
        # Commands and plans are taken with their publisher's GID: only the agent's own
        # controller may command it, only the assignment node may plan (PublisherGate).
        namespace = topics.graph_namespace(self.get_namespace())
        self.command_intakes = []
        self.command_channels = [CommandChannel(sc.models[m], name, self.world_frame)
                                 for m, name in zip(sc.agent_models, sc.agent_names)]
        for i, name in enumerate(sc.agent_names):
            self.command_channels[i].subscribe(
                self, topics.CMD.relative(agent=name),
                lambda data, gid, i=i: self._on_command(i, data, gid), qos.COMMAND_IN)
            self.command_intakes.append(GatedIntake(PublisherGate(
                self, topics.CMD.resolve(namespace, agent=name),
                f'{namespace}/{name}/controller'), self.drops))
        subscribe_attributed(self, DiagnosticArray, topics.PLAN.name, self._on_plan,
                             topics.PLAN.profile, decoder='rclpy')
        self.plan_intake = GatedIntake(PublisherGate(self, topics.PLAN.resolve(namespace),
                                                     f'{namespace}/assignment'),
                                       self.drops, keep=4)
        self.create_subscription(String, topics.READY.name, self._on_ready,
                                 topics.READY.profile)
        self.started = False
        self.stalls_logged = 0.0          # s of the sim's own stalls already logged
        on_set_parameters(self, parameter_schema.SIM, self._apply_parameters,
                          lambda name, value: parameter_change_problem(
                              name, value, self.timing, self.real_time))
        self.create_timer(DEADLINE_CHECK_PERIOD, self._check_deadline)
        self.create_timer(1.0, self._publish_diagnostics)
        self.mode.create_timers()
        self.get_logger().info(
            f'scenario {sc.name!r}: {sc.num_agents} agents, {sc.num_targets} targets, '
            f'{sc.num_steps} steps of {sc.control_period} s ({self.mode.description})')

    @property
    def finished(self) -> bool:
        return self.run.finished

    # ----------------------------------------------------------------- inputs
    def _apply_parameters(self, changes):
        """Apply checked changes of the run-time parameters (``ros2 param set``)."""
        if 'real_time_factor' in changes:      # only a real-time lockstep sim takes it
            self.mode.set_real_time_factor(float(changes['real_time_factor']))
            self.real_time_factor = float(changes['real_time_factor'])
        if 'command_timeout' in changes:
            self.run.loss_rule.set('command_timeout', float(changes['command_timeout']))

    def _on_ready(self, msg):
        self.barrier.report(msg.data)
        self._maybe_start()

    def _maybe_start(self):
        if self.started or not self.barrier.due():
            return
        if self.barrier.missing():
            self.get_logger().error(f'{self.barrier.missing()} did not report ready within '
                                    f'{self.barrier.timeout} s; starting without them')
        self.started = True
        self.mode.start()

    def _on_command(self, agent, data, gid):
        try:
            u, stamp = self.command_channels[agent].to_command(data)
            step = self.mode.command_step(stamp)
        except conv.ConversionError as err:
            self.drops.drop('bad_command', f'agent_{agent}: {err}')
            return
        if self.finished:
            return
        try:
            arrived = self.mode.admit_command(agent, step)
        except Refused as refused:
            self.drops.drop(refused.reason, str(refused))
            return
        self.command_intakes[agent].offer(gid, f'command for agent_{agent}',
                                          (agent, step, u, arrived),
                                          lambda command: self.mode.take_command(*command))

    def _take_held_command(self, command):
        if self.mode.wants_command(*command[:2]):
            self.mode.take_command(*command)

    def _on_plan(self, msg, gid):
        try:
            if isinstance(msg, conv.ConversionError):      # undecodable bytes
                raise msg
            plan, _ = conv.msg_to_plan(msg)
            self.run.check_plan(plan)
        except conv.ConversionError as err:
            self.drops.drop('bad_plan', str(err))
            return
        except PlanError as err:
            self.drops.drop(err.reason, str(err))
            return
        self.plan_intake.offer(gid, f'plan {plan.plan_id}', (plan, msg),
                               lambda item: self.mode.take_plan(*item))

    def _check_deadline(self):
        self._maybe_start()
        for intake in self.command_intakes:
            intake.release(self._take_held_command)
        self.plan_intake.release(lambda item: self.mode.take_plan(*item))
        lost = self.mode.overdue()
        unobserved = self.run.loss_rule.unobserved
        if unobserved > self.stalls_logged:
            self.get_logger().warning(
                f'the sim itself did not run for {unobserved - self.stalls_logged:.3f} s '
                f'(its process or the machine stalled); that time does not count against '
                f'any agent')
            self.stalls_logged = unobserved
        if lost:
            self.get_logger().error(
                f'no command for step {self.world.step_index} from '
                f'{[self.scenario.agent_names[e.agent] for e in lost]} within '
                f'{self.run.loss_rule.limit(self.world.step_index)} s: marking them lost')
            self.out.events(lost)
            self.mode.after_loss()

    # ------------------------------------------------------------------ the end
    def finish(self, summary):
        """Publish the final clock and ``summary`` (the runner stops the graph on it)."""
        self.out.summary(summary, self.mode.clock_stamp(self.world.time), self.exit_when_done)

    def _publish_diagnostics(self):
        counts = {'step': self.world.step_index, 'lost_agents': len(self.run.lost),
                  'clamped_commands': self.world.clamped_commands,
                  'unpublishable_states': self.out.unpublishable_states}
        counts.update(self.drops.as_values())
        counts.update(self.mode.diagnostic_counts())
        name = self.get_fully_qualified_name()
        entries = [(name, f'step {self.world.step_index}', counts),
                   self.out.separation_report.status()]
        # A second publisher on a command topic or plan gets a status of its own.
        for intake in self.command_intakes + [self.plan_intake]:
            entry = intake.gate.diagnostics_entry(name)
            if entry is not None:
                entries.append(entry)
        self.out.diagnostics(diagnostics_msg(self.get_clock().now().to_msg(), entries))


def main(args=None):
    return run_nodes('sim_node', lambda nodes: nodes.append(SimNode()), args,
                     done=lambda nodes: nodes[0].finished and nodes[0].exit_when_done)


if __name__ == '__main__':
    sys.exit(main())
