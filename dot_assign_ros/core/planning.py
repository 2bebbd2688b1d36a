# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Pricing and planning: LQT designs per model pair, cost matrices, plans.

:class:`Pricing` owns one LQT design per (agent model, target model) pair:
one Riccati solve per pair, however many agents and targets use it.
:func:`make_plan` builds the capability-aware (``dyn``) or distance-based
(``emd``) plan over the active agents and targets. :func:`check_plan` is the
rule a received plan must pass before anyone adopts it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import time

import numpy as np

from .assignment import (CostBlock, distance_cost_factors, distance_cost_matrix, LowRankCost,
                         solve_assignment, uses_sparse, warm_up, warm_up_dense)
from .kinds import Mode, Policy, values
from .lqt import ContinuousLQT, DigitalLQT, TargetRegulator, TrackingError
from .models import ModelError

__all__ = ['POLICIES', 'MODES', 'INFEASIBLE', 'Pricing', 'Plan', 'PlanSide', 'PlanOptions',
           'make_plan', 'count_switches', 'PlanError', 'check_plan']

POLICIES = values(Policy)
MODES = values(Mode)
INFEASIBLE = ('error', 'inf')


class Pricing:
    """The LQT designs a world needs, built lazily and cached.

    Parameters
    ----------
    models : dict of str → LinearModel
    mode : {'digital', 'continuous'}
    control_period : float
        Controller period h (s), used in digital mode.
    infeasible : {'error', 'inf'}
        A model pair whose agent cannot track the target (:class:`TrackingError`):
        raise (default), or price it +inf so that the assignment avoids it.
    """

    def __init__(self, models: dict, mode: str = 'digital', control_period: float = 0.02,
                 infeasible: str = 'error'):
        if mode not in MODES:
            raise ValueError(f'mode must be one of {MODES}, got {mode!r}')
        if infeasible not in INFEASIBLE:
            raise ValueError(f'infeasible must be one of {INFEASIBLE}, got {infeasible!r}')
        self.models = dict(models)
        self.mode = mode
        self.control_period = float(control_period)
        self.infeasible = infeasible
        self._pairs = {}
        self._refused = {}
        self._regulators = {}

    def pair(self, agent_model: str, target_model: str):
        """The LQT design (ContinuousLQT or DigitalLQT) for a model pair.

        Raises :class:`TrackingError` for a pair that cannot be tracked, whatever
        ``infeasible`` says (there is no policy to fly).
        """
        key = (agent_model, target_model)
        if key in self._refused:
            raise self._refused[key]
        if key not in self._pairs:
            a, t = self.models[agent_model], self.models[target_model]
            try:
                self._pairs[key] = (DigitalLQT(a, t, self.control_period)
                                    if self.mode == 'digital' else ContinuousLQT(a, t))
            except TrackingError as err:
                self._refused[key] = err
                raise
        return self._pairs[key]

    def trackable(self, agent_model: str, target_model: str) -> bool:
        """False if the pair is refused and ``infeasible='inf'`` (it is priced +inf)."""
        try:
            self.pair(agent_model, target_model)
        except TrackingError:
            if self.infeasible == 'error':
                raise
            return False
        return True

    def prepare(self, agent_models, target_models, sparse: bool | None = None) -> None:
        """Design every pair (and target regulator) these models need now, once.

        A node calls this at start-up, so its first plan or command does not carry
        the one-off Riccati solves, nor the loading of the sparse solver's compiled
        kernels (``sparse``; by default when this many agents and targets make
        backend 'auto' sparse).
        """
        for target_model in set(target_models):
            self.regulator(target_model)
            for agent_model in set(agent_models):
                self.trackable(agent_model, target_model)
        if sparse or (sparse is None and uses_sparse('auto', len(agent_models),
                                                     len(target_models))):
            warm_up()
        warm_up_dense()     # the sparse solver's fallback too

    def regulator(self, target_model: str) -> TargetRegulator:
        if target_model not in self._regulators:
            self._regulators[target_model] = TargetRegulator.design(self.models[target_model])
        return self._regulators[target_model]

    @property
    def riccati_solves(self) -> int:
        return len(self._pairs)

    def cost_matrix(self, agent_models, agent_states, target_models, target_states, goals):
        """C (n, m): exact LQT cost of each agent tracking each target.

        ``agent_models`` (n,) and ``target_models`` (m,) name each row's model;
        one block of C per model-class pair (+inf for a refused pair when
        ``infeasible='inf'``).

        Parameters
        ----------
        agent_models : sequence of str (n,)
        agent_states : array (n, d) or dict of str → array (n_a, d_a)
            One array (for models of different state dimensions, rows zero-padded to
            the largest, as :class:`Scenario` holds them); or one array per model
            class, whose rows are that class's agents in the order they appear in
            ``agent_models``.
        target_models : sequence of str (m,)
        target_states, goals : array (m, d) or dict of str → array (m_t, d_t)
            Likewise, per target model class.
        """
        agents = self._by_model('agent', agent_models, agent_states)
        targets = self._by_model('target', target_models, target_states, goals)
        if len(agents) == 1 and len(targets) == 1:     # one block: the usual swarm
            [(a_name, (_, x))], [(t_name, (_, y, g))] = agents.items(), targets.items()
            if self.trackable(a_name, t_name):
                return self.pair(a_name, t_name).cost_matrix(x, y, g)
            return np.full((len(x), len(y)), np.inf)
        C = np.empty((len(agent_models), len(target_models)))
        for a_name, (rows, x) in agents.items():
            for t_name, (cols, y, g) in targets.items():
                if self.trackable(a_name, t_name):
                    C[np.ix_(rows, cols)] = self.pair(a_name, t_name).cost_matrix(x, y, g)
                else:
                    C[np.ix_(rows, cols)] = np.inf
        return C

    def cost_factors(self, agent_models, agent_states, target_models, target_states,
                     goals) -> LowRankCost:
        """C (n, m) as low-rank factors, one block per model-class pair (never formed).

        Arguments as for :meth:`cost_matrix`. A refused pair has no factors: it raises
        :class:`TrackingError` whatever ``infeasible`` says (price it densely instead).
        """
        agents = self._by_model('agent', agent_models, agent_states)
        targets = self._by_model('target', target_models, target_states, goals)
        blocks = []
        for a_name, (rows, x) in agents.items():
            for t_name, (cols, y, g) in targets.items():
                a, b, X, W = self.pair(a_name, t_name).cost_factors(x, y, g)
                blocks.append(CostBlock(rows, cols, a, b, X, W))
        return LowRankCost((len(agent_models), len(target_models)), blocks)

    def all_trackable(self, agent_models, target_models) -> bool:
        """Whether every pair of these models is priced finitely."""
        return all(self.trackable(a, t) for a in set(agent_models) for t in set(target_models))

    def _by_model(self, side: str, names, states, goals=None) -> dict:
        """Validated ``{model: (row indices, states[, goals])}`` (ModelError naming the field).

        Model classes in order of first appearance; states per class as described in
        :meth:`cost_matrix`.
        """
        names = list(names)
        if not names:
            raise ModelError('cost_matrix needs at least one agent and one target')
        for name in names:
            if name not in self.models:
                raise ModelError(f'unknown model {name!r}; this pricing knows '
                                 f'{sorted(self.models)}')
        state_field = f'{side}_states'
        fields = [(state_field, states)] + ([('goals', goals)] if goals is not None else [])
        classes = list(dict.fromkeys(names))
        rows = {c: np.array([k for k, name in enumerate(names) if name == c]) for c in classes}
        out = {c: [rows[c]] for c in classes}
        for field_name, value in fields:
            if isinstance(value, dict):
                missing = [c for c in classes if c not in value]
                if missing:
                    raise ModelError(f'{field_name} has no array for model {missing[0]!r}')
                arrays = {c: self._rows(f'{field_name}[{c!r}]', c, value[c], len(rows[c]))
                          for c in classes}
            else:
                dims = {c: self.models[c].state_dim for c in classes}
                width = np.shape(value)[-1] if np.ndim(value) == 2 else 0
                if len(set(dims.values())) > 1 or width > max(dims.values()):
                    arrays = self._padded(field_name, value, rows, dims)
                else:
                    whole = self._rows(field_name, classes[0], value, len(names))
                    arrays = {c: whole[rows[c]] if len(classes) > 1 else whole
                              for c in classes}
            for c in classes:
                out[c].append(arrays[c])
        return {c: tuple(v) for c, v in out.items()}

    def _padded(self, field_name: str, value, rows: dict, dims: dict) -> dict:
        """Per-class arrays cut out of one array of zero-padded rows (a mixed swarm's).

        The array may be wider than every class present (the active part of a swarm).
        """
        whole = np.asarray(value, dtype=float)
        count = sum(len(r) for r in rows.values())
        if whole.ndim != 2 or len(whole) != count or whole.shape[1] < max(dims.values()):
            raise ModelError(f'{field_name}: models of state dimensions '
                             f'{sorted(set(dims.values()))} need one array per model (a dict '
                             f'of model → states) or {count} zero-padded rows, got '
                             f'{whole.shape}')
        for c, r in rows.items():
            if np.any(whole[r, dims[c]:]):
                raise ModelError(f'{field_name}: rows of model {c!r} ({dims[c]} states) have '
                                 f'nonzero values beyond column {dims[c] - 1}')
        return {c: self._rows(f'{field_name}[{c!r}]', c, whole[r, :dims[c]], len(r))
                for c, r in rows.items()}

    def _rows(self, field_name: str, model_name: str, value, count: int) -> np.ndarray:
        model = self.models[model_name]
        array = model.check_states(field_name, value)
        if array.ndim != 2 or array.shape[0] != count:
            raise ModelError(f'{field_name} must have shape ({count}, {model.state_dim}), got '
                             f'{array.shape}')
        return array

    def pair_costs(self, agent_models, agent_states, target_models, target_states, goals):
        """Cost-to-go (k,) of paired rows (agent k tracks target k; +inf if refused).

        States may be zero-padded rows (a mixed swarm): each pair reads its models' own.
        """
        out = np.empty(len(agent_models))
        keys = list(zip(agent_models, target_models))
        for key in set(keys):
            rows = np.array([i for i, k in enumerate(keys) if k == key])
            da, dt = self.models[key[0]].state_dim, self.models[key[1]].state_dim
            out[rows] = (self.pair(*key).pair_costs(agent_states[rows, :da],
                                                    target_states[rows, :dt], goals[rows, :dt])
                         if self.trackable(*key) else np.inf)
        return out


