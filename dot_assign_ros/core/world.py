# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The world: ground-truth states, exact stepping, captures and cost accounting.

One implementation serves the ROS-free reference simulator
(:mod:`dot_assign_ros.core.simulator`) and the graph's ``sim_node``.

Rules, in order, at each step k (time t_k = k h):

1. scheduled events at t_k change the active sets (``agent_removed``,
   ``target_appears``);
2. the planner may re-plan (see :class:`dot_assign_ros.core.run.ReplanSchedule`);
3. every active agent applies its command u_k, held over [t_k, t_k + h);
   an agent with no target holds u = 0 and accrues no cost;
4. the world advances exactly (ZOH) to t_{k+1}, adding each assigned agent's
   exact interval cost [z̃_k; u_k]ᵀ W [z̃_k; u_k] (:func:`interval_costs`, which the
   bag analysis uses too);
5. an agent within ``capture_radius`` of its assigned target's position
   captures it: both become inactive. Agents that shared that target lose it
   and force a re-plan.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from .kinds import EntityStatus
from .lqt import zoh_discretize
from .planning import PlanSide, Pricing

__all__ = ['World', 'WorldStatus', 'Capture', 'interval_costs']

ACTIVE, CAPTURED, LOST, REMOVED, PENDING = (EntityStatus.ACTIVE, EntityStatus.CAPTURED,
                                            EntityStatus.LOST, EntityStatus.REMOVED,
                                            EntityStatus.PENDING)


@dataclass(frozen=True)
class Capture:
    time: float
    agent: int
    target: int


@dataclass(frozen=True)
class WorldStatus:
    """The world at one step: what ``/sim/status`` carries.

    ``agent_status`` (n,) and ``target_status`` (m,) are :class:`EntityStatus` values;
    ``next_event_time`` is inf when no scheduled event is left.
    """

    step: int
    time: float
    next_event_time: float
    agent_status: tuple
    target_status: tuple

    def active_agents(self) -> list:
        return [i for i, s in enumerate(self.agent_status) if s == ACTIVE]

    def active_targets(self) -> list:
        return [j for j, s in enumerate(self.target_status) if s == ACTIVE]


def interval_costs(pricing: Pricing, pairs, agent_states, target_states, goals,
                   commands) -> np.ndarray:
    """Exact cost (k,) each paired row accrues over one period with its command held.

    Row r is an agent of model ``pairs[r][0]`` at ``agent_states[r]`` (d,) tracking a
    target of model ``pairs[r][1]`` at ``target_states[r]`` with goal ``goals[r]``,
    holding ``commands[r]`` (du,): [z̃; u]ᵀ W [z̃; u] of the pair's digital design.
    """
    costs = np.zeros(len(pairs))
    rows_of: dict = {}
    for row, pair in enumerate(pairs):
        rows_of.setdefault(tuple(pair), []).append(row)
    for pair, rows in rows_of.items():
        lqt = pricing.pair(*pair)
        z = lqt.shifted(agent_states[rows], target_states[rows], goals[rows])
        costs[rows] = lqt.interval_cost(z, commands[rows])
    return costs


