# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Lockstep speed of the real node graph: steps per second and real-time factor.

Runs the default (dyn) graph for each case and reads the simulator's own
timing from its summary: *lockstep* speed is ``steps_per_second`` from the
first commanded step to the last (the steady state, which the targets are
about); the *run* real-time factor also counts the wait for the first plan
(``wall_time`` from the first published state). Process start-up and shutdown
are excluded and reported separately as the graph's wall time.

    python benchmarks/bench_graph.py                 # the README table
    python benchmarks/bench_graph.py --quick         # 10v10 only, 1 and 2 processes
    python benchmarks/bench_graph.py --agents 500 --rate 10 --duration 3 --processes 2 \
        --executors events                           # one case of your own size

Results go to benchmarks/results/graph.json and a markdown table on stdout.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import sys

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dot_assign_ros.core.scenario import builtin_scenario  # noqa: E402
from dot_assign_ros.tools.runner import GraphRun, RunStatus  # noqa: E402

CASES = [  # (agents, rate Hz, sim seconds)
    (10, 50.0, 4.0),
    (100, 20.0, 2.0),
]


def run_case(agents, rate, duration, processes, executor, domain_id):
    scenario = builtin_scenario('double_integrator', agents, seed=0, duration=duration,
                                control_period=1.0 / rate)
    result = GraphRun(scenario, 'dyn', domain_id=domain_id, controller_processes=processes,
                      executor=executor, command_timeout=30.0).run(timeout=900)
    if result.status != RunStatus.SUCCEEDED:
        return {'agents': agents, 'rate': rate, 'processes': processes, 'executor': executor,
                'status': result.status.value, 'message': result.message}
    wall = result.summary.wall_time
    steps = result.summary.steps
    steps_per_second = result.summary.steps_per_second
    return {'agents': agents, 'rate': rate, 'processes': processes, 'executor': executor,
            'status': 'ok', 'steps': steps, 'sim_wall_time': wall,
            'steps_per_second': steps_per_second,
            'real_time_factor': steps_per_second / rate,
            'run_real_time_factor': duration / wall,
            'assignment_time': result.summary.assignment_time,
            'graph_wall_time': result.wall_time,
            'total_over_optimum': result.total_cost / result.predicted_optimum}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--quick', action='store_true')
    parser.add_argument('--agents', type=int, help='one case: agents (and as many targets)')
    parser.add_argument('--rate', type=float, default=50.0, help='with --agents: Hz')
    parser.add_argument('--duration', type=float, default=4.0, help='with --agents: sim s')
    parser.add_argument('--processes', type=int, nargs='+', default=[1, 2, 4])
    parser.add_argument('--executors', nargs='+', default=['events', 'single'])
    parser.add_argument('--domain-id', type=int, default=int(os.environ.get('BENCH_DOMAIN',
                                                                            '120')))
    parser.add_argument('--out', default=str(Path(__file__).parent / 'results' / 'graph.json'))
    args = parser.parse_args(argv)
    cases = CASES[:1] if args.quick else CASES
    if args.agents:
        cases = [(args.agents, args.rate, args.duration)]
    processes = [1, 2] if args.quick else args.processes
    rows = []
    for agents, rate, duration in cases:
        for executor in args.executors:
            for p in processes:
                row = run_case(agents, rate, duration, p, executor, args.domain_id)
                rows.append(row)
                print(json.dumps(row), flush=True)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(rows, indent=2))
    print('\n| swarm | rate | executor | controller processes | lockstep steps/s |'
          ' real-time factor | run real-time factor | graph wall (s) |')
    print('|---|---|---|---|---|---|---|---|')
    for r in rows:
        if r['status'] != 'ok':
            print(f"| {r['agents']}v{r['agents']} | {r['rate']:g} Hz | {r['executor']} | "
                  f"{r['processes']} | {r['status']} | | | |")
            continue
        print(f"| {r['agents']}v{r['agents']} | {r['rate']:g} Hz | {r['executor']} | "
              f"{r['processes']} | {r['steps_per_second']:.1f} | "
              f"{r['real_time_factor']:.2f}× | {r['run_real_time_factor']:.2f}× | "
              f"{r['graph_wall_time']:.1f} |")
    return 0


if __name__ == '__main__':
    sys.exit(main())