@dataclass
class Plan:
    """An assignment of active agents to active targets.

    Attributes
    ----------
    policy : {'dyn', 'emd'}
    time : float
        Sim time (s) of the states the plan was computed from.
    agents, targets : list of int
        Active agent and target indices the plan covers.
    assignment : dict int → int
        Agent index → target index.
    unassigned_targets : list of int
    predicted_cost : float
        Σ of the exact LQT cost-to-go of the chosen pairs (the optimum for dyn).
    pair_costs : dict int → float
        Each agent's predicted cost-to-go.
    cost_matrix_time, solve_time : float
        Wall time (s) to build the cost matrix (or its factors) and to solve the
        assignment.
    plan_id : int
    solver : str
        The assignment solver that produced it (``Assignment.backend``).
    certificate : dict
        The sparse solver's optimality certificate (``dual_objective``,
        ``worst_reduced_cost``, ``gap_bound`` floats and ``pricing_rounds``);
        empty for a dense solve.
    """

    policy: str
    time: float
    agents: list
    targets: list
    assignment: dict
    unassigned_targets: list
    predicted_cost: float
    pair_costs: dict
    cost_matrix_time: float
    solve_time: float
    plan_id: int = 0
    valid_until: float = float('inf')
    extra: dict = field(default_factory=dict)
    solver: str = ''
    certificate: dict = field(default_factory=dict)

    @property
    def compute_time(self) -> float:
        return self.cost_matrix_time + self.solve_time


