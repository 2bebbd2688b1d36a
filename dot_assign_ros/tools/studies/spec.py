# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""What a study runs: one task per (scenario, policy, mode), and the grid of scenario fields."""

from __future__ import annotations

from dataclasses import dataclass
import itertools
import math
import os

from ...core.planning import POLICIES, Pricing
from ...core.scenario import builtin_scenario, Scenario, ScenarioError
from ...core.simulator import simulate

__all__ = ['MIXED_SIZE', 'QUAD_SIZE', 'TRAJECTORY_SIZE', 'CSV_FIELDS', 'TIMING_FIELDS',
           'GRID_FIELDS', 'RunSpec', 'StudyTask', 'run_task', 'run_batch', 'parse_grid',
           'study_specs']


DI, QUAD, MIXED = 'double_integrator', 'quadcopter', 'mixed'
#: Default size of the mixed-swarm Monte Carlo (issue 12: 10 vs 10).
MIXED_SIZE = 10
#: Size of the quadcopter engagement (the paper's 5 vs 5).
QUAD_SIZE = 5
#: Preferred size of the double-integrator trajectory example (the paper's 5 vs 5).
TRAJECTORY_SIZE = 5
#: Columns of ``results.csv`` (grid fields, if any, follow ``policy``): the run's
#: results only, reproducible bit for bit.
CSV_FIELDS = ('model', 'n', 'seed', 'policy', 'total_cost', 'predicted_optimum',
              'remaining_cost', 'switches', 'replans')
#: Columns of ``timings.csv`` after the run's key columns (measured, so never reproducible).
TIMING_FIELDS = ('assignment_time', 'wall_time', 'worker')
#: Scenario fields a ``--grid`` may sweep (numbers; see :class:`Scenario`).
GRID_FIELDS = ('control_period', 'capture_radius', 'replan_period', 'duration',
               'emd_exponent')


@dataclass(frozen=True)
class RunSpec:
    """One simulation: a built-in scenario ``model`` n-vs-n with ``seed`` under ``policy``.

    ``grid`` holds the grid point's scenario overrides as (field, value) pairs;
    ``keep`` returns the time series (for figures) besides the CSV row.
    """

    model: str
    n: int
    seed: int
    policy: str
    mode: str
    group: str = 'mc'
    keep: bool = False
    grid: tuple = ()

    def scenario(self) -> Scenario:
        """The seeded scenario this run simulates (ScenarioError if a grid value is bad)."""
        return builtin_scenario(self.model, self.n, seed=self.seed, **dict(self.grid))


@dataclass(frozen=True)
class StudyTask:
    """What a worker receives: the spec and the scenario itself (workers read no files)."""

    spec: RunSpec
    scenario: Scenario


_PRICING: dict = {}


def _pricing(scenario, mode: str) -> Pricing:
    """One Pricing (hence one Riccati solve per model pair) per worker, model and mode."""
    key = (tuple(sorted(scenario.models)), mode, scenario.control_period)
    if key not in _PRICING:
        _PRICING[key] = Pricing(scenario.models, mode, scenario.control_period)
    return _PRICING[key]


def _worker_name() -> str:
    try:
        from distributed import get_worker
        return get_worker().address
    except (ImportError, ValueError):
        return f'pid {os.getpid()}'


def run_task(task: StudyTask) -> dict:
    """Simulate one task; returns ``{'spec', 'row', 'timing'}`` and, if kept, ``'series'``."""
    spec, scenario = task.spec, task.scenario
    result = simulate(scenario, spec.policy, spec.mode, pricing=_pricing(scenario, spec.mode))
    row = dict(model=spec.model, n=spec.n, seed=spec.seed, policy=spec.policy,
               **dict(spec.grid), total_cost=result.total_cost,
               predicted_optimum=result.predicted_optimum,
               remaining_cost=result.remaining_cost, switches=result.switches,
               replans=len(result.plans))
    timing = dict(assignment_time=result.assignment_time, wall_time=result.wall_time,
                  worker=_worker_name())
    out = {'spec': spec, 'row': row, 'timing': timing}
    if spec.keep:
        model = scenario.models[scenario.agent_models[0]]
        out['series'] = dict(times=result.times, cumulative_cost=result.cumulative_cost,
                             agent_trajectories=result.agent_trajectories,
                             target_trajectories=result.target_trajectories,
                             position_indices=tuple(model.position_indices),
                             final_assignment=dict(result.final_assignment))
    return out


