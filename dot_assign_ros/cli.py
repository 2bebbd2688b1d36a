# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""``dot-assign``: run the graph, the reference simulator, the studies, the analysis.

``dot-assign run`` starts the real node graph for a scenario and prints its
result; ``dot-assign reference`` runs the same scenario through the ROS-free
core simulator; ``dot-assign plan`` computes one plan without the graph (any
swarm size) and prints its cost, certificate and timings; ``dot-assign study``
runs the paper's Monte Carlo; ``dot-assign analyze BAG…`` analyses recorded bags.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys

from .core.assignment import AssignmentError, PLAN_BACKENDS
from .core.kinds import Executor, Mode, PlanBackend, Policy, RunStatus, Storage, Timing, values
from .core.models import ModelError
from .core.safety import DEFAULT_GAINS
from .core.scenario import (builtin_scenario, BUILTIN_SCENARIOS, load_scenario, MAX_ENTITIES,
                            MAX_PLAN_ENTITIES, paper_swarm, ScenarioError)
from .ros.parameter_schema import ASSIGNMENT, entry, TIMING

__all__ = ['main', 'scenario_from_args']


def _add_scenario_arguments(parser):
    group = parser.add_argument_group('scenario')
    group.add_argument('--scenario', metavar='FILE',
                       help="scenario YAML or .npz file (default: the paper's experiment for "
                            '--model)')
    group.add_argument('--model', default='double_integrator',
                       help=f'built-in model {sorted(BUILTIN_SCENARIOS)} (default: '
                            '%(default)s)')
    group.add_argument('--agents', type=int, default=5, help='agents (default: %(default)s)')
    group.add_argument('--targets', type=int, help='targets (default: as many as agents)')
    group.add_argument('--seed', type=int, default=0, help='scenario seed (default: 0)')
    group.add_argument('--duration', type=float, help='run length, s of sim time')
    group.add_argument('--rate', type=float, help='controller rate, Hz (default: the '
                                                  "model's recommended rate)")
    group.add_argument('--capture-radius', type=float, help='capture radius ε, m '
                                                            '(0 disables)')
    group.add_argument('--safety-radius', type=float,
                       help='safety radius r, m (0: off): separation violations are counted '
                            'against it, and the safety filter keeps it (reference and run)')


def _add_barrier_gains(parser):
    parser.add_argument('--barrier-gains', type=float, nargs=2, metavar=('ALPHA1', 'ALPHA2'),
                        default=list(DEFAULT_GAINS),
                        help='safety filter barrier gains, 1/s (default: %(default)s)')


def scenario_from_args(args, planning: bool = False):
    """The Scenario named by parsed arguments; ScenarioError/ModelError if bad.

    ``planning``: a file may hold up to MAX_PLAN_ENTITIES (``plan``; the graph's limit otherwise).
    """
    overrides = {}
    if args.duration is not None:
        overrides['duration'] = args.duration
    if args.rate is not None:
        if not (args.rate > 0 and math.isfinite(args.rate)):
            raise ScenarioError(f'--rate must be a finite number > 0 Hz, got {args.rate}')
        overrides['control_period'] = 1.0 / args.rate
    if args.capture_radius is not None:
        overrides['capture_radius'] = args.capture_radius
    if args.safety_radius is not None:
        overrides['safety_radius'] = args.safety_radius
    if args.scenario:
        scenario = load_scenario(args.scenario, planning=planning)
        if overrides:
            data = scenario.to_dict()
            data.update(overrides)
            scenario = type(scenario).from_dict(data)
        return scenario
    return builtin_scenario(args.model, args.agents, args.targets, args.seed, **overrides)


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def _live_sim_parameters(args) -> dict:
    """The sim's live-mode parameters the run's options set."""
    chosen = {name: _live_option(args, name) for name in ('state_rate', 'command_latency')}
    return {name: float(value) for name, value in chosen.items() if value is not None}


def _live_option(args, name: str):
    """The value of the live-timing option ``name`` (None if not given)."""
    value = getattr(args, name)
    if value is not None and args.timing != Timing.LIVE:
        raise ValueError(f'--{name.replace("_", "-")} needs --timing live')
    return value


