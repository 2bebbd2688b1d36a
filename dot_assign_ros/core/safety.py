# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

r"""Safety filter: the smallest change to each LQT command that keeps agents apart.

A control barrier function on every near pair of agents (Wang, Ames & Egerstedt 2017),
for models whose positions have relative degree 2 in their inputs (p̈ = D x + M u, as the
double integrator: D = 0, M = I). With Δp = p_i − p_j, Δv = ṗ_i − ṗ_j and
h = ‖Δp‖² − r² (r: ``safety_radius``)::

    ḣ = 2 Δpᵀ Δv,   ḧ = 2 ‖Δv‖² + 2 Δpᵀ (D_i x_i − D_j x_j) + 2 Δpᵀ (M_i u_i − M_j u_j),

and the second-order barrier ḧ + (α₁ + α₂) ḣ + α₁ α₂ h ≥ 0 is linear in the inputs:
2 Δpᵀ (M_i u_i − M_j u_j) ≥ c_ij with

    c_ij = −2 ‖Δv‖² − 2 Δpᵀ (D_i x_i − D_j x_j) − (α₁ + α₂) ḣ − α₁ α₂ h   (symmetric in i, j).

**Split responsibility** (decentralized): agent i enforces its half of every pair,
2 Δp_ijᵀ M_i u_i ≥ ½ c_ij, using only its own state and nominal command and its neighbours'
positions, velocities and drifts; agent j enforces 2 Δp_jiᵀ M_j u_j ≥ ½ c_ij. The two halves
add up to the pairwise constraint, so one per-agent function (:func:`safe_command`) serves
the reference simulator (:func:`filter_commands`, the same math vectorized over all pairs)
and any split of the controllers over processes. Each agent solves

    min_u ‖u − u_nom‖²  s.t.  2 Δp_ijᵀ M_i u ≥ ½ c_ij for every neighbour j,  |u| ≤ limits,

with DAQP (a dual active-set solver for small dense QPs). An agent's neighbours are the
agents closer than its reach: ``sensing_radius``, widened where its speed, the fastest
agent's and its command need it to :func:`sound_sensing_radius`, beyond which no half can be
violated (so no pair is missed whatever the swarm's speeds). When the nominal command
(clamped to the model's input limits, as the world applies it) already satisfies every
constraint it is returned untouched — bit for bit, so a run that never comes close is the
unfiltered run.

**Infeasible QP** (the halves and the input limits contradict each other): the agent flies
the command within its limits that violates its halves least, min ‖s‖² over
2 Δp_ijᵀ M_i u + s_j ≥ ½ c_ij (:func:`least_violation`; the nominal command breaks ties).
Every such agent-step is counted (``RELAXED``, ``infeasible_commands`` of a run), never
silent. (Maximum braking, u = clip(−v / h), was tried first and measured worse: it ignores
where the neighbours are — lab arena, 10 agents, limits 50 m/s², seed 0: closest approach
0.048 m and 7.5× the cost, against 0.165 m and 1.45× for the least violation.)

With input limits the second-order barrier at α = 40 is not always compatible with them
(it asks for the deceleration a closing pair needs at the rate α sets): infeasible QPs then
happen and r can be lost. Without limits (the built-in double integrator) the QP is always
feasible for pairs and r is kept up to the sampling margin.

The barrier holds in continuous time; the world holds each command over a control period,
so a sampled run can dip below r by a discretization margin (measured in the tests).

Models whose positions have a higher relative degree (the linearized quadcopter: 4, its
position responds to thrust and torques through its attitude) are refused
(:func:`barrier_model_problem`).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import daqp
import numpy as np

from .separation import pairs_within, radius_problem

__all__ = ['SafetyError', 'SafetySettings', 'BarrierModel', 'barrier_model_problem',
           'Neighbours', 'SafeCommand', 'UNTOUCHED', 'FILTERED', 'RELAXED',
           'relative_degrees', 'barrier_constraints', 'solve_barrier_qp', 'safe_command',
           'sound_sensing_radius', 'filter_commands', 'SwarmFilterResult', 'DEFAULT_GAINS',
           'QP_TOLERANCE', 'barrier_models', 'neighbours_of', 'swarm_kinematics', 'SwarmSteps',
           'FilterCounts']

UNTOUCHED, FILTERED, RELAXED = 'untouched', 'filtered', 'relaxed'

#: α₁ = α₂ = 40 kept r = 0.3 m in the lab arena; α = 4 was far too cautious (DESIGN-NOTES).
DEFAULT_GAINS = (40.0, 40.0)

#: DAQP's primal feasibility tolerance (its default): every constraint holds to this.
QP_TOLERANCE = 1e-6

_INF = 1e30   # DAQP's "no bound"


class SafetyError(ValueError):
    """A safety setting is bad, or a model cannot be kept apart by this barrier."""


@dataclass(frozen=True)
class SafetySettings:
    """The filter's parameters.

    Parameters
    ----------
    radius : float
        r (m) > 0: no two agents closer.
    alpha1, alpha2 : float
        Barrier gains (1/s) > 0: ḧ + (α₁ + α₂) ḣ + α₁ α₂ h ≥ 0.
    sensing_radius : float, optional
        Agents closer than this (m) always constrain each other (farther ones too where
        :func:`sound_sensing_radius` says so); default max(1 m, 3 r).
    """

    radius: float
    alpha1: float = DEFAULT_GAINS[0]
    alpha2: float = DEFAULT_GAINS[1]
    sensing_radius: float | None = None

    def __post_init__(self):
        problem = radius_problem('safety_radius', self.radius)
        if problem or self.radius == 0:
            raise SafetyError(problem or 'safety_radius must be > 0 (m) for a safety filter, '
                              'got 0')
        for name in ('alpha1', 'alpha2'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                    not (math.isfinite(value) and value > 0):
                raise SafetyError(f'barrier gain {name} must be finite and > 0 (1/s), '
                                  f'got {value!r}')
        sensing = (max(1.0, 3.0 * self.radius) if self.sensing_radius is None
                   else self.sensing_radius)
        problem = radius_problem('sensing_radius', sensing)
        if problem or sensing <= self.radius:
            raise SafetyError(problem or f'sensing_radius must be > safety_radius = '
                              f'{self.radius} m, got {sensing}')
        object.__setattr__(self, 'sensing_radius', float(sensing))
        object.__setattr__(self, 'radius', float(self.radius))


def relative_degrees(model) -> tuple:
    """Per position axis, the smallest k with (P A^(k−1) B) ≠ 0 (inf if the inputs never act)."""
    P = np.eye(model.state_dim)[list(model.position_indices)]
    scale = 1e-12 * max(1.0, np.abs(model.B).max())
    degrees = [math.inf] * 3
    row = P
    for k in range(1, model.state_dim + 1):
        reached = np.any(np.abs(row @ model.B) > scale, axis=1)
        degrees = [min(d, k) if hit else d for d, hit in zip(degrees, reached)]
        row = row @ model.A
    return tuple(degrees)


def barrier_model_problem(model) -> str | None:
    """Why the safety filter cannot keep agents of ``model`` apart, or None.

    The barrier is second order: every position axis must have relative degree 2 in the
    inputs (p̈ depends on u, ṗ does not) and p̈ must reach every direction (rank P A B = 3).
    """
    degrees = relative_degrees(model)
    if degrees == (2, 2, 2):
        P = np.eye(model.state_dim)[list(model.position_indices)]
        if np.linalg.matrix_rank(P @ model.A @ model.B) == 3:
            return None
        return (f'model {model.name!r}: its inputs do not reach every direction of its '
                'acceleration (rank P A B < 3), so the safety filter cannot steer it clear; '
                'use safety_radius: 0 for it')
    shown = ', '.join(f'{axis} {d}' for axis, d in zip('xyz', degrees))
    return (f'model {model.name!r}: its position has relative degree {shown} in its inputs '
            '(the safety filter is a second-order barrier on p̈ = D x + M u and needs '
            'relative degree 2 on every axis, as the double integrator; a higher-order '
            'barrier is not implemented), so safety_radius > 0 is refused for it')


@dataclass(frozen=True)
class BarrierModel:
    """A relative-degree-2 model seen by the barrier: p = P x, ṗ = V x, p̈ = D x + M u.

    ``limits`` (du,) are the model's input limits (inf where none).
    """

    name: str
    P: np.ndarray
    V: np.ndarray
    D: np.ndarray
    M: np.ndarray
    limits: np.ndarray

    @classmethod
    def of(cls, model) -> 'BarrierModel':
        problem = barrier_model_problem(model)
        if problem:
            raise SafetyError(problem)
        P = np.eye(model.state_dim)[list(model.position_indices)]
        limits = (np.asarray(model.input_limits, dtype=float) if model.input_limits
                  else np.full(model.input_dim, np.inf))
        return cls(model.name, P, P @ model.A, P @ model.A @ model.A, P @ model.A @ model.B,
                   limits)

    @property
    def input_dim(self) -> int:
        return self.M.shape[1]

    def kinematics(self, states: np.ndarray) -> tuple:
        """Positions, velocities and drifts D x, each (k, 3), of states (k, d)."""
        states = np.asarray(states, dtype=float)
        return states @ self.P.T, states @ self.V.T, states @ self.D.T


@dataclass(frozen=True)
class Neighbours:
    """Other agents as one agent sees them: positions, velocities and drifts D x, each (k, 3)."""

    positions: np.ndarray
    velocities: np.ndarray
    drifts: np.ndarray


@dataclass(frozen=True)
class SafeCommand:
    """A filtered command (du,) and how it came: UNTOUCHED, FILTERED or RELAXED."""

    command: np.ndarray
    status: str


def _dot3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a·b of (k, 3) arrays, summed in one fixed order (bit-identical anywhere)."""
    products = a * b
    return products[:, 0] + products[:, 1] + products[:, 2]


