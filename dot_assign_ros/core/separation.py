# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Separation between agents: the closest approach and the violations of a safety radius.

One implementation serves the world (:class:`dot_assign_ros.core.world.World`, so the
reference simulator and ``sim_node`` in both timings), the bag analysis and the tests.

* :func:`closest_pair` — the smallest distance between any two of k positions;
* :func:`pairs_within` — the pairs closer than a radius;
* :class:`SeparationMonitor` — fed the active agents' positions at every world step, it
  keeps the closest approach and counts violations: a pair of agents closer than
  ``safety_radius`` counts once per approach (entering counts, staying inside does not,
  leaving and coming back counts again);
* :func:`trajectory_separation` — the same over recorded trajectories.

Small sets compute all k(k−1)/2 distances (:func:`condensed_distances`, pdist's values and
order, without its per-call overhead: the world measures every step), large ones use a
:class:`scipy.spatial.cKDTree`.
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
import math

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.distance import pdist

__all__ = ['closest_pair', 'pairs_within', 'SeparationMonitor', 'Separation',
           'trajectory_separation', 'radius_problem', 'DENSE_LIMIT', 'condensed_distances']

#: Up to this many positions all k(k−1)/2 distances are computed (pdist); above, a k-d tree.
DENSE_LIMIT = 128


def radius_problem(name: str, value) -> str | None:
    """Why ``value`` is no good for the radius field ``name`` (finite, ≥ 0), or None."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        return f'{name} must be a number (m), got {value!r}'
    if not math.isfinite(value) or value < 0:
        return f'{name} must be finite and ≥ 0 (m), got {value}'
    return None


_NUMPY_PAIRS = 24


@functools.lru_cache(maxsize=DENSE_LIMIT)
def _pairs(k: int) -> tuple:
    """Rows (a, b), a < b, of every pair of k points, in pdist's order (0,1), (0,2) … (1,2) …."""
    a, b = np.triu_indices(k, 1)
    a.flags.writeable = b.flags.writeable = False
    return a, b


def _pair_of(flat: np.ndarray, k: int) -> tuple:
    """Rows (a, b), a < b, of condensed-distance indices ``flat`` of k points."""
    a, b = _pairs(k)
    return a[flat], b[flat]


def condensed_distances(positions: np.ndarray) -> np.ndarray:
    """Distances (k(k−1)/2,) between all pairs of ``positions`` (k, 3) (m), pdist's order.

    Bit for bit :func:`scipy.spatial.distance.pdist` (the squares summed x, y, z in that
    order, then the root: tests/unit/test_separation.py); for k ≤ 24 in numpy, which skips
    pdist's per-call overhead (5.8 against 8.5 µs at k = 10, measured 2026-12-24), above it
    pdist itself (the fancy indexing grows faster than pdist's C loop).
    """
    if len(positions) > _NUMPY_PAIRS:
        return pdist(positions)
    a, b = _pairs(len(positions))
    d = positions[a] - positions[b]
    d *= d
    total = d[:, 0] + d[:, 1]
    total += d[:, 2]
    return np.sqrt(total, out=total)


def closest_pair(positions: np.ndarray) -> tuple:
    """The closest two of ``positions`` (k, 3) (m): (distance, a, b) with a < b.

    (inf, -1, -1) for fewer than two positions.
    """
    positions = np.asarray(positions, dtype=float)
    k = len(positions)
    if k < 2:
        return math.inf, -1, -1
    if k <= DENSE_LIMIT:
        distances = condensed_distances(positions)
        flat = int(np.argmin(distances))
        a, b = _pairs(k)
        return float(distances[flat]), int(a[flat]), int(b[flat])
    distances, neighbours = cKDTree(positions).query(positions, k=2)
    a = int(np.argmin(distances[:, 1]))
    b = int(neighbours[a, 1])
    # The tree's distance may differ from the direct norm in the last bit: report the norm.
    return float(np.linalg.norm(positions[a] - positions[b])), min(a, b), max(a, b)


def pairs_within(positions: np.ndarray, radius: float) -> np.ndarray:
    """Pairs (p, 2) of row indices, a < b, of ``positions`` (k, 3) closer than ``radius`` (m).

    Strictly closer: a pair exactly ``radius`` apart is not within.
    """
    positions = np.asarray(positions, dtype=float)
    k = len(positions)
    if k < 2 or radius <= 0:
        return np.zeros((0, 2), dtype=int)
    if k <= DENSE_LIMIT:
        flat = np.flatnonzero(condensed_distances(positions) < radius)
        a, b = _pair_of(flat, k)
        return np.column_stack([a, b]).astype(int)
    pairs = cKDTree(positions).query_pairs(radius, output_type='ndarray')
    if len(pairs) == 0:
        return np.zeros((0, 2), dtype=int)
    gaps = np.linalg.norm(positions[pairs[:, 0]] - positions[pairs[:, 1]], axis=1)
    pairs = np.sort(pairs[gaps < radius], axis=1)
    return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))].astype(int)


@dataclass(frozen=True)
class Separation:
    """What a run says about separation.

    ``min_separation`` (m, inf if no two agents were ever active together) was reached by
    agents ``closest_agents`` at ``closest_time`` (s); ``violations`` counts approaches closer
    than ``safety_radius`` (m; 0: none counted).
    """

    min_separation: float
    closest_agents: tuple
    closest_time: float
    violations: int
    safety_radius: float


class SeparationMonitor:
    """The closest approach and the radius violations over a run, one world step at a time.

    Parameters
    ----------
    safety_radius : float
        m (≥ 0); 0 counts no violations.
    """

    def __init__(self, safety_radius: float = 0.0):
        problem = radius_problem('safety_radius', safety_radius)
        if problem:
            raise ValueError(problem)
        self.safety_radius = float(safety_radius)
        self.min_separation = math.inf
        self.closest_agents = (-1, -1)
        self.closest_time = math.nan
        self.violations = 0
        self.inside: set = set()          # agent pairs (a, b), a < b, now closer than r

    def observe(self, agents, positions: np.ndarray, time: float = math.nan) -> list:
        """Positions (k, 3) of the active ``agents`` (k,) (indices) at one world step.

        Returns the agent pairs that entered the radius at this step (each a violation).
        """
        agents = np.asarray(agents, dtype=int)
        distance, a, b = closest_pair(positions)
        if distance < self.min_separation:
            self.min_separation = distance
            self.closest_agents = (int(agents[a]), int(agents[b]))
            self.closest_time = float(time)
        if self.safety_radius <= 0:
            return []
        now = {(int(min(agents[p], agents[q])), int(max(agents[p], agents[q])))
               for p, q in pairs_within(positions, self.safety_radius)}
        entered = sorted(now - self.inside)
        self.violations += len(entered)
        self.inside = now
        return entered

    def result(self) -> Separation:
        return Separation(self.min_separation, self.closest_agents, self.closest_time,
                          self.violations, self.safety_radius)


def trajectory_separation(positions: np.ndarray, safety_radius: float = 0.0,
                          times=None) -> Separation:
    """:class:`Separation` of recorded ``positions`` (K + 1, n, 3) (m).

    A NaN row is an agent not active at that step (it does not count).
    """
    positions = np.asarray(positions, dtype=float)
    monitor = SeparationMonitor(safety_radius)
    for k, step in enumerate(positions):
        agents = np.flatnonzero(np.all(np.isfinite(step), axis=1))
        monitor.observe(agents, step[agents], math.nan if times is None else times[k])
    return monitor.result()
