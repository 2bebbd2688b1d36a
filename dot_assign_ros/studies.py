# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

r"""The paper's Monte Carlo study on the reference simulator (``dot-assign study``).

For each size n, ``realizations`` seeded n-vs-n double-integrator scenarios
(seed = base seed + realization index) are run under the capability-aware
(``dyn``) and the distance-based (``emd``) policy, on the same scenario; plus
one large ``big``-vs-``big`` double-integrator run and ``quad_realizations``
5-vs-5 linearized-quadcopter runs. Runs go in parallel over the cores
(:class:`concurrent.futures.ProcessPoolExecutor`, one BLAS thread per worker).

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

Outputs in ``out_dir``: ``results.csv`` (one row per run), ``summary.json``
and the paper's figures as PNG (see :data:`FIGURES`).
"""

from __future__ import annotations

import argparse
from concurrent.futures import as_completed, ProcessPoolExecutor
import csv
from dataclasses import dataclass
import json
import multiprocessing
import os
from pathlib import Path
import platform
import sys
import time

import numpy as np
from threadpoolctl import threadpool_limits
from tqdm import tqdm

from .core.kinds import Policy, values
from .core.planning import MODES, Pricing
from .core.scenario import builtin_scenario
from .core.simulator import simulate

__all__ = ['RunSpec', 'run_study', 'summarize', 'write_figures', 'main', 'CSV_FIELDS',
           'FIGURES', 'QUAD_SIZE']

DI, QUAD = 'double_integrator', 'quadcopter'
#: Size of the quadcopter engagement (the paper's 5 vs 5).
QUAD_SIZE = 5
#: Preferred size of the double-integrator trajectory example (the paper's 5 vs 5).
TRAJECTORY_SIZE = 5
CSV_FIELDS = ('model', 'n', 'seed', 'policy', 'total_cost', 'predicted_optimum',
              'remaining_cost', 'switches', 'replans', 'assignment_time', 'wall_time')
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
}
LABEL = {'dyn': 'Dyn', 'emd': 'EMD'}


# ------------------------------------------------------------------ one run
@dataclass(frozen=True)
class RunSpec:
    """One simulation: a built-in scenario ``model`` n-vs-n with ``seed`` under ``policy``.

    ``keep`` returns the time series (for figures) besides the CSV row.
    """

    model: str
    n: int
    seed: int
    policy: str
    mode: str
    group: str = 'mc'
    keep: bool = False


_PRICING: dict = {}


def _pricing(scenario, mode: str) -> Pricing:
    """One Pricing (hence one Riccati solve per model pair) per worker, model and mode."""
    key = (tuple(sorted(scenario.models)), mode, scenario.control_period)
    if key not in _PRICING:
        _PRICING[key] = Pricing(scenario.models, mode, scenario.control_period)
    return _PRICING[key]


def run_one(spec: RunSpec) -> dict:
    """Simulate ``spec``; returns ``{'spec', 'row'}`` and, if kept, ``'series'``."""
    scenario = builtin_scenario(spec.model, spec.n, seed=spec.seed)
    result = simulate(scenario, spec.policy, spec.mode,
                      pricing=_pricing(scenario, spec.mode))
    row = dict(model=spec.model, n=spec.n, seed=spec.seed, policy=spec.policy,
               total_cost=result.total_cost, predicted_optimum=result.predicted_optimum,
               remaining_cost=result.remaining_cost, switches=result.switches,
               replans=len(result.plans), assignment_time=result.assignment_time,
               wall_time=result.wall_time)
    out = {'spec': spec, 'row': row}
    if spec.keep:
        model = scenario.models[scenario.agent_models[0]]
        out['series'] = dict(times=result.times, cumulative_cost=result.cumulative_cost,
                             agent_trajectories=result.agent_trajectories,
                             target_trajectories=result.target_trajectories,
                             position_indices=tuple(model.position_indices),
                             final_assignment=dict(result.final_assignment))
    return out


def _init_worker():
    # Small linear algebra is ~10x slower with 2 BLAS threads when every core is busy.
    threadpool_limits(1)


