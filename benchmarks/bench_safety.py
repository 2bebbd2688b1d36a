#!/usr/bin/env python3
# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Safety filter benchmark: the filter's time per control tick, 10 to 500 agents.

    python benchmarks/bench_safety.py [--sizes 10 100 500] [--seeds 2]

Each case is a filtered reference run (:func:`dot_assign_ros.core.simulator.simulate`) of a
dense arena of double integrators at rest, 20 agents per 4 × 4 × 2 m lab cell, starts ≥ 0.5 m
and goals ≥ 0.8 m apart, r = 0.3 m, α₁ = α₂ = 40, 4 s at 50 Hz. Two layouts:

* ``tiled`` (the default): n / 20 lab cells side by side (0.8 m apart), each with its own
  20 agents and targets (:func:`~dot_assign_ros.core.scenario.lab_arena`): lab flights, lab speeds;
* ``scaled``: one arena whose floor grows with n (height 2 m) and whose starts and goals
  spread over all of it: flights of up to tens of metres, closing speeds of ~20 m/s, which
  the LQT gains make of them.
 Every call of :func:`~dot_assign_ros.core.safety.filter_commands`
(one control tick of the whole swarm: pairs within the sensing radius, the barrier rows,
the check of every nominal command and the QPs of the agents that need one) is timed, and
so is the separation monitor's look per world step. BLAS is held to one thread.

Target: < 1 ms per tick at 100 agents. Prints a table and writes
``benchmarks/results/safety.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import itertools
import json
import math
from pathlib import Path
import platform
import sys
import time

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from dot_assign_ros.core import simulator  # noqa: E402 (needs the repo on the path)
from dot_assign_ros.core.scenario import LAB_ARENA, lab_arena  # noqa: E402
from dot_assign_ros.core.separation import SeparationMonitor  # noqa: E402
import numpy as np  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

RADIUS = 0.3
AGENTS_PER_LAB = 20
PITCH = (LAB_ARENA[0] + 0.8, LAB_ARENA[1] + 0.8)


def arena_for(n: int) -> tuple:
    """A box (m) holding n agents at 20 per 4 × 4 × 2 m: the floor scales, 2 m high."""
    side = LAB_ARENA[0] * math.sqrt(n / AGENTS_PER_LAB)
    return (side, side, LAB_ARENA[2])