class World:
    """States and activity of every agent and target, stepped exactly.

    Parameters
    ----------
    scenario : Scenario
    pricing : Pricing
        Supplies the LQT designs (for cost accounting and the continuous policy); its
        control period must be ``period``.
    period : float, optional
        Step (s): the scenario's control period, or (live mode) a fine step that
        divides it; scheduled events apply at the first step at or after their time.
    """

    def __init__(self, scenario, pricing: Pricing, period: float | None = None):
        self.scenario = scenario
        self.pricing = pricing
        self.period = scenario.control_period if period is None else float(period)
        self.num_steps = int(round(scenario.duration / self.period))
        self.step_index = 0
        self.x = scenario.agent_states.copy()
        self.y = scenario.target_states.copy()
        self.goals = scenario.target_goals
        n = scenario.num_agents
        self.agent_models = list(scenario.agent_models)
        self.target_models = list(scenario.target_models)
        self.agent_status = [ACTIVE] * n
        self.target_status = [ACTIVE if a else PENDING
                              for a in scenario.initially_active_targets()]
        self.assigned = np.full(n, -1)
        self.cumulative_cost = np.zeros(n)
        self.clamped_commands = 0          # agent-steps whose command hit an input limit
        self.captures: list = []
        self._agent_zoh = {name: zoh_discretize(scenario.models[name], self.period)
                           for name in set(self.agent_models)}
        self._target_transition = {name: pricing.regulator(name).transition(self.period)
                                   for name in set(self.target_models)}
        self._events = list(scenario.events)
        self.input_dim = scenario.models[self.agent_models[0]].input_dim

    # ---------------------------------------------------------------- queries
    @property
    def time(self) -> float:
        return self.step_index * self.period

    @property
    def done(self) -> bool:
        return self.step_index >= self.num_steps

    def next_event_time(self) -> float:
        """Sim time (s) of the next scheduled event, inf if none."""
        return self._events[0].time if self._events else float('inf')

    def active_agents(self) -> list:
        return [i for i, s in enumerate(self.agent_status) if s == ACTIVE]

    def active_targets(self) -> list:
        return [j for j, s in enumerate(self.target_status) if s == ACTIVE]

    def status(self) -> WorldStatus:
        return WorldStatus(self.step_index, self.time, self.next_event_time(),
                           tuple(self.agent_status), tuple(self.target_status))

    def plan_inputs(self) -> dict:
        """The active sets as :func:`make_plan`'s ``agents`` and ``targets`` (PlanSide)."""
        return dict(agents=PlanSide.of(self.active_agents(), self.agent_models, self.x),
                    targets=PlanSide.of(self.active_targets(), self.target_models, self.y,
                                        self.goals))

    def _assigned_groups(self):
        """(pair, agent rows, target rows) for active agents with an active target."""
        groups = {}
        for i in self.active_agents():
            j = self.assigned[i]
            if j >= 0 and self.target_status[j] == ACTIVE:
                groups.setdefault((self.agent_models[i], self.target_models[j]), []).append(i)
        for key, rows in groups.items():
            rows = np.array(rows)
            yield self.pricing.pair(*key), rows, self.assigned[rows]

    def policy_inputs(self) -> np.ndarray:
        """The LQT command u_k (n, du) of every agent under the current assignment."""
        u = np.zeros((len(self.agent_status), self.input_dim))
        for lqt, rows, cols in self._assigned_groups():
            u[rows] = lqt.control(self.x[rows], self.y[cols], self.goals[cols])
        return u

    def remaining_cost(self) -> float:
        """Σ cost-to-go z̃ᵀPz̃ of the assigned active agents from now on."""
        total = 0.0
        for lqt, rows, cols in self._assigned_groups():
            total += float(lqt.pair_costs(self.x[rows], self.y[cols], self.goals[cols]).sum())
        return total

    # ---------------------------------------------------------------- changes
    def set_assignment(self, assignment: dict):
        """Agent index → target index for the active agents; others keep none."""
        self.assigned[:] = -1
        for agent, target in assignment.items():
            self.assigned[agent] = target

    def apply_due_events(self) -> list:
        """Apply the scheduled events of the current step; returns those applied."""
        applied = []
        while self._events and round(self._events[0].time / self.period) <= self.step_index:
            event = self._events.pop(0)
            if event.type == 'agent_removed' and self.agent_status[event.index] == ACTIVE:
                self.agent_status[event.index] = REMOVED
                self.assigned[event.index] = -1
            elif event.type == 'target_appears':
                self.target_status[event.index] = ACTIVE
            applied.append(event)
        return applied

    def mark_lost(self, agents) -> None:
        for i in agents:
            if self.agent_status[i] == ACTIVE:
                self.agent_status[i] = LOST
                self.assigned[i] = -1

    def step(self, u: np.ndarray) -> list:
        """Advance one period with commands u (n, du) held (rows of inactive agents unused).

        Returns the captures made at the new time.
        """
        u = self._limited(np.asarray(u, dtype=float))
        rows = [i for i in self.active_agents() if self.assigned[i] >= 0
                and self.target_status[self.assigned[i]] == ACTIVE]
        if rows:
            cols = self.assigned[rows]
            self.cumulative_cost[rows] += interval_costs(
                self.pricing, [(self.agent_models[i], self.target_models[j])
                               for i, j in zip(rows, cols)],
                self.x[rows], self.y[cols], self.goals[cols], u[rows])
        for name, (Phi, Gamma) in self._agent_zoh.items():
            rows = [i for i in self.active_agents() if self.agent_models[i] == name]
            if rows:
                self.x[rows] = self.x[rows] @ Phi.T + u[rows] @ Gamma.T
        self._step_targets(self._target_transition)
        self.step_index += 1
        return self.check_captures()

    def _limited(self, u: np.ndarray) -> np.ndarray:
        """Commands clamped to each agent model's input limits (counted in ``clamped_commands``).

        Models without limits pass through.
        """
        models = self.scenario.models
        limited = [name for name in self._agent_zoh if models[name].input_limits]
        if not limited:
            return u
        u = u.copy()
        for name in limited:
            rows = [i for i in self.active_agents() if self.agent_models[i] == name]
            if rows:
                u[rows], clamped = models[name].limit_inputs(u[rows])
                self.clamped_commands += clamped
        return u

    def _step_targets(self, transitions):
        for name, E in transitions.items():
            cols = [j for j in self.active_targets() if self.target_models[j] == name]
            if cols:
                self.y[cols] = self.goals[cols] + (self.y[cols] - self.goals[cols]) @ E.T

    def advance_continuous(self, rtol: float = 1e-10) -> list:
        """Advance one period under the continuous LQT policy, integrated by RK45.

        The paper's setting: the swarm's closed loop, with each agent's stage
        cost as an extra state, goes through ``solve_ivp``; captures are
        checked at the period's end.
        """
        groups = list(self._assigned_groups())
        free = [i for i in self.active_agents() if self.assigned[i] < 0
                or self.target_status[self.assigned[i]] != ACTIVE]
        targets = self.active_targets()
        d = self.x.shape[1]
        na_rows = [rows for _, rows, _ in groups]
        tracked = np.concatenate(na_rows) if na_rows else np.array([], dtype=int)
        tracked_cols = np.concatenate([c for _, _, c in groups]) if groups else tracked
        k = len(tracked)
        models = self.scenario.models

        def rhs(_t, s):
            z = s[:2 * d * k].reshape(k, 2 * d)
            out = np.zeros_like(s)
            dz = out[:2 * d * k].reshape(k, 2 * d)
            start = 0
            for lqt, rows, _ in groups:
                zz = z[start:start + len(rows)]
                uu = -zz @ lqt.K.T
                dz[start:start + len(rows)] = zz @ lqt.F.T + uu @ lqt.G.T
                out[2 * d * k + start:2 * d * k + start + len(rows)] = lqt.stage_cost(zz, uu)
                start += len(rows)
            offset = 2 * d * k + k
            for idx, i in enumerate(free):
                xi = s[offset + idx * d: offset + (idx + 1) * d]
                out[offset + idx * d: offset + (idx + 1) * d] = models[self.agent_models[i]].A @ xi
            offset += len(free) * d
            for idx, j in enumerate(targets):
                yj = s[offset + idx * d: offset + (idx + 1) * d]
                A_cl = self.pricing.regulator(self.target_models[j]).A_cl
                out[offset + idx * d: offset + (idx + 1) * d] = A_cl @ (yj - self.goals[j])
            return out

        z0 = [lqt.shifted(self.x[rows], self.y[cols], self.goals[cols]).ravel()
              for lqt, rows, cols in groups]
        s0 = np.concatenate(z0 + [np.zeros(k), self.x[free].ravel(), self.y[targets].ravel()])
        scale = max(1.0, float(np.abs(s0).max()))
        sol = solve_ivp(rhs, (self.time, self.time + self.period), s0, method='RK45',
                        rtol=rtol, atol=rtol * scale)
        s = sol.y[:, -1]
        z = s[:2 * d * k].reshape(k, 2 * d)
        if k:
            self.x[tracked] = z[:, :d] + self.goals[tracked_cols]
            self.cumulative_cost[tracked] += s[2 * d * k:2 * d * k + k]
        offset = 2 * d * k + k
        if free:
            self.x[free] = s[offset:offset + len(free) * d].reshape(len(free), d)
        offset += len(free) * d
        if targets:
            self.y[targets] = s[offset:offset + len(targets) * d].reshape(len(targets), d)
        self.step_index += 1
        return self.check_captures()

    def check_captures(self) -> list:
        """Deactivate agent–target pairs within ε; release agents that shared a taken target."""
        radius = self.scenario.capture_radius
        if radius <= 0:
            return []
        made = []
        for i in self.active_agents():
            j = self.assigned[i]
            if j < 0 or self.target_status[j] != ACTIVE:
                continue
            models = self.scenario.models
            gap = (models[self.agent_models[i]].positions(self.x[i])
                   - models[self.target_models[j]].positions(self.y[j]))
            if np.linalg.norm(gap) <= radius:
                self.agent_status[i] = CAPTURED
                self.target_status[j] = CAPTURED
                made.append(Capture(time=self.time, agent=int(i), target=int(j)))
        self.captures.extend(made)
        return made
