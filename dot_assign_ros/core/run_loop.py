# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The one loop of a run: what every world that steps a scenario shares.

:class:`RunLoop` is what the reference simulator (:func:`core.simulator.simulate`), the
lockstep world (:class:`core.lockstep.LockstepWorld`) and the live world
(:class:`core.live_world.LiveWorld`, :func:`core.live_world.ideal_live_run`) drive. From a
scenario it builds the pricing, the :class:`World` and the :class:`PlanLedger`; it computes
the predicted optimum once, at t = 0 (:attr:`RunLoop.start_plan`, which a ``dyn`` driver
may fly as its first plan); and it holds the verbs of a step:

1. :meth:`RunLoop.begin_step` — the scheduled events due now, applied;
2. :meth:`RunLoop.adopt` / :meth:`RunLoop.adopt_in_force` — a plan made the one flown
   (switches and compute time counted by the ledger), the world's assignment set from it;
3. :meth:`RunLoop.step` — the world advanced one period with the commands held (or, in
   ``continuous`` mode, under the continuous LQT policy); the captures;
4. :meth:`RunLoop.mark_lost` — agents the loss rule took out;
5. :meth:`RunLoop.summary` — the run's :class:`RunSummary`.

Each driver supplies only what differs: where plans come from (the simulator makes them
on its :class:`ReplanSchedule`; the nodes' worlds take them from ``/plan``), where the
commands come from (the world's own LQT policy, the controllers' messages) and the timing
(as fast as possible, lockstep with the controllers, fine steps on a clock).

A recorded run (``tools.analysis``) is a driver too: :func:`core.replay.replay` steps a
:class:`RunLoop` over a :class:`~.replay.RecordedWorld` (the recorded states, captures,
removals and appearances instead of integrated ones). :class:`Activity` reads who was
active at each step off the :class:`RunEvent` s a loop reported.
"""

from __future__ import annotations

import math

from .kinds import EntityStatus, EventKind, Mode
from .planning import Pricing
from .run import (apply_scheduled_events, optimal_plan, PlanLedger, RunEvent, RunSummary,
                  separation_fields)
from .world import World

__all__ = ['RunLoop', 'Activity']


class RunLoop:
    """A scenario's world, its plans and its accounting, stepped by a driver.

    Parameters
    ----------
    scenario : Scenario
    mode : {'digital', 'continuous'}
    period : float, optional
        The world's step (s): the control period by default, or (live) a fine step that
        divides it; the world then has its own pricing at that step.
    pricing : Pricing, optional
        The designs at the control period (plans, the optimum, the cost-to-go); reused
        across runs of the same models and mode.
    backend : str
        The assignment solver of the predicted optimum.
    prepare : bool
        Design every pair the scenario needs now (:meth:`Pricing.prepare`), as a node does
        at start-up.
    world : World, optional
        A world built by the driver over ``pricing`` (a replay's
        :class:`~.replay.RecordedWorld`) instead of the scenario's own.

    Attributes
    ----------
    start_plan : Plan
        The optimal (``dyn``) plan over the world at t = 0; its ``predicted_cost`` is the
        predicted optimum Σ C[i, σ*(i)] every summary reports. Scheduled events come at
        one control period or later (the scenario checks it), so the world as built is
        the world at t = 0. None (the optimum NaN) when the world has nothing to plan
        over (a recording without a state at t = 0: ``plan_inputs()`` is None).
    lost, removed : list of int
        The agents lost (:meth:`mark_lost`) and removed (scheduled events), in order.
    """

    def __init__(self, scenario, mode: str = Mode.DIGITAL, *, period: float | None = None,
                 pricing: Pricing | None = None, backend: str = 'pot', prepare: bool = False,
                 world: World | None = None):
        sc = self.scenario = scenario
        self.mode = Mode(mode)
        if pricing is None:
            pricing = Pricing(sc.models, self.mode, sc.control_period)
        self.pricing = pricing
        if prepare:
            pricing.prepare(sc.agent_models, sc.target_models)
        if world is None:
            world_pricing = pricing
            if period is not None:
                world_pricing = Pricing(sc.models, self.mode, period)
                if prepare:
                    world_pricing.prepare(sc.agent_models, sc.target_models)
            world = World(sc, world_pricing, period=period)
        self.world = world
        self.ledger = PlanLedger()
        self.lost: list = []
        self.removed: list = []
        inputs = world.plan_inputs()
        self.start_plan = (None if inputs is None
                           else optimal_plan(pricing, inputs, world.time, backend))

    @property
    def optimum(self) -> float:
        """The predicted optimum Σ C[i, σ*(i)] at t = 0 (of :attr:`start_plan`)."""
        return math.nan if self.start_plan is None else self.start_plan.predicted_cost

    # ---------------------------------------------------------------- a step
    def begin_step(self) -> list:
        """Apply the scheduled events due at the world's step, as :class:`RunEvent` s."""
        return apply_scheduled_events(self.world, self.removed)

    def adopt(self, plan) -> bool:
        """Fly ``plan`` from now on; False if it already is the plan flown."""
        world = self.world
        new = self.ledger.adopt(plan, world.time, world.active_agents())
        if new:
            world.set_assignment(self.ledger.assignment(world.agent_status))
        return new

    def adopt_in_force(self):
        """Adopt the received plan in force now if it is new (:meth:`PlanLedger.in_force`).

        Returns (plan, payload, new), or None when no plan is in force.
        """
        world = self.world
        found = self.ledger.adopt_in_force(world.time, world.active_agents())
        if found is not None and found[2]:
            world.set_assignment(self.ledger.assignment(world.agent_status))
        return found

    def step(self, u=None) -> list:
        """Advance the world one period; the captures made, as :class:`RunEvent` s.

        ``u`` (n, du): the commands held (digital mode; rows of inactive agents unused).
        In ``continuous`` mode the world integrates its continuous LQT policy instead.
        """
        world = self.world
        captures = (world.advance_continuous() if self.mode == Mode.CONTINUOUS
                    else world.step(u))
        return [RunEvent(EventKind.CAPTURED, c.time, c.agent, c.target) for c in captures]

    def mark_lost(self, agents) -> list:
        """Take ``agents`` (active) out as lost; the losses, as :class:`RunEvent` s."""
        world = self.world
        world.mark_lost(agents)
        self.lost.extend(agents)
        return [RunEvent(EventKind.LOST, world.time, agent=i) for i in agents]

    # ---------------------------------------------------------------- the end
    def remaining_cost(self) -> float:
        """Σ cost-to-go z̃ᵀPz̃ of the assigned active agents, in the control-period designs.

        A world stepped finer than the control period (live) is priced, as its
        controllers are, by the control period's designs, agent by agent.
        """
        world = self.world
        if world.pricing is self.pricing:
            return float(world.remaining_cost())
        remaining = 0.0
        for i in world.active_agents():
            j = world.assigned[i]
            if j >= 0 and world.target_status[j] == EntityStatus.ACTIVE:
                lqt = self.pricing.pair(world.agent_models[i], world.target_models[j])
                da, dt = lqt.agent_model.state_dim, lqt.target_model.state_dim
                remaining += float(lqt.pair_costs(world.x[[i], :da], world.y[[j], :dt],
                                                  world.goals[[j], :dt]).sum())
        return remaining

    def summary(self, **fields) -> RunSummary:
        """The run's :class:`RunSummary`, read off the world and the ledger now.

        ``fields`` gives what only the driver knows (steps, wall times …) and may set any
        field (the simulator names its ``policy``); the remaining cost is
        :meth:`remaining_cost` unless given.
        """
        sc, world, ledger = self.scenario, self.world, self.ledger
        values = dict(
            scenario=sc.name, policy=ledger.current.policy if ledger.current else '',
            mode=str(self.mode), agents=sc.num_agents, targets=sc.num_targets,
            steps=world.step_index, duration=float(world.time),
            total_cost=float(world.cumulative_cost.sum()), predicted_optimum=self.optimum,
            switches=ledger.switches, plans=ledger.plans,
            captures=[RunEvent(EventKind.CAPTURED, c.time, c.agent, c.target)
                      for c in world.captures],
            lost_agents=list(self.lost), removed_agents=list(self.removed),
            final_assignment={int(i): int(world.assigned[i]) for i in world.active_agents()
                              if world.assigned[i] >= 0},
            agent_costs=world.cumulative_cost.tolist(),
            assignment_time=float(ledger.assignment_time),
            plan_ids=[plan.plan_id for _, plan in ledger.adopted],
            **separation_fields(world.separation.result()))
        values.update(fields)
        if 'remaining_cost' not in fields:
            values['remaining_cost'] = self.remaining_cost()
        return RunSummary(**values)


class Activity:
    """Who was active at each step of a recorded run, from the events its loop reported.

    The :class:`RunEvent` s a :class:`RunLoop` reports read back in steps k = round(t / h):
    an agent is active for k < the step of its first capture, loss or removal; a target
    from the step it appeared (0 unless it appears) for k < the step of its capture.

    Parameters
    ----------
    num_agents, num_targets : int
    period : float
        The control period h (s).
    events : list of RunEvent
    """

    def __init__(self, num_agents: int, num_targets: int, period: float, events):
        self.agent_stop = [math.inf] * num_agents
        self.target_start, self.target_stop = [0] * num_targets, [math.inf] * num_targets
        appears = {e.target for e in events if e.kind == EventKind.APPEARED
                   and e.target is not None}
        for j in appears:
            self.target_start[j] = math.inf
        for e in events:
            step = int(round(e.time / period))
            if e.kind != EventKind.APPEARED and e.agent is not None:
                self.agent_stop[e.agent] = min(self.agent_stop[e.agent], step)
            if e.kind == EventKind.CAPTURED and e.target is not None:
                self.target_stop[e.target] = min(self.target_stop[e.target], step)
            if e.kind == EventKind.APPEARED and e.target is not None:
                self.target_start[e.target] = min(self.target_start[e.target], step)

    def agent_active(self, i: int, k: int) -> bool:
        return k < self.agent_stop[i]

    def target_active(self, j: int, k: int) -> bool:
        return self.target_start[j] <= k < self.target_stop[j]

    def active_agents(self, k: int) -> list:
        return [i for i, stop in enumerate(self.agent_stop) if k < stop]
