# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""A study's statistics: the EMD excess per group and grid point, and its table."""

from __future__ import annotations

import numpy as np

from .spec import DI, MIXED, point_label, QUAD, QUAD_SIZE

__all__ = ['summarize', 'point_summaries', 'format_table']


def _stats(values) -> dict:
    values = np.asarray(values, dtype=float)
    return {'mean': float(values.mean()), 'median': float(np.median(values)),
            'std': float(values.std(ddof=1)) if values.size > 1 else 0.0,
            'min': float(values.min()), 'max': float(values.max())}


def policy_pairs(rows, model: str, n: int) -> list:
    """(dyn row, emd row) per seed, in seed order."""
    by_seed = {}
    for row in rows:
        if row['model'] == model and row['n'] == n:
            by_seed.setdefault(row['seed'], {})[row['policy']] = row
    return [(p['dyn'], p['emd']) for _, p in sorted(by_seed.items())
            if 'dyn' in p and 'emd' in p]


def compare(dyn: dict, emd: dict) -> dict:
    j_dyn, j_emd = dyn['total_cost'], emd['total_cost']
    g_dyn = j_dyn + dyn['remaining_cost']
    g_emd = j_emd + emd['remaining_cost']
    return {'excess': (j_emd - j_dyn) / j_dyn, 'excess_to_go': (g_emd - g_dyn) / g_dyn,
            'reduction': (j_emd - j_dyn) / j_emd, 'ratio': j_emd / j_dyn}


def _group_summary(pairs) -> dict:
    comparisons = [compare(d, e) for d, e in pairs]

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
    comparison = compare(dyn, emd)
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
            policy_pairs(group('mixed'), MIXED, mixed_size)))
        summary['mixed_reference'] = dict(n=mixed_size, model=QUAD, **_group_summary(
            policy_pairs(group('mixed_ref'), QUAD, mixed_size)))
    for n in sizes:
        summary['double_integrator'][str(n)] = _group_summary(policy_pairs(group('mc'), DI, n))
    pairs = policy_pairs(group('big'), DI, big) if big else []
    if pairs:
        summary['big'] = dict(n=big, **_single(pairs[0]))
    pairs = policy_pairs(group('quad'), QUAD, QUAD_SIZE) if quad_realizations else []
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
    return [(point_label(tuple(p['values'].items())), p) for p in summary['grid']['points']]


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
