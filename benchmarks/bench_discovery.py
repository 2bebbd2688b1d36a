# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Discovery across two virtual hosts: simple discovery vs the Fast DDS discovery server.

Two hosts (``virtual_hosts``, network namespaces on one switch, DDS over UDPv4): *ground*
runs the sim and the assignment (and the runner's listener), *robots* runs the N controller
nodes in ``--processes`` processes. The scenario is one control period long, so the run is
its matching phase plus one lockstep step, and for each case it measures:

* **matched (s):** from :meth:`GraphRun.start` (the namespaces made, then the first process
  started) until the runner hears the sim's summary, which the sim publishes once step 0
  is complete: every controller has then been matched to the sim's states and the plan,
  and the sim to every controller's command publisher (the sim waits for the commands of
  every agent, ``startup_timeout`` 600 s). It includes starting the processes and the
  nodes and the first plan (``plan (ms)``, the sim's ``assignment_time``).
* **traffic:** packets and bytes through the robot host's ``eth0`` (received + sent, from
  ``VirtualHosts.link_counters``) over the same span: discovery, plus one step's states,
  plan and commands (small beside it: an ``AccelStamped`` and an ``Odometry`` per agent).

Each case runs in a fresh process (Fast DDS keeps process-wide state from a process's
first participant; ``tests/multihost_run.py``). Needs root.

    python benchmarks/bench_discovery.py                      # 10, 100, 500 × both modes
    python benchmarks/bench_discovery.py --agents 10 --modes simple

Results go to benchmarks/results/discovery.json and a markdown table on stdout.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import subprocess
import sys
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dot_assign_ros.core.scenario import builtin_scenario  # noqa: E402
from dot_assign_ros.tools.runner import GraphRun, RunStatus  # noqa: E402

MODES = ('simple', 'server')
CONTROL_PERIOD = 0.05                     # s: the scenario is this one step long


def run_case(agents: int, mode: str, processes: int, domain_id: int) -> dict:
    """One case in this process (which must not have made a DDS participant yet)."""
    scenario = builtin_scenario('double_integrator', agents, seed=0, duration=CONTROL_PERIOD,
                                control_period=CONTROL_PERIOD)
    run = GraphRun(scenario, 'dyn', domain_id=domain_id, controller_processes=processes,
                   hosts={'ground': ['sim', 'assignment'], 'robots': ['controllers']},
                   discovery_server=(mode == 'server'), command_timeout=600.0,
                   sim_parameters={'startup_timeout': 600.0})
    row = {'agents': agents, 'mode': mode, 'processes': processes}
    began = time.monotonic()
    finished = False
    try:
        run.start()
        finished = run.wait(timeout=900)          # the summary came (or a process died)
        if finished:
            matched = time.monotonic() - began
            row['counters'] = run.network.link_counters('robots')
    finally:
        codes = run.stop()
    result = run.result(RunStatus.SUCCEEDED if finished else RunStatus.FAILED, codes)
    if result.status != RunStatus.SUCCEEDED:
        row.update(status=str(result.status), message=result.message[:500])
        return row
    c = row['counters']
    row.update(status='ok', matched_s=matched, steps=result.summary.steps,
               plan_ms=1e3 * result.summary.assignment_time,
               packets=c['rx_packets'] + c['tx_packets'], bytes=c['rx_bytes'] + c['tx_bytes'],
               load=os.getloadavg()[0])
    return row


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--agents', type=int, nargs='+', default=[10, 100, 500])
    parser.add_argument('--modes', nargs='+', choices=MODES, default=list(MODES))
    parser.add_argument('--processes', type=int, default=4,
                        help='controller processes on the robot host')
    parser.add_argument('--domain-id', type=int, default=int(os.environ.get('BENCH_DOMAIN',
                                                                            '121')))
    parser.add_argument('--out', default=str(ROOT / 'benchmarks' / 'results' /
                                             'discovery.json'))
    parser.add_argument('--case', nargs=2, metavar=('AGENTS', 'MODE'),
                        help=argparse.SUPPRESS)   # one case, in this (fresh) process
    args = parser.parse_args(argv)
    if args.case:
        print(json.dumps(run_case(int(args.case[0]), args.case[1], args.processes,
                                  args.domain_id)), flush=True)
        return 0
    rows = []
    for agents in args.agents:
        for mode in args.modes:
            done = subprocess.run([sys.executable, __file__, '--case', str(agents), mode,
                                   '--processes', str(args.processes),
                                   '--domain-id', str(args.domain_id)],
                                  capture_output=True, text=True, timeout=1200)
            lines = done.stdout.strip().splitlines()
            row = json.loads(lines[-1]) if done.returncode == 0 and lines else {
                'agents': agents, 'mode': mode, 'status': f'exit {done.returncode}',
                'message': done.stderr[-500:]}
            rows.append(row)
            print(json.dumps(row), flush=True)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(rows, indent=2))
    print('\n| controller nodes | discovery | matched (s) | plan (ms) | robot eth0 packets |'
          ' robot eth0 MB | load |')
    print('|---|---|---|---|---|---|---|')
    for r in rows:
        if r['status'] != 'ok':
            print(f"| {r['agents']} | {r['mode']} | {r['status']} | | | | |")
            continue
        print(f"| {r['agents']} | {r['mode']} | {r['matched_s']:.1f} | {r['plan_ms']:.0f} | "
              f"{r['packets']} | {r['bytes'] / 1e6:.2f} | {r['load']:.1f} |")
    return 0


if __name__ == '__main__':
    sys.exit(main())
