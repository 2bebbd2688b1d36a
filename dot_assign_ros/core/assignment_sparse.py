# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The sparse solver of a factored cost (after Schmitzer, arXiv:1510.05466) and its certificate."""

from __future__ import annotations

from dataclasses import dataclass
import time

import numpy as np

from .assignment_dense import dense_solve
from .assignment_problem import (Assignment, AssignmentError, BACKENDS, Certificate, CostBlock,
                                 dense_of, LowRankCost, make_assignment)

__all__ = ['solve_sparse', 'balanced_square', 'SPARSE_STARTS', 'MULTISCALE_DIMENSION',
           'MULTISCALE_LEAF', 'MULTISCALE_SMALLEST', 'ROW_REDUCTION_STEPS']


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


def solve_sparse(cost: LowRankCost, max_rounds: int, fallback: str,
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
        agent_to_target, dense_time = dense_solve(dense_of(cost), fallback, num_iter_max)
        return make_assignment(agent_to_target, m,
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
    return make_assignment(agent_to_target, m, objective, 'sparse',
                           time.perf_counter() - began, certificate)
