# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Separation between agents: the closest approach and the violations of a safety radius.

One implementation serves the world (:class:`dot_assign_ros.core.world.World`, so the
reference simulator and ``sim_node`` in both timings), the bag analysis and the tests.

* :func:`closest_pair` — the smallest distance between any two of k positions;
* :func:`pairs_within` — the pairs closer than a radius;
* :func:`close_pairs` — the same by agent index, with their distances, closest first (what
  ``/diagnostics`` and the markers show);
* :class:`SeparationMonitor` — fed the active agents' positions at every world step, it
  keeps the closest approach and counts violations: a pair of agents closer than
  ``safety_radius`` counts once per approach (entering counts, staying inside does not,
  leaving and coming back counts again), the pairs inside now (``close``) and those inside
  at any step since the last :meth:`~SeparationMonitor.since_last_look`;
* :class:`CloseSightings` — the pairs closer than a radius from positions heard one agent
  at a time, judged among those of one stamp (a viewer's: markers_node);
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

__all__ = ['closest_pair', 'pairs_within', 'close_pairs', 'SeparationMonitor', 'Separation',
           'CloseSightings', 'trajectory_separation', 'radius_problem', 'DENSE_LIMIT',
           'condensed_distances']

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


def close_pairs(agents, positions: np.ndarray, radius: float) -> list:
    """The pairs of ``agents`` (k,) (indices) at ``positions`` (k, 3) closer than ``radius``.

    A list of (a, b, distance m), agent indices a < b, closest first (ties by (a, b));
    empty if ``radius`` ≤ 0. Strictly closer, as :func:`pairs_within`.
    """
    agents = np.asarray(agents, dtype=int)
    positions = np.asarray(positions, dtype=float)
    rows = pairs_within(positions, radius)
    if len(rows) == 0:
        return []
    gaps = np.linalg.norm(positions[rows[:, 0]] - positions[rows[:, 1]], axis=1)
    a, b = agents[rows[:, 0]], agents[rows[:, 1]]
    low, high = np.minimum(a, b), np.maximum(a, b)
    return sorted(zip(low.tolist(), high.tolist(), gaps.tolist()),
                  key=lambda pair: (pair[2], pair[0], pair[1]))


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
        self.close: list = []             # (a, b, distance) of ``inside``, closest first
        self.time = math.nan              # s of the last observation
        self._seen: dict = {}             # (a, b) → (closest distance, time) since last look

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
        self.time = float(time)
        if self.safety_radius <= 0:
            return []
        self.close = close_pairs(agents, positions, self.safety_radius)
        now = {(a, b) for a, b, _ in self.close}
        for a, b, gap in self.close:
            if gap < self._seen.get((a, b), (math.inf,))[0]:
                self._seen[(a, b)] = (gap, self.time)
        entered = sorted(now - self.inside)
        self.violations += len(entered)
        self.inside = now
        return entered

    def since_last_look(self) -> list:
        """The pairs closer than the radius at any step since the last call, then forgets them.

        A list of (a, b, closest distance m, its time s), closest first: a pair that came
        inside and left again between two looks is in it (a sampled report misses nothing).
        """
        seen, self._seen = self._seen, {}
        return sorted(((a, b, gap, t) for (a, b), (gap, t) in seen.items()),
                      key=lambda pair: (pair[2], pair[0], pair[1]))

    def result(self) -> Separation:
        return Separation(self.min_separation, self.closest_agents, self.closest_time,
                          self.violations, self.safety_radius)


class CloseSightings:
    """Pairs of agents closer than ``radius`` (m), from states heard one agent at a time.

    A world publishes each step's (or sample's) states with one stamp, agent after agent.
    Pairs are judged among the agents last heard at the same stamp: when a newer stamp
    begins (the previous stamp's set is complete) and at :meth:`take`. :meth:`take` returns
    every pair judged inside since the last take, so a viewer drawing a frame every few
    hundred ms still shows a pair that was inside for one step.
    """

    def __init__(self, radius: float):
        problem = radius_problem('safety_radius', radius)
        if problem:
            raise ValueError(problem)
        self.radius = float(radius)
        self.heard: dict = {}             # agent → (position (3,), stamp s)
        self.newest = -math.inf           # the newest stamp heard (s)
        self.seen: set = set()            # pairs (a, b) judged inside since the last take

    def hear(self, agent: int, position, stamp: float) -> None:
        """Agent ``agent`` at ``position`` (3,) (m) at ``stamp`` (s)."""
        if self.radius <= 0:
            return
        if stamp > self.newest:
            self._judge()
            self.newest = stamp
        self.heard[agent] = (np.asarray(position, dtype=float), stamp)

    def forget(self, agent: int) -> None:
        """Agent ``agent`` is no longer shown (silent): it judges no more pairs."""
        self.heard.pop(agent, None)

    def take(self) -> list:
        """The pairs (a, b), a < b, inside at any judged stamp since the last take, sorted."""
        self._judge()
        seen, self.seen = self.seen, set()
        return sorted(seen)

    def _judge(self):
        agents = [a for a, (_, stamp) in self.heard.items() if stamp == self.newest]
        if len(agents) >= 2:
            positions = np.array([self.heard[a][0] for a in agents])
            self.seen.update((a, b) for a, b, _ in close_pairs(agents, positions, self.radius))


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
