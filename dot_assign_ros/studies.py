# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

r"""The paper's Monte Carlo study on the reference simulator (``dot-assign study``).

For each size n, ``realizations`` seeded n-vs-n double-integrator scenarios
(seed = base seed + realization index) are run under the capability-aware
(``dyn``) and the distance-based (``emd``) policy, on the same scenario; plus
one large ``big``-vs-``big`` double-integrator run and ``quad_realizations``
5-vs-5 linearized-quadcopter runs. A ``grid`` of scenario fields (e.g.
``control_period``, ``capture_radius``) repeats all of it at every grid point.

Every run is an independent task (scenario, policy, mode) → result row, run
through ``dask.distributed``: by default on a ``LocalCluster`` of worker
processes on this machine (loopback only), or on an existing cluster given by
its scheduler address. The client builds the scenarios and ships them with the
tasks (workers need the package installed, no files); each worker process uses
one BLAS thread and runs no statistical profiler (:class:`StudyWorkerSetup`). A
worker that dies has its tasks re-run by Dask. Results do not depend on where a
task ran: the same seeds give the same ``results.csv``, bit for bit, sorted by
grid point, model, group, n, seed and policy.

How the policies are compared
-----------------------------
The paper compares the cost accumulated over the run. The headline number is
therefore the **EMD excess**

.. math::
    \mathrm{excess} = \frac{J_\mathrm{EMD} - J_\mathrm{Dyn}}{J_\mathrm{Dyn}},

with J the ``total_cost`` accrued over the run duration (5 s). It is also
reported with each run's ``remaining_cost`` (cost-to-go at the end) added,
``excess_to_go``, which charges a policy for work it left undone (negligible
here: by 5 s every agent has settled on its target). The abstract's "cost
reduction" is the same comparison seen from the EMD side,
``reduction = (J_EMD − J_Dyn) / J_EMD = 1 − J_Dyn / J_EMD``; an excess of
100 % is a 50 % reduction.

Outputs in ``out_dir``: ``results.csv`` (one row per run, no timings, so
that it is reproducible), ``timings.csv`` (the runs' wall and assignment times
and the worker that ran each), ``summary.json`` and the paper's figures as PNG
(see :data:`FIGURES`).
"""

from __future__ import annotations

import argparse
import csv
from dataclasses import dataclass
import itertools
import json
import logging
import math
import os
from pathlib import Path
import platform
import sys
import time
import uuid

from distributed import WorkerPlugin
import numpy as np
from threadpoolctl import threadpool_limits
from tqdm import tqdm

from .core.planning import MODES, POLICIES, Pricing
from .core.scenario import builtin_scenario, Scenario, ScenarioError
from .core.simulator import simulate

__all__ = ['RunSpec', 'StudyTask', 'run_task', 'run_batch', 'batches', 'run_study', 'summarize',
           'write_figures', 'parse_grid', 'main', 'CSV_FIELDS', 'TIMING_FIELDS', 'GRID_FIELDS',
           'FIGURES', 'QUAD_SIZE']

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
#: Figure key → file name pattern (``{big}``, ``{n}`` filled in).
FIGURES = {
    'big_cumulative_cost': 'di_{big}v{big}_cumulative_cost.png',
    'excess_histogram': 'di_excess_histogram.png',
    'switches': 'di_average_switches.png',
    'di_trajectories_3d': 'di_{n}v{n}_trajectories_3d.png',
    'di_trajectories_xy': 'di_{n}v{n}_trajectories_xy.png',
    'quad_cumulative_cost': 'quad_{q}v{q}_cumulative_cost.png',
    'quad_trajectories_3d': 'quad_{q}v{q}_trajectories_3d.png',
    'quad_trajectories_xy': 'quad_{q}v{q}_trajectories_xy.png',
    'mixed_excess_histogram': 'mixed_{x}v{x}_excess_histogram.png',
    'mixed_cumulative_cost': 'mixed_{x}v{x}_cumulative_cost.png',
}
LABEL = {'dyn': 'Dyn', 'emd': 'EMD'}


# ------------------------------------------------------------------ one run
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


