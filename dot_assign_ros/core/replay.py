# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""A recorded run driven through the one run loop (:class:`~.run_loop.RunLoop`).

A recording (what a bag holds: each entity's state at the steps it was recorded, the
goals, the plans the world adopted with their steps, the events it reported) is replayed
by the loop every world drives: :func:`replay` builds a :class:`RecordedWorld` — a
:class:`~.world.World` whose step takes the recorded state of step k + 1 instead of
integrating, and whose captures, removals and appearances are the recorded ones — and
steps a :class:`RunLoop` over it. The rules of a run are then the loop's own: the plan
adopted (:meth:`RunLoop.adopt`: switches, compute time, the assignment flown), the
events applied (:meth:`RunLoop.begin_step`, :meth:`RunLoop.mark_lost`), the interval
cost accrued (:meth:`World.accrue`), the separation observed, the optimum computed once
at t = 0 and the :class:`~.run.RunSummary`.

Only what a recording may lack is the replay's: a step whose assigned pair lacks a
state, a goal or a command (or that has no plan in force) stops the costs there; the
events and plans go on being applied to the end.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
import math

import numpy as np

from .kinds import EntityStatus, EventKind, Mode
from .planning import PlanSide, Pricing
from .roster import agent_name, target_name
from .run_loop import RunLoop
from .scenario_data import stack_padded
from .world import Capture, World

__all__ = ['Recording', 'RecordedScenario', 'RecordedWorld', 'Replay', 'replay']

ACTIVE = EntityStatus.ACTIVE


@dataclass
class Recording:
    """What a recorded run holds, by entity and step k = round(t / h).

    Attributes
    ----------
    agent_states, target_states : list of dict
        Per entity, step → state (d,) in its model's own columns.
    goals : dict
        Target → goal (d,); a target without one accrues no cost it can be charged.
    adoptions : list of (int, Plan)
        The plans the world adopted and the step it adopted each at, in order, each once.
    events : list of RunEvent
        The captures, losses, removals and appearances the world reported.
    """

    agent_states: list
    target_states: list
    goals: dict
    adoptions: list
    events: list = field(default_factory=list)


@dataclass(frozen=True)
class _Scheduled:
    """A recorded removal or appearance, as the world's scheduled events read."""

    time: float
    type: str
    index: int


@dataclass
class RecordedScenario:
    """The scenario a :class:`RecordedWorld` is built on: a roster and a recording's t = 0.

    Not validated (a recording may lack states and goals: their rows are NaN); its
    ``events`` are the recorded removals and appearances.
    """

    name: str
    models: dict
    agent_models: list
    target_models: list
    agent_states: np.ndarray
    target_states: np.ndarray
    target_goals: np.ndarray
    control_period: float
    duration: float
    events: list
    safety_radius: float = 0.0
    capture_radius: float = 0.0

    @property
    def num_agents(self) -> int:
        return len(self.agent_models)

    @property
    def num_targets(self) -> int:
        return len(self.target_models)

    def initially_active_targets(self) -> np.ndarray:
        active = np.ones(self.num_targets, dtype=bool)
        for event in self.events:
            if event.type == 'target_appears':
                active[event.index] = False
        return active


class RecordedWorld(World):
    """A :class:`World` whose states are a recording's, not integrated.

    :meth:`step` accrues the interval costs as :meth:`World.step` does (the commands as
    recorded, not limited: a recording holds what was applied) and then takes the
    recorded states of the next step; the captures are the recorded ones, at their
    steps; the separation is observed over the active agents recorded at a step.
    """

    def __init__(self, scenario: RecordedScenario, pricing: Pricing, recording: Recording,
                 num_steps: int):
        super().__init__(scenario, pricing)
        self.num_steps = num_steps
        self.recording = recording
        self.accruing = True            # False once a step lacked what its costs need
        h = self.period
        self._captures_at: dict = {}
        for e in recording.events:
            if e.kind == EventKind.CAPTURED:
                self._captures_at.setdefault(int(round(e.time / h)), []).append(e)
        self._load()
        # Events a recording reports at t = 0 are in force before the optimum is taken.
        self._at_start = World.apply_due_events(self)
        self.check_captures()

    def _load(self) -> None:
        k = self.step_index
        for table, states in ((self.x, self.recording.agent_states),
                              (self.y, self.recording.target_states)):
            for index, recorded in enumerate(states):
                state = recorded.get(k)
                table[index] = np.nan if state is None else 0.0
                if state is not None:
                    table[index, :len(state)] = state

    def recorded_agents(self, agents) -> list:
        """The agents of ``agents`` whose state is recorded at this step."""
        k = self.step_index
        return [i for i in agents if k in self.recording.agent_states[i]]

    def plan_inputs(self):
        """The active agents and targets recorded at this step (with a goal); None if none."""
        rec, k = self.recording, self.step_index
        agents = self.recorded_agents(self.active_agents())
        targets = [j for j in self.active_targets() if k in rec.target_states[j]
                   and j in rec.goals]
        if not agents or not targets:
            return None
        return dict(
            agents=PlanSide(agents, [self.agent_models[i] for i in agents],
                            stack_padded([rec.agent_states[i][k] for i in agents])),
            targets=PlanSide(targets, [self.target_models[j] for j in targets],
                             stack_padded([rec.target_states[j][k] for j in targets]),
                             stack_padded([rec.goals[j] for j in targets])))

    def observe_separation(self, agents=None) -> None:
        agents = self.active_agents() if agents is None else agents
        super().observe_separation(self.recorded_agents(agents))

    def apply_due_events(self) -> list:
        applied, self._at_start = self._at_start + World.apply_due_events(self), []
        return applied

    def step(self, u: np.ndarray) -> list:
        """Accrue this period's costs with ``u`` held, then take the next recorded states."""
        active = self.active_agents()
        self.observe_separation(active)
        if self.accruing:
            self.accrue(np.asarray(u, dtype=float), active)
        self.step_index += 1
        self._load()
        return self._captures_and_last_look()

    def check_captures(self) -> list:
        """The captures recorded at this step: the agent and its target made inactive."""
        made = []
        for e in self._captures_at.pop(self.step_index, []):
            if e.agent is not None and self.agent_status[e.agent] == ACTIVE:
                self.agent_status[e.agent] = EntityStatus.CAPTURED
            if e.target is not None:
                self.target_status[e.target] = EntityStatus.CAPTURED
            if e.agent is not None and e.target is not None:
                made.append(Capture(time=e.time, agent=int(e.agent), target=int(e.target)))
        self.captures.extend(made)
        return made


