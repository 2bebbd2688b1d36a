#!/usr/bin/env python3
# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""What flying on pose estimates costs: tracking cost over the predicted optimum.

    python benchmarks/bench_pose_filter.py [--pairs 5] [--seeds 3] [--duration 10]

Pure core, no nodes (the filter is not wired into them yet): double-integrator agents
each tracking a double-integrator target (agent i → target i), the world integrating the
known model exactly. The digital LQT (50 Hz) acts on

* ``full``: the true states at each tick (what the graph does with Odometry);
* ``pose σ, drop``: :class:`~dot_assign_ros.core.estimation.PoseFilter` estimates (agents
  driven by the commands they were sent, targets by their regulator) from poses at
  120 Hz (not a multiple of 50) with white position noise σ, a fraction ``drop`` of
  frames lost, carried to the tick by :meth:`PoseFilter.predict`.

The cost is the exact continuous cost of the true run (Van Loan per interval between
events), summed over pairs and seeds, over Σ z̃₀ᵀ P z̃₀ (the predicted optimum).
"""

from __future__ import annotations

import argparse
import functools
from pathlib import Path
import sys
import time

HERE = Path(__file__).resolve().parent
if str(HERE.parent) not in sys.path:
    sys.path.insert(0, str(HERE.parent))

from dot_assign_ros.core.estimation import PoseFilter  # noqa: E402
from dot_assign_ros.core.live import CommandHistory, Exponentials  # noqa: E402
from dot_assign_ros.core.lqt import DigitalLQT, TargetRegulator, van_loan  # noqa: E402
from dot_assign_ros.core.models import get_model  # noqa: E402
import numpy as np  # noqa: E402

PERIOD = 0.02
POSE_RATE = 120.0


def run(seed: int, pairs: int, duration: float, noise: float | None, drop: float):
    """(cost, predicted) of one seeded run; ``noise`` None: full states."""
    rng = np.random.default_rng(seed)
    model = get_model('double_integrator')
    lqt, regulator = DigitalLQT(model, model, PERIOD), TargetRegulator.design(model)
    exps = Exponentials(size=4096)
    x = np.hstack([rng.uniform(-5, 5, (pairs, 3)), np.zeros((pairs, 3))])
    y = np.hstack([rng.uniform(-5, 5, (pairs, 3)), rng.normal(0, 1, (pairs, 3))])
    g = np.hstack([rng.uniform(-5, 5, (pairs, 3)), np.zeros((pairs, 3))])
    predicted = float(lqt.pair_costs(x, y, g).sum())

    @functools.lru_cache(maxsize=None)
    def weight(tau):
        return van_loan(lqt.F, lqt.G, lqt.Q_z, model.R, tau)[2]

    ticks = np.arange(int(round(duration / PERIOD))) * PERIOD
    poses = np.arange(1, int(duration * POSE_RATE)) / POSE_RATE
    poses = poses[rng.random(len(poses)) >= drop]
    events = sorted({*ticks.tolist(), *poses.tolist(), duration})
    pose_times = set(poses.tolist())
    assumed = (max(noise, 5e-4) if noise is not None else 1.0, 0.01)
    histories = [CommandHistory(model.safe_input()) for _ in range(pairs)]
    filters = [(PoseFilter.for_agent(model, histories[i], assumed, [0.5] * 3, exps),
                PoseFilter.for_target(regulator, g[i], assumed, [0.5] * 3, exps))
               for i in range(pairs)]
    if noise is not None:
        for i, (fa, ft) in enumerate(filters):
            fa.update(0.0, x[i, :3] + noise * rng.standard_normal(3))
            ft.update(0.0, y[i, :3] + noise * rng.standard_normal(3))
    u = np.zeros((pairs, 3))
    cost, t = 0.0, 0.0
    tick_set = set(ticks.tolist())
    for event in events:
        tau = event - t
        if tau > 0:
            z = lqt.shifted(x, y, g)
            w = np.hstack([z, u])
            cost += float(np.einsum('ki,ij,kj->', w, weight(round(tau, 12)), w))
            Phi, Gamma = exps.zoh(model, round(tau, 12))
            x = x @ Phi.T + u @ Gamma.T
            y = g + (y - g) @ exps.transition(regulator, round(tau, 12)).T
            t = event
        if noise is not None and event in pose_times:
            for i, (fa, ft) in enumerate(filters):
                fa.update(event, x[i, :3] + noise * rng.standard_normal(3))
                ft.update(event, y[i, :3] + noise * rng.standard_normal(3))
        if event in tick_set:
            if noise is None:
                xs, ys = x, y
            else:
                xs = np.array([fa.predict(event)[0] for fa, _ in filters])
                ys = np.array([ft.predict(event)[0] for _, ft in filters])
            u = lqt.control(xs, ys, g)
            for i in range(pairs):
                histories[i].hold(event, u[i])
    return cost, predicted


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--pairs', type=int, default=5)
    parser.add_argument('--seeds', type=int, default=3)
    parser.add_argument('--duration', type=float, default=10.0)
    args = parser.parse_args(argv)
    print(f'{args.pairs} DI pairs x {args.seeds} seeds, {args.duration} s, LQT at '
          f'{1 / PERIOD:g} Hz, poses at {POSE_RATE:g} Hz')
    print('| states | pose noise (mm) | dropped | cost / predicted optimum | wall s |')
    print('|---|---|---|---|---|')
    cases = [(None, 0.0)] + [(n, d) for n in (0.0, 0.003, 0.01) for d in (0.0, 0.1)]
    for noise, drop in cases:
        start = time.perf_counter()
        totals = np.array([run(s, args.pairs, args.duration, noise, drop)
                           for s in range(args.seeds)]).sum(axis=0)
        label = 'full (true)' if noise is None else 'PoseStamped + KF'
        mm = '–' if noise is None else f'{1e3 * noise:g}'
        print(f'| {label} | {mm} | {"–" if noise is None else f"{drop:.0%}"} | '
              f'{totals[0] / totals[1]:.5f} | {time.perf_counter() - start:.1f} |',
              flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
