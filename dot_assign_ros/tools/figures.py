# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Paper-style figures from plain arrays (matplotlib Agg, no pyplot, no rclpy).

Every ``plot_*`` function draws on an ``Axes`` it is given and takes plain
arrays, so the same code serves the reference-simulator study
(:mod:`dot_assign_ros.tools.studies`) and bag analysis:

* times ``(K + 1,)`` in s;
* cumulative costs ``(K + 1,)`` or ``(K + 1, n)`` (summed over agents, NaN
  ignored);
* trajectories ``(K + 1, n, d)`` of states, NaN while an entity is inactive,
  with ``position_indices`` naming the x, y, z components.

The ``*_figure`` helpers build a whole :class:`matplotlib.figure.Figure` on an
Agg canvas (never the pyplot state machine, so importing this module changes
no global backend); :func:`save_figure` writes it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patheffects import withStroke
import numpy as np

__all__ = [
    'POLICY_STYLE',
    'total_cost_curve',
    'plot_cumulative_cost',
    'plot_excess_histograms',
    'plot_average_switches',
    'plot_trajectories',
    'new_figure',
    'cumulative_cost_figure',
    'excess_histogram_figure',
    'switches_figure',
    'trajectory_comparison_figure',
    'save_figure',
]

#: Line styles per policy label, after the paper: EMD solid cyan, optimum dotted black.
POLICY_STYLE = {
    'Dyn': dict(color='tab:blue', linestyle='-', linewidth=2.0),
    'EMD': dict(color='c', linestyle='-', linewidth=2.0),
}
OPTIMUM_STYLE = dict(color='k', linestyle=':', linewidth=2.0)
#: A white halo keeps entity labels legible over the paths.
LABEL_HALO = [withStroke(linewidth=3, foreground='white')]


def total_cost_curve(cumulative) -> np.ndarray:
    """Swarm cumulative cost (K + 1,) from per-agent (K + 1, n) or total (K + 1,) costs."""
    cumulative = np.asarray(cumulative, dtype=float)
    if cumulative.ndim == 1:
        return cumulative
    if cumulative.ndim != 2:
        raise ValueError(f'cumulative cost must be (K + 1,) or (K + 1, n), got shape '
                         f'{cumulative.shape}')
    return np.nansum(cumulative, axis=1)


def plot_cumulative_cost(ax, series: Mapping, optimum: float | None = None,
                         normalize: bool = True, title: str | None = None):
    """Cumulative control cost over time, one line per policy, optimum dotted.

    Parameters
    ----------
    ax : matplotlib Axes
    series : mapping of str → (times (K + 1,), cumulative (K + 1,) or (K + 1, n))
        One curve per label (``'Dyn'``, ``'EMD'`` get the paper's colours); the
        runs may have different time bases.
    optimum : float, optional
        Predicted optimal cost Σ C[i, σ*(i)]; drawn as a dotted line.
    normalize : bool
        Divide every curve by ``optimum`` (then the optimum is the line at 1).
    """
    scale = optimum if (normalize and optimum) else 1.0
    for index, (label, (times, cumulative)) in enumerate(series.items()):
        style = POLICY_STYLE.get(label, dict(color=f'C{index + 2}', linewidth=2.0))
        curve = total_cost_curve(cumulative) / scale
        end = f'{curve[-1]:.3f}' if scale != 1.0 else f'{curve[-1]:.4g}'
        ax.plot(np.asarray(times, dtype=float), curve, label=f'{label} (end {end})', **style)
    if optimum is not None:
        ax.axhline(optimum / scale, label='optimum', **OPTIMUM_STYLE)
    ax.set_xlabel('time (s)')
    ax.set_ylabel('normalized cumulative cost' if scale != 1.0 else 'cumulative cost')
    ax.set_ylim(bottom=0.0)
    ax.grid(True, alpha=0.3)
    ax.legend(loc='lower right')
    if title:
        ax.set_title(title)
    return ax


def plot_excess_histograms(ax, excess: Mapping, bins: int = 20, title: str | None = None):
    """Histograms of the EMD excess cost (EMD − Dyn)/Dyn in %, one per system size.

    Parameters
    ----------
    excess : mapping of int or str → array (runs,)
        Size n (labelled ``nvn``) or a label of its own (e.g. size and grid point)
        → excess of each realization, in percent.
    """
    values = [np.asarray(v, dtype=float) for v in excess.values()]
    finite = np.concatenate([v[np.isfinite(v)] for v in values]) if values else np.array([])
    if finite.size:
        low, high = float(finite.min()), float(finite.max())
        if high <= low:
            high = low + 1.0
        edges = np.linspace(min(0.0, low), high, bins + 1)
    else:
        edges = bins
    for index, (n, v) in enumerate(excess.items()):
        v = np.asarray(v, dtype=float)
        v = v[np.isfinite(v)]
        colour = f'C{index % 10}'
        name = f'{n}v{n}' if isinstance(n, (int, np.integer)) else str(n)
        label = f'{name} (mean {v.mean():.1f} %)' if v.size else name
        ax.hist(v, bins=edges, color=colour, alpha=0.35, label=label)
        ax.hist(v, bins=edges, color=colour, histtype='step', linewidth=1.5)
    ax.set_xlabel('EMD excess cost (EMD − Dyn) / Dyn (%)')
    ax.set_ylabel('realizations')
    ax.grid(True, alpha=0.3)
    ax.legend()
    if title:
        ax.set_title(title)
    return ax


