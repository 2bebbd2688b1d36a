# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

r"""The lab-arena safety study (``dot-assign study --safety``).

For each size n and seed, one lab arena (:func:`~dot_assign_ros.core.scenario.lab_arena`:
n double integrators at rest in 4 × 4 × 2 m, starts ≥ 0.5 m and goals ≥ 0.8 m apart) is run
on the reference simulator under ``dyn`` and ``emd``, each without and with the safety
filter at ``safety_radius`` r. Per run: the exact total cost, the closest approach, the
violations of r, the commands the filter changed and its infeasible QPs.

Summary per n (``summary.json``, the printed table):

* runs with a violation and the closest approach (median, worst), without and with the
  filter;
* the cost of safety, per run and policy: overhead = J_filtered / J_unfiltered − 1
  (median, p90, worst);
* infeasible QPs (agent-steps, and runs with any);
* dyn against emd: the EMD excess (J_EMD − J_Dyn) / J_Dyn (median), without and with the
  filter — whether the capability-aware plan keeps its advantage when agents give way.

Runs go to a process pool (one BLAS thread each); rows are sorted, so the same seeds give
the same ``safety_results.csv``.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
import csv
import json
import math
from pathlib import Path
import time

import numpy as np

__all__ = ['SAFETY_FIELDS', 'safety_row', 'run_safety_study', 'summarize_safety',
           'format_safety_table']

#: Columns of ``safety_results.csv``.
SAFETY_FIELDS = ('n', 'seed', 'policy', 'filter', 'total_cost', 'remaining_cost',
                 'min_separation', 'violations', 'filtered_commands', 'infeasible_commands')


def safety_row(task) -> list:
    """The rows (one per policy × filter) of one (n, seed, radius, gains) arena."""
    from threadpoolctl import threadpool_limits
    from ...core.scenario_builtins import lab_arena
    from ...core.simulator import simulate
    n, seed, radius, gains = task
    scenario = lab_arena(n, seed=seed, safety_radius=radius)
    rows = []
    with threadpool_limits(1):
        for policy in ('dyn', 'emd'):
            for filtered in (False, True):
                result = simulate(scenario, policy, safety_filter=filtered,
                                  barrier_gains=tuple(gains))
                rows.append(dict(n=n, seed=seed, policy=policy, filter=int(filtered),
                                 total_cost=result.total_cost,
                                 remaining_cost=result.remaining_cost,
                                 min_separation=result.separation.min_separation,
                                 violations=result.separation.violations,
                                 filtered_commands=result.filtered_commands,
                                 infeasible_commands=result.infeasible_commands))
    return rows


def _stats(values) -> dict:
    values = np.asarray(values, dtype=float)
    if not len(values):
        return {'median': math.nan, 'p90': math.nan, 'worst': math.nan}
    return {'median': float(np.median(values)), 'p90': float(np.percentile(values, 90)),
            'worst': float(values.max())}


def summarize_safety(rows, radius: float) -> dict:
    """The per-n summary of the module docstring."""
    out = {}
    for n in sorted({r['n'] for r in rows}):
        mine = [r for r in rows if r['n'] == n]
        key = {(r['seed'], r['policy'], r['filter']): r for r in mine}
        seeds = sorted({r['seed'] for r in mine})
        entry = {'seeds': len(seeds)}
        for label, flag in (('without_filter', 0), ('with_filter', 1)):
            dyn = [key[s, 'dyn', flag] for s in seeds]
            emd = [key[s, 'emd', flag] for s in seeds]
            both = dyn + emd
            entry[label] = {
                'runs_with_violation': sum(r['violations'] > 0 for r in both),
                'runs': len(both),
                'violations': sum(r['violations'] for r in both),
                'min_separation_median': float(np.median([r['min_separation'] for r in both])),
                'min_separation_worst': float(min(r['min_separation'] for r in both)),
                'emd_excess_median': float(np.median(
                    [(e['total_cost'] - d['total_cost']) / d['total_cost']
                     for d, e in zip(dyn, emd)])),
                'dyn_total_cost_median': float(np.median([r['total_cost'] for r in dyn])),
            }
        for policy in ('dyn', 'emd'):
            entry[f'{policy}_cost_overhead'] = _stats(
                [key[s, policy, 1]['total_cost'] / key[s, policy, 0]['total_cost'] - 1.0
                 for s in seeds])
        filtered = [r for r in mine if r['filter']]
        entry['infeasible_commands'] = sum(r['infeasible_commands'] for r in filtered)
        entry['runs_with_infeasible'] = sum(r['infeasible_commands'] > 0 for r in filtered)
        out[str(n)] = entry
    return {'safety_radius': radius, 'sizes': out}


def format_safety_table(summary: dict) -> str:
    """The summary as a markdown table."""
    lines = ['| n | seeds | runs violating r (no filter → filter) | closest approach median / '
             'worst, m (no filter → filter) | dyn overhead median / p90 / worst | emd overhead '
             'median / p90 / worst | EMD excess median (no filter → filter) | infeasible QPs '
             '(runs) |', '|' + '---|' * 8]
    for n, e in summary['sizes'].items():
        a, b = e['without_filter'], e['with_filter']
        d, m = e['dyn_cost_overhead'], e['emd_cost_overhead']
        lines.append(
            f"| {n} | {e['seeds']} | {a['runs_with_violation']}/{a['runs']} → "
            f"{b['runs_with_violation']}/{b['runs']} | {a['min_separation_median']:.3f} / "
            f"{a['min_separation_worst']:.3f} → {b['min_separation_median']:.3f} / "
            f"{b['min_separation_worst']:.3f} | {100 * d['median']:.1f} / {100 * d['p90']:.1f} "
            f"/ {100 * d['worst']:.1f} % | {100 * m['median']:.1f} / {100 * m['p90']:.1f} / "
            f"{100 * m['worst']:.1f} % | {100 * a['emd_excess_median']:+.1f} → "
            f"{100 * b['emd_excess_median']:+.1f} % | {e['infeasible_commands']} "
            f"({e['runs_with_infeasible']}) |")
    return '\n'.join(lines)


def run_safety_study(sizes=(5, 10, 20), seeds: int = 100, radius: float = 0.3,
                     gains=(40.0, 40.0), workers: int = 1, out_dir='safety_study',
                     base_seed: int = 0) -> dict:
    """Run the study; write ``safety_results.csv`` and ``safety_summary.json`` in ``out_dir``."""
    from ...core.safety import SafetySettings
    SafetySettings(radius, *gains)                  # refuse bad settings before any run
    for n in sizes:
        if isinstance(n, bool) or not isinstance(n, int) or n < 2:
            raise ValueError(f'sizes must be whole numbers ≥ 2, got {n!r}')
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise ValueError(f'seeds must be a whole number ≥ 1, got {seeds!r}')
    tasks = [(n, base_seed + k, float(radius), tuple(gains)) for n in sizes
             for k in range(seeds)]
    start = time.perf_counter()
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            rows = [row for rows in pool.map(safety_row, tasks) for row in rows]
    else:
        rows = [row for task in tasks for row in safety_row(task)]
    rows.sort(key=lambda r: (r['n'], r['seed'], r['policy'], r['filter']))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / 'safety_results.csv', 'w', newline='') as stream:
        writer = csv.DictWriter(stream, fieldnames=SAFETY_FIELDS)
        writer.writeheader()
        writer.writerows({k: repr(v) if isinstance(v, float) else v for k, v in r.items()}
                         for r in rows)
    summary = summarize_safety(rows, radius)
    summary.update(gains=list(gains), seeds=seeds, base_seed=base_seed, workers=workers,
                   wall_time_s=time.perf_counter() - start)
    (out / 'safety_summary.json').write_text(json.dumps(summary, indent=2) + '\n')
    write_safety_figure(rows, radius, out / SAFETY_FIGURE)
    return summary


#: The study's figure, beside its CSV.
SAFETY_FIGURE = 'safety_study.png'


def write_safety_figure(rows, radius: float, path, dpi: int = 100):
    """Render :func:`tools.figures.safety_study_figure` of ``rows`` to ``path`` (PNG)."""
    from .. import figures                  # matplotlib only where a figure is drawn
    return figures.save_figure(figures.safety_study_figure(rows, radius), path, dpi=dpi)


def figure_from_csv(csv_path, radius: float, path, dpi: int = 100):
    """The figure of a study already run, from its ``safety_results.csv``."""
    with open(csv_path, newline='') as stream:
        rows = list(csv.DictReader(stream))
    return write_safety_figure(rows, radius, path, dpi)