def _parse_hosts(items) -> dict:
    """``['ground:sim,assignment', 'robots:controllers']`` → ``{host: [process, …]}``."""
    hosts = {}
    for item in items or ():
        host, sep, names = item.partition(':')
        if not sep or not host or not names:
            raise ValueError(f'--hosts {item!r}: expected HOST:PROCESS[,PROCESS…], e.g. '
                             'ground:sim,assignment')
        if host in hosts:
            raise ValueError(f'--hosts: host {host!r} is given twice')
        hosts[host] = [n for n in names.split(',') if n]
    return hosts


def _cmd_run(args) -> int:
    from .tools.runner import GraphRun
    scenario = scenario_from_args(args)
    if args.timeout is not None and not args.timeout > 0:
        raise ValueError(f'--timeout must be > 0 s, got {args.timeout}')
    run = GraphRun(scenario, policy=args.policy, domain_id=args.domain_id,
                   controller_processes=args.processes, real_time=args.real_time,
                   bag=args.bag, bag_storage=args.storage, backend=args.backend,
                   executor=args.executor, command_timeout=args.command_timeout,
                   log_dir=args.log_dir, namespace=args.namespace, timing=args.timing,
                   markers=args.markers, sim_parameters=_live_sim_parameters(args),
                   hosts=_parse_hosts(args.hosts), discovery_server=args.discovery_server,
                   command_delay=_live_option(args, 'command_delay'),
                   controller_parameters={
                       **dict(zip(('barrier_alpha1', 'barrier_alpha2'),
                                  map(float, args.barrier_gains))),
                       'safety_filter': not args.no_safety_filter})
    # Progress on stderr: with --json, stdout is the JSON alone.
    print(f'running {scenario.name}: {scenario.num_agents} agents, {scenario.num_targets} '
          f'targets, policy {args.policy}, {scenario.num_steps} steps at '
          f'{1 / scenario.control_period:g} Hz'
          + (f' in {run.namespace}' if run.namespace else '')
          + f' (logs: {run.log_dir})', file=sys.stderr if args.json else sys.stdout,
          flush=True)
    # SIGTERM (a CI job cancelled, `timeout`) stops the graph as SIGINT does.
    signal.signal(signal.SIGTERM, _interrupt)
    result = run.run(timeout=args.timeout)
    if args.json:
        print(json.dumps(result.as_dict(), indent=2))
    else:
        print(result.report())
    if result.status != RunStatus.SUCCEEDED:
        for name in run.processes:
            tail = run.log_tail(name, 15)
            if tail:
                print(f'--- {name}.log (tail) ---\n{tail}', file=sys.stderr)
        return 130 if result.status == RunStatus.CANCELED else 1
    return 0


def _cmd_reference(args) -> int:
    from .core.simulator import simulate
    scenario = scenario_from_args(args)
    result = simulate(scenario, args.policy, args.mode, args.backend,
                      barrier_gains=tuple(args.barrier_gains))
    summary = result.summary().as_dict()
    if result.safety_filter:
        # The cost of safety: the same run with the nominal commands.
        free = simulate(scenario, args.policy, args.mode, args.backend, safety_filter=False)
        summary.update(unfiltered_total_cost=free.total_cost,
                       unfiltered_min_separation=free.separation.min_separation,
                       unfiltered_separation_violations=free.separation.violations,
                       safety_cost_overhead=result.total_cost / free.total_cost - 1.0
                       if free.total_cost else math.nan)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        width = max(len(k) for k in summary)
        for key, value in summary.items():
            if key not in ('final_assignment', 'captures', 'agent_costs'):
                print(f'{key:<{width}}  {value}')
    return 0


def _plan_inputs(args):
    """(make_plan keyword arguments, models, control period, name) for ``plan``."""
    if args.scenario or args.agents + (args.targets or args.agents) <= MAX_ENTITIES:
        from .core.planning import Pricing
        from .core.world import World
        scenario = scenario_from_args(args, planning=True)
        world = World(scenario, Pricing(scenario.models, args.mode, scenario.control_period))
        return (world.plan_inputs(), scenario.models, scenario.control_period, scenario.name,
                scenario.emd_exponent)
    from .core.planning import PlanSide
    if args.model not in BUILTIN_SCENARIOS:
        raise ScenarioError(f'--model {args.model!r} has no built-in scenario; choose one of '
                            f'{sorted(BUILTIN_SCENARIOS)}')
    swarm = paper_swarm(args.model, args.agents, args.targets, args.seed)
    period = 1.0 / args.rate if args.rate else swarm['control_period']
    inputs = dict(agents=PlanSide(range(args.agents), swarm['agent_models'],
                                  swarm['agent_states']),
                  targets=PlanSide(range(len(swarm['target_models'])), swarm['target_models'],
                                   swarm['target_states'], swarm['goals']))
    name = f'paper_{args.model}_{args.agents}v{len(swarm["target_models"])}'
    return inputs, swarm['models'], period, name, 1.0


