# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The simulator's side of a lockstep run, without ROS: what ``sim_node`` drives.

:class:`LockstepWorld` drives the run's :class:`~.run_loop.RunLoop` (its world, plan ledger,
optimum and summary) and owns the :class:`LossRule`. Its caller feeds it plans and commands
as they arrive and the wall clock; it answers what to publish. A step k goes:

1. :meth:`begin_step` applies the scheduled events of t_k and adopts the plan in force;
2. :meth:`take_command` stores each active agent's command u_k (others are refused);
3. once :meth:`ready` (every active agent has commanded, a plan is in force),
   :meth:`advance` steps the world exactly and returns the captures;
4. meanwhile :meth:`overdue` applies the loss rule.

In real time, :meth:`pace_due` holds each step until the wall clock reaches it.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .kinds import EntityStatus
from .planning import check_plan
from .run import LossRule, RunSummary
from .run_loop import RunLoop

__all__ = ['LockstepWorld', 'Refused']


class Refused(ValueError):
    """An input the run does not take; ``reason`` is the drop counter's key."""

    def __init__(self, reason: str, detail: str):
        super().__init__(detail)
        self.reason = reason


class LockstepWorld:
    """One scenario stepped in lockstep with its controllers (see module docstring).

    Parameters
    ----------
    scenario : Scenario
    loss_rule : LossRule
    clock : callable
        Wall clock (s), ``time.monotonic`` by default.
    """

    def __init__(self, scenario, loss_rule: LossRule, clock=time.monotonic):
        self.scenario = scenario
        self.loop = loop = RunLoop(scenario, prepare=True)
        self.pricing, self.world, self.ledger = loop.pricing, loop.world, loop.ledger
        self.lost, self.removed = loop.lost, loop.removed
        self.loss_rule = loss_rule
        self.clock = clock
        self.commands: dict = {}             # agent → (step, u)
        self.finished = False
        self.commandable_since = None        # observed wall s the step got its plan
        self.wall_start = None               # wall s of the first published step
        self.first_step_wall = None          # wall s step 0's commands were all in

    @property
    def optimum(self) -> float:
        """The predicted optimum at t = 0, computed once by the run loop."""
        return self.loop.optimum

    # ---------------------------------------------------------------- inputs
    def check_plan(self, plan) -> None:
        """PlanError unless ``plan`` is an assignment this world can adopt now.

        The rule is :func:`core.planning.check_plan`.
        """
        sc = self.scenario
        check_plan(plan, sc.num_agents, sc.num_targets, sc.control_period,
                   active_agents=self.world.active_agents(), now=self.world.time)

    def take_plan(self, plan, payload=None):
        """Keep a checked plan; (plan, payload) if that made it the one in force now, else None."""
        self.ledger.receive(plan, payload)
        return self._adopt()

    def check_command(self, agent: int, step: int) -> None:
        """Refused unless agent is active and ``step`` is the current one."""
        status = self.world.agent_status[agent]
        if status != EntityStatus.ACTIVE:
            raise Refused('inactive_agent', f'command from agent_{agent} ({status})')
        if step != self.world.step_index:
            raise Refused('stale_or_future_stamp', f'agent_{agent} command for step {step} '
                                                   f'at step {self.world.step_index}')

    def take_command(self, agent: int, step: int, u) -> None:
        """Keep agent's command u (du,) for ``step`` (:meth:`check_command` first)."""
        self.check_command(agent, step)
        self.commands[agent] = (step, np.asarray(u, dtype=float))

    # ---------------------------------------------------------------- stepping
    def begin_step(self) -> list:
        """Apply the step's scheduled events (returned as RunEvents); adopt the plan in force.

        The caller then publishes the world at ``world.time``.
        """
        world = self.world
        events = self.loop.begin_step()
        self.commands = {i: c for i, c in self.commands.items() if c[0] == world.step_index}
        self.commandable_since = None
        if self.wall_start is None:
            self.wall_start = self.clock()
        return events

    def adopt(self):
        """The plan newly adopted for the current step, (plan, payload), or None."""
        return self._adopt()

    def _adopt(self):
        found = self.loop.adopt_in_force()
        if found is None:
            return None
        plan, payload, new = found
        if self.commandable_since is None:
            self.commandable_since = self.loss_rule.observe(self.clock())
        return (plan, payload) if new else None

    def ready(self) -> bool:
        """Every active agent has commanded this step, under a plan in force."""
        if self.finished or self.commandable_since is None:
            return False
        return all(i in self.commands for i in self.world.active_agents())

    def wants_command(self, agent: int, step: int) -> bool:
        """Whether a command of agent for ``step`` would still be taken now."""
        try:
            self.check_command(agent, step)
        except Refused:
            return False
        return not self.finished

    def pace_due(self, real_time_factor: float) -> bool:
        """Real time: whether the wall clock has reached the current step.

        Step k is due t_k / ``real_time_factor`` wall s after the first published step.
        """
        return self.clock() >= self.wall_start + self.world.time / real_time_factor

    def repace(self, old_factor: float, new_factor: float) -> None:
        """Pace from now on at ``new_factor``.

        The wall anchor moves so that the current step is due now (or when it was due, if that is
        earlier).
        """
        if self.wall_start is not None:
            due = self.wall_start + self.world.time / old_factor
            self.wall_start = min(self.clock(), due) - self.world.time / new_factor

    def advance(self) -> list:
        """Step the world with the commands held; returns the captures (RunEvents)."""
        world = self.world
        if self.first_step_wall is None:
            self.first_step_wall = self.clock()
        u = np.zeros((len(world.agent_status), world.input_dim))
        for i, (_, command) in self.commands.items():   # a mixed swarm's rows are padded
            u[i, :len(command)] = command
        captures = self.loop.step(u)
        self.finished = world.done
        return captures

    def overdue(self) -> list:
        """Apply the loss rule now: the agents it marks lost, as RunEvents."""
        if self.finished:
            return []
        now = self.loss_rule.observe(self.clock())
        if self.commandable_since is None:
            return []
        world = self.world
        missing = self.loss_rule.lost(world.step_index, now - self.commandable_since,
                                      world.active_agents(), self.commands)
        return self.loop.mark_lost(missing)

    # ---------------------------------------------------------------- the end
    def summary(self, dropped_messages: int = 0) -> RunSummary:
        world = self.world
        now = self.clock()
        wall = now - self.wall_start if self.wall_start is not None else 0.0
        stepping = now - self.first_step_wall if self.first_step_wall is not None else 0.0
        return self.loop.summary(
            wall_time=float(wall),
            real_time_factor=float(world.time / wall) if wall > 0 else math.inf,
            # Lockstep speed once the first plan is in: the benchmarks' steps per second.
            stepping_wall_time=float(stepping),
            steps_per_second=(float((world.step_index - 1) / stepping) if stepping > 0
                              else math.inf),
            dropped_messages=int(dropped_messages))
