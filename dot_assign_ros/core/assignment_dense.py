# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The dense solvers of the square problem: POT's network simplex, scipy's Hungarian."""

from __future__ import annotations

import time

import numpy as np

from .assignment_problem import AssignmentError

__all__ = ['dense_solve']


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
    import ot            # here, not at import: a command line that refuses its input is quick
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
    from scipy.optimize import linear_sum_assignment
    M = square
    if forbidden is not None:
        M[forbidden] = np.inf                                      # square is ours to change
    rows, cols = linear_sum_assignment(M)
    result = np.empty(square.shape[0], dtype=int)
    result[rows] = cols
    return result


def dense_solve(C: np.ndarray, backend: str, num_iter_max: int | None):
    """Rows (n,) → column of the dense optimum, and the solver wall time (s).

    +inf entries are pairs that may not be assigned (see :func:`_penalized`).
    """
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
    return agent_to_target, elapsed
