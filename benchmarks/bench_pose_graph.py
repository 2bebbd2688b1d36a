# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""What flying on pose estimates costs through the graph (issue 23).

Two worlds in plain rclpy, tasked by ``assignment_node`` and ``controllers`` (live timing,
real processes), each seen as full states (``nav_msgs/Odometry`` at 37 Hz) or as poses only
(``PoseStamped`` at 120 Hz, σ = 0, 3, 10 mm on each coordinate, 0 / 10 % of the frames
dropped; the filters assume σ = 0.5 mm when the poses are exact):

* ``--world di`` (default): the mocap world of ``tests/graph/test_live_poses.py``
  (test_live's ``OdometryWorld``: 3 double-integrator agent→target pairs, commands applied
  from their stamps, states final, command_delay 0), seeds 39, 5, 16 drawing the world;
* ``--world velocity``: the issue's mocap world of ``tests/graph/test_vehicles.py``
  (``VehicleWorld('velocity')``: 3 velocity-controlled vehicles with a first-order lag,
  p' = v, v' = (v_cmd − v)/τ, τ = 0.1 s, taking ``TwistStamped``; integrated exactly, each
  command applied from its stamp, states final; the default command_delay of one period),
  seeds 1, 2 drawing the noise and the drops; ``VELOCITY_DURATION`` s from the plan.

For each case and seed: the world's exact cost of the plan's pairs from the plan's time over
the duration plus the digital LQT's cost-to-go at the end, over the predicted optimum
Σ z̃₀ᵀPz̃₀ of the optimal pairs on the world's *true* states at the plan's time.

    python benchmarks/bench_pose_graph.py [--world di|velocity] [--seeds ...]

Results: benchmarks/results/pose_graph.json (``di``) or mocap_velocity.json, and a markdown
table (stdout), with the machine's load average (this 2-core machine is shared).
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
from pathlib import Path
import signal
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from tests.domains import hold_domain  # noqa: E402
from tests.graph.test_live import _start, _stop, _world_setup, OdometryWorld, Poses  # noqa
from tests.graph.test_live_poses import _pose_fleet  # noqa: E402
from tests.graph.test_vehicles import (_fleet, _pricing, AGENTS, TARGETS,  # noqa: E402
                                       VehicleWorld)
from tests.unit.test_live import _fleet_file  # noqa: E402

DURATION = 10.0                   # s of world time from the plan
VELOCITY_DURATION = 6.0           # s: the velocity world (its loop settles in ≈ 3 s)
CASES = [None] + [(noise, drop) for noise in (0.0, 0.003, 0.01) for drop in (0.0, 0.1)]


def _best(cost) -> tuple:
    """(optimal assignment, its cost) of a cost matrix (agents × targets), by brute force."""
    total, best = min((sum(cost[i, j] for i, j in enumerate(p)), p)
                      for p in itertools.permutations(range(cost.shape[1])))
    return dict(enumerate(best)), float(total)


def _optimum(world, t, names, target_names) -> tuple:
    """(optimal assignment, Σ z̃₀ᵀPz̃₀) on the world's true states at ``t``."""
    with world.lock:
        x = np.array([world._agent_at(a, t) for a in names])
        y = np.array([world._target_at(n, t) for n in target_names])
    goals = np.array([world.goals[n] for n in target_names])
    return _best(world.lqt.cost_matrix(x, y, goals))


def run_case(case, seed: int, tmp: Path) -> dict:
    agents, targets, goals = _world_setup(seed=seed)
    names, target_names = list(agents), list(targets)
    with hold_domain() as domain:
        if case is None:
            fleet = _fleet_file(tmp, names, goals)
            world = OdometryWorld(domain, agents, targets, goals, final_states=True)
        else:
            noise, drop = case
            fleet = _pose_fleet(tmp, names, goals, max(noise, 0.0005))
            world = OdometryWorld(domain, agents, targets, goals, final_states=True,
                                  poses=Poses(noise=noise, drop=drop, rate=120.0,
                                              seed=seed))
        procs = _start(domain, tmp, fleet, names, '-p', 'agent_timeout:=30.0',
                       '-p', 'state_timeout:=30.0', '-p', 'command_delay:=0.0')
        try:
            assert world.wait_for(lambda m: m.get('/plan'), 300), 'no plan'
            plan = world.plans()[0]
            assert world.wait_for(lambda m: world.now() > plan.time + DURATION + 0.5, 120)
            accrued, remaining = world.cost_since(plan.time, plan.assignment, names,
                                                  target_names)
            optimal, optimum = _optimum(world, plan.time, names, target_names)
            plans = len(world.plans())
        finally:
            _stop(procs)
            world.close()
    return _row(case, seed, (accrued + remaining) / optimum, plan, optimal, plans, optimum)


