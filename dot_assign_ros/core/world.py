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

Separation (:class:`dot_assign_ros.core.separation.SeparationMonitor`) is observed over the
agents active at every step k as its commands are applied (after 1.–3. and the captures
of step k), and at the final step: the closest approach and the violations of the
scenario's ``safety_radius``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from .kinds import EntityStatus
from .lqt import zoh_discretize
from .planning import PlanSide, Pricing
from .separation import SeparationMonitor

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
    Rows may be zero-padded (a mixed swarm): each pair reads its models' own columns.
    """
    distinct = set(map(tuple, pairs))
    if len(distinct) == 1:            # one pair of models (the usual swarm): no regrouping
        lqt = pricing.pair(*distinct.pop())
        da, dt, du = _dims(lqt)
        z = lqt.shifted(agent_states[:, :da], target_states[:, :dt], goals[:, :dt])
        return lqt.interval_cost(z, commands[:, :du])
    costs = np.zeros(len(pairs))
    rows_of: dict = {}
    for row, pair in enumerate(pairs):
        rows_of.setdefault(tuple(pair), []).append(row)
    for pair, rows in rows_of.items():
        lqt = pricing.pair(*pair)
        da, dt, du = _dims(lqt)
        z = lqt.shifted(agent_states[rows, :da], target_states[rows, :dt], goals[rows, :dt])
        costs[rows] = lqt.interval_cost(z, commands[rows, :du])
    return costs


def _all_or(rows: list, n: int):
    """``rows`` (sorted, distinct) as an index: a slice when they are all n rows.

    The same values either way; the slice skips fancy indexing's copies every step.
    """
    return slice(None) if len(rows) == n else rows


def _dims(lqt) -> tuple:
    """(agent states, target states, agent inputs) of a pair's design."""
    return lqt.agent_model.state_dim, lqt.target_model.state_dim, lqt.agent_model.input_dim