def _cmd_plan(args) -> int:
    import time
    from .core.planning import make_plan, PlanOptions, Pricing
    if args.out and not args.out.endswith(('.yaml', '.yml', '.json')):
        raise ValueError(f'--out must end in .yaml, .yml or .json, got {args.out!r}')
    inputs, models, period, name, exponent = _plan_inputs(args)
    start = time.perf_counter()
    pricing = Pricing(models, args.mode, period)
    pricing.prepare(inputs['agents'].models, inputs['targets'].models,
                    sparse=True if args.backend == 'sparse' else None)
    design = time.perf_counter() - start
    start = time.perf_counter()
    plan = make_plan(pricing, args.policy, 0.0, **inputs,
                     options=PlanOptions(args.backend, emd_exponent=exponent))
    total = time.perf_counter() - start
    summary = {'scenario': name, 'policy': args.policy, 'mode': args.mode,
               'agents': len(plan.agents), 'targets': len(plan.targets),
               'solver': plan.solver, 'predicted_cost': plan.predicted_cost,
               'certificate': plan.certificate,
               'timings': {'design_s': design, 'cost_s': plan.cost_matrix_time,
                           'solve_s': plan.solve_time, 'plan_s': total}}
    if args.out:
        _write_plan(args.out, summary, plan)
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(f'{name}: {summary["agents"]} agents, {summary["targets"]} targets, '
          f'{args.policy} plan by {plan.solver}')
    print(f'predicted cost   {plan.predicted_cost:.12g}')
    if plan.certificate:
        cert = plan.certificate
        print(f'dual objective   {cert["dual_objective"]:.12g}')
        print(f'gap bound        {cert["gap_bound"]:.3g} '
              f'({cert["gap_bound"] / max(abs(plan.predicted_cost), 1e-300):.2g} relative)')
        print(f'worst reduced    {cert["worst_reduced_cost"]:.3g} '
              f'({cert["pricing_rounds"]} pricing rounds)')
    else:
        print('certificate      none (dense solver: exact by its own termination)')
    timings = summary['timings']
    print(f'time (s)         design {timings["design_s"]:.3f}, cost {timings["cost_s"]:.3f}, '
          f'solve {timings["solve_s"]:.3f}, plan {timings["plan_s"]:.3f}')
    if args.out:
        print(f'wrote {args.out}')
    return 0


def _write_plan(path: str, summary: dict, plan) -> None:
    """The summary and the assignment (agent → target, unassigned targets) as YAML/JSON."""
    data = dict(summary, assignment={
        'agents': [int(i) for i in plan.agents],
        'targets': [int(plan.assignment[i]) for i in plan.agents],
        'unassigned_targets': [int(j) for j in plan.unassigned_targets]})
    with open(path, 'w') as stream:
        if path.endswith('.json'):
            json.dump(data, stream)
        else:
            import yaml
            yaml.safe_dump(data, stream, default_flow_style=None, sort_keys=False)


def _cmd_study(args, rest) -> int:
    from .tools.studies.cli import main as study_main
    return study_main(rest)