@dataclass(frozen=True)
class PlanSide:
    """One side of a plan: the entities' ``indices`` (k,), ``models`` (k,) and ``states`` (k, d).

    The targets' side also their ``goals`` (k, d).

    ValueError, naming the field, if the lengths or shapes disagree.
    """

    indices: tuple
    models: tuple
    states: np.ndarray
    goals: np.ndarray | None = None

    def __post_init__(self):
        indices = tuple(int(i) for i in self.indices)
        models = tuple(str(m) for m in self.models)
        states = np.asarray(self.states, dtype=float)
        goals = None if self.goals is None else np.asarray(self.goals, dtype=float)
        k = len(indices)
        if len(models) != k:
            raise ValueError(f'PlanSide.models has {len(models)} names for {k} indices')
        if k and (states.ndim != 2 or len(states) != k):
            raise ValueError(f'PlanSide.states has shape {states.shape}, expected ({k}, d)')
        if goals is not None and k and goals.shape != states.shape:
            raise ValueError(f'PlanSide.goals has shape {goals.shape}, expected '
                             f'{states.shape} (as states)')
        for name, value in (('indices', indices), ('models', models), ('states', states),
                            ('goals', goals)):
            object.__setattr__(self, name, value)

    @classmethod
    def of(cls, indices, models, states, goals=None) -> PlanSide:
        """The side of entities ``indices``, picked out of all entities' data.

        ``models`` (N,), ``states`` (N, d) and ``goals`` (N, d) are those of all N entities.
        """
        indices = list(indices)
        return cls(indices, [models[i] for i in indices], np.asarray(states)[indices],
                   None if goals is None else np.asarray(goals)[indices])

    def __len__(self) -> int:
        return len(self.indices)


