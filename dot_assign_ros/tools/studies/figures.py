# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The paper's figures from a study's kept series (:data:`FIGURES`)."""

from __future__ import annotations

from pathlib import Path

from .spec import point_label, point_suffix
from .stats import compare, point_summaries

__all__ = ['FIGURES', 'write_figures']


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


def collect(outputs):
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


def median_seed(pairs) -> int:
    """Seed of the realization whose excess is the (lower) median: a typical run."""
    order = sorted(pairs, key=lambda p: compare(*p)['excess'])
    return order[(len(order) - 1) // 2][0]['seed']


def _panels(series_by_policy):
    return ({LABEL[p]: (s['agent_trajectories'], s['target_trajectories'])
             for p, s in series_by_policy.items()},
            {LABEL[p]: s['final_assignment'] for p, s in series_by_policy.items()})


def write_figures(out_dir: Path, kept: dict, summary: dict, sizes, dpi: int = 100,
                  pairs: dict | None = None) -> dict:
    """Render the study's PNG figures; returns figure key → file name.

    ``kept`` is grid point → group → policy → series (see :func:`collect`),
    ``pairs`` grid point → n → (dyn row, emd row) pairs of the Monte Carlo (and
    (grid point, ``'mixed'`` or ``'mixed_ref'``) → pairs of the mixed study). With a
    grid, the excess histogram and the switches figure show every point side by
    side, and the single-run figures are drawn per point (key ``name[point]``, the
    point appended to the file name).
    """
    # Imported here so that workers, which only simulate, skip matplotlib.
    from .. import figures
    written = {}
    points = [tuple(p) for p in kept] if kept else [()]
    if 'grid' in summary:
        points = [tuple(p['values'].items()) for p in summary['grid']['points']]
    by_point = dict(zip(points, (s for _, s in point_summaries(summary))))
    pairs = pairs or {}

    def save(key, fig, point=(), **names):
        name = FIGURES[key].format(**names)
        if point:
            name = name[:-len('.png')] + point_suffix(point) + '.png'
            key = f'{key}[{point_label(point)}]'
        figures.save_figure(fig, out_dir / name, dpi=dpi)
        written[key] = name

    def cumulative(series_by_policy, title):
        series = {LABEL[p]: (s['times'], s['cumulative_cost'])
                  for p, s in series_by_policy.items()}
        optimum = next(iter(series_by_policy.values()))['predicted_optimum']
        return figures.cumulative_cost_figure(series, optimum, normalize=True, title=title)

    def titled(text, point):
        return f'{text} ({point_label(point)})' if point else text

    sizes = [int(n) for n in sizes]
    if sizes and all(s['double_integrator'] for s in by_point.values()):
        excess, switches, spread = {}, {}, {}
        for point in points:
            label = point_label(point)
            for n in sizes:
                name = f'{n}v{n}, {label}' if point else n
                excess[name] = [100 * compare(*p)['excess']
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
            excess = {f'mixed {x}v{x}': [100 * compare(*p)['excess']
                                         for p in pairs.get((point, 'mixed'), [])],
                      f'quad {x}v{x} (same arena)': [
                          100 * compare(*p)['excess']
                          for p in pairs.get((point, 'mixed_ref'), [])]}
            if x in sizes:
                excess[f'DI {x}v{x}'] = [100 * compare(*p)['excess']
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