def _cmd_analyze(args, rest) -> int:
    from .tools import analysis
    return analysis.main(rest)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='dot-assign', description=__doc__.split('\n\n')[0])
    sub = parser.add_subparsers(dest='command', required=True)

    run = sub.add_parser('run', help='run the node graph and print its result')
    _add_scenario_arguments(run)
    # The choices of the node parameters these set, from their schema.
    for name in ('policy', 'backend'):
        parameter = entry(ASSIGNMENT, name)
        run.add_argument(f'--{name}', choices=parameter.choices, default=parameter.default)
    run.add_argument('--domain-id', type=int, help='ROS_DOMAIN_ID (default: the '
                                                   "environment's, else 0)")
    run.add_argument('--namespace', default='',
                     help='run the whole graph under this ROS namespace (default: the root)')
    run.add_argument('--processes', type=int,
                     help='processes the controllers are split over (default: 1 up to 100 '
                          'agents, else 2)')
    run.add_argument('--executor', choices=values(Executor), default=Executor.EVENTS,
                     help='executor of the controller processes (default: %(default)s)')
    run.add_argument('--real-time', action='store_true', help='pace to the wall clock')
    run.add_argument('--timing', choices=TIMING.choices, default=TIMING.default,
                     help='lockstep (deterministic: each step waits for every command) or '
                          'live (the sim runs on the wall clock, nobody waits)')
    run.add_argument('--state-rate', type=float, help='live: states per s the sim '
                     'publishes (default: the control rate)')
    run.add_argument('--command-latency', type=float, help='live: delay (s) the sim '
                     'injects between a command arriving and its effect')
    run.add_argument('--command-delay', type=float, help='live: the delay (s) the '
                     'controllers compensate and the assignment assumes, from a tick to the '
                     'world holding its command (default: one control period)')
    run.add_argument('--hosts', nargs='+', metavar='HOST:PROCS',
                     help='spread the graph over virtual hosts (network namespaces made for '
                          'the run; root): e.g. ground:sim,assignment robots:controllers')
    run.add_argument('--discovery-server', action='store_true',
                     help='with --hosts: discover through a Fast DDS discovery server on the '
                          "sim's host instead of multicast")
    _add_barrier_gains(run)
    run.add_argument('--no-safety-filter', action='store_true',
                     help='fly the LQT commands unfiltered even with --safety-radius '
                          '(separation is still measured against it)')
    run.add_argument('--markers', action='store_true', help='also start markers_node: '
                     'a MarkerArray on markers for RViz / Foxglove')
    run.add_argument('--bag', metavar='DIR', help='record every topic into this bag')
    run.add_argument('--storage', choices=values(Storage), default=Storage.MCAP)
    run.add_argument('--command-timeout', type=float, default=5.0,
                     help='wall s before a missing command marks its agent lost')
    run.add_argument('--timeout', type=float, help='wall s to wait for the run to end')
    run.add_argument('--log-dir', help="directory for each process's log")
    run.add_argument('--json', action='store_true',
                     help='print the result as JSON on stdout (progress goes to stderr)')

    ref = sub.add_parser('reference', help='run the ROS-free reference simulator')
    _add_scenario_arguments(ref)
    ref.add_argument('--policy', choices=values(Policy), default=Policy.DYN)
    ref.add_argument('--mode', choices=values(Mode), default=Mode.DIGITAL)
    ref.add_argument('--backend', choices=PLAN_BACKENDS, default=PlanBackend.AUTO)
    _add_barrier_gains(ref)
    ref.add_argument('--json', action='store_true')

    plan = sub.add_parser('plan', help='one plan without the graph: cost, certificate, '
                                       'timings (with --model/--agents up to '
                                       f'{MAX_PLAN_ENTITIES} agents + targets)')
    _add_scenario_arguments(plan)
    plan.add_argument('--policy', choices=values(Policy), default=Policy.DYN)
    plan.add_argument('--mode', choices=values(Mode), default=Mode.DIGITAL)
    plan.add_argument('--backend', choices=PLAN_BACKENDS, default=PlanBackend.AUTO)
    plan.add_argument('--out', metavar='FILE', help='write the plan (.yaml/.yml or .json)')
    plan.add_argument('--json', action='store_true', help='print the summary as JSON')

    sub.add_parser('study', help="the paper's Monte Carlo (see dot-assign study --help)",
                   add_help=False)
    sub.add_parser('analyze', help='analyse bags (see dot-assign analyze --help)',
                   add_help=False)

    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] in ('study', 'analyze'):
        handler = _cmd_study if argv[0] == 'study' else _cmd_analyze
        return handler(None, argv[1:])
    args = parser.parse_args(argv)
    try:
        if args.command == 'run':
            return _cmd_run(args)
        if args.command == 'plan':
            return _cmd_plan(args)
        return _cmd_reference(args)
    except (ScenarioError, ModelError, AssignmentError, ValueError) as err:
        print(f'dot-assign {args.command}: error: {err}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        # Before the graph started, or after its result was in (GraphRun.run handles
        # an interrupt in between and stops every process it started).
        print(f'dot-assign {args.command}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
