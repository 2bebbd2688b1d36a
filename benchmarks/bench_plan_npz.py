#!/usr/bin/env python3
# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""A user's own large swarm planned from a file: ``dot-assign plan --scenario FILE.npz``.

    nice -n 10 python benchmarks/bench_plan_npz.py [--agents 100000] [--seed 7]

Writes an n × n double-integrator ``.npz`` scenario of random states drawn here (the paper's
ranges: positions U(−1000, 1000) m, agent velocities U(−5000, 5000) m/s, target velocities
U(−1000, 1000) m/s, goals at rest at U(−1000, 1000) m; ``models`` left out, the model is a
built-in), then runs the CLI on it under ``/usr/bin/time -v`` in its own process: wall time,
peak RSS, the plan's certificate. Certified means the sparse solver's own rule, gap bound
≤ 1e-9 · the plan's cost. Target (issue 24): 10⁵ × 10⁵ in < 150 s and < 4 GB, certified.
Writes ``benchmarks/results/plan_npz.json``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
from pathlib import Path
import re
import subprocess
import sys
import tempfile
import time

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

TARGET_S, TARGET_MB = 150.0, 4096.0


def write_swarm(path: Path, n: int, seed: int) -> None:
    """An n × n double-integrator scenario of random states as an .npz."""
    import numpy as np
    rng = np.random.default_rng(seed)
    names = np.array(['double_integrator'] * n)
    agents = np.hstack([rng.uniform(-1000, 1000, (n, 3)), rng.uniform(-5000, 5000, (n, 3))])
    targets = np.hstack([rng.uniform(-1000, 1000, (n, 3)), rng.uniform(-1000, 1000, (n, 3))])
    goals = np.hstack([rng.uniform(-1000, 1000, (n, 3)), np.zeros((n, 3))])
    with path.open('wb') as stream:
        np.savez(stream, name=np.array(f'own_di_{n}v{n}'), agent_models=names,
                 target_models=names, agent_states=agents, target_states=targets,
                 target_goals=goals, control_period=np.array(0.02), seed=np.array(seed))


def _time_v(stderr: str, label: str) -> str:
    match = re.search(rf'{re.escape(label)}: (.+)', stderr)
    return match.group(1).strip() if match else ''


def _wall_seconds(text: str) -> float:
    parts = [float(p) for p in text.split(':')]     # [h:]m:s
    return sum(p * 60 ** k for k, p in enumerate(reversed(parts)))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--agents', type=int, default=100_000, help='n = m (default 10⁵)')
    parser.add_argument('--seed', type=int, default=7)
    parser.add_argument('--out', default=str(HERE / 'results' / 'plan_npz.json'))
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / 'swarm.npz'
        start = time.perf_counter()
        write_swarm(path, args.agents, args.seed)
        write_s = time.perf_counter() - start
        command = ['/usr/bin/time', '-v', sys.executable, '-m', 'dot_assign_ros.cli', 'plan',
                   '--scenario', str(path), '--json']
        env = dict(os.environ, PYTHONPATH=str(REPO))
        start = time.perf_counter()
        proc = subprocess.run(command, capture_output=True, text=True, env=env, cwd=REPO)
        wall = time.perf_counter() - start
        file_bytes = path.stat().st_size
    if proc.returncode != 0:
        print(proc.stdout, proc.stderr, sep='\n', file=sys.stderr)
        return proc.returncode
    summary = json.loads(proc.stdout)
    peak_mb = int(_time_v(proc.stderr, 'Maximum resident set size (kbytes)')) / 1024
    cert = summary['certificate']
    certified = bool(cert) and cert['gap_bound'] <= 1e-9 * max(1.0, abs(summary['predicted_cost']))
    niced = ['nice', '-n', str(os.nice(0))] if os.nice(0) else []
    record = dict(date=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds'),
                  command=' '.join([*niced, 'python', *sys.argv]),
                  agents=args.agents, seed=args.seed, file_bytes=file_bytes, write_s=write_s,
                  wall_s=wall, time_v_wall_s=_wall_seconds(
                      _time_v(proc.stderr, 'Elapsed (wall clock) time (h:mm:ss or m:ss)')),
                  user_s=float(_time_v(proc.stderr, 'User time (seconds)')),
                  peak_rss_mb=peak_mb, certified=certified, solver=summary['solver'],
                  predicted_cost=summary['predicted_cost'], certificate=cert,
                  timings=summary['timings'], loadavg=os.getloadavg(),
                  met=bool(wall < TARGET_S and peak_mb < TARGET_MB and certified))
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(record, indent=2))
    print('| n = m | file MB | wall s | plan s (design / cost / solve) | peak RSS MB | solver '
          '| gap bound | certified | < 150 s, < 4 GB |')
    print('|---|---|---|---|---|---|---|---|---|')
    t = summary['timings']
    print(f'| {args.agents} | {file_bytes / 1e6:.1f} | {wall:.1f} | {t["plan_s"]:.1f} '
          f'({t["design_s"]:.1f} / {t["cost_s"]:.1f} / {t["solve_s"]:.1f}) | {peak_mb:.0f} '
          f'| {summary["solver"]} | {cert.get("gap_bound", float("nan")):.3g} | {certified} '
          f'| {"met" if record["met"] else "not met"} |')
    print(f'load average {record["loadavg"]}; wrote {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