@dataclass(frozen=True)
class PlanOptions:
    """How :func:`make_plan` plans.

    The assignment ``backend``, the ``emd`` distance exponent α and the new plan's ``plan_id``.
    """

    backend: str = 'auto'
    emd_exponent: float = 1.0
    plan_id: int = 0


def make_plan(pricing: Pricing, policy: str, time_s: float, agents: PlanSide,
              targets: PlanSide, options: PlanOptions = PlanOptions()) -> Plan:
    """Plan at ``time_s`` (s) over the active ``agents`` and ``targets`` (with goals).

    ``dyn`` prices pairs by the exact LQT cost; ``emd`` by ‖p − q‖^α of the
    model positions. Either way ``predicted_cost`` is the LQT cost of the plan.
    When the sparse solver runs (``backend`` 'sparse', or 'auto' on a large
    problem), the cost is passed as factors and never formed; ``emd`` with
    α = 1 is not low-rank and stays dense.
    """
    if policy not in POLICIES:
        raise ValueError(f'policy must be one of {POLICIES}, got {policy!r}')
    if targets.goals is None:
        raise ValueError('make_plan: the targets PlanSide has no goals')
    backend, emd_exponent, plan_id = options.backend, options.emd_exponent, options.plan_id
    agent_models, agent_states = list(agents.models), agents.states
    target_models, target_states, goals = list(targets.models), targets.states, targets.goals
    agents, targets = list(agents.indices), list(targets.indices)
    if not agents or not targets:
        return Plan(policy=policy, time=time_s, agents=agents, targets=targets, assignment={},
                    unassigned_targets=targets, predicted_cost=0.0, pair_costs={},
                    cost_matrix_time=0.0, solve_time=0.0, plan_id=plan_id)
    start = time.perf_counter()
    factored = (policy == 'dyn' or emd_exponent == 2) and uses_sparse(
        backend, len(agents), len(targets))
    if factored and policy == 'dyn' and not pricing.all_trackable(agent_models, target_models):
        factored = False                                 # +inf pairs have no factors
    if policy == 'dyn':
        price = pricing.cost_factors if factored else pricing.cost_matrix
        C = price(agent_models, agent_states, target_models, target_states, goals)
    else:
        agent_positions = _positions(pricing, agent_models, agent_states)
        target_positions = _positions(pricing, target_models, target_states)
        C = (distance_cost_factors(agent_positions, target_positions) if factored else
             distance_cost_matrix(agent_positions, target_positions, emd_exponent))
    cost_matrix_time = time.perf_counter() - start
    if backend in ('auto', 'sparse') and not factored:   # emd with α = 1 is not low-rank
        backend = 'pot'
    result = solve_assignment(C, backend=backend)
    columns = result.agent_to_target
    costs = pricing.pair_costs(list(agent_models), agent_states,
                               [target_models[c] for c in columns], target_states[columns],
                               goals[columns])
    return Plan(policy=policy, time=time_s, agents=agents, targets=targets,
                assignment={agents[i]: targets[c] for i, c in enumerate(columns)},
                unassigned_targets=[targets[c] for c in result.unassigned_targets],
                predicted_cost=float(costs.sum()),
                pair_costs={agents[i]: float(c) for i, c in enumerate(costs)},
                cost_matrix_time=cost_matrix_time, solve_time=result.compute_time,
                plan_id=plan_id, solver=result.backend,
                certificate=_certificate(result.certificate))


def _certificate(certificate) -> dict:
    if certificate is None:
        return {}
    return {'dual_objective': certificate.dual_objective,
            'worst_reduced_cost': certificate.worst_reduced_cost,
            'gap_bound': certificate.gap_bound, 'pricing_rounds': certificate.rounds}


def _positions(pricing: Pricing, models, states) -> np.ndarray:
    """World positions (k, 3) of entities of the named models at states (k, d)."""
    models = np.asarray(models)
    out = np.empty((len(models), 3))
    for name in np.unique(models):
        rows = np.flatnonzero(models == name)
        out[rows] = pricing.models[str(name)].positions(states[rows])
    return out


def count_switches(previous: dict, current: dict) -> int:
    """Agents present in both plans whose target changed."""
    return sum(1 for agent, target in current.items()
               if agent in previous and previous[agent] != target)


