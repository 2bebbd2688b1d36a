#!/usr/bin/env python3
# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0
"""Study engines: the default study's runs on a process pool, a LocalCluster, a scheduler.

    python benchmarks/bench_study.py [--mode digital] [--workers 2] [--repeat 3] [--quick]

Runs the task list of the default ``dot-assign study`` (100 realizations each of
5v5, 10v10, 20v20, one 100v100, one quadcopter 5v5, both policies: 604 runs) in
digital mode through three engines, each with ``--workers`` worker processes of
one thread and one BLAS thread:

* **pool**: ``dot-assign study`` before Dask — a spawn ``ProcessPoolExecutor``
  (initializer ``threadpool_limits(1)``), every run submitted, gathered as completed;
* **LocalCluster**: :class:`dot_assign_ros.tools.studies.cluster.StudyCluster` as ``dot-assign
  study`` starts it (worker processes on 127.0.0.1);
* **scheduler**: a ``dask scheduler`` and ``--workers`` ``dask worker --nthreads 1``
  processes started here on 127.0.0.1 (free ports), the study's client connected to it
  as ``dot-assign study --scheduler`` does.

*engine wall* counts from starting the pool / cluster (the scheduler's own start is
reported apart: an existing cluster is already up) to the last result, building the
runs' scenarios (as ``dot-assign study`` does, while the first runs go) included;
*runs wall* from the first submit to the last result. The rows of all engines are checked to be
identical. Prints a markdown table and writes ``benchmarks/results/study.json``.
"""

from __future__ import annotations

import argparse
from concurrent.futures import as_completed, ProcessPoolExecutor
import json
import multiprocessing
import os
from pathlib import Path
import platform
import signal
import subprocess
import sys
import tempfile
import time

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from dot_assign_ros.tools.studies import cluster, figures, spec, study  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402


def _one_blas_thread():
    threadpool_limits(1)


def _rows(outputs) -> list:
    rows, _ = figures.collect(outputs)
    return sorted(rows, key=study.row_order)


def _same_rows(a, b) -> bool:
    fields = spec.CSV_FIELDS
    return [[r[f] for f in fields] for r in a] == [[r[f] for f in fields] for r in b]


def run_pool(specs, workers: int) -> dict:
    start = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers,
                             mp_context=multiprocessing.get_context('spawn'),
                             initializer=_one_blas_thread) as pool:
        submitted = time.perf_counter()
        futures = [pool.submit(spec.run_task, spec.StudyTask(s, s.scenario()))
                   for s in specs]
        outputs = [f.result() for f in as_completed(futures)]
        done = time.perf_counter()
    return {'engine_wall_s': done - start, 'runs_wall_s': done - submitted,
            'startup_s': submitted - start, 'rows': _rows(outputs)}


def run_cluster(specs, workers: int, scheduler: str | None = None) -> dict:
    start = time.perf_counter()
    with cluster.StudyCluster(workers, scheduler) as engine:
        submitted = time.perf_counter()
        outputs = engine.run(specs)
        done = time.perf_counter()
        count = engine.worker_count()
    return {'engine_wall_s': done - start, 'runs_wall_s': done - submitted,
            'startup_s': submitted - start, 'workers_seen': count, 'rows': _rows(outputs)}


