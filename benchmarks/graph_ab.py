#!/usr/bin/env python3
# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Lockstep graph speed, this tree against another, the whole ``dot-assign run`` in turn.

    python benchmarks/graph_ab.py --before DIR [--agents 10] [--rate 50]
        [--duration 10] [--pairs 3] [--domain-id 97] [--label TEXT] [--out FILE]

*After* is the package as installed in this interpreter (``make venv``); *before* is the
same interpreter with ``PYTHONPATH=DIR``, a checkout (``git archive``) of the tree to
compare against, so that every process of the graph imports its ``dot_assign_ros``. The
runs go after, before, after, before, ... (``--pairs`` of each, one warm-up pair first,
not counted), so a drift of the shared machine's load falls on both alike; each run is
``dot-assign run --agents N --rate R --duration D --domain-id ID --json`` (double
integrators, dyn, lockstep) and its lockstep speed is the summary's ``steps_per_second``
(the first commanded step to the last: start-up and shutdown excluded), and its CPU time
is every process of the run (user + system, ``RUSAGE_CHILDREN``: start-up included), the
figure a loaded machine inflates least. Prints each run
and a row of medians, and appends the case to ``--out``
(``benchmarks/results/graph_ab.json``) with the load average and every run's total cost
and drops (the two trees must agree on the cost bit for bit).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
from pathlib import Path
import resource
import statistics
import subprocess
import sys

HERE = Path(__file__).resolve().parent


def one_run(command: list, before: str | None) -> dict:
    """The summary fields of one ``dot-assign run --json`` (before: with PYTHONPATH)."""
    env = dict(os.environ)
    env.pop('PYTHONPATH', None)
    if before:
        env['PYTHONPATH'] = before
    used = resource.getrusage(resource.RUSAGE_CHILDREN)
    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=900)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - used.ru_utime) + (after.ru_stime - used.ru_stime)
    try:
        result = json.loads(done.stdout)
    except json.JSONDecodeError:
        return {'status': f'no JSON (exit {done.returncode})', 'stderr': done.stderr[-2000:]}
    row = {key: result.get(key) for key in ('status', 'steps_per_second', 'total_cost',
                                            'dropped_messages', 'graph_wall_time',
                                            'wall_time', 'lost_agents')}
    row['cpu_s'] = cpu          # every process of the run (each waited for by its parent)
    return row


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--before', required=True, help='a checkout of the tree to compare')
    parser.add_argument('--agents', type=int, default=10)
    parser.add_argument('--rate', type=float, default=50.0)
    parser.add_argument('--duration', type=float, default=10.0)
    parser.add_argument('--pairs', type=int, default=3)
    parser.add_argument('--domain-id', type=int,
                        default=int(os.environ.get('ROS_DOMAIN_ID', '97')))
    parser.add_argument('--label', default='')
    parser.add_argument('--out', default=str(HERE / 'results' / 'graph_ab.json'))
    args = parser.parse_args(argv)
    before = str(Path(args.before).resolve())
    if not (Path(before) / 'dot_assign_ros' / '__init__.py').is_file():
        parser.error(f'--before {args.before}: no dot_assign_ros package in it')
    cli = str(Path(sys.executable).with_name('dot-assign'))
    command = [cli, 'run', '--agents', str(args.agents), '--rate', f'{args.rate:g}',
               '--duration', f'{args.duration:g}', '--domain-id', str(args.domain_id),
               '--json']
    load = [os.getloadavg()[0]]
    runs = {'after': [], 'before': []}
    for k in range(args.pairs + 1):
        for name, path in (('after', None), ('before', before)):
            row = one_run(command, path)
            load.append(os.getloadavg()[0])
            print(name, 'warm-up' if k == 0 else k, json.dumps(row), flush=True)
            if k:
                runs[name].append(row)
    speed = {name: [r['steps_per_second'] for r in rows if r.get('steps_per_second')]
             for name, rows in runs.items()}
    ratios = [a / b for a, b in zip(speed['after'], speed['before'])]
    cpu = {name: [r['cpu_s'] for r in rows if r.get('cpu_s')] for name, rows in runs.items()}
    case = {
        'date': datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds'),
        'label': args.label, 'command': ' '.join(['dot-assign', *command[1:]]),
        'before': before, 'load_average_1min': [min(load), max(load)],
        'runs': runs, 'median_after': statistics.median(speed['after']) if speed['after']
        else None,
        'median_before': statistics.median(speed['before']) if speed['before'] else None,
        'pairwise_ratio_median': statistics.median(ratios) if ratios else None,
        'cpu_s_median_after': statistics.median(cpu['after']) if cpu['after'] else None,
        'cpu_s_median_before': statistics.median(cpu['before']) if cpu['before'] else None,
        'total_costs': sorted({r.get('total_cost') for rows in runs.values() for r in rows},
                              key=str),
    }
    out = Path(args.out)
    cases = json.loads(out.read_text()) if out.exists() else []
    cases.append(case)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(cases, indent=2))
    ratio = case['pairwise_ratio_median'] or float('nan')
    cells = [f'{args.agents}v{args.agents}', f'{args.rate:g} Hz', f'{args.duration:g} s',
             f'{min(load):.1f}-{max(load):.1f}',
             f'{len(speed["before"])} + {len(speed["after"])}', _spread(speed['before']),
             _spread(speed['after']), f'{ratio:.2f}']
    print('| ' + ' | '.join(cells) + ' |')
    print(f'total costs: {case["total_costs"]}; wrote {out}')
    return 0


def _spread(values) -> str:
    if not values:
        return '–'
    return f'{min(values):.0f}–{max(values):.0f}, median {statistics.median(values):.0f}'


if __name__ == '__main__':
    sys.exit(main())
