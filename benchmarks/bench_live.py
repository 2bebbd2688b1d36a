# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Live mode against lockstep, and whether the live simulator keeps real time.

``cost``: the graph (sim, assignment, controllers) on the same scenario in lockstep and
live, total cost / predicted optimum, for DI 10v10 at 50 Hz and the quadcopter 5v5 at
100 Hz, states at the control rate and at half of it, 0 / 10 / 50 ms of command latency
injected by the sim, commands held from their arrival, and 10 / 50 ms held from their
stamp (timed commands, sim_node ``command_timing:=stamp``). ``model``: the same cases
with ideal controllers in the core's live loop (no ROS), the floor that the injected
latency alone sets.

``lag``: DI 100v100 live at 20 Hz: how far the sim's published states lag their sample
times (median, worst; the summary's ``sim_lag_*``), the sim's CPU share, and, with the
graph, the controllers' command age when each command took effect
(``command_age_*``), with commands held from their arrival and, timed, 0.25 s after
their stamp (the world stepped 0 and 0.25 s behind its clock). ``--sim-only`` runs
the sim alone (a plan from this process, no controllers: every agent holds u = 0).

    python benchmarks/bench_live.py cost                # table + docs/figures/live_cost.png
    python benchmarks/bench_live.py model               # ideal controllers, no ROS
    python benchmarks/bench_live.py lag [--sim-only]   # live_lag[_sim_only].json
    python benchmarks/bench_live.py lag --agents 250 --rate 10 --runs 3 --cases arrival \
        --out benchmarks/results/live_lag_250.json       # a size of your own, repeated

``lag --cases arrival`` is the default live graph (commands held from their arrival, the
controllers compensating one control period); ``stamp`` and ``stamp-lag`` the timed cases
above. ``--runs`` repeats each case (the rows in turn) and the table ends with each case's
medians.

The machine's load average is recorded with every result (this 2-core machine is
shared). Results go to benchmarks/results/live_<part>.json and a markdown table.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dot_assign_ros.core.scenario import builtin_scenario  # noqa: E402
from dot_assign_ros.tools.runner import GraphRun, ros_environment, RunStatus  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
COST_CASES = [  # (model, agents, rate Hz, sim seconds)
    ('double_integrator', 10, 50.0, 3.0),
    ('quadcopter', 5, 100.0, 3.0),
]
LATENCIES = (0.0, 0.01, 0.05)
TIMED_LATENCIES = (0.01, 0.05)
TIMED_WORLD_LAG = 0.03       # s the sim steps behind its clock with timed commands
LAG_TIMED_LATENCY = 0.25     # s: DI 100v100's commands took 94-191 ms median, 1.3 s worst


def _load() -> str:
    return ' '.join(f'{x:.2f}' for x in os.getloadavg())


def _scenario(model, agents, rate, duration):
    return builtin_scenario(model, agents, seed=0, duration=duration,
                            control_period=1.0 / rate)


def graph_case(model, agents, rate, duration, timing, domain_id, state_rate=None,
               latency=0.0, command_timing='arrival', command_delay=None, world_lag=0.0):
    """One graph run, and its row of the table.

    Live: the sim's state rate, latency and command timing, and the controllers'
    command_delay (None: their default, one control period).
    """
    sc = _scenario(model, agents, rate, duration)
    sim = ({} if timing == 'lockstep'
           else {'state_rate': state_rate or rate, 'command_latency': latency,
                 'command_timing': command_timing, 'world_lag': world_lag})
    started = time.monotonic()
    result = GraphRun(sc, 'dyn', domain_id=domain_id, command_timeout=30.0, timing=timing,
                      sim_parameters=sim, command_delay=command_delay).run(timeout=600)
    row = {'model': model, 'agents': agents, 'rate': rate, 'timing': timing,
           'command_timing': sim.get('command_timing', ''),
           'state_rate': sim.get('state_rate', rate), 'latency': latency,
           'world_lag': sim.get('world_lag', 0.0),
           'command_delay': (command_delay if command_delay is not None
                             else (1.0 / rate if timing == 'live' else math.nan)),
           'status': str(result.status), 'load': _load(),
           'wall': time.monotonic() - started}
    if result.status != RunStatus.SUCCEEDED:
        row['message'] = result.message
        return row
    s = result.summary
    row.update(total_over_optimum=result.total_cost / result.predicted_optimum,
               lost=len(s.lost_agents), late_commands=s.late_commands,
               sim_lag_median=s.sim_lag_median,
               sim_lag_max=s.sim_lag_max, command_age_median=s.command_age_median,
               command_age_max=s.command_age_max)
    return row