class _Runner:
    """Runs specs in one reused process pool, or in this process when ``workers`` is 1."""

    def __init__(self, workers: int):
        self.workers = workers
        self._pool = None
        self._limits = None

    def __enter__(self):
        if self.workers > 1:
            # spawn: workers start clean (no inherited BLAS threads, ROS contexts or locks).
            self._pool = ProcessPoolExecutor(
                max_workers=self.workers, mp_context=multiprocessing.get_context('spawn'),
                initializer=_init_worker)
        else:
            self._limits = threadpool_limits(1)
        return self

    def __exit__(self, *exc):
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
        if self._limits is not None:
            self._limits.restore_original_limits()
        return False

    def run(self, specs, progress: bool = False, desc: str = 'study') -> list:
        """Outputs of :func:`run_one` for every spec, in completion order."""
        outputs = []
        with tqdm(total=len(specs), desc=desc, unit='run', disable=not progress,
                  dynamic_ncols=True) as bar:
            if self._pool is None:
                for spec in specs:
                    outputs.append(run_one(spec))
                    bar.update()
            else:
                for future in as_completed([self._pool.submit(run_one, s) for s in specs]):
                    outputs.append(future.result())
                    bar.update()
        return outputs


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


def summarize(rows, sizes, big: int, quad_realizations: int) -> dict:
    """Per-size statistics of the Monte Carlo, the big run and the quadcopter runs.

    ``rows`` are CSV rows with a ``_group`` key: ``'mc'``, ``'big'`` or ``'quad'``.
    """
    def group(name):
        return [r for r in rows if r['_group'] == name]

    summary = {'double_integrator': {}, 'big': None, 'quadcopter': None}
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


# ------------------------------------------------------------------ figures
def _collect(outputs):
    """CSV rows (with their ``_group``) and kept series by group and policy."""
    rows, kept = [], {}
    for out in outputs:
        spec = out['spec']
        rows.append(dict(out['row'], _group=spec.group))
        if 'series' in out:
            kept.setdefault(spec.group, {})[spec.policy] = dict(
                out['series'], predicted_optimum=out['row']['predicted_optimum'],
                seed=spec.seed)
    # Pool results arrive in completion order; figures always show Dyn first.
    kept = {group: {p: series[p] for p in LABEL if p in series}
            for group, series in kept.items()}
    return rows, kept


