# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Compiled kernels of the certified sparse assignment solver (numba).

* :func:`shortest_augmenting_paths`: the shortest-augmenting-path method on a
  sparse candidate graph (CSR), keeping dual potentials u, v with
  c_ij − u_i − v_j ≥ 0 on every candidate edge and = 0 on matched ones
  (the Dijkstra variant of Crouse 2016, scipy's ``linear_sum_assignment``,
  with a binary heap and per-search resets so each search costs only what it
  touches).
* :func:`price_rows`: reduced costs α_i + β_j + x_i·w_j of every pair,
  computed from the factors row by column cluster (the n × m matrix is never
  stored), skipping the clusters that a distance bound proves non-negative.

All kernels run on the calling thread; :func:`price_rows` releases the GIL, so the
solver may price row blocks on several Python threads (``pricing_threads``). No numba
threading layer is used: with the machine busy, OpenMP's spinning threads cost the pricing
4x its CPU time (DI 10⁴: 9.2 s of CPU with two threads against 2.1 s with one, at load 15).
All kernels are compiled on first use and cached on disk (``cache=True``);
:func:`warm_up` compiles or loads them on tiny inputs.
"""

from __future__ import annotations

from numba import njit
import numpy as np


@njit(cache=True)
def _heap_push(keys, items, size, key, item):
    i = size
    keys[i] = key
    items[i] = item
    while i > 0:
        parent = (i - 1) >> 1
        if keys[parent] <= keys[i]:
            break
        keys[parent], keys[i] = keys[i], keys[parent]
        items[parent], items[i] = items[i], items[parent]
        i = parent
    return size + 1


@njit(cache=True)
def _heap_pop(keys, items, size):
    """Remove the root; returns (key, item, new size)."""
    key, item = keys[0], items[0]
    size -= 1
    keys[0] = keys[size]
    items[0] = items[size]
    i = 0
    while True:
        left = 2 * i + 1
        if left >= size:
            break
        child = left
        if left + 1 < size and keys[left + 1] < keys[left]:
            child = left + 1
        if keys[i] <= keys[child]:
            break
        keys[child], keys[i] = keys[i], keys[child]
        items[child], items[i] = items[i], items[child]
        i = child
    return key, item, size


@njit(cache=True)
def augmenting_row_reduction(indptr, indices, costs, u, v, col4row, row4col, max_steps):
    """Jonker–Volgenant augmenting row reduction on the sparse graph, in place.

    Each free row takes its cheapest column j₁ (reduced by v), lowering v[j₁] by
    the gap to its second cheapest so that both tie, and the displaced owner of
    j₁ becomes free. Matched rows stay feasible and tight (v only decreases).
    Stops after ``max_steps`` row visits; returns the number of free rows left.
    """
    n = indptr.shape[0] - 1
    free = np.empty(n, np.int64)
    n_free = 0
    for i in range(n):
        if col4row[i] == -1:
            free[n_free] = i
            n_free += 1
    steps = 0
    for _ in range(2):                           # two passes, as in Jonker–Volgenant
        current = 0
        previous_free = n_free
        n_free = 0
        while current < previous_free and steps < max_steps:
            i = free[current]
            current += 1
            steps += 1
            first, second = np.inf, np.inf
            j1, j2 = -1, -1
            for e in range(indptr[i], indptr[i + 1]):
                j = indices[e]
                r = costs[e] - v[j]
                if r < second:
                    if r < first:
                        second, j2 = first, j1
                        first, j1 = r, j
                    else:
                        second, j2 = r, j
            if j1 == -1:
                continue
            if second == np.inf:
                second = first
            i0 = row4col[j1]
            if first < second:
                v[j1] -= second - first
            elif i0 >= 0 and j2 >= 0:
                j1 = j2
                i0 = row4col[j1]
            row4col[j1] = i
            col4row[i] = j1
            u[i] = costs_at(indptr, indices, costs, i, j1) - v[j1]
            if i0 >= 0:
                col4row[i0] = -1
                if first < second:
                    current -= 1
                    free[current] = i0
                else:
                    free[n_free] = i0
                    n_free += 1
        while current < previous_free:           # the step limit left these unvisited
            free[n_free] = free[current]
            n_free += 1
            current += 1
    return n_free


@njit(cache=True)
def costs_at(indptr, indices, costs, i, j):
    """c_ij of the candidate edge (i, j) (inf if absent)."""
    for e in range(indptr[i], indptr[i + 1]):
        if indices[e] == j:
            return costs[e]
    return np.inf


@njit(cache=True)
def shortest_augmenting_paths(indptr, indices, costs, u, v, col4row, row4col):
    """Match every free row (col4row == −1) along shortest augmenting paths.

    ``indptr`` (n + 1,), ``indices`` (nnz,), ``costs`` (nnz,) are the CSR
    candidate graph. ``u`` (n,), ``v`` (m,), ``col4row`` (n,), ``row4col`` (m,)
    are updated in place; matched rows must have feasible edges and a tight
    matched edge on entry (free rows may have any u). Returns −1 on success,
    else the row for which the candidate graph has no augmenting path.
    """
    n = indptr.shape[0] - 1
    m = v.shape[0]
    nnz = indices.shape[0]
    shortest = np.full(m, np.inf)
    path = np.full(m, -1, np.int64)
    scanned = np.zeros(m, np.bool_)
    touched_cols = np.empty(m, np.int64)
    touched_rows = np.empty(n, np.int64)
    heap_keys = np.empty(nnz + 1)
    heap_items = np.empty(nnz + 1, np.int64)
    for start in range(n):
        if col4row[start] != -1:
            continue
        n_cols = 0
        n_rows = 0
        size = 0
        min_val = 0.0
        i = start
        sink = -1
        while True:
            touched_rows[n_rows] = i
            n_rows += 1
            ui = u[i]
            for e in range(indptr[i], indptr[i + 1]):
                j = indices[e]
                if scanned[j]:
                    continue
                r = min_val + costs[e] - ui - v[j]
                if r < shortest[j]:
                    if shortest[j] == np.inf:
                        touched_cols[n_cols] = j
                        n_cols += 1
                    shortest[j] = r
                    path[j] = i
                    size = _heap_push(heap_keys, heap_items, size, r, j)
            j = -1
            while size > 0:
                key, candidate, size = _heap_pop(heap_keys, heap_items, size)
                if not scanned[candidate] and key <= shortest[candidate]:
                    j = candidate
                    break
            if j == -1:
                return start
            min_val = shortest[j]
            scanned[j] = True
            if row4col[j] == -1:
                sink = j
                break
            i = row4col[j]
        u[start] += min_val
        for k in range(1, n_rows):
            r = touched_rows[k]
            u[r] += min_val - shortest[col4row[r]]
        for k in range(n_cols):
            j = touched_cols[k]
            if scanned[j]:
                v[j] -= min_val - shortest[j]
        j = sink
        while True:
            i = path[j]
            row4col[j] = i
            previous = col4row[i]
            col4row[i] = j
            j = previous
            if i == start:
                break
        for k in range(n_cols):
            j = touched_cols[k]
            shortest[j] = np.inf
            path[j] = -1
            scanned[j] = False
    return -1


@njit(cache=True, fastmath=True, nogil=True)
def price_rows(X, alpha, W, beta, P, A, col_starts, centres, radii, slopes, offsets,
               margin, kept_cols, kept_vals, rest, shift):
    """Reduced costs r_ij = α_i + β_j + x_i·w_j of every pair, by column clusters.

    With matching points p_i (``P`` (n, e)) and q_j, r_ij = ½‖p_i − q_j‖² + A_i + B_j.
    Column cluster T (columns ``col_starts[T]:col_starts[T + 1]``, centre c_T,
    radius ρ_T ≥ ‖q_j − c_T‖) carries a linear lower bound B_j ≥ o_T + g_T·(q_j − c_T)
    (``slopes`` g (T, e), ``offsets`` o (T,)); minimising over the ball gives

        r_ij ≥ A_i + o_T + g_T·(p_i − c_T) − ½‖g_T‖² + ½ max(0, ‖p_i − g_T − c_T‖ − ρ_T)².

    A (row, cluster) pair whose bound exceeds ``margin`` is skipped; every other
    pair is computed from the factors X (n, d), W (m, d).

    Each row keeps its ``count`` lowest reduced costs (``kept_cols``, ``kept_vals``
    (n, count), −1 / inf where fewer) and a bound ``rest`` (n,) on all its other
    pairs, in place. Between rounds v only decreases, so a row whose u rose by
    ``shift[i]`` since it was priced has every other pair ≥ rest_i − shift_i: if
    that exceeds ``margin``, only its kept columns are recomputed (rest = −inf
    forces a full pricing).

    Returns
    -------
    row_min : array (n,)
        A lower bound on min_j r_ij, attained by a kept column when that is lower.
    computed : int
        Pairs computed.
    full : int
        Rows priced in full.
    """
    n, d = X.shape
    e = P.shape[1]
    count = kept_cols.shape[1]
    n_clusters = col_starts.shape[0] - 1
    row_min = np.full(n, np.inf)
    computed = np.zeros(n, np.int64)
    full = np.zeros(n, np.int64)
    half_g2 = np.empty(n_clusters)
    for t in range(n_clusters):
        half_g2[t] = 0.5 * np.sum(slopes[t] ** 2)
    for i in range(n):
        ai = alpha[i]
        xi = X[i]
        low = rest[i] - shift[i]
        if low > margin:                          # the kept columns alone can violate
            for slot in range(count):
                c = kept_cols[i, slot]
                if c < 0:
                    continue
                value = ai + beta[c]
                for k in range(d):
                    value += xi[k] * W[c, k]
                kept_vals[i, slot] = value
                if value < low:
                    low = value
            computed[i] = count
            rest[i] -= shift[i]
            row_min[i] = low
            continue
        full[i] = 1
        for slot in range(count):
            kept_cols[i, slot] = -1
            kept_vals[i, slot] = np.inf
        beyond = np.inf                          # least of the pairs not kept
        for t in range(n_clusters):
            linear = 0.0
            dist2 = 0.0
            for k in range(e):
                delta = P[i, k] - centres[t, k]
                linear += slopes[t, k] * delta
                shifted = delta - slopes[t, k]
                dist2 += shifted * shifted
            gap = np.sqrt(dist2) - radii[t]
            bound = A[i] + offsets[t] + linear - half_g2[t]
            if gap > 0.0:
                bound += 0.5 * gap * gap
            if bound > margin:
                if bound < beyond:
                    beyond = bound
                continue
            c0 = col_starts[t]
            c1 = col_starts[t + 1]
            computed[i] += c1 - c0
            for c in range(c0, c1):
                # one dot product per pair over W's contiguous row (8 ns per pair at
                # d = 6; d passes over a column tile took 26 ns)
                value = ai + beta[c]
                for k in range(d):
                    value += xi[k] * W[c, k]
                if value >= kept_vals[i, count - 1]:
                    if value < beyond:
                        beyond = value
                    continue
                if kept_vals[i, count - 1] < beyond:
                    beyond = kept_vals[i, count - 1]
                slot = count - 1                     # insertion into the sorted list
                while slot > 0 and kept_vals[i, slot - 1] > value:
                    kept_vals[i, slot] = kept_vals[i, slot - 1]
                    kept_cols[i, slot] = kept_cols[i, slot - 1]
                    slot -= 1
                kept_vals[i, slot] = value
                kept_cols[i, slot] = c
        rest[i] = beyond
        row_min[i] = min(kept_vals[i, 0], beyond)
    return row_min, computed.sum(), full.sum()


def warm_up() -> None:
    """Compile (or load from the on-disk cache) every kernel on a 2 × 2 problem."""
    indptr = np.array([0, 2, 4], np.int64)
    indices = np.array([0, 1, 0, 1], np.int64)
    costs = np.array([1.0, 2.0, 2.0, 1.0])
    augmenting_row_reduction(indptr, indices, costs, np.zeros(2), np.zeros(2),
                             np.full(2, -1, np.int64), np.full(2, -1, np.int64), 4)
    shortest_augmenting_paths(indptr, indices, costs, np.zeros(2), np.zeros(2),
                              np.full(2, -1, np.int64), np.full(2, -1, np.int64))
    price_rows(np.zeros((2, 1)), np.zeros(2), np.zeros((2, 1)), np.zeros(2), np.zeros((2, 1)),
               np.zeros(2), np.array([0, 2], np.int64), np.zeros((1, 1)), np.zeros(1),
               np.zeros((1, 1)), np.zeros(1), 0.0, np.full((2, 2), -1, np.int64),
               np.full((2, 2), np.inf), np.full(2, -np.inf), np.zeros(2))
