# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Soak: many consecutive graph runs, and one big one, watching for leaks.

    python benchmarks/soak.py [--runs 20] [--agents 10] [--duration 2.0]
    python benchmarks/soak.py --big [--big-agents 100] [--big-rate 20]

Consecutive runs (default 20 × 10v10, 2 s of sim time at 50 Hz) go through
:class:`GraphRun` in this one process, as a study or a CI job would. After each run it
records the run's status and wall time, the processes left whose command line names the
run's log directory (a ``/proc`` scan: there must be none), this process's resident set
(VmRSS), threads and open files, and the ``/dev/shm/fastrtps_*`` segment count (shared
by every Fast DDS process on the machine, so only a trend means anything).

``--big`` runs one 100v100 scenario (20 Hz, the default 5 s) to its end and reports its
wall time, every process's peak resident set (VmHWM, read just before the graph is
stopped) and its cost against the reference simulator.

Not a pytest test: it takes minutes. Prints a table and, with ``--json FILE``, writes the
numbers.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import shutil
import sys
import tempfile
import time

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dot_assign_ros.core.scenario import builtin_scenario  # noqa: E402
from dot_assign_ros.core.simulator import simulate  # noqa: E402
from dot_assign_ros.tools.runner import GraphRun, RunStatus  # noqa: E402


def _status_kib(pid, key: str) -> int:
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith(f'{key}:'):
                return int(line.split()[1])
    except OSError:
        pass
    return 0


def processes_mentioning(text: str) -> list:
    """Live (non-zombie) processes whose command line contains ``text``."""
    found = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cmdline = (entry / 'cmdline').read_bytes().replace(b'\0', b' ').decode(
                errors='replace')
            status = (entry / 'status').read_text()
        except OSError:
            continue
        if text in cmdline and 'zombie' not in status:
            found.append(int(entry.name))
    return found


def shm_segments() -> int:
    return sum(1 for p in Path('/dev/shm').glob('fastrtps_*'))


def _self_sample() -> dict:
    return {'rss_mib': _status_kib('self', 'VmRSS') / 1024,
            'threads': _status_kib('self', 'Threads'),
            'fds': len(os.listdir('/proc/self/fd'))}


def consecutive(runs: int, agents: int, duration: float, domain_id: int, root: Path,
                executor: str) -> list:
    rows = []
    print(f'{"run":>3} {"status":>9} {"wall s":>7} {"leaked":>6} {"RSS MiB":>8} '
          f'{"threads":>7} {"fds":>4} {"shm":>4}', flush=True)
    for k in range(runs):
        scenario = builtin_scenario('double_integrator', agents, seed=k, duration=duration)
        run = GraphRun(scenario, 'dyn', domain_id=domain_id, log_dir=root / f'run_{k}',
                       executor=executor)
        start = time.monotonic()
        result = run.run()
        wall = time.monotonic() - start
        leaked = processes_mentioning(str(run.log_dir))
        row = {'run': k, 'status': result.status.value, 'wall_s': wall,
               'exit_codes': result.exit_codes, 'leaked': len(leaked), 'shm': shm_segments(),
               **_self_sample()}
        if result.status != RunStatus.SUCCEEDED:
            row['message'] = result.message
        rows.append(row)
        print(f'{k:>3} {row["status"]:>9} {wall:>7.1f} {len(leaked):>6} '
              f'{row["rss_mib"]:>8.1f} {row["threads"]:>7} {row["fds"]:>4} {row["shm"]:>4}',
              flush=True)
        shutil.rmtree(run.log_dir, ignore_errors=True)
    return rows


def big(agents: int, rate: float, domain_id: int, root: Path, executor: str,
        processes: int | None) -> dict:
    scenario = builtin_scenario('double_integrator', agents, seed=0,
                                control_period=1.0 / rate)
    run = GraphRun(scenario, 'dyn', domain_id=domain_id, log_dir=root / 'big',
                   executor=executor, controller_processes=processes)
    start = time.monotonic()
    hwm = {}
    try:
        run.start()
        finished = run.wait()
        hwm = {name: _status_kib(proc.pid, 'VmHWM') / 1024
               for name, proc in run.processes.items()}
    finally:
        codes = run.stop()
    wall = time.monotonic() - start
    result = run.result(RunStatus.SUCCEEDED if finished else RunStatus.FAILED, codes)
    reference = simulate(scenario, 'dyn', 'digital')
    out = {'agents': agents, 'targets': agents, 'rate_hz': rate, 'steps': scenario.num_steps,
           'controller_processes': run.controller_processes,
           'status': result.status.value, 'wall_s': wall,
           'sim_wall_s': result.summary.wall_time if result.summary else float('nan'),
           'real_time_factor': (result.summary.real_time_factor if result.summary
                                else float('nan')),
           'exit_codes': codes, 'peak_rss_mib': hwm,
           'runner_rss_mib': _status_kib('self', 'VmHWM') / 1024,
           'total_cost': result.total_cost, 'reference_cost': reference.total_cost,
           'relative_error': abs(result.total_cost - reference.total_cost)
           / abs(reference.total_cost),
           'leaked': len(processes_mentioning(str(run.log_dir)))}
    print(json.dumps(out, indent=2), flush=True)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--runs', type=int, default=20)
    parser.add_argument('--agents', type=int, default=10)
    parser.add_argument('--duration', type=float, default=2.0)
    parser.add_argument('--big', action='store_true', help='also one big run (100v100)')
    parser.add_argument('--big-agents', type=int, default=100)
    parser.add_argument('--big-rate', type=float, default=20.0)
    parser.add_argument('--processes', type=int,
                        help="controller processes of the big run (default: the runner's "
                             'split for its size)')
    parser.add_argument('--executor', default='events')
    parser.add_argument('--domain-id', type=int, default=int(os.environ.get('ROS_DOMAIN_ID',
                                                                            '0')))
    parser.add_argument('--json', help='write the numbers here')
    args = parser.parse_args(argv)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    root = Path(tempfile.mkdtemp(prefix='dot-assign-soak-'))
    report = {'machine': {'cpus': os.cpu_count(), 'load_avg_start': os.getloadavg()}}
    shm_before = shm_segments()
    try:
        if args.runs:
            rows = consecutive(args.runs, args.agents, args.duration, args.domain_id, root,
                               args.executor)
            rss = [r['rss_mib'] for r in rows]
            report['consecutive'] = {
                'runs': rows, 'agents': args.agents, 'duration': args.duration,
                'succeeded': sum(r['status'] == 'succeeded' for r in rows),
                'leaked_total': sum(r['leaked'] for r in rows),
                'rss_first_mib': rss[0], 'rss_last_mib': rss[-1],
                'rss_growth_after_first_mib': rss[-1] - rss[0],
                'rss_growth_per_run_kib': 1024 * (rss[-1] - rss[0]) / max(1, len(rss) - 1),
                'shm_before': shm_before, 'shm_after': shm_segments()}
            summary = {k: v for k, v in report['consecutive'].items() if k != 'runs'}
            print(json.dumps(summary, indent=2), flush=True)
        if args.big:
            report['big'] = big(args.big_agents, args.big_rate, args.domain_id, root,
                                args.executor, args.processes)
        report['machine']['load_avg_end'] = os.getloadavg()
    finally:
        shutil.rmtree(root, ignore_errors=True)
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2, default=str))
    ok = all(r['status'] == 'succeeded' and not r['leaked']
             for r in report.get('consecutive', {}).get('runs', []))
    ok = ok and report.get('big', {}).get('status', 'succeeded') == 'succeeded'
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