def run_batch(tasks) -> list:
    """:func:`run_task` of each task in turn: one Dask task carries a few short runs."""
    return [run_task(task) for task in tasks]


def point_label(point) -> str:
    return ', '.join(f'{name}={value:g}' for name, value in point)


def point_suffix(point) -> str:
    return ''.join(f'__{name}_{value:g}' for name, value in point)


def parse_grid(items) -> dict:
    """``['field=v1,v2', ...]`` → ``{field: [v1, v2], ...}`` (floats), in the given order.

    Raises ValueError naming the bad item: an unknown field (see
    :data:`GRID_FIELDS`), a field given twice, or a value that is not a finite number.
    """
    grid = {}
    for item in items or ():
        name, sep, values = str(item).partition('=')
        name = name.strip()
        if not sep or not name:
            raise ValueError(f'--grid {item!r}: expected FIELD=V1,V2,… with FIELD one of '
                             f'{list(GRID_FIELDS)}')
        if name not in GRID_FIELDS:
            raise ValueError(f'--grid {item!r}: unknown scenario field {name!r}; a grid '
                             f'sweeps one of {list(GRID_FIELDS)}')
        if name in grid:
            raise ValueError(f'--grid {item!r}: field {name!r} given twice')
        parsed = []
        for text in values.split(','):
            try:
                value = float(text)
            except ValueError:
                raise ValueError(f'--grid {item!r}: {name} value {text.strip()!r} is not a '
                                 'number') from None
            if not math.isfinite(value):
                raise ValueError(f'--grid {item!r}: {name} value {text.strip()!r} is not '
                                 'finite')
            if value in parsed:
                raise ValueError(f'--grid {item!r}: {name} value {value:g} given twice')
            parsed.append(value)
        grid[name] = parsed
    return grid


def grid_points(grid) -> list:
    """Every combination of the grid's values as a tuple of (field, value) pairs."""
    if not grid:
        return [()]
    if isinstance(grid, (list, tuple)):
        grid = parse_grid(grid)
    for name, values in grid.items():
        if name not in GRID_FIELDS:
            raise ValueError(f'grid: unknown scenario field {name!r}; a grid sweeps one of '
                             f'{list(GRID_FIELDS)}')
        if not values:
            raise ValueError(f'grid: {name} has no values')
    names = list(grid)
    return [tuple(zip(names, (float(v) for v in combo)))
            for combo in itertools.product(*(grid[name] for name in names))]


def check_point(point, models) -> None:
    """ScenarioError naming the grid point if one of the study's scenarios refuses it."""
    for model in models:
        try:
            builtin_scenario(model, 1, seed=0, **dict(point))
        except ScenarioError as err:
            raise ScenarioError(f'--grid {point_label(point)} is not a valid {model} '
                                f'scenario: {err}') from None


def study_specs(sizes, realizations: int, big: int, quad_realizations: int, mode: str,
                seed: int = 0, points=((),), mixed_realizations: int = 0,
                mixed_size: int = MIXED_SIZE) -> list:
    """The study's runs (before the trajectory examples), largest first, per grid point.

    ``mixed_realizations`` mixed ``mixed_size``-vs-``mixed_size`` swarms (seeds ``seed + r``)
    come with the all-quadcopter swarm of the same size and seeds (group ``mixed_ref``):
    the mixed swarm's arena is the quadcopter experiment's.
    """
    specs = []
    for point in points:
        for model, group in ((MIXED, 'mixed'), (QUAD, 'mixed_ref')):
            specs += [RunSpec(model, mixed_size, seed + r, p, mode, group,
                              r == 0 and model == MIXED, point)
                      for r in range(mixed_realizations) for p in POLICIES]
        for policy in POLICIES:
            if big:
                specs.append(RunSpec(DI, big, seed, policy, mode, 'big', True, point))
        specs += [RunSpec(QUAD, QUAD_SIZE, seed + r, p, mode, 'quad', r == 0, point)
                  for r in range(quad_realizations) for p in POLICIES]
    # Largest first, so that the slowest runs do not trail at the end.
    specs += [RunSpec(DI, n, seed + r, p, mode, grid=point)
              for n in sorted(sizes, reverse=True) for point in points
              for r in range(realizations) for p in POLICIES]
    return specs
