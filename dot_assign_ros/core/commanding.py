# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""What a controller commands, given the newest inputs: one rule for both timings.

A controller commands for a time t (lockstep: its step's; live: its tick's) from the
plan it holds, its own state, and its target's state and goal. :func:`decide_command`
says what, in this order:

1. no plan in force at t (:func:`~dot_assign_ros.core.run.plan_holds`): wait for one, or
   the safe command (``no_plan``);
2. no target in the plan: the model's safe command
   (:meth:`~dot_assign_ros.core.models.LinearModel.safe_input`, zero: the trim), the
   agent holds still (``no_target``);
3. no own state, no state of the target, no goal: wait for it, or the safe command
   (``no_state``, ``no_target_state``, ``no_goal``);
4. an own or target state older than ``state_timeout`` at t: the safe command
   (``stale_state``, ``stale_target_state``);
5. before the first policy command, a state stamped before ``fresh_since`` (a world that
   held its robots still until tasked said so in the states before it; carried forward
   they would move): the safe command (``awaiting_state_after_plan``);
6. else the LQT policy on the target.

A timing that ``waits`` for its inputs (lockstep: each step's states come, and the plan
in force with them) waits where one is missing; one that does not (live) sends the safe
command instead. The timings differ only in that and in how the policy's command is
computed from the inputs (lockstep: at the step; live: carried to when it acts).
"""

from __future__ import annotations

import enum
import math
from typing import Callable, NamedTuple

import numpy as np

from .run import plan_holds

__all__ = ['Act', 'Decision', 'decide_command', 'NO_PLAN', 'NO_TARGET',
           'AWAITING_STATE_AFTER_PLAN', 'ORDINARY']

#: No plan in force at t.
NO_PLAN = 'no_plan'
#: The plan in force gives this agent no target.
NO_TARGET = 'no_target'
#: Before the first policy command, a state older than ``fresh_since``.
AWAITING_STATE_AFTER_PLAN = 'awaiting_state_after_plan'
#: Reasons that are a run's ordinary course (not a fault to count or warn of).
ORDINARY = frozenset({NO_PLAN, NO_TARGET})


class Act(enum.StrEnum):
    """What a controller does at t."""

    POLICY = 'policy'           # the LQT policy on the decision's target
    SAFE = 'safe'               # the model's safe command (the decision's ``u``)
    WAIT = 'wait'               # nothing yet: an input the timing waits for is missing


class Decision(NamedTuple):
    """What to command at t (:func:`decide_command`).

    ``act``; ``reason``: why not the policy (None for the policy); ``u`` (du,): the safe
    command (None unless ``act`` is SAFE); ``target``: the plan's target (None: none);
    ``target_state``: its (stamp, state) and ``goal`` (d,), for the policy; ``age``: a
    stale state's age at t (s).
    """

    act: Act
    reason: str | None = None
    u: np.ndarray | None = None
    target: int | None = None
    target_state: tuple | None = None
    goal: np.ndarray | None = None
    age: float | None = None


def decide_command(model, plan, agent: int, t: float, own, target_state: Callable,
                   goal: Callable, *, waits: bool, state_timeout: float = math.inf,
                   fresh_since: float | None = None) -> Decision:
    """What agent ``agent`` (of ``model``, a LinearModel) commands at ``t`` (module docstring).

    Parameters
    ----------
    model : LinearModel
        The agent's model: its :meth:`safe_input` is the safe command.
    plan : Plan or None
        The newest plan the controller holds.
    agent : int
        The agent's index in the plan.
    t : float
        The time the command is for (s).
    own : tuple or None
        (stamp s, state (d,)) of the agent.
    target_state, goal : callable
        Target index → its (stamp s, state (d,)) / its goal (d,), or None if not heard.
    waits : bool
        Wait for a missing plan or input (lockstep) instead of the safe command (live).
    state_timeout : float
        Oldest usable state at t (s).
    fresh_since : float, optional
        Before the first policy command: the oldest stamp that may start it.
    """
    missing = Act.WAIT if waits else Act.SAFE
    safe = None if waits else model.safe_input()
    if plan is None or not plan_holds(plan, t):
        return Decision(missing, NO_PLAN, safe)
    target = plan.assignment.get(agent)
    if target is None:
        return Decision(Act.SAFE, NO_TARGET, model.safe_input())
    other, aim = target_state(target), goal(target)
    for reason, absent in (('no_state', own is None), ('no_target_state', other is None),
                           ('no_goal', aim is None)):
        if absent:
            return Decision(missing, reason, safe, target)
    for reason, stamp in (('stale_state', own[0]), ('stale_target_state', other[0])):
        if t - stamp > state_timeout:
            return Decision(Act.SAFE, reason, model.safe_input(), target, age=t - stamp)
    if fresh_since is not None and min(own[0], other[0]) < fresh_since:
        return Decision(Act.SAFE, AWAITING_STATE_AFTER_PLAN, model.safe_input(), target)
    return Decision(Act.POLICY, target=target, target_state=other, goal=aim)