class DaskProcesses:
    """A `dask scheduler` and ``workers`` `dask worker --nthreads 1` on 127.0.0.1."""

    def __init__(self, workers: int, root: Path):
        self.workers, self.root = workers, root
        self.processes, self.address = [], None

    def _start(self, *args, log):
        dask_cli = Path(sys.executable).with_name('dask')
        return subprocess.Popen([str(dask_cli), *args], stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)

    def __enter__(self):
        import distributed
        start = time.perf_counter()
        file = self.root / 'scheduler.json'
        self.processes.append(self._start(
            'scheduler', '--host', '127.0.0.1', '--port', '0', '--no-dashboard',
            '--dashboard-address', '127.0.0.1:0', '--scheduler-file', str(file),
            log=open(self.root / 'scheduler.log', 'w')))
        deadline = time.monotonic() + 120
        while not file.exists() or not file.read_text().strip():
            if time.monotonic() > deadline or self.processes[0].poll() is not None:
                raise RuntimeError('the dask scheduler did not start')
            time.sleep(0.1)
        self.address = json.loads(file.read_text())['address']
        for index in range(self.workers):
            self.processes.append(self._start(
                'worker', self.address, '--host', '127.0.0.1', '--nthreads', '1',
                '--no-dashboard', '--name', f'bench{index}',
                log=open(self.root / f'worker{index}.log', 'w')))
        with distributed.Client(self.address, timeout=120) as client:
            client.wait_for_workers(self.workers, timeout=120)
        self.startup_s = time.perf_counter() - start
        return self

    def __exit__(self, *exc):
        for process in reversed(self.processes):
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGTERM)
                try:
                    process.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    os.killpg(process.pid, signal.SIGKILL)
                    process.wait(timeout=30)
        return False


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--mode', choices=('digital', 'continuous'), default='digital')
    parser.add_argument('--workers', type=int, default=2)
    parser.add_argument('--quick', action='store_true',
                        help='5v5 × 10 realizations only (a smoke run)')
    parser.add_argument('--engines', nargs='+', default=['pool', 'local', 'scheduler'],
                        choices=('pool', 'local', 'scheduler'))
    parser.add_argument('--repeat', type=int, default=1,
                        help='run the engines this many times, interleaved, and report '
                             "each engine's median (the load of a 2-core machine drifts)")
    parser.add_argument('--out', default=str(HERE / 'results' / 'study.json'))
    args = parser.parse_args(argv)

    if args.quick:
        study = dict(sizes=[5], realizations=10, big=0, quad_realizations=0)
    else:
        study = dict(sizes=[5, 10, 20], realizations=100, big=100, quad_realizations=1)
    specs = spec.study_specs(mode=args.mode, **study)
    trials = {engine: [] for engine in args.engines}
    for trial in range(args.repeat):
        for engine in args.engines:
            load = os.getloadavg()
            if engine == 'pool':
                result = run_pool(specs, args.workers)
            elif engine == 'local':
                result = run_cluster(specs, args.workers)
            else:
                with tempfile.TemporaryDirectory() as root, \
                        DaskProcesses(args.workers, Path(root)) as cluster:
                    result = run_cluster(specs, args.workers, cluster.address)
                    result['scheduler_startup_s'] = cluster.startup_s
            result['load_average_before'] = load
            result['load_average_after'] = os.getloadavg()
            trials[engine].append(result)
            print(f'{engine} (trial {trial + 1}): {result["engine_wall_s"]:.1f} s', flush=True)
    first = trials[args.engines[0]][0]['rows']
    identical = all(_same_rows(first, r['rows']) for runs in trials.values() for r in runs)
    results = {}
    for engine, runs in trials.items():
        for result in runs:
            del result['rows']
        walls = sorted(r['engine_wall_s'] for r in runs)
        median = min(runs, key=lambda r: abs(r['engine_wall_s'] - walls[len(walls) // 2]))
        results[engine] = dict(median, trials=runs)

    names = {'pool': 'ProcessPoolExecutor (before Dask)', 'local': 'LocalCluster',
             'scheduler': f'dask scheduler + {args.workers} dask workers'}
    print(f'\n{len(specs)} runs, {args.mode} mode, {args.workers} worker processes; '
          f'rows identical across engines: {identical}; median of {args.repeat} '
          f'interleaved trial(s)\n')
    print('| engine | engine wall (s) | runs wall (s) | startup (s) | load avg before / after |')
    print('|---|---|---|---|---|')
    for engine, r in results.items():
        startup = f'{r["startup_s"]:.1f}'
        if 'scheduler_startup_s' in r:
            startup += f' (+ {r["scheduler_startup_s"]:.1f} cluster start)'
        print(f'| {names[engine]} | {r["engine_wall_s"]:.1f} | {r["runs_wall_s"]:.1f} | '
              f'{startup} | {r["load_average_before"][0]:.1f} / '
              f'{r["load_average_after"][0]:.1f} |')
    report = {'meta': {'python': platform.python_version(), 'cpu_count': os.cpu_count(),
                       'mode': args.mode, 'workers': args.workers, 'runs': len(specs),
                       'study': study, 'quick': args.quick, 'repeat': args.repeat,
                       'command': 'python benchmarks/bench_study.py ' + ' '.join(
                           sys.argv[1:] if argv is None else argv),
                       'rows_identical': identical},
              'engines': results}
    if not args.quick:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(report, indent=2))
    return 0 if identical else 1


if __name__ == '__main__':
    sys.exit(main())
