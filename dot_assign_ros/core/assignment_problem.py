# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""An assignment problem and its answer: the cost (dense or factored), plan, certificate."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kinds import Backend, PlanBackend, values

__all__ = ['BACKENDS', 'PLAN_BACKENDS', 'AUTO_SPARSE_PAIRS', 'DENSE_LIMIT_PAIRS',
           'AssignmentError', 'Assignment', 'Certificate', 'CostBlock', 'LowRankCost',
           'check_cost_matrix', 'make_assignment', 'dense_of', 'distance_cost_factors',
           'distance_cost_matrix']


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


def check_cost_matrix(C) -> np.ndarray:
    C = np.asarray(C, dtype=float)
    if C.ndim != 2 or 0 in C.shape:
        raise AssignmentError(f'cost matrix must be a non-empty 2-D array, got shape {C.shape}')
    bad = np.isnan(C) | (C == -np.inf)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise AssignmentError(f'cost matrix entry C[{i}, {j}] is {C[i, j]}: costs must be '
                              'finite, or +inf for a pair that may not be assigned')
    return C


def make_assignment(agent_to_target, m, objective, backend, elapsed, certificate=None):
    unassigned = np.setdiff1d(np.arange(m), agent_to_target)
    return Assignment(agent_to_target=agent_to_target, unassigned_targets=unassigned,
                      objective=objective, backend=backend, compute_time=elapsed,
                      certificate=certificate)


def dense_of(cost: LowRankCost) -> np.ndarray:
    n, m = cost.shape
    if n * m > DENSE_LIMIT_PAIRS:
        raise AssignmentError(f'a dense solve of {n} × {m} would form {n * m:.3g} costs '
                              f'(limit {DENSE_LIMIT_PAIRS:.0e}); use backend sparse')
    return cost.dense()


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