def cost(domain_id):
    """Lockstep, then live with commands held from their arrival and from their stamp.

    Arrival: the controllers compensate the injected latency plus one control period
    (transport, the sim's step). Stamp (timed commands, held from stamp + latency): they
    compensate exactly the latency; with none every command would come late, so only
    TIMED_LATENCIES, and the sim steps TIMED_WORLD_LAG behind its clock (world_lag).
    """
    rows = []
    for model, agents, rate, duration in COST_CASES:
        rows.append(graph_case(model, agents, rate, duration, 'lockstep', domain_id))
        print(rows[-1], flush=True)
        for state_rate in (rate, rate / 2):
            for command_timing, latencies in (('arrival', LATENCIES),
                                              ('stamp', TIMED_LATENCIES)):
                for latency in latencies:
                    arrival = command_timing == 'arrival'
                    delay = latency + (1.0 / rate if arrival else 0.0)
                    rows.append(graph_case(model, agents, rate, duration, 'live',
                                           domain_id, state_rate, latency, command_timing,
                                           delay, 0.0 if arrival else TIMED_WORLD_LAG))
                    print(rows[-1], flush=True)
    return rows


def model():
    """The floor: the controllers' logic in the live loop on exact states; no ROS.

    core.live_world.ideal_live_run with the commands late by the injected latency only,
    uncompensated (command_delay 0) and compensated (command_delay = the latency).
    """
    import threadpoolctl
    from dot_assign_ros.core.live_world import ideal_live_run
    rows = []
    with threadpoolctl.threadpool_limits(1):       # OpenBLAS threads slow 9x9 expm 10x
        for model_name, agents, rate, duration in COST_CASES:
            sc = _scenario(model_name, agents, rate, duration)
            for latency in LATENCIES:
                for delay in sorted({0.0, latency}):
                    s = ideal_live_run(sc, latency, command_delay=delay)
                    rows.append({'model': model_name, 'agents': agents, 'rate': rate,
                                 'timing': 'ideal live', 'latency': latency,
                                 'command_delay': delay,
                                 'total_over_optimum': s.total_cost / s.predicted_optimum})
                    print(rows[-1], flush=True)
    return rows


def lag_sim_only(agents, rate, duration, domain_id):
    """The live sim alone: this process plans (as ``/assignment``), nobody commands."""
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry
    from dot_assign_ros import msg_conversions as conv
    from dot_assign_ros.core.planning import Pricing
    from dot_assign_ros.core.run import optimal_plan
    from dot_assign_ros.core.world import World
    from dot_assign_ros.ros import qos
    from dot_assign_ros.ros.background_node import BackgroundNode
    sc = _scenario('double_integrator', agents, rate, duration)
    tmp = Path(tempfile.mkdtemp(prefix='bench-live-'))
    sc.to_yaml(tmp / 'scenario.yaml')
    log = open(tmp / 'sim.log', 'w')
    proc = subprocess.Popen(
        # BENCH_LIVE_PROFILE='-m cProfile -o FILE' profiles the sim.
        [sys.executable] + os.environ.get('BENCH_LIVE_PROFILE', '').split() + [
            '-m', 'dot_assign_ros.sim_node', '--ros-args',
            '-p', f'scenario:={tmp / "scenario.yaml"}', '-p', 'timing:=live',
            '-p', 'startup_timeout:=600.0'],
        env=ros_environment(domain_id), stdout=log, stderr=subprocess.STDOUT)
    planner = BackgroundNode(domain_id, 'assignment')
    heard, summaries = [], []
    planner.node.create_subscription(Odometry, '/agent_0/odom', heard.append, qos.STATE_IN)
    planner.node.create_subscription(DiagnosticArray, '/sim/summary', summaries.append,
                                     qos.LATCHED)
    plans = planner.node.create_publisher(DiagnosticArray, '/plan', qos.PLANS)
    planner.start()
    pricing = Pricing(sc.models, 'digital', sc.control_period)
    plan = optimal_plan(pricing, World(sc, pricing).plan_inputs())
    deadline = time.monotonic() + 300
    while not heard and time.monotonic() < deadline:
        time.sleep(0.05)
    plans.publish(conv.plan_to_msg(plan, sc.target_models))
    while not summaries and time.monotonic() < deadline:
        time.sleep(0.05)
    _, status, usage = os.wait4(proc.pid, 0)
    planner.close()
    log.close()
    row = {'agents': agents, 'rate': rate, 'duration': duration, 'mode': 'sim only',
           'load': _load(), 'exit': os.waitstatus_to_exitcode(status),
           'sim_cpu_s': usage.ru_utime + usage.ru_stime}
    if summaries:
        s = conv.msg_to_summary(summaries[-1])
        row.update(sim_lag_median=s.sim_lag_median, sim_lag_max=s.sim_lag_max,
                   wall=s.wall_time, real_time_factor=s.real_time_factor)
    return row


#: ``lag`` cases: name → (command timing, injected latency s, world lag s).
LAG_CASES = {'arrival': ('arrival', 0.0, 0.0),
             'stamp': ('stamp', LAG_TIMED_LATENCY, 0.0),
             'stamp-lag': ('stamp', LAG_TIMED_LATENCY, LAG_TIMED_LATENCY)}


def lag(domain_id, sim_only, agents=100, rate=20.0, duration=10.0, runs=1,
        cases=tuple(LAG_CASES)):
    if sim_only:
        return [lag_sim_only(agents, rate, duration, domain_id) for _ in range(runs)]
    rows = []
    for run in range(runs):
        for name in cases:
            command_timing, latency, world_lag = LAG_CASES[name]
            rows.append(graph_case('double_integrator', agents, rate, duration, 'live',
                                   domain_id, latency=latency, command_timing=command_timing,
                                   command_delay=latency or None, world_lag=world_lag))
            rows[-1].update(case=name, run=run)
            print(rows[-1], flush=True)
    return rows


