# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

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

Large problems (backend ``'sparse'``) are solved from the low-rank factors of
the cost, :class:`LowRankCost` (C = a 1ᵀ + 1 bᵀ + X Wᵀ per model block), without
forming C (after Schmitzer, arXiv:1510.05466): a candidate graph of nearest
neighbours after a covariance-matching linear map, a sparse shortest-augmenting-
path solve that keeps duals u, v, then a check of every reduced cost
c_ij − u_i − v_j computed in tiles from the factors; violating pairs join the
graph and the solve is repeated (warm-started when n = m) until none violates;
n > m is first made square and still factored (:func:`balanced_square`).
The result carries its :class:`Certificate`: by LP duality the optimum lies in
[dual objective − n·max(0, −worst reduced cost), objective]. If no
certificate is reached within ``max_rounds``, a dense solver takes over
(when the dense matrix fits), else :class:`AssignmentError`.
"""

from __future__ import annotations

import numpy as np

from .assignment_dense import dense_solve
from .assignment_problem import (Assignment, AssignmentError, AUTO_SPARSE_PAIRS, BACKENDS,
                                 Certificate, check_cost_matrix, CostBlock, dense_of,
                                 distance_cost_factors, distance_cost_matrix, LowRankCost,
                                 make_assignment, PLAN_BACKENDS)
from .assignment_sparse import balanced_square, solve_sparse

__all__ = ['AssignmentError', 'Assignment', 'Certificate', 'CostBlock', 'LowRankCost',
           'solve_assignment', 'distance_cost_matrix', 'distance_cost_factors', 'BACKENDS',
           'PLAN_BACKENDS', 'balanced_square', 'uses_sparse', 'warm_up', 'warm_up_dense']


def solve_assignment(C, backend: str = 'pot', num_iter_max: int | None = None,
                     max_rounds: int = 30, fallback: str = 'pot',
                     sparse_start: str = 'auto', pricing_threads: int = 1) -> Assignment:
    """Optimal assignment for an n × m cost (agents × targets).

    Parameters
    ----------
    C : array (n, m) or LowRankCost
        Finite costs, dense or as low-rank factors; in a dense C, +inf marks a pair
        that may not be assigned (the optimum avoids every such pair, or
        :class:`AssignmentError` says none can).
    backend : {'pot', 'scipy', 'sparse', 'auto'}
        'sparse' needs a LowRankCost (n > m: :func:`balanced_square`, whose problem
        the certificate is then about); 'auto' picks it for such a cost
        with n·m ≥ AUTO_SPARSE_PAIRS and is 'pot' otherwise. The dense solvers
        form a LowRankCost's matrix (up to DENSE_LIMIT_PAIRS entries).
    num_iter_max : int, optional
        POT's simplex iteration cap; by default large enough for N ≤ 10⁴.
        Reaching it raises :class:`AssignmentError` instead of returning a
        feasible but suboptimal plan.
    max_rounds : int
        Sparse solver: pricing rounds before the dense fallback.
    fallback : {'pot', 'scipy'}
        Sparse solver: the dense solver used when no certificate is reached.
    sparse_start : {'auto', 'multiscale', 'column_term'}
        Sparse solver: the first solve's column duals (speed only; the optimum and its
        certificate do not depend on it); see SPARSE_STARTS.
    pricing_threads : int
        Sparse solver: Python threads pricing row blocks (the kernel releases the GIL);
        1 by default, as a node shares the cores with the rest of the graph.
    """
    if backend not in PLAN_BACKENDS:
        raise AssignmentError(f'backend must be one of {PLAN_BACKENDS}, got {backend!r}')
    factored = isinstance(C, LowRankCost)
    if not factored:
        C = check_cost_matrix(C)
    n, m = C.shape
    if backend == 'auto':
        backend = 'sparse' if factored and uses_sparse(backend, n, m) else 'pot'
    if backend == 'sparse':
        if not factored:
            raise AssignmentError('backend sparse needs the cost as a LowRankCost '
                                  '(factors), got a dense array')
        return solve_sparse(C, max_rounds, fallback, num_iter_max, start=sparse_start,
                            threads=pricing_threads)
    if factored:
        C = dense_of(C)
    agent_to_target, elapsed = dense_solve(C, backend, num_iter_max)
    return make_assignment(agent_to_target, m, float(C[np.arange(n), agent_to_target].sum()),
                           backend, elapsed)


def uses_sparse(backend: str, n: int, m: int) -> bool:
    """Whether ``backend`` solves an n × m factored cost with the sparse solver."""
    return backend == 'sparse' or (backend == 'auto' and n * m >= AUTO_SPARSE_PAIRS)


def warm_up() -> None:
    """Compile (or load from numba's cache) the sparse solver's kernels."""
    from . import _lap_kernels
    _lap_kernels.warm_up()


def warm_up_dense() -> None:
    """Import the dense solvers (POT, scipy) and solve a 2 × 2 problem with each.

    A node's first plan then does not pay their imports (about 0.1 s).
    """
    square = np.array([[0.0, 1.0], [1.0, 0.0]])
    for backend in BACKENDS:
        solve_assignment(square, backend=backend)