class World:
    """States and activity of every agent and target, stepped exactly.

    ``x`` (n, d_a), ``y`` and ``goals`` (m, d_t) and commands (n, du) hold one row per
    entity; in a mixed swarm rows are zero-padded to the side's largest model, and
    each model class is stepped on its own columns with its own discretization.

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
        self.separation = SeparationMonitor(getattr(scenario, 'safety_radius', 0.0))
        self._agent_model_array = np.array(self.agent_models, dtype=object)
        self._agent_zoh = {name: zoh_discretize(scenario.models[name], self.period)
                           for name in set(self.agent_models)}
        self._target_transition = {name: pricing.regulator(name).transition(self.period)
                                   for name in set(self.target_models)}
        self._events = list(scenario.events)
        self.input_dim = max(scenario.models[name].input_dim for name in self._agent_zoh)
        # One agent model (the usual swarm): its position columns, for the per-step paths.
        self._one_agent_model = (next(iter(self._agent_zoh)) if len(self._agent_zoh) == 1
                                 else None)
        self._one_pair = ((self._one_agent_model, self.target_models[0])
                          if self._one_agent_model is not None
                          and len(set(self.target_models)) == 1 else None)
        self._position_columns = (
            np.array(scenario.models[self._one_agent_model].position_indices)
            if self._one_agent_model is not None else None)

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
        """(pair design, agent rows, target rows) for active agents with an active target."""
        rows = self._paired_rows(self.active_agents())
        if self._one_pair is not None:
            if rows:
                rows = np.array(rows)
                yield self.pricing.pair(*self._one_pair), rows, self.assigned[rows]
            return
        groups = {}
        for i in rows:
            groups.setdefault((self.agent_models[i], self.target_models[self.assigned[i]]),
                              []).append(i)
        for key, rows in groups.items():
            rows = np.array(rows)
            yield self.pricing.pair(*key), rows, self.assigned[rows]

    def _paired_rows(self, active) -> list:
        """The agents of ``active`` assigned to an active target."""
        assigned, status = self.assigned, self.target_status
        return [i for i in active if assigned[i] >= 0 and status[assigned[i]] == ACTIVE]

    def policy_inputs(self) -> np.ndarray:
        """The LQT command u_k (n, du) of every agent under the current assignment."""
        u = np.zeros((len(self.agent_status), self.input_dim))
        for lqt, rows, cols in self._assigned_groups():
            u[rows, :_dims(lqt)[2]] = lqt.control(*self._own(lqt, rows, cols))
        return u

    def _own(self, lqt, rows, cols) -> tuple:
        """Agent states, target states and goals of paired rows, in their models' columns."""
        da, dt, _ = _dims(lqt)
        return self.x[rows, :da], self.y[cols, :dt], self.goals[cols, :dt]

    def agent_positions(self, agents) -> np.ndarray:
        """Positions (k, 3) (m) of ``agents`` (k,), each in its model's position components."""
        agents = np.asarray(agents, dtype=int)
        if self._position_columns is not None:
            return self.x[agents[:, None], self._position_columns]
        positions = np.zeros((len(agents), 3))
        names = self._agent_model_array[agents]
        for name in set(names):
            rows = names == name
            positions[rows] = self.scenario.models[name].positions(self.x[agents[rows]])
        return positions

    def observe_separation(self, agents=None) -> None:
        """Feed the active agents' positions now to ``separation`` (``agents``: if known)."""
        agents = self.active_agents() if agents is None else agents
        self.separation.observe(agents, self.agent_positions(agents), self.time)

    def remaining_cost(self) -> float:
        """Σ cost-to-go z̃ᵀPz̃ of the assigned active agents from now on."""
        total = 0.0
        for lqt, rows, cols in self._assigned_groups():
            total += float(lqt.pair_costs(*self._own(lqt, rows, cols)).sum())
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
        active = self.active_agents()
        self.observe_separation(active)
        u = self._limited(np.asarray(u, dtype=float), active)
        self.accrue(u, active)
        for name, (Phi, Gamma) in self._agent_zoh.items():
            rows = (active if self._one_agent_model is not None
                    else [i for i in active if self.agent_models[i] == name])
            if rows:
                d, du = Gamma.shape
                rows = _all_or(rows, len(self.x))
                self.x[rows, :d] = self.x[rows, :d] @ Phi.T + u[rows, :du] @ Gamma.T
        self._step_targets(self._target_transition)
        self.step_index += 1
        return self._captures_and_last_look()

    def accrue(self, u: np.ndarray, active=None) -> None:
        """Add each assigned agent's exact interval cost over this period with ``u`` held.

        [z̃_k; u_k]ᵀ W [z̃_k; u_k] (:func:`interval_costs`) for the active agents with an
        active target; ``active``: the active agents, if known.
        """
        rows = self._paired_rows(self.active_agents() if active is None else active)
        if rows:
            cols = self.assigned[rows]
            pairs = ([self._one_pair] * len(rows) if self._one_pair is not None else
                     [(self.agent_models[i], self.target_models[j]) for i, j in zip(rows, cols)])
            self.cumulative_cost[rows] += interval_costs(
                self.pricing, pairs, self.x[rows], self.y[cols], self.goals[cols], u[rows])

    def paired_agents(self) -> list:
        """The active agents assigned to an active target (those that accrue cost)."""
        return self._paired_rows(self.active_agents())

    def _captures_and_last_look(self) -> list:
        made = self.check_captures()
        if self.done:
            self.observe_separation()
        return made

    def _limited(self, u: np.ndarray, active=None) -> np.ndarray:
        """Commands clamped to each agent model's input limits (counted in ``clamped_commands``).

        Models without limits pass through. ``active``: the active agents, if known.
        """
        models = self.scenario.models
        limited = [name for name in self._agent_zoh if models[name].input_limits]
        if not limited:
            return u
        u = u.copy()
        active = self.active_agents() if active is None else active
        for name in limited:
            rows = [i for i in active if self.agent_models[i] == name]
            if rows:
                du = models[name].input_dim
                u[rows, :du], clamped = models[name].limit_inputs(u[rows, :du])
                self.clamped_commands += clamped
        return u

    def _step_targets(self, transitions):
        active = self.active_targets()
        for name, E in transitions.items():
            cols = (active if len(transitions) == 1
                    else [j for j in active if self.target_models[j] == name])
            if cols:
                d = len(E)
                cols = _all_or(cols, len(self.y))
                g = self.goals[cols, :d]
                self.y[cols, :d] = g + (self.y[cols, :d] - g) @ E.T

    def advance_continuous(self, rtol: float = 1e-10) -> list:
        """Advance one period under the continuous LQT policy, integrated by RK45.

        The paper's setting: the swarm's closed loop, with each agent's stage
        cost as an extra state, goes through ``solve_ivp``; captures are
        checked at the period's end.
        """
        self.observe_separation()
        groups = list(self._assigned_groups())
        free = [i for i in self.active_agents() if self.assigned[i] < 0
                or self.target_status[self.assigned[i]] != ACTIVE]
        targets = self.active_targets()
        models = self.scenario.models
        # One flat state: each group's shifted pairs (k_g, d_a + d_t), the k tracked
        # agents' accrued costs, then each free agent's and each target's own state.
        spans, offset = [], 0
        for lqt, rows, _ in groups:
            width = len(lqt.F)
            spans.append((offset, offset + len(rows) * width, width))
            offset += len(rows) * width
        k = sum(len(rows) for _, rows, _ in groups)
        cost_at = offset
        free_dims = [models[self.agent_models[i]].state_dim for i in free]
        target_dims = [models[self.target_models[j]].state_dim for j in targets]
        free_at = np.cumsum([cost_at + k] + free_dims)
        target_at = np.cumsum([free_at[-1]] + target_dims)
        regulators = [self.pricing.regulator(self.target_models[j]) for j in targets]

        def rhs(_t, s):
            out = np.zeros_like(s)
            start = 0
            for (lqt, rows, _), (lo, hi, width) in zip(groups, spans):
                zz = s[lo:hi].reshape(len(rows), width)
                uu = -zz @ lqt.K.T
                out[lo:hi] = (zz @ lqt.F.T + uu @ lqt.G.T).ravel()
                out[cost_at + start:cost_at + start + len(rows)] = lqt.stage_cost(zz, uu)
                start += len(rows)
            for idx, i in enumerate(free):
                lo, hi = free_at[idx], free_at[idx + 1]
                out[lo:hi] = models[self.agent_models[i]].A @ s[lo:hi]
            for idx, j in enumerate(targets):
                lo, hi = target_at[idx], target_at[idx + 1]
                out[lo:hi] = regulators[idx].A_cl @ (s[lo:hi] - self.goals[j, :hi - lo])
            return out

        z0 = [lqt.shifted(*self._own(lqt, rows, cols)).ravel() for lqt, rows, cols in groups]
        s0 = np.concatenate(z0 + [np.zeros(k)]
                            + [self.x[i, :d] for i, d in zip(free, free_dims)]
                            + [self.y[j, :d] for j, d in zip(targets, target_dims)])
        scale = max(1.0, float(np.abs(s0).max()))
        sol = solve_ivp(rhs, (self.time, self.time + self.period), s0, method='RK45',
                        rtol=rtol, atol=rtol * scale)
        s = sol.y[:, -1]
        start = 0
        for (lqt, rows, cols), (lo, hi, width) in zip(groups, spans):
            da = lqt.agent_model.state_dim
            z = s[lo:hi].reshape(len(rows), width)
            self.x[rows, :da] = z[:, :da] + lqt.rest_states(self.goals[cols, :width - da])
            self.cumulative_cost[rows] += s[cost_at + start:cost_at + start + len(rows)]
            start += len(rows)
        for idx, i in enumerate(free):
            self.x[i, :free_dims[idx]] = s[free_at[idx]:free_at[idx + 1]]
        for idx, j in enumerate(targets):
            self.y[j, :target_dims[idx]] = s[target_at[idx]:target_at[idx + 1]]
        self.step_index += 1
        return self._captures_and_last_look()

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