def medians(rows) -> list:
    """Per ``case``: the median of each numeric field over its runs, and the run count."""
    import statistics
    out = []
    for name in dict.fromkeys(r.get('case') for r in rows):
        group = [r for r in rows if r.get('case') == name]
        row = {'case': f'{name}: median of {len(group)}'}
        for key in ('total_over_optimum', 'sim_lag_median', 'sim_lag_max',
                    'command_age_median', 'command_age_max', 'late_commands', 'lost'):
            values = [r[key] for r in group if isinstance(r.get(key), (int, float))]
            row[key] = statistics.median(values) if values else None
        out.append(row)
    return out


def table(rows) -> str:
    keys = [k for k in rows[0] if k not in ('message',)]
    lines = ['| ' + ' | '.join(keys) + ' |', '|' + '---|' * len(keys)]
    for row in rows:
        lines.append('| ' + ' | '.join(_cell(row.get(k)) for k in keys) + ' |')
    return '\n'.join(lines)


def _cell(value) -> str:
    if isinstance(value, float):
        return f'{value:.4g}'
    return str(value)


def figure(rows, path: Path, ideal=()):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(COST_CASES), figsize=(10, 3.6))
    for ax, (model, agents, rate, _) in zip(axes, COST_CASES):
        case = [r for r in rows if r['model'] == model and 'total_over_optimum' in r]
        lockstep = [r for r in case if r['timing'] == 'lockstep']
        if lockstep:
            ax.axhline(lockstep[0]['total_over_optimum'], color='k', ls='--', label='lockstep')
        for compensated, style in ((False, 'k:'), (True, 'g-.')):
            floor = [r for r in ideal if r['model'] == model and r.get('command_delay', 0.0)
                     == (r['latency'] if compensated else 0.0)]
            if floor:
                ax.plot([1e3 * r['latency'] for r in floor],
                        [r['total_over_optimum'] for r in floor], style, marker='^',
                        label='ideal, delay compensated' if compensated else
                        'ideal, uncompensated (no ROS)')
        for command_timing, style in (('arrival', '-'), ('stamp', '--')):
            for state_rate, marker in ((rate, 'o'), (rate / 2, 's')):
                live = [r for r in case if r['timing'] == 'live' and r['state_rate'] ==
                        state_rate and r.get('command_timing', 'arrival') == command_timing]
                if live:
                    ax.plot([1e3 * r['latency'] for r in live],
                            [r['total_over_optimum'] for r in live], ls=style, marker=marker,
                            label=f'live, states at {state_rate:g} Hz, commands held '
                                  f'from {command_timing}')
        ax.set(title=f'{model} {agents}v{agents} at {rate:g} Hz',
               xlabel='injected command latency (ms)', ylabel='total cost / predicted optimum')
        ax.set_yscale('log')
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('part', choices=('cost', 'lag', 'model'))
    parser.add_argument('--replot', action='store_true',
                        help='cost: redraw the figure from the saved results only')
    parser.add_argument('--sim-only', action='store_true',
                        help='lag: the live sim alone, without tasking nodes')
    parser.add_argument('--domain-id', type=int,
                        default=int(os.environ.get('ROS_DOMAIN_ID', '77')))
    parser.add_argument('--agents', type=int, default=100, help='lag: agents (and targets)')
    parser.add_argument('--rate', type=float, default=20.0, help='lag: control rate, Hz')
    parser.add_argument('--duration', type=float, default=10.0, help='lag: sim s')
    parser.add_argument('--runs', type=int, default=1, help='lag: runs of each case')
    parser.add_argument('--cases', nargs='+', choices=tuple(LAG_CASES),
                        default=list(LAG_CASES), help='lag: which cases')
    parser.add_argument('--out', help='results file (default: benchmarks/results/'
                                      'live_<part>[_sim_only].json)')
    args = parser.parse_args(argv)
    results = ROOT / 'benchmarks' / 'results'
    if args.part == 'cost':
        rows = (json.loads((results / 'live_cost.json').read_text()) if args.replot
                else cost(args.domain_id))
        model_path = results / 'live_model.json'
        ideal = json.loads(model_path.read_text()) if model_path.exists() else []
        figure(rows, ROOT / 'docs' / 'figures' / 'live_cost.png', ideal)
    elif args.part == 'model':
        rows = model()
    else:
        rows = lag(args.domain_id, args.sim_only, args.agents, args.rate, args.duration,
                   args.runs, args.cases)
    suffix = '_sim_only' if args.part == 'lag' and args.sim_only else ''
    out = Path(args.out) if args.out else results / f'live_{args.part}{suffix}.json'
    out.write_text(json.dumps(rows, indent=2))
    print(table(rows))
    if args.part == 'lag' and not args.sim_only and args.runs > 1:
        print()
        print(table(medians(rows)))
    return 0


if __name__ == '__main__':
    sys.exit(main())