class PlanError(ValueError):
    """A plan that is not an assignment the world can adopt.

    ``reason`` is a short code (``unknown_entity``, ``uncovered_agent``,
    ``over_capacity``, ``inconsistent_plan``, ``bad_plan_time``, ``bad_plan_id``)
    for drop counters; the message says what and where.
    """

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


def check_plan(plan: Plan, num_agents: int, num_targets: int, control_period: float, *,
               active_agents=(), now: float | None = None,
               only_agent: int | None = None) -> None:
    """Raise :class:`PlanError` unless ``plan`` is an assignment that can be adopted.

    The rule (what :func:`make_plan` always produces):

    * ``plan_id`` is an int ≥ 0; ``time`` is finite, ≥ 0, on the control-period grid
      and, given ``now`` (s), not in the future; ``valid_until`` > ``time``;
    * every agent and target index is in the scenario (0..n−1, 0..m−1), none twice;
      every assignment maps a listed agent to a listed target;
    * every agent of ``active_agents`` is covered (listed), and with at least one
      target every listed agent is assigned;
    * capacities: with n' listed agents and m' listed targets, a target takes at most
      one agent if n' ≤ m', else ⌊n'/m'⌋ or ⌈n'/m'⌉ (balanced sharing);
      ``unassigned_targets`` are exactly the listed targets nobody took.

    ``only_agent``: the plan is one agent's part (``/<agent>/assigned_target``);
    the capacity and unassigned checks, which need the whole assignment, are skipped.
    """
    def fail(reason, message):
        raise PlanError(reason, f'plan {plan.plan_id!r}: {message}')

    if isinstance(plan.plan_id, bool) or not isinstance(plan.plan_id, int) or plan.plan_id < 0:
        fail('bad_plan_id', 'plan_id must be an int >= 0')
    t = plan.time
    if not (math.isfinite(t) and t >= 0):
        fail('bad_plan_time', f'time {t} must be finite and >= 0')
    steps = t / control_period
    if abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
        fail('bad_plan_time', f'time {t!r} s is not a multiple of the control period '
                              f'{control_period} s')
    if now is not None and t > now + 1e-9 * max(1.0, now):
        fail('bad_plan_time', f'time {t!r} s is after now ({now!r} s)')
    if not plan.valid_until > t:
        fail('bad_plan_time', f'valid_until {plan.valid_until!r} must be after time {t!r}')
    for kind, indices, limit in (('agent', plan.agents, num_agents),
                                 ('target', plan.targets, num_targets),
                                 ('target', plan.unassigned_targets, num_targets)):
        unknown = [i for i in indices if not 0 <= i < limit]
        if unknown:
            fail('unknown_entity', f'names {kind}s {unknown}; the scenario has {limit}')
        if len(set(indices)) != len(indices):
            fail('inconsistent_plan', f'lists a {kind} twice: {list(indices)}')
    agents, targets = set(plan.agents), set(plan.targets)
    for agent, target in plan.assignment.items():
        if not 0 <= target < num_targets:
            fail('unknown_entity', f'assigns agent_{agent} to target_{target}; the scenario '
                                   f'has {num_targets} targets')
        if agent not in agents or target not in targets:
            fail('inconsistent_plan', f'assigns agent_{agent} to target_{target}, which it '
                                      'does not list')
    uncovered = sorted(set(active_agents) - agents)
    if uncovered:
        fail('uncovered_agent', f'does not cover active agents {uncovered}')
    expected = agents if only_agent is None else agents & {only_agent}
    if only_agent is not None and set(plan.assignment) - {only_agent}:
        fail('inconsistent_plan', f"is agent_{only_agent}'s part but assigns "
                                  f'{sorted(set(plan.assignment) - {only_agent})}')
    unassigned = sorted(expected - set(plan.assignment)) if targets else []
    if unassigned:
        fail('uncovered_agent', f'leaves agents {unassigned} without a target')
    if only_agent is not None:
        return
    n, m = len(agents), len(targets)
    takers = {j: 0 for j in targets}
    for target in plan.assignment.values():
        takers[target] += 1
    low, high = (0, 1) if n <= m else (n // m, -(-n // m))
    crowded = {j: k for j, k in takers.items() if not low <= k <= high}
    if crowded:
        fail('over_capacity', f'over {n} agents and {m} targets gives targets '
                              f'{sorted(crowded)} {sorted(set(crowded.values()))} agents; each '
                              f'must take {low}..{high}')
    idle = sorted(j for j, k in takers.items() if k == 0)
    if sorted(plan.unassigned_targets) != idle:
        fail('inconsistent_plan', f'lists unassigned targets {sorted(plan.unassigned_targets)}'
                                  f', but nobody takes {idle}')