def _median_seed(pairs) -> int:
    """Seed of the realization whose excess is the (lower) median: a typical run."""
    order = sorted(pairs, key=lambda p: _comparison(*p)['excess'])
    return order[(len(order) - 1) // 2][0]['seed']


def _panels(series_by_policy):
    return ({LABEL[p]: (s['agent_trajectories'], s['target_trajectories'])
             for p, s in series_by_policy.items()},
            {LABEL[p]: s['final_assignment'] for p, s in series_by_policy.items()})


def write_figures(out_dir: Path, kept: dict, summary: dict, sizes, dpi: int = 100) -> dict:
    """Render the study's PNG figures; returns figure key → file name."""
    # Imported here so that pool workers, which only simulate, skip matplotlib.
    from . import figures
    written = {}

    def save(key, fig, **names):
        name = FIGURES[key].format(**names)
        figures.save_figure(fig, out_dir / name, dpi=dpi)
        written[key] = name

    def cumulative(series_by_policy, title):
        series = {LABEL[p]: (s['times'], s['cumulative_cost'])
                  for p, s in series_by_policy.items()}
        optimum = next(iter(series_by_policy.values()))['predicted_optimum']
        return figures.cumulative_cost_figure(series, optimum, normalize=True, title=title)

    if 'big' in kept:
        n = summary['big']['n']
        save('big_cumulative_cost',
             cumulative(kept['big'], f'Double integrators, {n} agents vs {n} targets'), big=n)
    mc = summary['double_integrator']
    if mc:
        excess = {int(n): [] for n in sizes}
        for n in sizes:
            excess[int(n)] = [100 * _comparison(*p)['excess'] for p in kept['pairs'][n]]
        save('excess_histogram', figures.excess_histogram_figure(
            excess, title=f'EMD excess cost, {mc[str(sizes[0])]["runs"]} realizations per size'))
        save('switches', figures.switches_figure(
            sizes, [mc[str(n)]['emd_switches']['mean'] for n in sizes],
            [mc[str(n)]['emd_switches']['std'] for n in sizes],
            title='EMD assignment switches'))
    for key, model_tag, group in (('di', 'Double integrators', 'di_traj'),
                                  ('quad', 'Linearized quadcopters', 'quad')):
        if group not in kept:
            continue
        series_by_policy = kept[group]
        any_series = next(iter(series_by_policy.values()))
        n = any_series['cumulative_cost'].shape[1]
        seed = any_series['seed']
        panels, assignments = _panels(series_by_policy)
        positions = any_series['position_indices']
        for projection in ('3d', 'xy'):
            where = '' if projection == '3d' else ', X–Y projection'
            fig = figures.trajectory_comparison_figure(
                panels, positions, projection, assignments,
                title=f'{model_tag}, {n} vs {n} (seed {seed}){where}')
            save(f'{key}_trajectories_{projection}', fig, n=n, q=n)
        if key == 'quad':
            save('quad_cumulative_cost', cumulative(
                series_by_policy, f'Linearized quadcopters, {n} vs {n} (seed {seed})'), q=n)
    return written


# ------------------------------------------------------------------ the study
def run_study(sizes=(5, 10, 20), realizations: int = 100, big: int = 100,
              quad_realizations: int = 1, mode: str = 'continuous', workers: int | None = None,
              out_dir='results/study', seed: int = 0, progress: bool = True,
              dpi: int = 100) -> dict:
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
        Worker processes (default ``os.cpu_count()``); 1 runs in this process.
    out_dir : path
    seed : int
        Base seed.
    progress : bool
        Show a tqdm progress bar on stderr.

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
    if big < 0 or quad_realizations < 0:
        raise ValueError('big and quad_realizations must be ≥ 0')
    workers = int(workers or os.cpu_count() or 1)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()

    specs = []
    policies = values(Policy)
    if big:
        specs += [RunSpec(DI, big, seed, p, mode, 'big', keep=True) for p in policies]
    specs += [RunSpec(QUAD, QUAD_SIZE, seed + r, p, mode, 'quad', keep=(r == 0))
              for r in range(quad_realizations) for p in policies]
    # Largest first, so that the slowest runs do not trail at the end.
    specs += [RunSpec(DI, n, seed + r, p, mode) for n in sorted(sizes, reverse=True)
              for r in range(realizations) for p in policies]
    with _Runner(workers) as runner:
        outputs = runner.run(specs, progress, f'study ({mode})')
        rows, kept = _collect(outputs)
        rows.sort(key=lambda r: (r['model'], r['_group'] != 'big', r['n'], r['seed'],
                                 r['policy']))
        kept['pairs'] = {n: _pairs([r for r in rows if r['_group'] == 'mc'], DI, n)
                         for n in sizes}
        # A typical double-integrator example for the trajectory figures: the
        # median-excess realization of the paper's 5 vs 5 (or of the smallest size run).
        if sizes:
            traj_n = TRAJECTORY_SIZE if TRAJECTORY_SIZE in sizes else min(sizes)
            traj_seed = _median_seed(kept['pairs'][traj_n])
            _, traj = _collect(runner.run([RunSpec(DI, traj_n, traj_seed, p, mode, 'di_traj',
                                                   keep=True) for p in policies]))
            kept.update(traj)

    with open(out_dir / 'results.csv', 'w', newline='') as stream:
        writer = csv.DictWriter(stream, fieldnames=CSV_FIELDS, extrasaction='ignore')
        writer.writeheader()
        writer.writerows(rows)

    summary = summarize(rows, sizes, big, quad_realizations)
    run_time = time.perf_counter() - start
    summary['config'] = {
        'sizes': sizes, 'realizations': realizations, 'big': big,
        'quad_realizations': quad_realizations, 'quad_size': QUAD_SIZE, 'mode': mode,
        'seed': seed, 'workers': workers, 'policies': list(policies),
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
    if 'di_traj' in kept:
        summary['trajectory_example'] = {'n': traj_n, 'seed': traj_seed}
    summary['figures'] = write_figures(out_dir, kept, summary, sizes, dpi=dpi)
    summary['wall_time_s'] = run_time
    summary['wall_time_with_figures_s'] = time.perf_counter() - start
    with open(out_dir / 'summary.json', 'w') as stream:
        json.dump(summary, stream, indent=2)
    return summary


def _scenario_settings(mode: str) -> dict:
    settings = {}
    for model in (DI, QUAD):
        scenario = builtin_scenario(model, 1, seed=0)
        settings[model] = {'duration_s': scenario.duration,
                           'control_period_s': scenario.control_period,
                           'replan_period_s': scenario.replan_period,
                           'emd_exponent': scenario.emd_exponent,
                           'integration': 'RK45 (rtol 1e-10)' if mode == 'continuous'
                           else 'exact ZOH'}
    return settings


def format_table(summary: dict) -> str:
    """The headline numbers as a markdown table."""
    lines = ['| system | runs | excess mean % | excess median % | excess std % | '
             'reduction mean % | EMD/Dyn mean | EMD switches mean |',
             '|---|---|---|---|---|---|---|---|']

    def line(name, group):
        lines.append(f'| {name} | {group["runs"]} | {group["excess_pct"]["mean"]:.1f} | '
                     f'{group["excess_pct"]["median"]:.1f} | {group["excess_pct"]["std"]:.1f} '
                     f'| {group["reduction_pct"]["mean"]:.1f} | '
                     f'{group["emd_over_dyn"]["mean"]:.3f} | '
                     f'{group["emd_switches"]["mean"]:.1f} |')

    for n, group in summary['double_integrator'].items():
        line(f'DI {n}v{n}', group)
    big = summary.get('big')
    if big:
        lines.append(f'| DI {big["n"]}v{big["n"]} (seed {big["seed"]}) | 1 | '
                     f'{big["excess_pct"]:.1f} | – | – | {big["reduction_pct"]:.1f} | '
                     f'{big["emd_over_dyn"]:.3f} | {big["emd_switches"]} |')
    quad = summary.get('quadcopter')
    if quad:
        line(f'quad {quad["n"]}v{quad["n"]}', quad)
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
                    "assignment on the reference simulator (the paper's simulation study).")
    parser.add_argument('--sizes', type=_positive, nargs='+', default=[5, 10, 20],
                        help='double-integrator sizes n (n vs n) (default: 5 10 20)')
    parser.add_argument('--realizations', type=_positive, default=100,
                        help='seeded realizations per size (default: 100)')
    parser.add_argument('--big', type=_nonnegative, default=100,
                        help='size of the single large DI run, 0 to skip (default: 100)')
    parser.add_argument('--quad', type=_nonnegative, default=1,
                        help=f'number of {QUAD_SIZE}v{QUAD_SIZE} quadcopter runs (default: 1)')
    parser.add_argument('--mode', choices=MODES, default='continuous',
                        help='continuous: RK45 (the paper); digital: ZOH at the control '
                             'period (default: continuous)')
    parser.add_argument('--workers', type=_positive, default=None,
                        help='worker processes (default: all cores)')
    parser.add_argument('--out', default='results/study', help='output directory')
    parser.add_argument('--seed', type=int, default=0, help='base seed (default: 0)')
    parser.add_argument('--dpi', type=_positive, default=100, help='PNG resolution')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    summary = run_study(sizes=args.sizes, realizations=args.realizations, big=args.big,
                        quad_realizations=args.quad, mode=args.mode, workers=args.workers,
                        out_dir=args.out, seed=args.seed, progress=not args.no_progress,
                        dpi=args.dpi)
    print(format_table(summary))
    print(f'\n{summary["config"]["mode"]} mode, {summary["config"]["workers"]} workers, '
          f'{summary["wall_time_s"]:.1f} s simulation, '
          f'{summary["wall_time_with_figures_s"]:.1f} s total; wrote {args.out}/results.csv, '
          f'summary.json and {len(summary["figures"])} figures')
    return 0


if __name__ == '__main__':
    # Call the importable module's main, not this __main__ copy's, so that what the
    # spawn workers unpickle (run_one, RunSpec) resolves to dot_assign_ros.studies.
    from dot_assign_ros.studies import main as _main
    sys.exit(_main())