def plot_average_switches(ax, sizes, mean_switches, std=None, title: str | None = None):
    """Average number of EMD assignment switches per run against system size.

    ``mean_switches`` (and ``std``) are one value per size, or a mapping of group
    label (e.g. a grid point) → one value per size; groups are drawn as bars side by
    side within each size.
    """
    sizes = [int(n) for n in sizes]
    grouped = isinstance(mean_switches, Mapping)
    means = dict(mean_switches) if grouped else {None: mean_switches}
    spreads = (dict(std) if grouped else {None: std}) if std is not None else {}
    positions = np.arange(len(sizes))
    width = 0.6 / len(means)
    for index, (label, values) in enumerate(means.items()):
        values = np.asarray(values, dtype=float)
        yerr = None
        if label in spreads:
            spread = np.asarray(spreads[label], dtype=float)
            yerr = np.vstack([np.minimum(spread, values), spread])   # ± 1 s.d., clipped at 0
        x = positions + (index - (len(means) - 1) / 2) * width
        name = 'mean' + ('' if yerr is None else ' ± 1 s.d.')
        ax.bar(x, values, yerr=yerr, capsize=6 if not grouped else 3,
               color='c' if not grouped else f'C{index % 10}', edgecolor='k', width=width,
               label=name if not grouped else label)
        for xi, value in zip(x, values):
            ax.annotate(f'{value:.1f}', (xi, value), textcoords='offset points',
                        xytext=(8, 3) if not grouped else (0, 3),
                        ha='left' if not grouped else 'center')
    ax.set_xticks(positions, [f'{n}v{n}' for n in sizes])
    ax.set_xlabel('system size')
    ax.set_ylabel('average switches per run (EMD)')
    ax.set_ylim(bottom=0.0)
    ax.grid(True, axis='y', alpha=0.3)
    ax.legend(loc='upper left')
    if title:
        ax.set_title(title)
    return ax


def _first_finite(points: np.ndarray):
    rows = np.flatnonzero(np.all(np.isfinite(points), axis=1))
    return points[rows[0]] if rows.size else None


def plot_trajectories(ax, agent_trajectories, target_trajectories,
                      position_indices=(0, 1, 2), assignment: Mapping | None = None,
                      labels: bool = True, title: str | None = None):
    """Agent (solid) and target (dashed) paths, labelled A0.. and T0.. at their start.

    Draws in 3-D on a ``projection='3d'`` axes and the X–Y projection otherwise.

    Parameters
    ----------
    agent_trajectories : array (K + 1, n, d)
    target_trajectories : array (K + 1, m, d)
        States; NaN rows (inactive) leave gaps.
    position_indices : 3 ints
        State components that are x, y, z (m).
    assignment : mapping int → int, optional
        Agent → target; an assigned target is drawn in its agent's colour.
    """
    three_d = getattr(ax, 'name', '') == '3d'
    axes = list(position_indices) if three_d else list(position_indices)[:2]
    agents = np.asarray(agent_trajectories, dtype=float)[..., axes]
    targets = np.asarray(target_trajectories, dtype=float)[..., axes]
    target_colour = {}
    for agent, target in (assignment or {}).items():
        target_colour[int(target)] = f'C{int(agent) % 10}'
    for i in range(agents.shape[1]):
        path = agents[:, i]
        colour = f'C{i % 10}'
        ax.plot(*path.T, color=colour, linewidth=1.6)
        start = _first_finite(path)
        if start is not None:
            ax.scatter(*start, color=colour, marker='o', s=30)
            if labels:
                ax.text(*start, f' A{i}', color=colour, fontsize=9, fontweight='bold',
                        path_effects=LABEL_HALO)
    for j in range(targets.shape[1]):
        path = targets[:, j]
        colour = target_colour.get(j, 'dimgray')
        ax.plot(*path.T, color=colour, linestyle='--', linewidth=1.2)
        start = _first_finite(path)
        if start is not None:
            ax.scatter(*start, color=colour, marker='^', s=40, edgecolors='k',
                       linewidths=0.5)
            if labels:
                ax.text(*start, f' T{j}', color=colour, fontsize=9, path_effects=LABEL_HALO)
    ax.set_xlabel('X (m)')
    ax.set_ylabel('Y (m)')
    if three_d:
        ax.set_zlabel('Z (m)')
    else:
        ax.set_aspect('equal', adjustable='box')
        ax.grid(True, alpha=0.3)
    if title:
        ax.set_title(title)
    return ax


# ------------------------------------------------------------------ figures
def new_figure(figsize=(6.4, 4.8)) -> Figure:
    """A Figure on its own Agg canvas (independent of any pyplot backend)."""
    fig = Figure(figsize=figsize, layout='constrained')
    FigureCanvasAgg(fig)
    return fig