def tiled_arena(n: int, seed: int, radius: float):
    """n agents (a multiple of 20) in n / 20 lab cells on a grid, each its own arena.

    Cells are ``PITCH`` apart (0.8 m between them: goals across a border stay ≥ 0.8 m apart).
    """
    cells = max(1, n // AGENTS_PER_LAB)
    if cells * AGENTS_PER_LAB != n and n > AGENTS_PER_LAB:
        raise ValueError(f'tiled: n must be a multiple of {AGENTS_PER_LAB}, got {n}')
    per = min(n, AGENTS_PER_LAB)
    columns = math.ceil(math.sqrt(cells))
    parts = []
    for c in range(cells):
        cell = lab_arena(per, seed=seed * 1000 + c)
        shift = np.array([PITCH[0] * (c % columns), PITCH[1] * (c // columns), 0, 0, 0, 0])
        parts.append((cell.agent_states + shift, cell.target_states + shift,
                      cell.target_goals + shift))
    first = lab_arena(per, seed=seed * 1000)
    agents, targets, goals = (np.vstack(p) for p in zip(*parts))
    return dataclasses.replace(first, name=f'lab_tiled_{n}', agent_models=first.agent_models[:1]
                               * n, target_models=first.target_models[:1] * n,
                               agent_states=agents, target_states=targets, target_goals=goals,
                               safety_radius=radius)


def timed_run(n: int, seed: int, layout: str = 'tiled') -> dict:
    """One filtered run; the wall time of each filter tick and separation look (s)."""
    ticks, looks, solves = [], [], []
    filter_commands, observe = simulator.filter_commands, SeparationMonitor.observe

    def timed_filter(*args, **kwargs):
        start = time.perf_counter()
        result = filter_commands(*args, **kwargs)
        ticks.append(time.perf_counter() - start)
        solves.append(result.filtered + result.infeasible)
        return result

    def timed_observe(self, *args, **kwargs):
        start = time.perf_counter()
        entered = observe(self, *args, **kwargs)
        looks.append(time.perf_counter() - start)
        return entered

    scenario = (tiled_arena(n, seed, RADIUS) if layout == 'tiled' else
                lab_arena(n, seed=seed, arena=arena_for(n), safety_radius=RADIUS))
    simulator.filter_commands, SeparationMonitor.observe = timed_filter, timed_observe
    try:
        result = simulator.simulate(scenario)
    finally:
        simulator.filter_commands, SeparationMonitor.observe = filter_commands, observe
    return dict(ticks=ticks, looks=looks, solves=solves,
                min_separation=result.separation.min_separation,
                violations=result.separation.violations,
                filtered=result.filtered_commands, infeasible=result.infeasible_commands)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--sizes', type=int, nargs='+', default=[10, 100, 500])
    parser.add_argument('--seeds', type=int, default=2)
    parser.add_argument('--layouts', nargs='+', choices=('tiled', 'scaled'),
                        default=['tiled', 'scaled'])
    parser.add_argument('--out', default=str(HERE / 'results' / 'safety.json'))
    args = parser.parse_args(argv)
    rows = []
    with threadpool_limits(1):
        timed_run(10, 0)                         # warm imports and caches
        for layout, n in itertools.product(args.layouts, args.sizes):
            ticks, looks, solves, runs = [], [], [], []
            for seed in range(args.seeds):
                run = timed_run(n, seed, layout)
                ticks += run['ticks']
                looks += run['looks']
                solves += run['solves']
                runs.append({k: v for k, v in run.items()
                             if k not in ('ticks', 'looks', 'solves')})
            ms = np.array(ticks) * 1e3
            side = math.ceil(math.sqrt(max(1, n // AGENTS_PER_LAB)))
            rows.append(dict(
                layout=layout, agents=n,
                arena=([PITCH[0] * side - 0.8, PITCH[1] * side - 0.8, LAB_ARENA[2]]
                       if layout == 'tiled' else list(arena_for(n))),
                seeds=args.seeds, ticks=len(ticks),
                tick_ms_median=float(np.median(ms)), tick_ms_p90=float(np.percentile(ms, 90)),
                tick_ms_max=float(ms.max()), tick_ms_mean=float(ms.mean()),
                qp_agents_per_tick_mean=float(np.mean(solves)),
                qp_agents_per_tick_max=int(max(solves)),
                separation_look_ms_median=float(np.median(looks) * 1e3),
                min_separation=min(r['min_separation'] for r in runs),
                violations=sum(r['violations'] for r in runs),
                infeasible=sum(r['infeasible'] for r in runs)))
    header = ('| layout | agents | arena (m) | ticks | tick median (ms) | p90 | max | '
              'QP agents/tick (mean, max) | separation look (ms) | min separation (m) | '
              'violations | infeasible |')
    print(header)
    print('|' + '---|' * (header.count('|') - 1))
    for r in rows:
        print(f"| {r['layout']} | {r['agents']} | {r['arena'][0]:.1f} × {r['arena'][1]:.1f} × 2 "
              f"| {r['ticks']} "
              f"| {r['tick_ms_median']:.3f} | {r['tick_ms_p90']:.3f} | {r['tick_ms_max']:.3f} "
              f"| {r['qp_agents_per_tick_mean']:.2f}, {r['qp_agents_per_tick_max']} "
              f"| {r['separation_look_ms_median']:.3f} | {r['min_separation']:.4f} "
              f"| {r['violations']} | {r['infeasible']} |")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({
        'command': 'python benchmarks/bench_safety.py ' + ' '.join(argv or sys.argv[1:]),
        'date': datetime.date.today().isoformat(), 'machine': platform.platform(),
        'python': platform.python_version(), 'blas_threads': 1,
        'median_of': 'every control tick of every seed', 'rows': rows}, indent=2) + '\n')
    print(f'wrote {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
