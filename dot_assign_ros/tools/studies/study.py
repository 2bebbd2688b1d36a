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

import csv
import json
import os
from pathlib import Path
import platform
import time

import numpy as np

from .cluster import StudyCluster
from .figures import collect, median_seed, write_figures
from .spec import (check_point, CSV_FIELDS, DI, grid_points, MIXED, MIXED_SIZE, QUAD, QUAD_SIZE,
                   RunSpec, study_specs, TIMING_FIELDS, TRAJECTORY_SIZE)
from .stats import point_summaries, policy_pairs, summarize
from ...core.planning import MODES, POLICIES
from ...core.scenario_builtins import builtin_scenario

__all__ = ['run_study']


def row_order(row):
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
    points = grid_points(grid)
    models = (([DI] if sizes or big else []) + ([QUAD] if quad_realizations else [])
              + ([MIXED] if mixed_realizations else []))
    for point in points:
        check_point(point, models)
    workers = int(workers or os.cpu_count() or 1)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()

    specs = study_specs(sizes, realizations, big, quad_realizations, mode, seed, points,
                        mixed_realizations, mixed_size or MIXED_SIZE)
    with StudyCluster(workers, scheduler) as cluster:
        outputs = cluster.run(specs, progress, f'study ({mode})')
        cluster_workers = cluster.worker_count()
        rows, kept = collect(outputs)
        rows.sort(key=row_order)
        pairs = {point: {n: policy_pairs([r for r in rows if r['_group'] == 'mc'
                                          and r['_point'] == point], DI, n) for n in sizes}
                 for point in points}
        for point in points:
            for group, model in (('mixed', MIXED), ('mixed_ref', QUAD)):
                pairs[(point, group)] = policy_pairs(
                    [r for r in rows if r['_group'] == group and r['_point'] == point],
                    model, mixed_size)
        # A typical double-integrator example for the trajectory figures: the
        # median-excess realization of the paper's 5 vs 5 (or of the smallest size run).
        examples = {}
        if sizes and figures:
            traj_n = TRAJECTORY_SIZE if TRAJECTORY_SIZE in sizes else min(sizes)
            examples = {point: median_seed(pairs[point][traj_n]) for point in points}
            traj_specs = [RunSpec(DI, traj_n, examples[point], p, mode, 'di_traj', True,
                                  point) for point in points for p in POLICIES]
            _, traj = collect(cluster.run(traj_specs))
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