def cumulative_cost_figure(series: Mapping, optimum: float | None = None,
                           normalize: bool = True, title: str | None = None) -> Figure:
    fig = new_figure()
    plot_cumulative_cost(fig.add_subplot(), series, optimum, normalize, title)
    return fig


def excess_histogram_figure(excess: Mapping, bins: int = 20,
                            title: str | None = None) -> Figure:
    fig = new_figure()
    plot_excess_histograms(fig.add_subplot(), excess, bins, title)
    return fig


def switches_figure(sizes, mean_switches, std=None, title: str | None = None) -> Figure:
    fig = new_figure(figsize=(5.0, 4.0))
    plot_average_switches(fig.add_subplot(), sizes, mean_switches, std, title)
    return fig


def trajectory_comparison_figure(panels: Mapping, position_indices=(0, 1, 2),
                                 projection: str = '3d', assignments: Mapping | None = None,
                                 title: str | None = None) -> Figure:
    """Side-by-side trajectory panels, e.g. ``{'Dyn': (agents, targets), 'EMD': ...}``.

    ``projection`` is ``'3d'`` or ``'xy'``; ``assignments`` maps a panel's
    label to its agent → target mapping (for colouring targets). All panels
    get the same axes limits so the policies compare at the same scale.
    """
    if projection not in ('3d', 'xy'):
        raise ValueError(f"projection must be '3d' or 'xy', got {projection!r}")
    count = len(panels)
    fig = new_figure(figsize=(6.0 * count, 5.6 if projection == '3d' else 5.2))
    axes = []
    for index, (label, (agents, targets)) in enumerate(panels.items()):
        ax = fig.add_subplot(1, count, index + 1,
                             projection='3d' if projection == '3d' else None)
        plot_trajectories(ax, agents, targets, position_indices,
                          assignment=(assignments or {}).get(label), title=label)
        axes.append(ax)
    getters = ['get_xlim', 'get_ylim'] + (['get_zlim'] if projection == '3d' else [])
    for getter in getters:
        limits = np.array([getattr(ax, getter)() for ax in axes])
        for ax in axes:
            getattr(ax, getter.replace('get', 'set'))(limits[:, 0].min(), limits[:, 1].max())
    if title:
        fig.suptitle(title)
    return fig


def safety_study_figure(rows, radius: float) -> Figure:
    """The safety study in two panels, per swarm size n (``rows``: safety_results.csv rows).

    Left: every dyn run's closest approach (m), without and with the filter, and the
    radius. Right: the filter's cost overhead (%) per run, dyn and emd, at each n.
    """
    fig = new_figure((9.6, 4.2))
    near, cost = fig.subplots(1, 2)
    sizes = sorted({int(r['n']) for r in rows})
    by = {}
    for r in rows:
        by.setdefault((int(r['n']), r['policy'], int(r['filter'])), {})[int(r['seed'])] = r
    positions, data, colours = [], [], []
    for k, n in enumerate(sizes):
        for f, colour in ((0, 'tab:red'), (1, 'tab:blue')):
            data.append([float(r['min_separation']) for r in by.get((n, 'dyn', f), {}).values()])
            positions.append(3 * k + f)
            colours.append(colour)
    parts = near.boxplot(data, positions=positions, widths=0.8, patch_artist=True,
                         showfliers=True)
    for box, colour in zip(parts['boxes'], colours):
        box.set_facecolor(colour)
        box.set_alpha(0.5)
    near.axhline(radius, color='k', linestyle='--', linewidth=1, label=f'r = {radius:g} m')
    near.set_xticks([3 * k + 0.5 for k in range(len(sizes))], [f'n = {n}' for n in sizes])
    near.set_ylabel('closest approach of a dyn run (m)')
    near.set_title('red: no filter, blue: filter')
    near.legend(loc='upper right')
    for j, (policy, colour) in enumerate((('dyn', 'tab:green'), ('emd', 'tab:purple'))):
        overhead = []
        for n in sizes:
            free, kept = by.get((n, policy, 0), {}), by.get((n, policy, 1), {})
            overhead.append([100 * (float(kept[s]['total_cost']) / float(free[s]['total_cost'])
                                    - 1) for s in sorted(set(free) & set(kept))])
        parts = cost.boxplot(overhead, positions=[3 * k + j for k in range(len(sizes))],
                             widths=0.8, patch_artist=True, showfliers=True)
        for box in parts['boxes']:
            box.set_facecolor(colour)
            box.set_alpha(0.5)
        parts['boxes'][0].set_label(policy)
    cost.set_xticks([3 * k + 0.5 for k in range(len(sizes))], [f'n = {n}' for n in sizes])
    cost.set_ylabel('cost with the filter over without (%)')
    cost.set_yscale('symlog', linthresh=1.0)
    cost.legend(loc='upper left')
    cost.set_title('the cost of safety')
    return fig


def save_figure(fig: Figure, path, dpi: int = 100) -> Path:
    """Write ``fig`` as PNG (parents created); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path