def run_velocity_case(case, seed: int, tmp: Path) -> dict:
    """One run of the velocity world (``--world velocity``)."""
    names, target_names = list(AGENTS), list(TARGETS)
    fleet_model, lqt = _pricing(tmp, 'velocity')
    R = fleet_model.models[fleet_model.agent_models[0]].R
    goals = np.array([m.goal for m in fleet_model.targets])
    poses = None if case is None else Poses(noise=case[0], drop=case[1], rate=120.0,
                                            seed=seed)
    with hold_domain() as domain:
        fleet = _fleet(tmp, 'velocity', 'enu', poses=poses)
        world = VehicleWorld(domain, 'velocity', 'enu', AGENTS, TARGETS, poses=poses)
        procs = _start(domain, tmp, fleet, names, '-p', 'agent_timeout:=30.0',
                       '-p', 'state_timeout:=30.0')
        try:
            assert world.wait_for(lambda m: m.get('/plan'), 300), 'no plan'
            plan = world.plans()[0]
            t1 = plan.time + VELOCITY_DURATION
            # The record is final to t1 once every agent has commanded after it.
            assert world.wait_for(lambda m: min(world.newest_stamp.values()) > t1, 120)
            cost = world.cost_since(plan.time, t1, plan.assignment, names, target_names,
                                    lqt, R)
            with world.lock:
                x = np.array([world.state_at(a, plan.time) for a in names])
            optimal, optimum = _best(lqt.cost_matrix(x, goals, goals))
            plans = len(world.plans())
        finally:
            try:
                _stop(procs)
                clean = True
            except AssertionError:       # e.g. the DDS teardown hang (README, FAULTS)
                clean = False
            world.close()
    return {**_row(case, seed, cost / optimum, plan, optimal, plans, optimum),
            'clean_exit': clean}


def _row(case, seed, ratio, plan, optimal, plans, optimum) -> dict:
    return {'states': 'full' if case is None else 'poses',
            'noise_mm': None if case is None else 1e3 * case[0],
            'dropped': None if case is None else case[1], 'seed': seed,
            'ratio': ratio, 'optimal_pairs': plan.assignment == optimal,
            'plans': plans, 'predicted_over_true': plan.predicted_cost / optimum}


WORLDS = {'di': (run_case, [39, 5, 16], 'pose_graph.json'),
          'velocity': (run_velocity_case, [1, 2], 'mocap_velocity.json')}


def main():
    # As tests/conftest.py: localhost discovery, and SIGINT reaching the nodes it starts
    # (a background job starts with SIGINT ignored, which its children would inherit).
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--world', choices=sorted(WORLDS), default='di')
    parser.add_argument('--seeds', type=int, nargs='+',
                        help='default: 39 5 16 (di), 1 2 (velocity)')
    options = parser.parse_args()
    run, seeds, name = WORLDS[options.world]
    rows, loads = [], []
    started = time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())
    t_start = time.monotonic()
    for case in CASES:
        for seed in options.seeds or seeds:
            with tempfile.TemporaryDirectory() as tmp:
                rows.append(run(case, seed, Path(tmp)))
            loads.append(os.getloadavg()[0])
            print(rows[-1], f'load {loads[-1]:.2f}', flush=True)
    wall = time.monotonic() - t_start
    out = ROOT / 'benchmarks' / 'results' / name
    out.write_text(json.dumps({'date': started, 'world': options.world, 'wall_s': wall,
                               'load_1min': loads, 'rows': rows}, indent=1))
    print(f'\n{started}, world {options.world}, {wall:.0f} s, '
          f'load {min(loads):.1f}-{max(loads):.1f}\n')
    print('| states | pose noise (mm) | dropped | cost / predicted optimum (mean, max over '
          "seeds) | optimal pairs | plans | planner's prediction off by (max) |")
    print('|---|---|---|---|---|---|---|')
    for case in CASES:
        sel = [r for r in rows if (r['states'] == 'full') == (case is None)
               and (case is None or (r['noise_mm'] == 1e3 * case[0]
                                     and r['dropped'] == case[1]))]
        ratios = [r['ratio'] for r in sel]
        off = max(abs(r['predicted_over_true'] - 1.0) for r in sel)
        label = ('full (Odometry, 37 Hz)', '–', '–') if case is None else (
            'PoseStamped + KF (120 Hz)', f'{1e3 * case[0]:g}', f'{100 * case[1]:g} %')
        print(f'| {" | ".join(label)} | {np.mean(ratios):.4f}, {max(ratios):.4f} | '
              f'{sum(r["optimal_pairs"] for r in sel)}/{len(sel)} | '
              f'{sorted(set(r["plans"] for r in sel))} | {off:.2g} |')


if __name__ == '__main__':
    main()