def _pair_rhs(dp, dv, dd, settings: SafetySettings) -> np.ndarray:
    """c (k,) of pairs with Δp, Δv, Δ(D x) (k, 3): symmetric, c(−Δ) = c(Δ) bit for bit."""
    a1, a2, r = settings.alpha1, settings.alpha2, settings.radius
    h = _dot3(dp, dp) - r * r
    h_dot = 2.0 * _dot3(dp, dv)
    return -2.0 * _dot3(dv, dv) - 2.0 * _dot3(dp, dd) - (a1 + a2) * h_dot - a1 * a2 * h


def barrier_constraints(dp, dv, dd, M, settings: SafetySettings) -> tuple:
    """One agent's halves of its pairs: rows G (k, du) and bounds b (k,), G u ≥ b.

    ``dp``, ``dv``, ``dd`` (k, 3): own position, velocity, drift minus each neighbour's;
    ``M`` (3, du) or (k, 3, du): the agent's p̈ = … + M u. G = 2 Δpᵀ M, b = ½ c.
    """
    dp = np.asarray(dp, dtype=float)
    M = np.broadcast_to(np.asarray(M, dtype=float), (len(dp),) + np.shape(M)[-2:])
    rows = 2.0 * (dp[:, 0, None] * M[:, 0, :] + dp[:, 1, None] * M[:, 1, :]
                  + dp[:, 2, None] * M[:, 2, :])
    return rows, 0.5 * _pair_rhs(dp, np.asarray(dv, float), np.asarray(dd, float), settings)


