# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""sim_node's lockstep timing: the ROS side of :class:`core.lockstep.LockstepWorld`.

Each step waits until every active agent's command for that step has arrived (and the
plan in force at that time), then steps the core's world; with ``real_time`` a timer
paces the steps to the wall clock at ``real_time_factor``.
"""

from __future__ import annotations

from .. import msg_conversions as conv
from ..core.kinds import Timing
from ..core.lockstep import LockstepWorld

__all__ = ['LockstepTiming']


class LockstepTiming:
    """The lockstep mode of ``node`` (a :class:`sim_node.SimNode`)."""

    timing = Timing.LOCKSTEP

    def __init__(self, node, loss_rule):
        self.node = node
        self.run = LockstepWorld(node.scenario, loss_rule)
        self.pace_timer = None
        self.description = 'real time' if node.real_time else 'lockstep'

    def create_timers(self):
        node = self.node
        if node.real_time:
            self.pace_timer = node.create_timer(
                node.scenario.control_period / node.real_time_factor, self._try_advance)

    def start(self):
        self._begin_step()

    def set_real_time_factor(self, factor: float):
        """Pace at ``factor`` from the current step on."""
        self.run.repace(self.node.real_time_factor, factor)
        self.pace_timer.timer_period_ns = int(round(1e9 * self.node.scenario.control_period
                                                    / factor))

    # ----------------------------------------------------------------- inputs
    def command_step(self, stamp) -> int:
        """The step a command stamped ``stamp`` (``sec``, ``nanosec``) is for."""
        return conv.stamp_to_step(stamp, self.node.scenario.control_period)

    def admit_command(self, agent: int, step: int):
        """Refused unless the command is for the current step of an active agent."""
        self.run.check_command(agent, step)

    def wants_command(self, agent: int, step: int) -> bool:
        return self.run.wants_command(agent, step)

    def take_command(self, agent: int, step: int, u, arrived=None):
        self.run.take_command(agent, step, u)
        if not self.node.real_time:
            self._try_advance()

    def take_plan(self, plan, msg):
        self.node.out.adopted(self.run.take_plan(plan, msg))
        if not self.node.real_time:
            self._try_advance()

    # ---------------------------------------------------------------- stepping
    def _begin_step(self):
        node, world = self.node, self.run.world
        node.out.events(self.run.begin_step())
        node.out.clock(world.time)
        node.out.status()
        node.out.states(world.x, world.y, world.time, world.active_agents(),
                        world.active_targets())
        node.out.adopted(self.run.adopt())

    def _try_advance(self):
        node, run = self.node, self.run
        while run.ready():
            # Real time: at most one step per timer tick, never ahead of the wall clock.
            if node.real_time and not run.pace_due(node.real_time_factor):
                return
            node.out.events(run.advance())
            node.out.separation()
            if run.finished:
                node.finish(run.summary(node.drops.total))
                return
            self._begin_step()
            if node.real_time:
                return

    def overdue(self) -> list:
        return self.run.overdue()

    def after_loss(self):
        self._try_advance()

    # ------------------------------------------------------------------ the end
    def clock_stamp(self, t: float) -> float:
        return t

    def diagnostic_counts(self) -> dict:
        return {}