@dataclass
class Replay:
    """A recorded run replayed: its loop, the costs step by step, where they stopped.

    Attributes
    ----------
    loop : RunLoop
        The loop at the run's end (:meth:`RunLoop.summary`, its world and ledger).
    agent_costs : array (K + 1, n)
        Each agent's cumulative cost up to t_k; NaN after ``steps_analyzed``.
    steps_analyzed : int
    missing : list of str
        What step ``steps_analyzed`` lacked (empty if the costs reach the end).
    final_assignment : dict
        Agent → target of the plan in force at step K over the agents active then.
    """

    loop: RunLoop
    agent_costs: np.ndarray
    steps_analyzed: int
    missing: list
    final_assignment: dict

    @property
    def complete(self) -> bool:
        return not self.missing


def replay(roster, recording: Recording, num_steps: int, command, *,
           pricing: Pricing | None = None) -> Replay:
    """Replay ``recording`` of a run of ``roster`` over ``num_steps`` steps through a RunLoop.

    Parameters
    ----------
    roster : Roster
        Names, models and control period (a scenario, or a roster read off a bag), with
        ``name`` and ``safety_radius``.
    recording : Recording
    num_steps : int
        K: the run's steps.
    command : callable (agent, step) → array (du,) or None
        The command agent i held over step k; called for each assigned pair's agent of
        each step whose costs are taken, in order.
    pricing : Pricing, optional
        The digital designs at the control period.
    """
    n, m = len(roster.agent_models), len(roster.target_models)
    h, K = roster.control_period, int(num_steps)
    models = roster.models
    if pricing is None:
        pricing = Pricing(models, Mode.DIGITAL, h)
    d_agent = max(models[name].state_dim for name in roster.agent_models)
    d_target = max(models[name].state_dim for name in roster.target_models)
    goals = np.full((m, d_target), np.nan)
    for j, goal in recording.goals.items():
        goals[j] = 0.0
        goals[j, :len(goal)] = goal
    scheduled = sorted(
        (_Scheduled(e.time, 'agent_removed', e.agent) if e.kind == EventKind.REMOVED
         else _Scheduled(e.time, 'target_appears', e.target)
         for e in recording.events if (e.kind == EventKind.REMOVED and e.agent is not None)
         or (e.kind == EventKind.APPEARED and e.target is not None)), key=lambda e: e.time)
    scenario = RecordedScenario(
        roster.name, models, list(roster.agent_models), list(roster.target_models),
        np.zeros((n, d_agent)), np.zeros((m, d_target)), goals, h, K * h, scheduled,
        getattr(roster, 'safety_radius', 0.0))
    world = RecordedWorld(scenario, pricing, recording, K)
    loop = RunLoop(scenario, pricing=pricing, world=world)
    lost_at: dict = {}
    for e in recording.events:
        if e.kind == EventKind.LOST and e.agent is not None:
            lost_at.setdefault(int(round(e.time / h)), []).append(e.agent)
    adoptions = deque(recording.adoptions)
    costs = np.full((K + 1, n), np.nan)
    costs[0] = 0.0
    steps_analyzed, missing = K, []
    final_assignment = None
    for k in range(K + 1):
        loop.begin_step()
        lost = [i for i in dict.fromkeys(lost_at.get(k, []))
                if world.agent_status[i] == ACTIVE]
        if lost:
            loop.mark_lost(lost)
        while adoptions and adoptions[0][0] <= k:
            loop.adopt(adoptions.popleft()[1])
        if k == K:
            break
        u = np.zeros((n, world.input_dim))
        if world.accruing:
            missing = _lacking(loop, recording, command, k, u)
            if missing:
                steps_analyzed, world.accruing = k, False
        loop.step(u)
        if world.accruing:
            costs[k + 1] = world.cumulative_cost
    if loop.ledger.current is not None:
        final_assignment = loop.summary(remaining_cost=math.nan).final_assignment
    while adoptions:                    # plans adopted after the end: counted, not flown
        loop.adopt(adoptions.popleft()[1])
    if final_assignment is None:
        final_assignment = loop.summary(remaining_cost=math.nan).final_assignment
    return Replay(loop, costs, steps_analyzed, missing, final_assignment)


def _lacking(loop, recording: Recording, command, k: int, u: np.ndarray) -> list:
    """What step k lacks for its costs (its commands written into ``u``)."""
    world = loop.world
    missing = [] if loop.ledger.current is not None else ['a plan in force']
    for i in world.paired_agents():
        j = int(world.assigned[i])
        need = [(recording.agent_states[i].get(k), f'{agent_name(i)} state'),
                (recording.target_states[j].get(k), f'{target_name(j)} state'),
                (recording.goals.get(j), f'{target_name(j)} goal'),
                (command(i, k), f'{agent_name(i)} command')]
        absent = [what for value, what in need if value is None]
        missing += absent
        if not absent:
            ui = need[3][0]
            u[i, :len(ui)] = ui
    return missing