def batches(tasks, workers: int, max_size: int = 8) -> list:
    """Split ``tasks`` (in order) into consecutive batches of decreasing size.

    A batch holds about 1/(4·workers) of the runs still left, between 1 and
    ``max_size``: early batches amortize the scheduler's per-task cost, the last
    ones are single runs so that no worker idles at the end while another finishes
    a long batch (guided self-scheduling).
    """
    tasks, out, start = list(tasks), [], 0
    while start < len(tasks):
        size = max(1, min(max_size, (len(tasks) - start) // (4 * max(workers, 1))))
        out.append(tasks[start:start + size])
        start += size
    return out


class StudyWorkerSetup(WorkerPlugin):
    """Every worker process of the cluster, present and future, set up to compute.

    * One BLAS thread: small linear algebra is ~10x slower with 2 BLAS threads when
      every core is busy.
    * No statistical profiler, and the event loop's health tick, system monitor and
      memory monitor every 1–2 s instead of 20, 500 and 100 ms: the profiler walks the
      task thread's stack every 10 ms, and each of these wake-ups takes the GIL from the
      task. With Dask's defaults the study's runs took 1.2–1.4x as long in a worker as
      in a plain process. They feed the dashboard's profile and plots, the
      blocked-loop warnings and the memory limits (a study sets none).

    The scheduler keeps the plugin and sets it up on workers that join (or restart) later.
    """

    name = 'dot-assign-study-worker'
    #: The worker's periodic callbacks slowed down (ms; Dask's defaults 20, 500 and 100).
    PERIODS_MS = {'tick': 1000.0, 'monitor': 2000.0, 'memory_monitor': 1000.0}

    def setup(self, worker):
        threadpool_limits(1)
        callbacks = getattr(worker, 'periodic_callbacks', {})
        for name in ('profile', 'profile-cycle'):
            if name in callbacks:
                callbacks[name].stop()
        for name, period in self.PERIODS_MS.items():
            if name in callbacks:
                callbacks[name].callback_time = period


class StudyCluster:
    """A dask.distributed client for a study, as a context manager.

    ``scheduler`` (``tcp://host:port``) uses that existing cluster; otherwise a
    ``LocalCluster`` of ``workers`` processes on 127.0.0.1 is started (and stopped
    on exit); ``workers`` = 1 runs the tasks in one thread of this process.
    """

    def __init__(self, workers: int = 1, scheduler: str | None = None,
                 connect_timeout: float = 30.0, start_timeout: float = 120.0):
        self.workers = workers
        self.scheduler = scheduler
        self.connect_timeout = connect_timeout
        self.start_timeout = start_timeout
        self.client = None
        self._cluster = None
        self._limits = None

    def __enter__(self):
        from distributed import Client, LocalCluster
        if self.scheduler:
            try:
                self.client = Client(self.scheduler, timeout=self.connect_timeout)
            except OSError as err:
                raise StudyError(f'cannot reach the Dask scheduler at {self.scheduler!r}: '
                                 f'{err}') from None
        else:
            # workers = 1: a worker thread in this process, BLAS limited for the run only;
            # else spawned worker processes (no inherited BLAS threads, ROS contexts or
            # locks). Everything, the scheduler's HTTP routes too, listens on loopback only.
            in_process = self.workers == 1
            if in_process:
                self._limits = threadpool_limits(1)
            # Started without workers and scaled up at once: the worker processes start
            # (about 3 s for two) while this process builds the study's tasks;
            # run() waits for the first of them.
            self._cluster = LocalCluster(
                n_workers=0, threads_per_worker=1, processes=not in_process,
                host='127.0.0.1', protocol='tcp://', dashboard_address=None,
                scheduler_kwargs={'dashboard_address': '127.0.0.1:0'},
                silence_logs=logging.ERROR)
            self._cluster.scale(self.workers)
            self.client = Client(self._cluster)
        if self._limits is None:
            self.client.register_plugin(StudyWorkerSetup(), name=StudyWorkerSetup.name)
        return self

    def __exit__(self, *exc):
        if self.client is not None:
            self.client.close()
        if self._cluster is not None:
            self._cluster.close()
        if self._limits is not None:
            self._limits.restore_original_limits()
        return False

    @property
    def description(self) -> str:
        if self.scheduler:
            return f'scheduler {self.scheduler}'
        return f'LocalCluster of {self.workers} worker{"s" * (self.workers > 1)}'

    def worker_count(self) -> int:
        """Workers connected now."""
        return len(self.client.scheduler_info(n_workers=-1)['workers'])

    def _wait_for_a_worker(self) -> None:
        """A LocalCluster's workers may still be starting: wait for one.

        A worker that cannot start is an error here, not a study that never ends; an
        existing cluster may get its workers later (adaptive), so it is not waited on.
        """
        if self._cluster is None:
            return
        try:
            self.client.wait_for_workers(1, timeout=self.start_timeout)
        except TimeoutError:
            raise StudyError(f'no worker of the LocalCluster started in '
                             f'{self.start_timeout:g} s') from None

    def run(self, specs, progress: bool = False, desc: str = 'study') -> list:
        """Outputs of :func:`run_task` for every :class:`RunSpec`, in completion order.

        Each batch's scenarios are built here and shipped with it, batch by batch, so
        that the workers start on the first while the rest are built.
        """
        from distributed import as_completed
        prefix = f'dot-assign-study-{uuid.uuid4().hex[:8]}'
        specs = list(specs)
        workers = self.workers if self._cluster is not None else max(1, self.worker_count())
        # Submitted in order; the scheduler runs earlier submissions first.
        futures = [self.client.submit(run_batch, [StudyTask(s, s.scenario()) for s in batch],
                                      key=f'{prefix}-{index}', pure=False)
                   for index, batch in enumerate(batches(specs, workers))]
        self._wait_for_a_worker()
        outputs = []
        try:
            with tqdm(total=len(specs), desc=desc, unit='run', disable=not progress,
                      dynamic_ncols=True) as bar:
                for future in as_completed(futures):
                    done = future.result()
                    outputs += done
                    future.release()
                    bar.update(len(done))
        finally:
            self.client.cancel(futures)
        return outputs


class StudyError(RuntimeError):
    """A study that cannot run (e.g. no scheduler at the given address)."""


# ------------------------------------------------------------------ statistics
def _stats(values) -> dict:
    values = np.asarray(values, dtype=float)
    return {'mean': float(values.mean()), 'median': float(np.median(values)),
            'std': float(values.std(ddof=1)) if values.size > 1 else 0.0,
            'min': float(values.min()), 'max': float(values.max())}


def _pairs(rows, model: str, n: int) -> list:
    """(dyn row, emd row) per seed, in seed order."""
    by_seed = {}
    for row in rows:
        if row['model'] == model and row['n'] == n:
            by_seed.setdefault(row['seed'], {})[row['policy']] = row
    return [(p['dyn'], p['emd']) for _, p in sorted(by_seed.items())
            if 'dyn' in p and 'emd' in p]


def _comparison(dyn: dict, emd: dict) -> dict:
    j_dyn, j_emd = dyn['total_cost'], emd['total_cost']
    g_dyn = j_dyn + dyn['remaining_cost']
    g_emd = j_emd + emd['remaining_cost']
    return {'excess': (j_emd - j_dyn) / j_dyn, 'excess_to_go': (g_emd - g_dyn) / g_dyn,
            'reduction': (j_emd - j_dyn) / j_emd, 'ratio': j_emd / j_dyn}


def _group_summary(pairs) -> dict:
    comparisons = [_comparison(d, e) for d, e in pairs]

    def pct(key):
        return {k: 100.0 * v for k, v in _stats([c[key] for c in comparisons]).items()}

    return {
        'runs': len(pairs),
        'seeds': [d['seed'] for d, _ in pairs],
        'excess_pct': pct('excess'),
        'excess_to_go_pct': pct('excess_to_go'),
        'reduction_pct': pct('reduction'),
        'emd_over_dyn': _stats([c['ratio'] for c in comparisons]),
        'emd_switches': _stats([e['switches'] for _, e in pairs]),
        'dyn_switches': _stats([d['switches'] for d, _ in pairs]),
        'emd_replans': _stats([e['replans'] for _, e in pairs]),
        'assignment_time_s': {'dyn': _stats([d['assignment_time'] for d, _ in pairs]),
                              'emd': _stats([e['assignment_time'] for _, e in pairs])},
        'dyn_optimality_gap': _stats([(d['total_cost'] + d['remaining_cost'])
                                      / d['predicted_optimum'] - 1.0 for d, _ in pairs]),
    }


def _single(pair) -> dict:
    dyn, emd = pair
    out = {'seed': dyn['seed'], 'predicted_optimum': dyn['predicted_optimum'],
           'dyn_total_cost': dyn['total_cost'], 'emd_total_cost': emd['total_cost'],
           'dyn_remaining_cost': dyn['remaining_cost'],
           'emd_remaining_cost': emd['remaining_cost']}
    comparison = _comparison(dyn, emd)
    out.update(excess_pct=100 * comparison['excess'],
               excess_to_go_pct=100 * comparison['excess_to_go'],
               reduction_pct=100 * comparison['reduction'], emd_over_dyn=comparison['ratio'],
               emd_switches=emd['switches'], emd_replans=emd['replans'],
               dyn_assignment_time_s=dyn['assignment_time'],
               emd_assignment_time_s=emd['assignment_time'],
               dyn_wall_time_s=dyn['wall_time'], emd_wall_time_s=emd['wall_time'])
    return out


def _point_summary(rows, sizes, big: int, quad_realizations: int, mixed_size: int = 0) -> dict:
    def group(name):
        return [r for r in rows if r['_group'] == name]

    summary = {'double_integrator': {}, 'big': None, 'quadcopter': None}
    if mixed_size:
        # The mixed swarm and, on the same seeds and arena, the all-quadcopter swarm.
        summary['mixed'] = dict(n=mixed_size, **_group_summary(
            _pairs(group('mixed'), MIXED, mixed_size)))
        summary['mixed_reference'] = dict(n=mixed_size, model=QUAD, **_group_summary(
            _pairs(group('mixed_ref'), QUAD, mixed_size)))
    for n in sizes:
        summary['double_integrator'][str(n)] = _group_summary(_pairs(group('mc'), DI, n))
    pairs = _pairs(group('big'), DI, big) if big else []
    if pairs:
        summary['big'] = dict(n=big, **_single(pairs[0]))
    pairs = _pairs(group('quad'), QUAD, QUAD_SIZE) if quad_realizations else []
    if pairs:
        summary['quadcopter'] = dict(n=QUAD_SIZE, **_group_summary(pairs),
                                     runs_detail=[_single(p) for p in pairs])
    return summary


def summarize(rows, sizes, big: int, quad_realizations: int, points=((),),
              mixed_size: int = 0) -> dict:
    """Per-size statistics of the Monte Carlo, the big run and the quadcopter runs.

    ``rows`` are result rows (with timings) with a ``_group`` key (``'mc'``,
    ``'big'`` or ``'quad'``) and a ``_point`` key (the grid point, ``()`` without a
    grid). Without a grid the statistics are the summary's top level; with one they
    are listed per point under ``grid.points``, each with its ``values``. With
    ``mixed_size``, the ``'mixed'`` and ``'mixed_ref'`` groups are summarized too.
    """
    points = [tuple(p) for p in points]
    if points == [()]:
        return _point_summary(rows, sizes, big, quad_realizations, mixed_size)
    fields = [name for name, _ in points[0]]
    return {'grid': {'fields': fields, 'points': [
        dict(values=dict(point), **_point_summary([r for r in rows if r['_point'] == point],
                                                  sizes, big, quad_realizations, mixed_size))
        for point in points]}}


def point_summaries(summary: dict) -> list:
    """(grid point label, that point's statistics) for every point ('' without a grid)."""
    if 'grid' not in summary:
        return [('', summary)]
    return [(_point_label(tuple(p['values'].items())), p) for p in summary['grid']['points']]


def _point_label(point) -> str:
    return ', '.join(f'{name}={value:g}' for name, value in point)


def _point_suffix(point) -> str:
    return ''.join(f'__{name}_{value:g}' for name, value in point)


# ------------------------------------------------------------------ figures
def _collect(outputs):
    """Rows (with timings, ``_group`` and ``_point``) and kept series.

    Series are keyed by grid point, group and policy (Dyn first).
    """
    rows, kept = [], {}
    for out in outputs:
        spec = out['spec']
        rows.append(dict(out['row'], **out.get('timing', {}), _group=spec.group,
                         _point=spec.grid))
        if 'series' in out:
            kept.setdefault(spec.grid, {}).setdefault(spec.group, {})[spec.policy] = dict(
                out['series'], predicted_optimum=out['row']['predicted_optimum'],
                seed=spec.seed)
    # Results arrive in completion order; figures always show Dyn first.
    kept = {point: {group: {p: series[p] for p in LABEL if p in series}
                    for group, series in groups.items()}
            for point, groups in kept.items()}
    return rows, kept


def _median_seed(pairs) -> int:
    """Seed of the realization whose excess is the (lower) median: a typical run."""
    order = sorted(pairs, key=lambda p: _comparison(*p)['excess'])
    return order[(len(order) - 1) // 2][0]['seed']


def _panels(series_by_policy):
    return ({LABEL[p]: (s['agent_trajectories'], s['target_trajectories'])
             for p, s in series_by_policy.items()},
            {LABEL[p]: s['final_assignment'] for p, s in series_by_policy.items()})


def write_figures(out_dir: Path, kept: dict, summary: dict, sizes, dpi: int = 100,
                  pairs: dict | None = None) -> dict:
    """Render the study's PNG figures; returns figure key → file name.

    ``kept`` is grid point → group → policy → series (see :func:`_collect`),
    ``pairs`` grid point → n → (dyn row, emd row) pairs of the Monte Carlo (and
    (grid point, ``'mixed'`` or ``'mixed_ref'``) → pairs of the mixed study). With a
    grid, the excess histogram and the switches figure show every point side by
    side, and the single-run figures are drawn per point (key ``name[point]``, the
    point appended to the file name).
    """
    # Imported here so that workers, which only simulate, skip matplotlib.
    from . import figures
    written = {}
    points = [tuple(p) for p in kept] if kept else [()]
    if 'grid' in summary:
        points = [tuple(p['values'].items()) for p in summary['grid']['points']]
    by_point = dict(zip(points, (s for _, s in point_summaries(summary))))
    pairs = pairs or {}

    def save(key, fig, point=(), **names):
        name = FIGURES[key].format(**names)
        if point:
            name = name[:-len('.png')] + _point_suffix(point) + '.png'
            key = f'{key}[{_point_label(point)}]'
        figures.save_figure(fig, out_dir / name, dpi=dpi)
        written[key] = name

    def cumulative(series_by_policy, title):
        series = {LABEL[p]: (s['times'], s['cumulative_cost'])
                  for p, s in series_by_policy.items()}
        optimum = next(iter(series_by_policy.values()))['predicted_optimum']
        return figures.cumulative_cost_figure(series, optimum, normalize=True, title=title)

    def titled(text, point):
        return f'{text} ({_point_label(point)})' if point else text

    sizes = [int(n) for n in sizes]
    if sizes and all(s['double_integrator'] for s in by_point.values()):
        excess, switches, spread = {}, {}, {}
        for point in points:
            label = _point_label(point)
            for n in sizes:
                name = f'{n}v{n}, {label}' if point else n
                excess[name] = [100 * _comparison(*p)['excess']
                                for p in pairs.get(point, {}).get(n, [])]
            mc = by_point[point]['double_integrator']
            switches[label] = [mc[str(n)]['emd_switches']['mean'] for n in sizes]
            spread[label] = [mc[str(n)]['emd_switches']['std'] for n in sizes]
        runs = by_point[points[0]]['double_integrator'][str(sizes[0])]['runs']
        save('excess_histogram', figures.excess_histogram_figure(
            excess, title=f'EMD excess cost, {runs} realizations per size'))
        if points == [()]:
            switches, spread = switches[''], spread['']
        save('switches', figures.switches_figure(sizes, switches, spread,
                                                 title='EMD assignment switches'))
    for point in points:
        mixed = by_point[point].get('mixed')
        if mixed and mixed['runs']:
            x = mixed['n']
            excess = {f'mixed {x}v{x}': [100 * _comparison(*p)['excess']
                                         for p in pairs.get((point, 'mixed'), [])],
                      f'quad {x}v{x} (same arena)': [
                          100 * _comparison(*p)['excess']
                          for p in pairs.get((point, 'mixed_ref'), [])]}
            if x in sizes:
                excess[f'DI {x}v{x}'] = [100 * _comparison(*p)['excess']
                                         for p in pairs.get(point, {}).get(x, [])]
            save('mixed_excess_histogram', figures.excess_histogram_figure(
                excess, title=titled(f'EMD excess cost, {mixed["runs"]} realizations', point)),
                point, x=x)
            series = kept.get(point, {}).get('mixed')
            if series:
                seed = next(iter(series.values()))['seed']
                save('mixed_cumulative_cost', cumulative(series, titled(
                    f'Mixed swarm (quadcopters + double integrators), {x} vs {x} '
                    f'(seed {seed})', point)), point, x=x)
    for point in points:
        groups = kept.get(point, {})
        if 'big' in groups and by_point[point]['big']:
            n = by_point[point]['big']['n']
            save('big_cumulative_cost', cumulative(
                groups['big'], titled(f'Double integrators, {n} agents vs {n} targets', point)),
                point, big=n)
        for key, model_tag, group in (('di', 'Double integrators', 'di_traj'),
                                      ('quad', 'Linearized quadcopters', 'quad')):
            if group not in groups:
                continue
            series_by_policy = groups[group]
            any_series = next(iter(series_by_policy.values()))
            n = any_series['cumulative_cost'].shape[1]
            seed = any_series['seed']
            panels, assignments = _panels(series_by_policy)
            positions = any_series['position_indices']
            for projection in ('3d', 'xy'):
                where = '' if projection == '3d' else ', X–Y projection'
                fig = figures.trajectory_comparison_figure(
                    panels, positions, projection, assignments,
                    title=titled(f'{model_tag}, {n} vs {n} (seed {seed}){where}', point))
                save(f'{key}_trajectories_{projection}', fig, point, n=n, q=n)
            if key == 'quad':
                save('quad_cumulative_cost', cumulative(
                    series_by_policy,
                    titled(f'Linearized quadcopters, {n} vs {n} (seed {seed})', point)),
                    point, q=n)
    return written


# ------------------------------------------------------------------ the grid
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


def _grid_points(grid) -> list:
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


def _check_point(point, models) -> None:
    """ScenarioError naming the grid point if one of the study's scenarios refuses it."""
    for model in models:
        try:
            builtin_scenario(model, 1, seed=0, **dict(point))
        except ScenarioError as err:
            raise ScenarioError(f'--grid {_point_label(point)} is not a valid {model} '
                                f'scenario: {err}') from None


# ------------------------------------------------------------------ the study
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


def _row_order(row):
    return (row['_point'], row['model'], row['_group'] != 'big', row['n'], row['seed'],
            row['policy'])


def run_study(sizes=(5, 10, 20), realizations: int = 100, big: int = 100,
              quad_realizations: int = 1, mode: str = 'continuous', workers: int | None = None,
              out_dir='results/study', seed: int = 0, progress: bool = True,
              dpi: int = 100, scheduler: str | None = None, grid=None,
              figures: bool = True, mixed_realizations: int = 0,
              mixed_size: int = MIXED_SIZE) -> dict:
    """Run the Monte Carlo study and write ``results.csv``, ``summary.json`` and figures.

    Parameters
    ----------
    sizes : sequence of int
        Double-integrator system sizes n (n agents vs n targets).
    realizations : int
        Seeded scenarios per size; realization r uses seed ``seed + r``.
    big : int
        Size of the single large double-integrator run (seed ``seed``); 0 skips it.
    quad_realizations : int
        Number of 5-vs-5 quadcopter runs (seeds ``seed + r``); 0 skips them.
    mode : {'continuous', 'digital'}
        ``continuous``: RK45 on the continuous LQT policy (the paper);
        ``digital``: zero-order-hold controllers at the control period.
    workers : int, optional
        Worker processes of the LocalCluster (default ``os.cpu_count()``); 1 runs the
        tasks in a thread of this process. Ignored with ``scheduler``.
    out_dir : path
    seed : int
        Base seed.
    progress : bool
        Show a tqdm progress bar on stderr.
    scheduler : str, optional
        Address (``tcp://host:port``) of an existing Dask scheduler to run the tasks
        on instead of a LocalCluster.
    grid : mapping of str → sequence of float, or list of ``'field=v1,v2'``, optional
        Scenario fields (:data:`GRID_FIELDS`) to sweep: the whole study runs at every
        combination of values, with the same seeds.
    figures : bool
        Render the figures (False: no figures, no trajectory-example runs).
    mixed_realizations : int
        Seeded mixed swarms (``builtin_scenario('mixed')``: quadcopters and double
        integrators on both sides) of ``mixed_size`` vs ``mixed_size``, each with the
        all-quadcopter swarm of the same seed as reference; 0 skips them.
    mixed_size : int

    Returns
    -------
    dict
        The content of ``summary.json``.
    """
    sizes = [int(n) for n in sizes]
    if mode not in MODES:
        raise ValueError(f'mode must be one of {MODES}, got {mode!r}')
    if any(n < 1 for n in sizes) or realizations < (1 if sizes else 0):
        raise ValueError(f'sizes must be ≥ 1 and realizations ≥ 1, got {sizes}, '
                         f'{realizations}')
    if big < 0 or quad_realizations < 0 or mixed_realizations < 0 or mixed_size < 1:
        raise ValueError('big, quad_realizations and mixed_realizations must be ≥ 0, '
                         'mixed_size ≥ 1')
    mixed_size = int(mixed_size) if mixed_realizations else 0
    points = _grid_points(grid)
    models = (([DI] if sizes or big else []) + ([QUAD] if quad_realizations else [])
              + ([MIXED] if mixed_realizations else []))
    for point in points:
        _check_point(point, models)
    workers = int(workers or os.cpu_count() or 1)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()

    specs = study_specs(sizes, realizations, big, quad_realizations, mode, seed, points,
                        mixed_realizations, mixed_size or MIXED_SIZE)
    with StudyCluster(workers, scheduler) as cluster:
        outputs = cluster.run(specs, progress, f'study ({mode})')
        cluster_workers = cluster.worker_count()
        rows, kept = _collect(outputs)
        rows.sort(key=_row_order)
        pairs = {point: {n: _pairs([r for r in rows if r['_group'] == 'mc'
                                    and r['_point'] == point], DI, n) for n in sizes}
                 for point in points}
        for point in points:
            for group, model in (('mixed', MIXED), ('mixed_ref', QUAD)):
                pairs[(point, group)] = _pairs(
                    [r for r in rows if r['_group'] == group and r['_point'] == point],
                    model, mixed_size)
        # A typical double-integrator example for the trajectory figures: the
        # median-excess realization of the paper's 5 vs 5 (or of the smallest size run).
        examples = {}
        if sizes and figures:
            traj_n = TRAJECTORY_SIZE if TRAJECTORY_SIZE in sizes else min(sizes)
            examples = {point: _median_seed(pairs[point][traj_n]) for point in points}
            traj_specs = [RunSpec(DI, traj_n, examples[point], p, mode, 'di_traj', True,
                                  point) for point in points for p in POLICIES]
            _, traj = _collect(cluster.run(traj_specs))
            for point, groups in traj.items():
                kept.setdefault(point, {}).update(groups)
    run_time = time.perf_counter() - start

    fields = [name for name, _ in points[0]]
    key_fields = list(CSV_FIELDS[:4]) + fields
    with open(out_dir / 'results.csv', 'w', newline='') as stream:
        writer = csv.DictWriter(stream, fieldnames=key_fields + list(CSV_FIELDS[4:]),
                                extrasaction='ignore')
        writer.writeheader()
        writer.writerows(rows)
    with open(out_dir / 'timings.csv', 'w', newline='') as stream:
        writer = csv.DictWriter(stream, fieldnames=key_fields + list(TIMING_FIELDS),
                                extrasaction='ignore')
        writer.writeheader()
        writer.writerows(rows)

    summary = summarize(rows, sizes, big, quad_realizations, points, mixed_size)
    summary['config'] = {
        'sizes': sizes, 'realizations': realizations, 'big': big,
        'quad_realizations': quad_realizations, 'quad_size': QUAD_SIZE, 'mode': mode,
        'mixed_realizations': mixed_realizations, 'mixed_size': mixed_size,
        'seed': seed, 'policies': list(POLICIES),
        'grid': {name: sorted({v for p in points for n, v in p if n == name})
                 for name in fields},
        'cluster': 'scheduler' if scheduler else 'LocalCluster',
        'scheduler': scheduler, 'workers': cluster_workers,
        'tasks': len(specs) + len(points) * len(POLICIES) * bool(examples),
        'scenario': _scenario_settings(mode),
        'python': platform.python_version(),
        'numpy': np.__version__,
    }
    summary['definitions'] = {
        'excess': '(EMD − Dyn) / Dyn of total_cost: the cost accrued over the run duration',
        'excess_to_go': "as excess, with each run's remaining_cost (cost-to-go at the end) "
                        'added',
        'reduction': "(EMD − Dyn) / EMD = 1 − Dyn / EMD of total_cost (the abstract's "
                     '"cost reduction"); excess 100 % = reduction 50 %',
        'emd_over_dyn': 'EMD total_cost / Dyn total_cost (the quadcopter\'s "1.7 times")',
        'dyn_optimality_gap': '(Dyn total_cost + remaining_cost) / predicted_optimum − 1',
        'trajectory_example': 'the realization with the median excess among the '
                              f'{TRAJECTORY_SIZE}v{TRAJECTORY_SIZE} runs',
    }
    for (_, point_summary), point in zip(point_summaries(summary), points):
        if point in examples:
            point_summary['trajectory_example'] = {'n': traj_n, 'seed': examples[point]}
    summary['figures'] = (write_figures(out_dir, kept, summary, sizes, dpi=dpi, pairs=pairs)
                          if figures else {})
    summary['wall_time_s'] = run_time
    summary['wall_time_with_figures_s'] = time.perf_counter() - start
    with open(out_dir / 'summary.json', 'w') as stream:
        json.dump(summary, stream, indent=2)
    return summary


def _scenario_settings(mode: str) -> dict:
    settings = {}
    for model in (DI, QUAD, MIXED):
        scenario = builtin_scenario(model, 1, seed=0)
        settings[model] = {'duration_s': scenario.duration,
                           'control_period_s': scenario.control_period,
                           'replan_period_s': scenario.replan_period,
                           'emd_exponent': scenario.emd_exponent,
                           'integration': 'RK45 (rtol 1e-10)' if mode == 'continuous'
                           else 'exact ZOH'}
    return settings


def format_table(summary: dict) -> str:
    """The headline numbers as a markdown table (a grid column when there is a grid)."""
    grid = 'grid' in summary
    lines = [('| grid ' if grid else '') + '| system | runs | excess mean % | '
             'excess median % | excess std % | reduction mean % | EMD/Dyn mean | '
             'EMD switches mean |',
             ('|---' if grid else '') + '|---|---|---|---|---|---|---|---|']

    for label, point in point_summaries(summary):
        first = f'| {label} ' if grid else ''

        def line(name, group):
            lines.append(f'{first}| {name} | {group["runs"]} | '
                         f'{group["excess_pct"]["mean"]:.1f} | '
                         f'{group["excess_pct"]["median"]:.1f} | '
                         f'{group["excess_pct"]["std"]:.1f} '
                         f'| {group["reduction_pct"]["mean"]:.1f} | '
                         f'{group["emd_over_dyn"]["mean"]:.3f} | '
                         f'{group["emd_switches"]["mean"]:.1f} |')

        for n, group in point['double_integrator'].items():
            line(f'DI {n}v{n}', group)
        big = point.get('big')
        if big:
            lines.append(f'{first}| DI {big["n"]}v{big["n"]} (seed {big["seed"]}) | 1 | '
                         f'{big["excess_pct"]:.1f} | – | – | {big["reduction_pct"]:.1f} | '
                         f'{big["emd_over_dyn"]:.3f} | {big["emd_switches"]} |')
        quad = point.get('quadcopter')
        if quad:
            line(f'quad {quad["n"]}v{quad["n"]}', quad)
        mixed, reference = point.get('mixed'), point.get('mixed_reference')
        if mixed and mixed['runs']:
            line(f'mixed {mixed["n"]}v{mixed["n"]}', mixed)
        if reference and reference['runs']:
            line(f'quad {reference["n"]}v{reference["n"]} (mixed arena, same seeds)',
                 reference)
    return '\n'.join(lines)


# ------------------------------------------------------------------ command line
def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f'must be ≥ 1, got {value}')
    return value


def _nonnegative(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f'must be ≥ 0, got {value}')
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='dot-assign study',
        description='Monte Carlo of capability-aware (Dyn) vs distance-based (EMD) '
                    "assignment on the reference simulator (the paper's simulation study), "
                    'run on a Dask cluster (by default a LocalCluster on this machine).')
    parser.add_argument('--sizes', type=_positive, nargs='+', default=[5, 10, 20],
                        help='double-integrator sizes n (n vs n) (default: 5 10 20)')
    parser.add_argument('--realizations', type=_positive, default=100,
                        help='seeded realizations per size (default: 100)')
    parser.add_argument('--big', type=_nonnegative, default=100,
                        help='size of the single large DI run, 0 to skip (default: 100)')
    parser.add_argument('--quad', type=_nonnegative, default=1,
                        help=f'number of {QUAD_SIZE}v{QUAD_SIZE} quadcopter runs (default: 1)')
    parser.add_argument('--mixed', type=_nonnegative, default=0,
                        help='seeded mixed swarms (quadcopters + double integrators on both '
                             'sides), each with the all-quadcopter swarm of its seed; '
                             '0 to skip (default: 0)')
    parser.add_argument('--mixed-size', type=_positive, default=MIXED_SIZE,
                        help=f'size n of the mixed swarms, n vs n (default: {MIXED_SIZE})')
    parser.add_argument('--mode', choices=MODES, default='continuous',
                        help='continuous: RK45 (the paper); digital: ZOH at the control '
                             'period (default: continuous)')
    parser.add_argument('--grid', action='append', metavar='FIELD=V1,V2,…', default=[],
                        help='sweep a scenario field over values; repeat for a product grid '
                             f'(fields: {", ".join(GRID_FIELDS)})')
    parser.add_argument('--workers', type=_positive, default=None,
                        help='LocalCluster worker processes (default: all cores)')
    parser.add_argument('--scheduler', metavar='tcp://HOST:PORT',
                        help='run on this existing Dask scheduler instead of a LocalCluster '
                             '(default: $DASK_SCHEDULER_ADDRESS if set)')
    parser.add_argument('--out', default='results/study', help='output directory')
    parser.add_argument('--seed', type=int, default=0, help='base seed (default: 0)')
    parser.add_argument('--dpi', type=_positive, default=100, help='PNG resolution')
    parser.add_argument('--no-figures', action='store_true',
                        help='write results.csv, timings.csv and summary.json only')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    safety = parser.add_argument_group(
        'safety study', 'with --safety, the lab-arena safety study instead '
        '(dot_assign_ros.safety_study): --sizes, --realizations (seeds), --seed, --workers '
        '(default 1) and --out apply')
    safety.add_argument('--safety', action='store_true',
                        help='run the safety study: n double integrators in 4 × 4 × 2 m, dyn '
                             'and emd, without and with the safety filter')
    safety.add_argument('--safety-radius', type=float, default=0.3,
                        help='r, m (default: %(default)s)')
    safety.add_argument('--barrier-gains', type=float, nargs=2, default=[40.0, 40.0],
                        metavar=('ALPHA1', 'ALPHA2'), help='1/s (default: %(default)s)')
    return parser


def _safety_main(parser, args) -> int:
    from .core.safety import SafetyError
    from .safety_study import format_safety_table, run_safety_study
    try:
        summary = run_safety_study(sizes=args.sizes, seeds=args.realizations,
                                   radius=args.safety_radius, gains=args.barrier_gains,
                                   workers=args.workers or 1, out_dir=args.out,
                                   base_seed=args.seed)
    except (ValueError, SafetyError, ScenarioError) as err:
        print(f'{parser.prog}: error: {err}', file=sys.stderr)
        return 2
    print(format_safety_table(summary))
    print(f'\nr = {args.safety_radius} m, gains {args.barrier_gains}, '
          f'{summary["wall_time_s"]:.1f} s; wrote {args.out}/safety_results.csv and '
          'safety_summary.json')
    return 0


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        grid = parse_grid(args.grid)
    except ValueError as err:
        parser.error(str(err))
    if args.safety:
        return _safety_main(parser, args)
    import dask
    scheduler = args.scheduler or dask.config.get('scheduler-address', None)
    try:
        summary = run_study(sizes=args.sizes, realizations=args.realizations, big=args.big,
                            quad_realizations=args.quad, mode=args.mode,
                            workers=args.workers, out_dir=args.out, seed=args.seed,
                            progress=not args.no_progress, dpi=args.dpi,
                            scheduler=scheduler, grid=grid, figures=not args.no_figures,
                            mixed_realizations=args.mixed, mixed_size=args.mixed_size)
    except (ValueError, StudyError) as err:
        print(f'{parser.prog}: error: {err}', file=sys.stderr)
        return 2
    print(format_table(summary))
    config = summary['config']
    where = (f'scheduler {config["scheduler"]}' if config['scheduler']
             else 'LocalCluster')
    workers = f'{config["workers"]} worker' + 's' * (config['workers'] != 1)
    print(f'\n{config["mode"]} mode, {config["tasks"]} tasks on {where} ({workers}), '
          f'{summary["wall_time_s"]:.1f} s simulation, '
          f'{summary["wall_time_with_figures_s"]:.1f} s total; wrote {args.out}/results.csv, '
          f'timings.csv, summary.json and {len(summary["figures"])} figures')
    return 0


if __name__ == '__main__':
    # Call the importable module's main, not this __main__ copy's, so that what the
    # workers unpickle (run_task, StudyTask) resolves to dot_assign_ros.studies.
    from dot_assign_ros.studies import main as _main
    sys.exit(_main())
