# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Shutdown soak: many consecutive ``dot-assign run`` invocations, each must exit 0.

    python benchmarks/shutdown_soak.py --runs 50 --policy emd [--agents 10] [--json FILE]
    python benchmarks/shutdown_soak.py --runs 50 --policy dyn --dump-stuck 3

Each run is the command line a user types (``dot-assign run --agents 10 --policy …`` as
a subprocess, on its own ROS_DOMAIN_ID), so the whole stop path is exercised: the sim's
summary, the runner's SIGINT to every node, each node's exit. A run counts as clean when
the CLI exits 0, every node's exit code in its JSON result is 0 and no process of the run
is left. A failed run's log tails are printed. Runs in which a node's DDS teardown hung
and its exit watchdog ended it (``process.ExitWatchdog``: exit code kept, stacks in
the log) are counted apart: clean, but not silent.

``--dump-stuck S``: a node still alive ``S`` s after the summary was logged gets a
``py-spy dump`` (py-spy must be installed; it is a diagnosis tool, not a requirement).

Run it inside ``unshare -n`` on a shared machine. Not a pytest test: 50 runs take minutes.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import tempfile
import time

from dot_assign_ros.ros.supervisor import ended_by_watchdog


def processes_mentioning(text: str) -> list:
    """(pid, cmdline) of live (non-zombie) processes whose command line contains ``text``."""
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
        state = next((ln for ln in status.splitlines() if ln.startswith('State:')), '')
        if text in cmdline and 'zombie' not in state:
            found.append((int(entry.name), cmdline))
    return found


def _dump(pid: int) -> str:
    py_spy = shutil.which('py-spy') or str(Path(sys.executable).with_name('py-spy'))
    if not Path(py_spy).exists():
        return '(py-spy not installed)'
    done = subprocess.run([py_spy, 'dump', '--native', '--pid', str(pid)],
                          capture_output=True, text=True, timeout=60, check=False)
    return done.stdout + done.stderr


def one_run(k: int, args, root: Path) -> dict:
    log_dir = root / f'run_{k}'
    argv = [sys.executable, '-m', 'dot_assign_ros.cli', 'run', '--agents', str(args.agents),
            '--policy', args.policy, '--seed', str(k), '--domain-id',
            str(args.domain_id + k % 50), '--log-dir', str(log_dir), '--json']
    if args.duration is not None:
        argv += ['--duration', str(args.duration)]
    start = time.monotonic()
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            stdin=subprocess.DEVNULL)
    dumps = {}
    summary_at = None
    while proc.poll() is None:
        time.sleep(0.2)
        if args.dump_stuck is None:
            continue
        sim_log = log_dir / 'sim.log'
        if summary_at is None and sim_log.exists() and 'done:' in sim_log.read_text(
                errors='replace'):
            summary_at = time.monotonic()
        if summary_at is not None and time.monotonic() - summary_at > args.dump_stuck:
            for pid, cmdline in processes_mentioning(str(log_dir)):
                if pid not in dumps and 'dot_assign_ros.cli' not in cmdline:
                    dumps[pid] = cmdline + '\n' + _dump(pid)
    out, err = proc.communicate()
    wall = time.monotonic() - start
    leftovers = processes_mentioning(str(log_dir))
    for pid, _ in leftovers:
        os.kill(pid, signal.SIGKILL)
    try:            # stdout is the JSON result alone
        result = json.loads(out)
    except ValueError:
        result = {'message': f'stdout is not one JSON document: {out[-2000:]!r}'}
    codes = result.get('exit_codes', {})
    watchdog = sorted(p.stem for p in log_dir.glob('*.log')
                      if ended_by_watchdog(p.read_text(errors='replace')))
    row = {'run': k, 'exit': proc.returncode, 'status': result.get('status', '?'),
           'exit_codes': codes, 'wall_s': wall, 'leftovers': len(leftovers),
           'watchdog': watchdog,
           'clean': bool(proc.returncode == 0 and codes and set(codes.values()) == {0}
                         and not leftovers)}
    if not row['clean']:
        row['message'] = result.get('message', '')
        row['stderr'] = err[-4000:]
        row['logs'] = {p.stem: '\n'.join(p.read_text(errors='replace').splitlines()[-25:])
                       for p in sorted(log_dir.glob('*.log'))}
    if dumps:
        row['py_spy'] = dumps
    if row['clean'] and not args.keep_logs:
        shutil.rmtree(log_dir, ignore_errors=True)
    return row


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--runs', type=int, default=50)
    parser.add_argument('--policy', choices=('dyn', 'emd'), default='emd')
    parser.add_argument('--agents', type=int, default=10)
    parser.add_argument('--duration', type=float,
                        help="s of sim time (default: the scenario's)")
    parser.add_argument('--domain-id', type=int, default=150,
                        help='first ROS_DOMAIN_ID; run k uses domain-id + k %% 50')
    parser.add_argument('--dump-stuck', type=float, metavar='S',
                        help='py-spy dump a node alive S s after the summary')
    parser.add_argument('--keep-logs', action='store_true')
    parser.add_argument('--json', metavar='FILE', help='write every row here')
    args = parser.parse_args(argv)
    root = Path(tempfile.mkdtemp(prefix='shutdown-soak-'))
    rows = []
    print(f'{"run":>3} {"exit":>4} {"status":>9} {"wall s":>7} {"left":>4}  exit codes',
          flush=True)
    for k in range(args.runs):
        row = one_run(k, args, root)
        rows.append(row)
        codes = ' '.join(f'{n}={c}' for n, c in row['exit_codes'].items())
        print(f'{k:>3} {row["exit"]:>4} {row["status"]:>9} {row["wall_s"]:>7.1f} '
              f'{row["leftovers"]:>4}  {codes}'
              + (f'  teardown ended by watchdog: {row["watchdog"]}' if row['watchdog']
                 else ''), flush=True)
        if not row['clean']:
            print(f'    message: {row["message"]}\n    stderr: {row["stderr"][-1500:]}')
            for name, tail in row['logs'].items():
                indented = '\n'.join('    ' + line for line in tail.splitlines())
                print(f'    --- {name}.log\n{indented}')
        for pid, dump in row.get('py_spy', {}).items():
            print(f'    --- py-spy dump of {pid}\n{dump}', flush=True)
    clean = sum(r['clean'] for r in rows)
    watchdog = sum(bool(r['watchdog']) for r in rows)
    walls = sorted(r['wall_s'] for r in rows)
    print(f'{args.policy}: {clean}/{len(rows)} runs clean (exit 0, every node 0, nothing '
          f'left); wall {walls[0]:.1f}–{walls[-1]:.1f} s, median '
          f'{walls[len(walls) // 2]:.1f} s; {watchdog} with a teardown ended by the exit '
          'watchdog', flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    if clean == len(rows):
        shutil.rmtree(root, ignore_errors=True)
    return 0 if clean == len(rows) else 1


if __name__ == '__main__':
    sys.exit(main())