def _row_products(rows: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Row-wise G u (k,) for rows (k, du) and u (k, du) or (du,), in a fixed order."""
    u = np.broadcast_to(u, rows.shape)
    total = rows[:, 0] * u[:, 0]
    for c in range(1, rows.shape[1]):
        total = total + rows[:, c] * u[:, c]
    return total


def solve_barrier_qp(nominal: np.ndarray, rows: np.ndarray, bounds: np.ndarray,
                     limits: np.ndarray) -> tuple:
    """min ‖u − u_nom‖² s.t. rows u ≥ bounds and |u| ≤ limits: (u (du,), solved).

    ``solved`` is False when DAQP finds the QP infeasible (or fails); u is then None.
    """
    du = len(nominal)
    upper = np.concatenate([np.where(np.isfinite(limits), limits, _INF),
                            np.full(len(rows), _INF)])
    lower = np.concatenate([np.where(np.isfinite(limits), -limits, -_INF), bounds])
    u, _, exitflag, _ = daqp.solve(np.eye(du), -np.asarray(nominal, dtype=float),
                                   np.ascontiguousarray(rows, dtype=float), upper, lower,
                                   np.zeros(du + len(rows), dtype=np.int32),
                                   primal_tol=QP_TOLERANCE)
    if exitflag < 1:
        return None, False
    return np.asarray(u, dtype=float), True


def _resolve(model: BarrierModel, nominal, rows, bounds) -> SafeCommand:
    """The rule for one agent with its constraint rows: untouched, QP, or least violation."""
    applied = np.clip(nominal, -model.limits, model.limits)
    if len(rows) == 0 or np.all(_row_products(rows, applied) >= bounds):
        return SafeCommand(nominal, UNTOUCHED)
    u, solved = solve_barrier_qp(nominal, rows, bounds, model.limits)
    if solved:
        return SafeCommand(u, FILTERED)
    return SafeCommand(least_violation(nominal, rows, bounds, model.limits), RELAXED)


def least_violation(nominal, rows, bounds, limits, weight: float = 1e-6) -> np.ndarray:
    """The command within ``limits`` that violates rows u ≥ bounds least (squared slack).

    min ε‖u − u_nom‖² + ‖s‖² s.t. rows u + s ≥ bounds, |u| ≤ limits: always feasible
    (should DAQP still fail, the nominal command clamped to the limits).
    """
    du, k = len(nominal), len(rows)
    H = np.diag(np.concatenate([np.full(du, weight), np.ones(k)]))
    f = np.concatenate([-weight * np.asarray(nominal, dtype=float), np.zeros(k)])
    A = np.hstack([rows, np.eye(k)])
    upper = np.concatenate([np.where(np.isfinite(limits), limits, _INF), np.full(k, _INF),
                            np.full(k, _INF)])
    lower = np.concatenate([np.where(np.isfinite(limits), -limits, -_INF), np.full(k, -_INF),
                            bounds])
    x, _, exitflag, _ = daqp.solve(H, f, A, upper, lower, np.zeros(len(upper), dtype=np.int32),
                                   primal_tol=QP_TOLERANCE)
    if exitflag < 1:
        return np.clip(nominal, -limits, limits)
    return np.asarray(x[:du], dtype=float)


def _reach(settings: SafetySettings, speed_bound: float, command: float,
           drift_bound: float) -> float:
    """An agent's neighbour radius (m): the sensing radius, or wider where the tick needs it."""
    reach = np.maximum(settings.sensing_radius,
                       sound_sensing_radius(settings, speed_bound, command, drift_bound))
    return float(reach) if np.ndim(reach) == 0 else reach


def _sizes(u: np.ndarray) -> np.ndarray:
    """Row-wise ‖u‖ (k,) of u (k, du), summed in one fixed order."""
    return np.sqrt(_row_products(u, u))


def _agent_command(model, nominal, dp, dv, dd, distances, settings, speed_bound,
                   drift_bound) -> tuple:
    """One agent's rule over the others (rows of dp, dv, dd, distances): (SafeCommand, reach).

    Neighbours are the others within the reach of the command's size; a QP answer larger
    than that widens the reach and, if that brings new neighbours, solves again.
    """
    command = float(_sizes(np.clip(nominal, -model.limits, model.limits)[None])[0])
    near, result = np.zeros(len(distances), dtype=bool), None
    while True:
        reach = _reach(settings, speed_bound, command, drift_bound)
        wider = distances < reach
        if result is None and not wider.any():
            return SafeCommand(nominal, UNTOUCHED), reach     # nobody near: no rows
        if result is not None and np.array_equal(wider, near):
            return result, reach
        near = wider
        rows, bounds = barrier_constraints(dp[near], dv[near], dd[near], model.M, settings)
        result = _resolve(model, nominal, rows, bounds)
        size = float(_sizes(np.clip(result.command, -model.limits, model.limits)[None])[0])
        if size <= command or result.status == UNTOUCHED:
            return result, reach
        command = size


def safe_command(model: BarrierModel, state: np.ndarray, nominal: np.ndarray,
                 others: Neighbours, settings: SafetySettings) -> SafeCommand:
    """One agent's filtered command from its own state and the other agents' kinematics.

    Parameters
    ----------
    model : BarrierModel
        The agent's model.
    state : array (d,)
    nominal : array (du,)
        Its LQT command.
    others : Neighbours
        Every other active agent (k may be 0). The agent's neighbours among them are those
        closer than its reach: ``settings.sensing_radius``, widened to
        :func:`sound_sensing_radius` for a closing speed of its own speed plus the fastest
        agent's (itself included), its command's size and drifts bounded likewise, so that
        no half beyond it can be violated by a command of that size.
    settings : SafetySettings
    """
    p, v, a = (row[0] for row in model.kinematics(np.asarray(state)[None, :]))
    nominal = np.asarray(nominal, dtype=float)
    if len(others.positions) == 0:
        return SafeCommand(nominal, UNTOUCHED)
    dp, dv, dd = p - others.positions, v - others.velocities, a - others.drifts
    speeds = np.sqrt(_dot3(others.velocities, others.velocities))
    drifts = np.sqrt(_dot3(others.drifts, others.drifts))
    own_speed = float(np.sqrt(_dot3(v[None], v[None]))[0])
    own_drift = float(np.sqrt(_dot3(a[None], a[None]))[0])
    result, _ = _agent_command(model, nominal, dp, dv, dd, np.sqrt(_dot3(dp, dp)), settings,
                               own_speed + max(own_speed, float(speeds.max())),
                               own_drift + max(own_drift, float(drifts.max())))
    return result


@dataclass
class SwarmFilterResult:
    """One tick of the swarm's filter.

    Filtered ``commands`` (n, du); per agent ``statuses`` UNTOUCHED / FILTERED / RELAXED; the
    ``sensing_radius`` (m) within which agents were neighbours (nan with < 2 active).
    """

    commands: np.ndarray
    statuses: list
    sensing_radius: float = math.nan

    @property
    def filtered(self) -> int:
        return sum(s == FILTERED for s in self.statuses)

    @property
    def infeasible(self) -> int:
        return sum(s == RELAXED for s in self.statuses)


def sound_sensing_radius(settings: SafetySettings, closing_speed, command, drift=0.0):
    """The distance (m) beyond which no agent's half can be violated.

    For a pair at distance D closing at most at ``closing_speed`` (m/s) whose agents command
    at most ``command`` and drift at most ``drift`` (m/s²): c ≤ −2s² + 2(α₁+α₂)Ds + 4Dd −
    α₁α₂(D² − r²), and agent i's half holds for any such command once c + 4D·command ≤ 0,
    i.e. for every D beyond the larger root of
    α₁α₂D² − (2(α₁+α₂)s + 4(command + drift))D + 2s² − α₁α₂r² = 0. Arrays give arrays.
    """
    a1, a2, r, s = settings.alpha1, settings.alpha2, settings.radius, closing_speed
    a = a1 * a2
    b = 2.0 * (a1 + a2) * s + 4.0 * (command + drift)
    c = 2.0 * s * s - a * r * r
    root = (b + np.sqrt(b * b - 4.0 * a * c)) / (2.0 * a)
    return float(root) if np.ndim(root) == 0 else root


def filter_commands(models: list, states: np.ndarray, nominal: np.ndarray, agents,
                    settings: SafetySettings) -> SwarmFilterResult:
    """Every active agent's :func:`safe_command`, the pairs found and built at once.

    Parameters
    ----------
    models : list of BarrierModel (n,)
    states : array (n, d)
        Rows zero-padded to the widest model.
    nominal : array (n, du)
        LQT commands (rows padded to the widest input).
    agents : sequence of int
        The active agents; the others keep their nominal rows and status UNTOUCHED.
    settings : SafetySettings

    Each agent's result is exactly what :func:`safe_command` gives it with the other active
    agents as ``others``; the pairs are found and the halves of every nominal command
    checked at once, and only the agents with a violated half run the per-agent rule.
    """
    agents = np.asarray(agents, dtype=int)
    commands = np.array(nominal, dtype=float, copy=True)
    statuses = [UNTOUCHED] * len(commands)
    if len(agents) < 2:
        return SwarmFilterResult(commands, statuses)
    # Each model class once: its agents' kinematics, its padded M and limits.
    distinct = {}
    kind = np.array([distinct.setdefault(models[i].name, len(distinct)) for i in agents])
    classes = [None] * len(distinct)
    for a, c in zip(agents, kind):
        classes[c] = classes[c] or models[a]
    du_max = commands.shape[1]
    M_of = np.zeros((len(classes), 3, du_max))
    limits_of = np.full((len(classes), du_max), np.inf)
    kin = np.zeros((3, len(agents), 3))
    for c, model in enumerate(classes):
        sel = kind == c
        kin[:, sel] = model.kinematics(states[agents[sel], :model.P.shape[1]])
        M_of[c, :, :model.input_dim] = model.M
        limits_of[c, :model.input_dim] = model.limits
    positions, velocities, drifts = kin
    speeds = np.sqrt(_dot3(velocities, velocities))
    drift_sizes = np.sqrt(_dot3(drifts, drifts))
    speed_bound = speeds + float(speeds.max())
    drift_bound = drift_sizes + float(drift_sizes.max())
    applied = np.clip(commands[agents], -limits_of[kind], limits_of[kind])
    reach = _reach(settings, speed_bound, _sizes(applied), drift_bound)
    sensing = float(reach.max())
    # Candidates within the widest reach (a hair wider: pdist's rounding), then each owner's.
    pairs = pairs_within(positions, sensing * (1 + 1e-9))
    if len(pairs) == 0:
        return SwarmFilterResult(commands, statuses, sensing)
    # Directed halves: pair (a, b) gives a its row and b its own.
    owner = np.concatenate([pairs[:, 0], pairs[:, 1]])
    other = np.concatenate([pairs[:, 1], pairs[:, 0]])
    dp = positions[owner] - positions[other]
    keep = np.sqrt(_dot3(dp, dp)) < reach[owner]
    owner, other, dp = owner[keep], other[keep], dp[keep]
    dv, dd = velocities[owner] - velocities[other], drifts[owner] - drifts[other]
    rows, bounds = barrier_constraints(dp, dv, dd, M_of[kind[owner]], settings)
    violated = _row_products(rows, applied[owner]) < bounds
    for a in np.unique(owner[violated]):
        i = agents[a]
        model = models[i]
        du = model.input_dim
        rest = np.flatnonzero(np.arange(len(agents)) != a)
        dp_a = positions[a] - positions[rest]
        result, wide = _agent_command(
            model, commands[i, :du], dp_a, velocities[a] - velocities[rest],
            drifts[a] - drifts[rest], np.sqrt(_dot3(dp_a, dp_a)), settings, speed_bound[a],
            drift_bound[a])
        commands[i, :du] = result.command
        statuses[i] = result.status
        sensing = max(sensing, wide)
    return SwarmFilterResult(commands, statuses, sensing)


def swarm_kinematics(models, states: dict) -> tuple:
    """Positions, velocities and drifts (k, 3) of the agents of ``states``, in index order.

    ``models``: index → BarrierModel; ``states``: index → state (d,). Each model class's
    agents in one product, as :func:`filter_commands` computes them. Returns
    (indices (k,), positions, velocities, drifts).
    """
    order = np.array(sorted(states), dtype=int)
    kin = np.zeros((3, len(order), 3))
    classes: dict = {}
    for row, i in enumerate(order):
        classes.setdefault(models[i].name, []).append(row)
    for rows in classes.values():
        model = models[order[rows[0]]]
        block = np.array([np.asarray(states[order[r]], dtype=float)[:model.P.shape[1]]
                          for r in rows])
        kin[:, rows] = model.kinematics(block)
    return order, kin[0], kin[1], kin[2]


def barrier_models(models) -> list:
    """The :class:`BarrierModel` of each of ``models`` (one per model name, shared)."""
    barriers = {m.name: BarrierModel.of(m) for m in models}
    return [barriers[m.name] for m in models]


def neighbours_of(models, states: dict, agent: int) -> Neighbours:
    """Every agent of ``states`` but ``agent``, in index order, as :class:`Neighbours`.

    ``models``: index → BarrierModel (a list or dict); ``states``: index → state (d,) of
    that agent's model. The order is :func:`filter_commands`' (the active agents by
    index), so one agent's :func:`safe_command` over them is its row of the swarm's filter.
    """
    order, positions, velocities, drifts = swarm_kinematics(models, states)
    others = order != agent
    return Neighbours(positions[others], velocities[others], drifts[others])


class SwarmSteps:
    """Lockstep: every agent's state at each step and which agents are active then.

    What one agent's filter needs before it commands step k (:meth:`neighbours`): the
    active set of step k and the state of every agent in it. Steps before the newest
    active set are forgotten when it comes (a world publishes step k's set only after
    every command of step k − 1 arrived). A complete step's kinematics are computed once
    for all the agents that ask.
    """

    def __init__(self, models):
        self.models = models            # index → BarrierModel
        self.states: dict = {}          # step → {agent: state (d,)}
        self.active: dict = {}          # step → tuple of agent indices
        self._kinematics: dict = {}     # step → swarm_kinematics of its active agents

    def put_state(self, step: int, agent: int, state: np.ndarray) -> bool:
        """Keep agent's state of ``step``; whether it completed that step."""
        self.states.setdefault(step, {})[agent] = state
        self._kinematics.pop(step, None)
        return self.complete(step)

    def put_active(self, step: int, agents) -> bool:
        """Keep the active set of ``step``; whether that step is complete."""
        self.active[step] = tuple(sorted(int(a) for a in agents))
        for table in (self.active, self.states, self._kinematics):
            for old in [k for k in table if k < step]:
                del table[old]
        self._kinematics.pop(step, None)
        return self.complete(step)

    def complete(self, step: int) -> bool:
        active = self.active.get(step)
        have = self.states.get(step, {})
        return active is not None and all(a in have for a in active)

    def neighbours(self, step: int, agent: int) -> Neighbours | None:
        """The other active agents of ``step`` (None until that step is complete)."""
        if not self.complete(step):
            return None
        if step not in self._kinematics:
            have = self.states[step]
            self._kinematics[step] = swarm_kinematics(
                self.models, {a: have[a] for a in self.active[step]})
        order, positions, velocities, drifts = self._kinematics[step]
        others = order != agent
        return Neighbours(positions[others], velocities[others], drifts[others])


@dataclass
class FilterCounts:
    """Commands a controller's filter saw: ``filtered`` (QP) and ``infeasible`` (RELAXED)."""

    filtered: int = 0
    infeasible: int = 0

    def count(self, result: SafeCommand) -> None:
        self.filtered += result.status == FILTERED
        self.infeasible += result.status == RELAXED

    def as_values(self) -> dict:
        return {'filtered_commands': self.filtered, 'infeasible_commands': self.infeasible}
