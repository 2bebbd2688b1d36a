#!/usr/bin/env python3
# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0
"""Output-tracking benchmark: every built-in (agent model, target model) pair.

    python benchmarks/bench_hetero.py [--draws 10000] [--n 1000]

Prints a markdown table and writes ``benchmarks/results/hetero.json``. Per pair:
the Riccati design time (continuous CARE and digital DARE at h = 0.01 s), the
digital closed loop's spectral radius, the continuous closed loop's slowest and
fastest pole (|λ|, rad/s), and the digital cost's excess over the continuous
optimum over ``--draws`` paper-range states (mean of the sums, worst single
pair). Then the cost-matrix build of a mixed swarm (half quadcopters, half double
integrators on each side, per-class state arrays) against a homogeneous one of the
same size, n × n. BLAS runs on one thread (threadpoolctl): on this shared 2-core
machine a second OpenBLAS thread makes a (500, 12) × (12, 500) product take 0.1 s
instead of 0.3 ms whenever the other core is busy.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys
import time

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from dot_assign_ros.core.lqt import ContinuousLQT, DigitalLQT  # noqa: E402
from dot_assign_ros.core.models import get_model  # noqa: E402
from dot_assign_ros.core.planning import Pricing  # noqa: E402
import numpy as np  # noqa: E402

DI, QUAD = 'double_integrator', 'quadcopter'
PAIRS = [(DI, DI), (DI, QUAD), (QUAD, DI), (QUAD, QUAD)]
PERIOD = 0.01


def paper_states(name, rng, k, role):
    """States (k, d) from the paper's ranges; role 'agent', 'target' or 'goal'."""
    if name == DI:
        if role == 'goal':
            return np.hstack([rng.uniform(-1000, 1000, (k, 3)), np.zeros((k, 3))])
        speed = 5000 if role == 'agent' else 1000
        return np.hstack([rng.uniform(-1000, 1000, (k, 3)), rng.uniform(-speed, speed, (k, 3))])
    if role == 'goal':
        return np.hstack([rng.uniform(-100, 100, (k, 3)), np.zeros((k, 9))])
    speed = 500 if role == 'agent' else 50
    return np.hstack([rng.uniform(-100, 100, (k, 3)), rng.uniform(-2 * np.pi, 2 * np.pi, (k, 3)),
                      rng.uniform(-speed, speed, (k, 3)), rng.uniform(-25, 25, (k, 3))])


def timed(make, repeats=3):
    best, value = float('inf'), None
    for _ in range(repeats):
        start = time.perf_counter()
        value = make()
        best = min(best, time.perf_counter() - start)
    return best, value


def pair_row(agent_name, target_name, draws):
    agent, target = get_model(agent_name), get_model(target_name)
    care_s, continuous = timed(lambda: ContinuousLQT(agent, target))
    dare_s, digital = timed(lambda: DigitalLQT(agent, target, PERIOD))
    rng = np.random.default_rng(0)
    x = paper_states(agent_name, rng, draws, 'agent')
    y = paper_states(target_name, rng, draws, 'target')
    g = paper_states(target_name, rng, draws, 'goal')
    J_c, J_d = continuous.pair_costs(x, y, g), digital.pair_costs(x, y, g)
    poles = np.abs(continuous.closed_loop_poles())
    return dict(agent=agent_name, target=target_name, care_s=care_s, dare_s=dare_s,
                spectral_radius=digital.spectral_radius, slowest_pole=float(poles.min()),
                fastest_pole=float(poles.max()),
                excess_mean=float(J_d.sum() / J_c.sum() - 1),
                excess_max=float(np.max(J_d / J_c - 1)),
                projected_out=0 if continuous.T_z is None
                else continuous.F.shape[0] - continuous.T_z.shape[1])


def matrix_rows(n):
    models = {DI: get_model(DI), QUAD: get_model(QUAD)}
    pricing = Pricing(models, 'digital', PERIOD)
    pricing.prepare([DI, QUAD], [DI, QUAD])
    rng = np.random.default_rng(1)
    rows = []
    half = n // 2
    names = [QUAD] * half + [DI] * (n - half)
    mixed = [{c: paper_states(c, rng, names.count(c), role) for c in (QUAD, DI)}
             for role in ('agent', 'target', 'goal')]
    seconds, C = timed(lambda: pricing.cost_matrix(names, mixed[0], names, mixed[1], mixed[2]))
    rows.append(dict(swarm=f'mixed {half} quad + {n - half} DI', n=n, seconds=seconds,
                     finite=bool(np.isfinite(C).all())))
    for name in (DI, QUAD):
        states = [paper_states(name, rng, n, role) for role in ('agent', 'target', 'goal')]
        seconds, _ = timed(lambda: pricing.cost_matrix([name] * n, states[0], [name] * n,
                                                       states[1], states[2]))
        rows.append(dict(swarm=f'homogeneous {name}', n=n, seconds=seconds, finite=True))
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--draws', type=int, default=10000)
    parser.add_argument('--n', type=int, default=1000)
    args, _ = parser.parse_known_args(argv)       # `make bench ARGS=...` passes others on
    from threadpoolctl import threadpool_limits
    threadpool_limits(1)
    pairs = [pair_row(a, t, args.draws) for a, t in PAIRS]
    print(f'| agent → target | CARE s | DARE s (h = {PERIOD}) | spectral radius | '
          '|λ| slowest..fastest (rad/s) | digital excess mean / worst | projected out |')
    print('|---|---|---|---|---|---|---|')
    for r in pairs:
        print(f'| {r["agent"]} → {r["target"]} | {r["care_s"]:.4f} | {r["dare_s"]:.4f} | '
              f'{r["spectral_radius"]:.4f} | {r["slowest_pole"]:.2f}..{r["fastest_pole"]:.1f} | '
              f'{100 * r["excess_mean"]:.3f} % / {100 * r["excess_max"]:.2f} % | '
              f'{r["projected_out"]} |')
    matrices = matrix_rows(args.n)
    print(f'\n| swarm ({args.n} × {args.n}) | cost matrix s |')
    print('|---|---|')
    for r in matrices:
        print(f'| {r["swarm"]} | {r["seconds"]:.4f} |')
    out = HERE / 'results' / 'hetero.json'
    out.write_text(json.dumps(dict(draws=args.draws, period=PERIOD, pairs=pairs,
                                   matrices=matrices), indent=1) + '\n')
    print(f'\nwrote {out.relative_to(REPO)}')


if __name__ == '__main__':
    main()
