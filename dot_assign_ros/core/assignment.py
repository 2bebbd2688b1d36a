r"""Discrete optimal transport assignment of agents to targets.

Given the cost matrix :math:`C \in \mathbb{R}^{n\times m}`, solve the
Kantorovich LP

.. math::
    \min_{\gamma \ge 0} \langle \gamma, C \rangle \quad
    \text{s.t. } \gamma \mathbf 1 = \mathbf 1/N,\ \gamma^\top \mathbf 1 = \mathbf 1/N

on a square N × N problem (see below) with POT's network simplex
(``ot.emd``); its optimal vertex is a permutation matrix / N, from which the
assignment σ is read. ``scipy.optimize.linear_sum_assignment`` is a second,
exact backend.

Unequal sizes are made square:

* n < m: each agent gets a distinct target; m − n zero-cost dummy agents take
  the unassigned targets.
* n > m: every agent gets a target and every target ⌊n/m⌋ or ⌈n/m⌉ agents.
  Each target is copied ⌈n/m⌉ times; m·⌈n/m⌉ − n dummy agents may take only
  the spare (last) copies, so every target keeps at least ⌊n/m⌋ real agents.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import ot
from scipy.optimize import linear_sum_assignment

__all__ = ['AssignmentError', 'Assignment', 'solve_assignment', 'distance_cost_matrix',
           'BACKENDS']

BACKENDS = ('pot', 'scipy')


class AssignmentError(RuntimeError):
    """The transport problem was malformed or its solver did not reach the optimum."""


@dataclass(frozen=True)
class Assignment:
    """An optimal assignment.

    Attributes
    ----------
    agent_to_target : int array (n,)
        Column index of each agent's target.
    unassigned_targets : int array (k,)
        Targets no agent was given (n < m only).
    objective : float
        Σᵢ C[i, σ(i)].
    backend : str
    compute_time : float
        Wall time (s) of the solver call, cost matrix excluded.
    """

    agent_to_target: np.ndarray
    unassigned_targets: np.ndarray
    objective: float
    backend: str
    compute_time: float


def _check_cost_matrix(C) -> np.ndarray:
    C = np.asarray(C, dtype=float)
    if C.ndim != 2 or 0 in C.shape:
        raise AssignmentError(f'cost matrix must be a non-empty 2-D array, got shape {C.shape}')
    bad = np.isnan(C) | (C == -np.inf)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise AssignmentError(f'cost matrix entry C[{i}, {j}] is {C[i, j]}: costs must be '
                              'finite, or +inf for a pair that may not be assigned')
    return C


def _penalized(C: np.ndarray) -> np.ndarray:
    """C with every +inf (a pair that may not be assigned) replaced by a finite penalty.

    The penalty is max + (span + 1)(N + 1) over the finite entries (N = the larger
    side), so any assignment through a +inf pair costs more than every assignment
    avoiding all of them; :func:`solve_assignment` then refuses an optimum that still
    uses one (no feasible assignment exists).
    """
    forbidden = np.isposinf(C)
    if not forbidden.any():
        return C
    agent = np.flatnonzero(forbidden.all(axis=1))
    if agent.size:
        raise AssignmentError(f'agent row {agent[0]} has no finite cost: every target is '
                              'infeasible for it (+inf)')
    finite = C[~forbidden]
    span = float(finite.max() - finite.min())
    out = C.copy()
    out[forbidden] = finite.max() + (span + 1.0) * (max(C.shape) + 1)
    return out


def _squared(C: np.ndarray):
    """Square problem (N, N), forbidden mask or None, and column → target map."""
    n, m = C.shape
    if n == m:
        return C, None, np.arange(m)
    if n < m:
        square = np.vstack([C, np.zeros((m - n, m))])
        return square, None, np.arange(m)
    copies = -(-n // m)
    N = m * copies
    columns = np.tile(np.arange(m), copies)          # copy c of target j is column c·m + j
    square = np.zeros((N, N))
    square[:n] = C[:, columns]
    forbidden = np.zeros((N, N), dtype=bool)
    forbidden[n:, :m * (n // m)] = True              # dummies may take only spare copies
    return square, forbidden, columns


def _reduced(square: np.ndarray) -> np.ndarray:
    """Subtract each row's then each column's minimum (a new array, ≥ 0).

    Every permutation's cost drops by the same constant, so the optimal
    assignments are unchanged; both solvers start nearer the optimum and are
    measurably faster (benchmarks/bench_plan.py).
    """
    reduced = square - square.min(axis=1, keepdims=True)
    reduced -= reduced.min(axis=0, keepdims=True)
    return reduced


def _solve_pot(square: np.ndarray, forbidden, num_iter_max: int | None) -> np.ndarray:
    N = square.shape[0]
    M = square
    if forbidden is not None:
        # Any plan through a forbidden cell costs more than every plan avoiding one.
        span = float(square.max() - square.min()) if square.size else 0.0
        M[forbidden] = square.max() + (span + 1.0) * (N + 1)     # square is ours to change
    weights = np.full(N, 1.0 / N)
    iterations = num_iter_max if num_iter_max is not None else max(100_000, 50 * N * N)
    plan, log = ot.emd(weights, weights, np.ascontiguousarray(M), numItermax=iterations,
                       log=True)
    if log['warning'] is not None or log['result_code'] != 1:
        raise AssignmentError(
            f'ot.emd did not reach the optimum for N = {N} (numItermax = {iterations}): '
            f'{log["warning"]}')
    rows = np.argmax(plan, axis=1)
    mass = plan[np.arange(N), rows] * N
    if not np.all(np.abs(mass - 1.0) < 1e-6) or len(np.unique(rows)) != N:
        raise AssignmentError('ot.emd returned a coupling that is not a permutation '
                              f'(largest row masses × N range {mass.min():.3g}..{mass.max():.3g})')
    return rows


def _solve_scipy(square: np.ndarray, forbidden) -> np.ndarray:
    M = square
    if forbidden is not None:
        M[forbidden] = np.inf                                      # square is ours to change
    rows, cols = linear_sum_assignment(M)
    result = np.empty(square.shape[0], dtype=int)
    result[rows] = cols
    return result


def solve_assignment(C, backend: str = 'pot', num_iter_max: int | None = None) -> Assignment:
    """Optimal assignment for an n × m cost matrix (agents × targets).

    Parameters
    ----------
    C : array (n, m)
        Finite costs; +inf marks a pair that may not be assigned (the optimum avoids
        every such pair, or :class:`AssignmentError` says none can).
    backend : {'pot', 'scipy'}
    num_iter_max : int, optional
        POT's simplex iteration cap; by default large enough for N ≤ 10⁴.
        Reaching it raises :class:`AssignmentError` instead of returning a
        feasible but suboptimal plan.
    """
    C = _check_cost_matrix(C)
    if backend not in BACKENDS:
        raise AssignmentError(f'backend must be one of {BACKENDS}, got {backend!r}')
    n, m = C.shape
    square, forbidden, columns = _squared(_penalized(C))
    start = time.perf_counter()
    square = _reduced(square)
    if backend == 'pot':
        rows = _solve_pot(square, forbidden, num_iter_max)
    else:
        rows = _solve_scipy(square, forbidden)
    elapsed = time.perf_counter() - start
    agent_to_target = columns[rows[:n]]
    chosen = C[np.arange(n), agent_to_target]
    if np.isposinf(chosen).any():
        i = int(np.flatnonzero(np.isposinf(chosen))[0])
        raise AssignmentError(f'no assignment avoids every +inf pair (the optimum still '
                              f'gives agent row {i} target column {agent_to_target[i]})')
    assigned = np.unique(agent_to_target)
    unassigned = np.setdiff1d(np.arange(m), assigned)
    objective = float(C[np.arange(n), agent_to_target].sum())
    return Assignment(agent_to_target=agent_to_target, unassigned_targets=unassigned,
                      objective=objective, backend=backend, compute_time=elapsed)


def distance_cost_matrix(agent_positions: np.ndarray, target_positions: np.ndarray,
                         exponent: float = 1.0) -> np.ndarray:
    """Distance-based (EMD) cost ‖p_i − q_j‖^α (n, m) from positions (n, 3), (m, 3) in m."""
    if exponent not in (1, 2, 1.0, 2.0):
        raise AssignmentError(f'emd_exponent must be 1 or 2, got {exponent!r}')
    diff = agent_positions[:, None, :] - target_positions[None, :, :]
    squared = np.einsum('nmk,nmk->nm', diff, diff)
    return squared if exponent == 2 else np.sqrt(squared)
