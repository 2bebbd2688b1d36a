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

from dataclasses import dataclass
import time

import numpy as np

from .kinds import Backend, PlanBackend, values

__all__ = ['AssignmentError', 'Assignment', 'Certificate', 'CostBlock', 'LowRankCost',
           'solve_assignment', 'distance_cost_matrix', 'distance_cost_factors', 'BACKENDS',
           'PLAN_BACKENDS', 'balanced_square', 'uses_sparse', 'warm_up', 'warm_up_dense']

#: The dense solvers (exact on any n × m matrix; the sparse solver's fallback and oracle).
BACKENDS = values(Backend)
#: Every backend :func:`solve_assignment` takes: 'sparse' needs a LowRankCost; 'auto' is
#: 'sparse' for such a cost with n·m ≥ AUTO_SPARSE_PAIRS, else 'pot'.
PLAN_BACKENDS = values(PlanBackend)
AUTO_SPARSE_PAIRS = 250_000
#: The dense fallback (and 'pot'/'scipy' on a LowRankCost) forms C only up to this many
#: entries (10⁸ float64 = 0.8 GB).
DENSE_LIMIT_PAIRS = 10 ** 8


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
        The solver that produced it ('pot', 'scipy', 'sparse', or 'sparse→pot' /
        'sparse→scipy' for the dense fallback).
    compute_time : float
        Wall time (s) of the solver call, cost matrix excluded.
    certificate : Certificate or None
        The optimality certificate (sparse solver only).
    """

    agent_to_target: np.ndarray
    unassigned_targets: np.ndarray
    objective: float
    backend: str
    compute_time: float
    certificate: 'Certificate | None' = None


@dataclass(frozen=True)
class Certificate:
    """LP-duality certificate of a sparse solve.

    Attributes
    ----------
    dual_objective : float
        Σ u + Σ v of the returned duals (v ≤ 0 when n < m).
    worst_reduced_cost : float
        min over all n·m pairs of c_ij − u_i − v_j (≥ 0 up to rounding).
    gap_bound : float
        objective − optimum ≤ gap_bound = objective − dual_objective
        + n·max(0, −worst_reduced_cost).
    rounds : int
        Sparse solves (one per pricing round).
    candidate_edges : int
        Edges of the final candidate graph.
    priced_pairs : int
        Reduced costs computed over all rounds (the other pairs were bounded
        ≥ 0 cluster pair by cluster pair).
    tolerance : float
        Reduced costs above −tolerance count as non-violating.
    certified : bool
        gap_bound ≤ 1e-9 · max(1, Σ |c_iσ(i)|).
    timings : dict of str → float
        Wall time (s) per phase: candidates, start (the multi-scale coarse solve), solve,
        pricing.
    row_duals, column_duals : arrays (n,), (m,)
        u and v (v ≤ 0 when n < m), for an independent check.
    history : list of dict
        Per round: violating_rows, priced_rows, priced_pairs, candidate_edges,
        worst_reduced_cost, solve_s (that round's augmenting-path time); round 1 also
        free_rows_after_reduction.
    start : str
        The first solve's column duals: 'multiscale', 'column_term' or 'zero' (n < m).
    """

    dual_objective: float
    worst_reduced_cost: float
    gap_bound: float
    rounds: int
    candidate_edges: int
    priced_pairs: int
    tolerance: float
    certified: bool
    timings: dict
    row_duals: np.ndarray
    column_duals: np.ndarray
    history: tuple = ()
    start: str = 'column_term'


@dataclass(frozen=True)
class CostBlock:
    """C[rows, cols] = a 1ᵀ + 1 bᵀ + X Wᵀ for one (agent model, target model) block.

    ``rows`` (k,) and ``cols`` (l,) index the full matrix; a (k,), b (l,),
    X (k, d), W (l, d).
    """

    rows: np.ndarray
    cols: np.ndarray
    a: np.ndarray
    b: np.ndarray
    X: np.ndarray
    W: np.ndarray


class LowRankCost:
    """An n × m cost matrix held as low-rank blocks that tile it (never formed).

    Parameters
    ----------
    shape : (int, int)
    blocks : sequence of CostBlock
        Every (row, column) pair lies in exactly one block.
    """

    def __init__(self, shape, blocks):
        self.shape = (int(shape[0]), int(shape[1]))
        self.blocks = tuple(blocks)
        n, m = self.shape
        if 0 in self.shape:
            raise AssignmentError(f'cost must be non-empty, got shape {self.shape}')
        covered = 0
        for k, block in enumerate(self.blocks):
            for name in ('a', 'b', 'X', 'W'):
                values = getattr(block, name)
                if not np.all(np.isfinite(values)):
                    where = np.argwhere(~np.isfinite(values))[0].tolist()
                    raise AssignmentError(f'cost block {k}: {name}{where} is not finite: '
                                          'costs must be finite')
            covered += len(block.rows) * len(block.cols)
        if covered != n * m:
            raise AssignmentError(f'cost blocks cover {covered} pairs, not n·m = {n * m}')
        self._row_local = np.empty(n, dtype=np.int64)
        for k, block in enumerate(self.blocks):
            self._row_local[block.rows] = np.arange(len(block.rows))
        self._col_local = np.empty(m, dtype=np.int64)
        for block in self.blocks:
            self._col_local[block.cols] = np.arange(len(block.cols))

    @classmethod
    def single(cls, a, b, X, W) -> 'LowRankCost':
        """One block: C = a 1ᵀ + 1 bᵀ + X Wᵀ (n, m)."""
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        X, W = np.asarray(X, dtype=float), np.asarray(W, dtype=float)
        return cls((len(a), len(b)), [CostBlock(np.arange(len(a)), np.arange(len(b)),
                                                a, b, X, W)])

    def dense(self) -> np.ndarray:
        """The full matrix C (n, m); only for problems that fit in memory."""
        C = np.empty(self.shape)
        for block in self.blocks:
            C[np.ix_(block.rows, block.cols)] = (block.X @ block.W.T + block.a[:, None]
                                                 + block.b[None, :])
        return C

    def entries(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """C[rows[e], cols[e]] for each edge e (k,)."""
        out = np.empty(len(rows))
        for block in self._blocks_of(rows, cols):
            mask, block = block
            r = self._row_local[rows[mask]]
            c = self._col_local[cols[mask]]
            out[mask] = (block.a[r] + block.b[c]
                         + np.einsum('ek,ek->e', block.X[r], block.W[c]))
        return out

    def _blocks_of(self, rows, cols):
        if len(self.blocks) == 1:
            yield np.ones(len(rows), dtype=bool), self.blocks[0]
            return
        for block in self.blocks:
            in_rows = np.zeros(self.shape[0], dtype=bool)
            in_rows[block.rows] = True
            in_cols = np.zeros(self.shape[1], dtype=bool)
            in_cols[block.cols] = True
            mask = in_rows[rows] & in_cols[cols]
            if mask.any():
                yield mask, block

    def scale(self) -> float:
        """A bound on |c_ij| from the factors (sets the rounding tolerance)."""
        return max(float(np.abs(b.a).max() + np.abs(b.b).max()
                         + np.linalg.norm(b.X, axis=1).max()
                         * np.linalg.norm(b.W, axis=1).max()) for b in self.blocks)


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


def _dense_solve(C: np.ndarray, backend: str, num_iter_max: int | None):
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
        C = _check_cost_matrix(C)
    n, m = C.shape
    if backend == 'auto':
        backend = 'sparse' if factored and uses_sparse(backend, n, m) else 'pot'
    if backend == 'sparse':
        if not factored:
            raise AssignmentError('backend sparse needs the cost as a LowRankCost '
                                  '(factors), got a dense array')
        return _solve_sparse(C, max_rounds, fallback, num_iter_max, start=sparse_start,
                             threads=pricing_threads)
    if factored:
        C = _dense_of(C)
    agent_to_target, elapsed = _dense_solve(C, backend, num_iter_max)
    return _result(agent_to_target, m, float(C[np.arange(n), agent_to_target].sum()),
                   backend, elapsed)


def uses_sparse(backend: str, n: int, m: int) -> bool:
    """Whether ``backend`` solves an n × m factored cost with the sparse solver."""
    return backend == 'sparse' or (backend == 'auto' and n * m >= AUTO_SPARSE_PAIRS)


def _result(agent_to_target, m, objective, backend, elapsed, certificate=None):
    unassigned = np.setdiff1d(np.arange(m), agent_to_target)
    return Assignment(agent_to_target=agent_to_target, unassigned_targets=unassigned,
                      objective=objective, backend=backend, compute_time=elapsed,
                      certificate=certificate)


def _dense_of(cost: LowRankCost) -> np.ndarray:
    n, m = cost.shape
    if n * m > DENSE_LIMIT_PAIRS:
        raise AssignmentError(f'a dense solve of {n} × {m} would form {n * m:.3g} costs '
                              f'(limit {DENSE_LIMIT_PAIRS:.0e}); use backend sparse')
    return cost.dense()


# ================================================================ sparse solver
def _symmetric_power(S: np.ndarray, power: float) -> np.ndarray:
    w, V = np.linalg.eigh(0.5 * (S + S.T))
    w = np.maximum(w, 1e-12 * max(w.max(), 1e-300))
    return (V * w ** power) @ V.T


def _matching_coordinates(X: np.ndarray, W: np.ndarray):
    """Points p (n, d), q (m, d) with x_i·w_j = ½‖p_i − q_j‖² + f_i + g_j.

    p = T^½ x̃, q = −T^−½ w̃ for the centred x̃, w̃, with T the Gaussian OT map
    between the covariances of x̃ and −w̃ (T Σx T = Σw): both clouds get the same
    spread, so nearest neighbours in ‖p − q‖ are cheap pairs. Returns p, q, f (n,),
    g (m,).
    """
    x_mean, w_mean = X.mean(axis=0), W.mean(axis=0)
    Xc, Wc = X - x_mean, W - w_mean
    d = X.shape[1]

    def covariance(Z):
        S = Z.T @ Z / len(Z)
        return S + 1e-12 * (np.trace(S) + 1e-300) * np.eye(d)

    if Xc.any() and Wc.any():
        Sx, Sw = covariance(Xc), covariance(Wc)
        root, inv_root = _symmetric_power(Sx, 0.5), _symmetric_power(Sx, -0.5)
        T = inv_root @ _symmetric_power(root @ Sw @ root, 0.5) @ inv_root
        p = Xc @ _symmetric_power(T, 0.5)
        q = -Wc @ _symmetric_power(T, -0.5)
    else:                                   # a constant side (balanced_square's dummies)
        p, q = Xc, -Wc
    f = Xc @ w_mean - 0.5 * np.einsum('nk,nk->n', p, p)
    g = float(x_mean @ w_mean) + Wc @ x_mean - 0.5 * np.einsum('mk,mk->m', q, q)
    return p, q, f, g


def _clusters(points: np.ndarray, leaf: int):
    """k-d order of the points: a permutation (k,) and cluster starts (c + 1,).

    Each cluster is a contiguous run of ≤ ``leaf`` points, split on the widest coordinate.
    """
    order = np.arange(len(points))
    stack, starts = [(0, len(points))], []
    while stack:
        lo, hi = stack.pop()
        if hi - lo <= leaf:
            starts.append(lo)
            continue
        sub = points[order[lo:hi]]
        axis = int(np.argmax(sub.max(axis=0) - sub.min(axis=0)))
        mid = (hi - lo) // 2
        order[lo:hi] = order[lo:hi][np.argpartition(sub[:, axis], mid)]
        stack += [(lo + mid, hi), (lo, lo + mid)]
    return order, np.array(sorted(starts) + [len(points)], dtype=np.int64)


def _centres(points, starts):
    centres = np.add.reduceat(points, starts[:-1], axis=0) / np.diff(starts)[:, None]
    owner = np.repeat(np.arange(len(starts) - 1), np.diff(starts))
    radii = np.zeros(len(starts) - 1)
    np.maximum.at(radii, owner, np.linalg.norm(points - centres[owner], axis=1))
    return centres, radii * (1 + 1e-12)


class _BlockPricer:
    """The reduced costs of one cost block, by k-d clusters of its column points.

    r_ij = ½‖p_i − q_j‖² + A_i + B_j (see :func:`_matching_coordinates`); per round,
    each column cluster gets the least-squares linear fit of B over its points,
    lowered to a bound, which :func:`_lap_kernels.price_rows` uses to skip clusters.
    """

    ROW_LEAF, COL_LEAF = 32, 32

    def __init__(self, block: CostBlock):
        self.block = block
        self.p, self.q, f, g = _matching_coordinates(block.X, block.W)
        self.row_order, _ = _clusters(self.p, self.ROW_LEAF)   # locality of W tiles
        self.col_order, self.col_starts = _clusters(self.q, self.COL_LEAF)
        self.rows = block.rows[self.row_order]
        self.cols = block.cols[self.col_order]
        self.X = np.ascontiguousarray(block.X[self.row_order])
        self.W = np.ascontiguousarray(block.W[self.col_order])
        self.P = np.ascontiguousarray(self.p[self.row_order])
        self.a, self.b = block.a[self.row_order], block.b[self.col_order]
        self.A = self.a + f[self.row_order]
        self.B = self.b + g[self.col_order]
        q = self.q[self.col_order]
        self.centres, self.radii = _centres(q, self.col_starts)
        sizes = np.diff(self.col_starts)
        self.owner = np.repeat(np.arange(len(sizes)), sizes)
        self.slot = np.arange(len(q)) - self.col_starts[self.owner]
        offsets = np.zeros((len(sizes), self.COL_LEAF, q.shape[1]))   # padded clusters
        offsets[self.owner, self.slot] = q - self.centres[self.owner]
        self.offsets_q = q - self.centres[self.owner]
        self.fit = np.linalg.pinv(offsets)                           # (T, e, leaf)

    def _bounds(self, B):
        """Slopes g (T, e) and offsets o (T,) with B_j ≥ o_T + g_T·(q_j − c_T)."""
        padded = np.zeros((len(self.centres), self.COL_LEAF))
        padded[self.owner, self.slot] = B
        slopes = np.einsum('tel,tl->te', self.fit, padded)
        residual = B - np.einsum('je,je->j', self.offsets_q, slopes[self.owner])
        offsets = np.full(len(self.centres), np.inf)
        np.minimum.at(offsets, self.owner, residual)
        return slopes, offsets

    def reset(self, per_row: int):
        """Forget the kept columns: the next :meth:`price` prices every row in full."""
        k = len(self.rows)
        self.kept_cols = np.full((k, per_row), -1, np.int64)
        self.kept_vals = np.full((k, per_row), np.inf)
        self.rest = np.full(k, -np.inf)

    def price(self, u, v, tolerance, shift, threads=1):
        """Row minima (n_block,), violating edges, pairs computed and rows priced in full.

        The minima are in block row order; ``shift`` (n,) is each row's rise of u since its
        last pricing (v only fell meanwhile). ``threads`` > 1 prices that many contiguous
        row blocks on Python threads (the kernel releases the GIL).
        """
        from . import _lap_kernels as kernels
        ur, vc = u[self.rows], v[self.cols]
        slopes, offsets = self._bounds(self.B - vc)
        alpha, A, beta, row_shift = self.a - ur, self.A - ur, self.b - vc, shift[self.rows]

        def rows_between(lo, hi):
            return kernels.price_rows(
                self.X[lo:hi], alpha[lo:hi], self.W, beta, self.P[lo:hi], A[lo:hi],
                self.col_starts, self.centres, self.radii, slopes, offsets, 10 * tolerance,
                self.kept_cols[lo:hi], self.kept_vals[lo:hi], self.rest[lo:hi],
                row_shift[lo:hi])

        k = len(self.rows)
        if threads <= 1 or k < 2 * threads:
            row_min, computed, full = rows_between(0, k)
        else:
            from concurrent.futures import ThreadPoolExecutor
            edges = np.linspace(0, k, threads + 1).astype(int)
            with ThreadPoolExecutor(threads) as pool:
                parts = list(pool.map(rows_between, edges[:-1], edges[1:]))
            row_min = np.concatenate([part[0] for part in parts])
            computed = sum(part[1] for part in parts)
            full = sum(part[2] for part in parts)
        here, slot = np.nonzero(self.kept_vals < -tolerance)
        return (row_min, self.rows[here], self.cols[self.kept_cols[here, slot]], int(computed),
                int(full))


def _initial_candidates(cost: LowRankCost, pricers, neighbours: int):
    """Candidate edges (rows, cols): k nearest neighbours both ways in every block.

    Neighbours in the matching coordinates, plus one injective row → column map so that
    the graph always has a full matching.
    """
    from scipy.spatial import cKDTree
    n, m = cost.shape
    rows, cols = [np.arange(n)], [(np.arange(n) * m) // n]
    for pricer in pricers:
        block = pricer.block
        for source, target, forward in ((pricer.p, pricer.q, True),
                                        (pricer.q, pricer.p, False)):
            k = min(neighbours, len(target))
            _, nearest = cKDTree(target).query(source, k=k, workers=-1)
            nearest = nearest.reshape(len(source), k)
            here = np.repeat(np.arange(len(source)), k)
            there = nearest.ravel()
            r, c = (here, there) if forward else (there, here)
            rows.append(block.rows[r])
            cols.append(block.cols[c])
    return np.concatenate(rows), np.concatenate(cols)


def _graph(cost: LowRankCost, rows, cols):
    """CSR (indptr, indices, costs) of the unique candidate edges, rows sorted."""
    n, m = cost.shape
    key = np.sort(rows.astype(np.int64) * m + cols)     # sort + diff: 10x np.unique's hash
    key = key[np.concatenate([[True], key[1:] != key[:-1]])]
    r, c = key // m, key % m
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(r, minlength=n), out=indptr[1:])
    return indptr, c.astype(np.int64), cost.entries(r, c)


def _price(pricers, u, v, tolerance, shift, threads):
    """Row bounds (n,), the violating edges, pairs computed and rows priced in full.

    The bounds are lower bounds of min_j c_ij − u_i − v_j.
    """
    row_low = np.full(len(u), np.inf)
    add_rows, add_cols, computed, full = [], [], 0, 0
    for pricer in pricers:
        low, r, c, count, rows_full = pricer.price(u, v, tolerance, shift, threads)
        np.minimum.at(row_low, pricer.rows, low)
        add_rows.append(r)
        add_cols.append(c)
        computed += count
        full += rows_full
    return row_low, np.concatenate(add_rows), np.concatenate(add_cols), computed, full


#: Row visits of the augmenting row reduction per row before the shortest-path searches
#: (each unmatched row left costs one search; at DI 10⁴, 32 leaves about 300 of 10⁴).
ROW_REDUCTION_STEPS = 32


def _greedy_start(indptr, indices, costs, n, start_v):
    """Feasible duals and a partial matching from the column duals ``start_v`` (m,).

    u_i = min_j c_ij − v_j over the candidate edges; then augmenting row reduction
    (which only lowers v on the columns it matches) matches most rows. For n = m,
    ``start_v`` is the column term B_j of the matching coordinates (so u, v start
    near the optimum's: the row/column reduction would mix the large row terms into
    v); for n < m, 0 (v ≤ 0, and = 0 on free columns, is what the certificate needs).
    """
    from . import _lap_kernels as kernels
    v = np.array(start_v, dtype=float)
    edge_rows = np.repeat(np.arange(n), np.diff(indptr))
    u = np.full(n, np.inf)
    np.minimum.at(u, edge_rows, costs - v[indices])
    col4row = np.full(n, -1, np.int64)
    row4col = np.full(len(v), -1, np.int64)
    kernels.augmenting_row_reduction(indptr, indices, costs, u, v, col4row, row4col,
                                     ROW_REDUCTION_STEPS * n)
    return u, v, col4row, row4col


def _start_column_duals(cost: LowRankCost, pricers) -> np.ndarray:
    """B_j = b_j + g_j of the matching coordinates (m,), the least over blocks."""
    v = np.full(cost.shape[1], np.inf)
    for pricer in pricers:
        np.minimum.at(v, pricer.cols, pricer.B)
    return v


#: Points per cell from one level of the multi-scale start to the next coarser one, and
#: the size below which a level starts from its column term instead of a coarser level
#: (quadcopter 10⁴, CPU: leaf 8 left 604 free rows after the row reduction and took 0.6 s
#: + 1.5 s of augmenting paths, leaf 4 318 rows and 1.3 s + 1.1 s; the column term 1630
#: rows and 4.8 s of augmenting paths).
MULTISCALE_LEAF, MULTISCALE_SMALLEST = 8, 1000


def _multiscale_column_duals(pricer: '_BlockPricer', neighbours: int) -> np.ndarray:
    """Start column duals (m,) of one n = m block, in the block's column order.

    The rows' and the columns' matching points are split into k-d cells of ≤ 8 points (the
    same number of cells on both sides); the cells' centres p̄_I, q̄_J are matched as an
    assignment with cost ½‖p̄_I − q̄_J‖² (cell sizes differ by at most one: a start
    needs no exact masses), solved by this sparse solver on its candidate graph only (no
    pricing: the coarse duals need not be optimal), itself multi-scale down to
    MULTISCALE_SMALLEST cells. A dual of ½‖p − q‖² has gradient q − p*(q) (p* the matched agent
    point), so column j of cell J starts at v_j = B_j + V_J + (q̄_J − p̄_σ⁻¹(J))·(q_j − q̄_J)
    (after Schmitzer, arXiv:1510.05466). Only the starting point of the fine solve, never
    its answer.
    """
    row_order, row_starts = _clusters(pricer.p, MULTISCALE_LEAF)
    col_order, col_starts = _clusters(pricer.q, MULTISCALE_LEAF)
    row_centres, _ = _centres(pricer.p[row_order], row_starts)
    col_centres, _ = _centres(pricer.q[col_order], col_starts)
    coarse = LowRankCost.single(0.5 * np.einsum('ke,ke->k', row_centres, row_centres),
                                0.5 * np.einsum('ke,ke->k', col_centres, col_centres),
                                row_centres, -col_centres)
    level = 'multiscale' if len(col_centres) >= MULTISCALE_SMALLEST else 'column_term'
    solve = _sparse_core(coarse, 1, neighbours, 8, level, price=False)
    sources = np.empty_like(col_centres)
    sources[solve.col4row] = row_centres
    sizes = np.diff(col_starts)
    owner = np.repeat(np.arange(len(sizes)), sizes)
    offsets = pricer.q[col_order] - col_centres[owner]
    potential = np.empty(len(col_order))
    potential[col_order] = solve.v[owner] + np.einsum(
        'je,je->j', (col_centres - sources)[owner], offsets)
    start = np.empty(len(col_order))
    start[pricer.col_order] = pricer.B
    return start + potential


#: The first fine solve's column duals: 'multiscale' (:func:`_multiscale_column_duals`;
#: one square block, else 'column_term'), 'column_term' (B_j) or 'auto': multi-scale when
#: the factors have ≥ MULTISCALE_DIMENSION dimensions. Measured at 10⁴ (CPU, first solve):
#: quadcopter (d = 12) 1630 → 604 free rows after the row reduction and 4.8 s → 0.6 s +
#: 1.5 s; double integrator (d = 6) 198 → 718 rows and 1.1 s → 0.45 s + 1.6 s (there the
#: column term alone is the better start).
SPARSE_STARTS = ('auto', 'multiscale', 'column_term')
MULTISCALE_DIMENSION = 12


def _first_column_duals(cost: LowRankCost, pricers, start: str, neighbours: int):
    """The start's column duals (m,) and the start actually used."""
    n, m = cost.shape
    if start == 'auto':
        start = ('multiscale' if cost.blocks[0].X.shape[1] >= MULTISCALE_DIMENSION
                 else 'column_term')
    if (start == 'multiscale' and len(pricers) == 1 and n == m
            and n >= MULTISCALE_LEAF * MULTISCALE_LEAF):
        v = np.empty(m)
        v[pricers[0].block.cols] = _multiscale_column_duals(pricers[0], neighbours)
        return v, 'multiscale'
    return _start_column_duals(cost, pricers), 'column_term'


@dataclass
class _SparseSolve:
    col4row: np.ndarray
    u: np.ndarray
    v: np.ndarray
    worst: float
    rounds: int
    candidate_edges: int
    priced_pairs: int
    tolerance: float
    timings: dict
    converged: bool
    history: list
    start: str


def _sparse_core(cost: LowRankCost, max_rounds: int, neighbours: int,
                 per_row: int, start: str, price: bool = True,
                 threads: int = 1) -> _SparseSolve:
    """The sparse solve; ``price=False``: the first solve only (no pricing, no certificate)."""
    from . import _lap_kernels as kernels
    n, m = cost.shape
    square = n == m
    timings = {'candidates': 0.0, 'start': 0.0, 'solve': 0.0, 'pricing': 0.0}
    tick = time.perf_counter()
    pricers = [_BlockPricer(block) for block in cost.blocks]
    rows, cols = _initial_candidates(cost, pricers, neighbours)
    timings['candidates'] = time.perf_counter() - tick
    used = 'zero'
    tolerance = 1e-12 * cost.scale()
    u = v = col4row = row4col = priced_u = None
    priced_pairs = 0
    history = []
    converged = False
    for rounds in range(1, max_rounds + 1):
        tick = time.perf_counter()
        indptr, indices, costs = _graph(cost, rows, cols)
        if u is None or not square:          # n < m: a cold start keeps v = 0 on free columns
            start_v = np.zeros(m)
            if square:
                coarse = time.perf_counter()
                start_v, used = _first_column_duals(cost, pricers, start, neighbours)
                timings['start'] = time.perf_counter() - coarse
                tick += timings['start']
            u, v, col4row, row4col = _greedy_start(indptr, indices, costs, n, start_v)
            if rounds == 1:
                history_first = {'free_rows_after_reduction': int((col4row < 0).sum())}
        else:
            kernels.augmenting_row_reduction(indptr, indices, costs, u, v, col4row, row4col,
                                             ROW_REDUCTION_STEPS * n)
        failed = kernels.shortest_augmenting_paths(indptr, indices, costs, u, v, col4row,
                                                   row4col)
        if failed >= 0:
            raise AssignmentError(f'sparse assignment: no augmenting path for agent {failed} '
                                  'in the candidate graph')
        tock = time.perf_counter()
        timings['solve'] += tock - tick
        if not price:
            worst = -np.inf
            break
        if priced_u is None:                 # n < m: the cold start may raise v
            for pricer in pricers:
                pricer.reset(per_row)
            shift = np.zeros(n)
        else:
            shift = u - priced_u
        row_low, add_rows, add_cols, computed, full = _price(pricers, u, v, tolerance, shift,
                                                             threads)
        priced_u = u.copy() if square else None
        worst = float(row_low.min())
        priced_pairs += computed
        timings['pricing'] += time.perf_counter() - tock
        history.append({**(history_first if rounds == 1 else {}),
                        'solve_s': tock - tick,
                        'violating_rows': int(len(np.unique(add_rows))),
                        'priced_rows': full, 'priced_pairs': computed,
                        'candidate_edges': int(len(indices)), 'worst_reduced_cost': worst})
        if worst >= -tolerance:
            converged = True
            break
        if square:                           # warm start: re-solve only the violating rows
            freed = np.unique(add_rows)
            row4col[col4row[freed]] = -1
            col4row[freed] = -1
        rows, cols = np.concatenate([rows, add_rows]), np.concatenate([cols, add_cols])
    return _SparseSolve(col4row=col4row, u=u, v=v, worst=worst, rounds=rounds,
                        candidate_edges=int(len(indices)), priced_pairs=priced_pairs,
                        tolerance=tolerance, timings=timings, converged=converged,
                        history=history, start=used)


def balanced_square(cost: LowRankCost):
    """The n > m cost as the square N × N problem of :func:`_squared`, still factored.

    Target j's copy c is column c·m + j (N = m·⌈n/m⌉); the N − n dummy agents cost 0
    on the spare (last) copies and a penalty M > the span of C on the others, so an
    optimum never puts a dummy on one of the first ⌊n/m⌋ copies (swapping it with a
    real agent on a spare copy would save M − (c_ij − c_is) > 0). Returns the square
    LowRankCost and the column → target map (N,).
    """
    n, m = cost.shape
    copies = -(-n // m)
    N = m * copies
    columns = np.tile(np.arange(m), copies)
    offsets = np.arange(copies) * m
    blocks = [CostBlock(block.rows, (offsets[:, None] + block.cols[None, :]).ravel(),
                        block.a, np.tile(block.b, copies), block.X, np.tile(block.W, (copies, 1)))
              for block in cost.blocks]
    if N > n:
        dummies, mandatory = np.arange(n, N), m * (n // m)
        penalty = 2.0 * cost.scale() + 1.0
        for cols, b in ((np.arange(mandatory), penalty), (np.arange(mandatory, N), 0.0)):
            if len(cols):
                blocks.append(CostBlock(dummies, cols, np.zeros(len(dummies)),
                                        np.full(len(cols), b), np.zeros((len(dummies), 1)),
                                        np.zeros((len(cols), 1))))
    return LowRankCost((N, N), blocks), columns


def _candidate_neighbours(cost: LowRankCost) -> int:
    """Nearest neighbours each way per point in the initial candidate graph: 2·d, at least 8.

    d is the factor dimension. A k-nearest-neighbour graph in more dimensions needs more
    neighbours to hold the optimal pairs: at 10⁴ × 10⁴ (benchmarks/bench_plan.py), k = 8
    left 407 violating rows after the first solve for the double integrator (d = 6) and
    8303 of 10⁴ for the quadcopter (d = 12); k = 12 and 24 leave 67 and 588, and the whole
    solve takes 0.9x and 0.47x the CPU time of k = 8.
    """
    dimension = max(block.X.shape[1] for block in cost.blocks)
    return max(8, 2 * dimension)


def _solve_sparse(cost: LowRankCost, max_rounds: int, fallback: str,
                  num_iter_max: int | None, neighbours: int | None = None,
                  per_row: int = 8, start: str = 'auto', threads: int = 1) -> Assignment:
    if fallback not in BACKENDS:
        raise AssignmentError(f'fallback must be one of {BACKENDS}, got {fallback!r}')
    if start not in SPARSE_STARTS:
        raise AssignmentError(f'sparse_start must be one of {SPARSE_STARTS}, got {start!r}')
    n, m = cost.shape
    if neighbours is None:
        neighbours = _candidate_neighbours(cost)
    began = time.perf_counter()
    square, columns = (cost, np.arange(m)) if n <= m else balanced_square(cost)
    if int(threads) != threads or threads < 1:
        raise AssignmentError(f'pricing_threads must be an integer ≥ 1, got {threads!r}')
    solve = _sparse_core(square, max_rounds, neighbours, per_row, start, threads=int(threads))
    if not solve.converged:
        agent_to_target, dense_time = _dense_solve(_dense_of(cost), fallback, num_iter_max)
        return _result(agent_to_target, m,
                       float(cost.entries(np.arange(n), agent_to_target).sum()),
                       f'sparse→{fallback}', time.perf_counter() - began)
    u, v, worst = solve.u, solve.v, solve.worst
    rows = len(u)
    matched = square.entries(np.arange(rows), solve.col4row)
    agent_to_target = columns[solve.col4row[:n]]
    objective = float(matched.sum())            # the dummies' matched costs are 0
    shift = max(0.0, float(v.max())) if n < m else 0.0          # make v ≤ 0 (n < m)
    u, v = u + shift, v - shift
    dual = float(u.sum() + v.sum())
    gap = objective - dual + rows * max(0.0, -worst)
    certificate = Certificate(
        dual_objective=dual, worst_reduced_cost=worst, gap_bound=gap, rounds=solve.rounds,
        candidate_edges=solve.candidate_edges, priced_pairs=solve.priced_pairs,
        tolerance=solve.tolerance,
        certified=bool(gap <= 1e-9 * max(1.0, float(np.abs(matched).sum()))),
        timings=solve.timings, row_duals=u, column_duals=v, history=tuple(solve.history),
        start=solve.start)
    return _result(agent_to_target, m, objective, 'sparse', time.perf_counter() - began,
                   certificate)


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


def distance_cost_factors(agent_positions: np.ndarray,
                          target_positions: np.ndarray) -> LowRankCost:
    """‖p_i − q_j‖² as factors: a = ‖p‖², b = ‖q‖², X = p, W = −2 q (EMD, α = 2)."""
    p = np.asarray(agent_positions, dtype=float)
    q = np.asarray(target_positions, dtype=float)
    centre = q.mean(axis=0)                  # cuts cancellation between the three terms
    p, q = p - centre, q - centre
    return LowRankCost.single(np.einsum('nk,nk->n', p, p), np.einsum('mk,mk->m', q, q),
                              p, -2.0 * q)


def distance_cost_matrix(agent_positions: np.ndarray, target_positions: np.ndarray,
                         exponent: float = 1.0) -> np.ndarray:
    """Distance-based (EMD) cost ‖p_i − q_j‖^α (n, m) from positions (n, 3), (m, 3) in m."""
    if exponent not in (1, 2, 1.0, 2.0):
        raise AssignmentError(f'emd_exponent must be 1 or 2, got {exponent!r}')
    diff = agent_positions[:, None, :] - target_positions[None, :, :]
    squared = np.einsum('nmk,nmk->nm', diff, diff)
    return squared if exponent == 2 else np.sqrt(squared)
