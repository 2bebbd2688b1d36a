# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""``dot-assign study``: the command line of a study."""

from __future__ import annotations

import argparse
import sys

from .cluster import StudyError
from .spec import GRID_FIELDS, MIXED_SIZE, parse_grid, QUAD_SIZE
from .stats import format_table
from .study import run_study
from ...core.planning import MODES

__all__ = ['build_parser', 'main']


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f'must be ≥ 1, got {value}')
    return value


def _nonnegative(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f'must be ≥ 0, got {value}')
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='dot-assign study',
        description='Monte Carlo of capability-aware (Dyn) vs distance-based (EMD) '
                    "assignment on the reference simulator (the paper's simulation study), "
                    'run on a Dask cluster (by default a LocalCluster on this machine).')
    parser.add_argument('--sizes', type=_positive, nargs='+', default=[5, 10, 20],
                        help='double-integrator sizes n (n vs n) (default: 5 10 20)')
    parser.add_argument('--realizations', type=_positive, default=100,
                        help='seeded realizations per size (default: 100)')
    parser.add_argument('--big', type=_nonnegative, default=100,
                        help='size of the single large DI run, 0 to skip (default: 100)')
    parser.add_argument('--quad', type=_nonnegative, default=1,
                        help=f'number of {QUAD_SIZE}v{QUAD_SIZE} quadcopter runs (default: 1)')
    parser.add_argument('--mixed', type=_nonnegative, default=0,
                        help='seeded mixed swarms (quadcopters + double integrators on both '
                             'sides), each with the all-quadcopter swarm of its seed; '
                             '0 to skip (default: 0)')
    parser.add_argument('--mixed-size', type=_positive, default=MIXED_SIZE,
                        help=f'size n of the mixed swarms, n vs n (default: {MIXED_SIZE})')
    parser.add_argument('--mode', choices=MODES, default='continuous',
                        help='continuous: RK45 (the paper); digital: ZOH at the control '
                             'period (default: continuous)')
    parser.add_argument('--grid', action='append', metavar='FIELD=V1,V2,…', default=[],
                        help='sweep a scenario field over values; repeat for a product grid '
                             f'(fields: {", ".join(GRID_FIELDS)})')
    parser.add_argument('--workers', type=_positive, default=None,
                        help='LocalCluster worker processes (default: all cores)')
    parser.add_argument('--scheduler', metavar='tcp://HOST:PORT',
                        help='run on this existing Dask scheduler instead of a LocalCluster '
                             '(default: $DASK_SCHEDULER_ADDRESS if set)')
    parser.add_argument('--out', default='results/study', help='output directory')
    parser.add_argument('--seed', type=int, default=0, help='base seed (default: 0)')
    parser.add_argument('--dpi', type=_positive, default=100, help='PNG resolution')
    parser.add_argument('--no-figures', action='store_true',
                        help='write results.csv, timings.csv and summary.json only')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    safety = parser.add_argument_group(
        'safety study', 'with --safety, the lab-arena safety study instead '
        '(dot_assign_ros.tools.studies.safety): --sizes, --realizations (seeds), --seed, '
        '--workers (default 1) and --out apply')
    safety.add_argument('--safety', action='store_true',
                        help='run the safety study: n double integrators in 4 × 4 × 2 m, dyn '
                             'and emd, without and with the safety filter')
    safety.add_argument('--safety-radius', type=float, default=0.3,
                        help='r, m (default: %(default)s)')
    safety.add_argument('--barrier-gains', type=float, nargs=2, default=[40.0, 40.0],
                        metavar=('ALPHA1', 'ALPHA2'), help='1/s (default: %(default)s)')
    return parser


def _safety_main(parser, args) -> int:
    from .safety import format_safety_table, run_safety_study
    from ...core.safety import SafetyError
    from ...core.scenario_limits import ScenarioError
    try:
        summary = run_safety_study(sizes=args.sizes, seeds=args.realizations,
                                   radius=args.safety_radius, gains=args.barrier_gains,
                                   workers=args.workers or 1, out_dir=args.out,
                                   base_seed=args.seed)
    except (ValueError, SafetyError, ScenarioError) as err:
        print(f'{parser.prog}: error: {err}', file=sys.stderr)
        return 2
    print(format_safety_table(summary))
    print(f'\nr = {args.safety_radius} m, gains {args.barrier_gains}, '
          f'{summary["wall_time_s"]:.1f} s; wrote {args.out}/safety_results.csv, '
          'safety_summary.json and safety_study.png')
    return 0


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        grid = parse_grid(args.grid)
    except ValueError as err:
        parser.error(str(err))
    if args.safety:
        return _safety_main(parser, args)
    import dask
    scheduler = args.scheduler or dask.config.get('scheduler-address', None)
    try:
        summary = run_study(sizes=args.sizes, realizations=args.realizations, big=args.big,
                            quad_realizations=args.quad, mode=args.mode,
                            workers=args.workers, out_dir=args.out, seed=args.seed,
                            progress=not args.no_progress, dpi=args.dpi,
                            scheduler=scheduler, grid=grid, figures=not args.no_figures,
                            mixed_realizations=args.mixed, mixed_size=args.mixed_size)
    except (ValueError, StudyError) as err:
        print(f'{parser.prog}: error: {err}', file=sys.stderr)
        return 2
    print(format_table(summary))
    config = summary['config']
    where = (f'scheduler {config["scheduler"]}' if config['scheduler']
             else 'LocalCluster')
    workers = f'{config["workers"]} worker' + 's' * (config['workers'] != 1)
    print(f'\n{config["mode"]} mode, {config["tasks"]} tasks on {where} ({workers}), '
          f'{summary["wall_time_s"]:.1f} s simulation, '
          f'{summary["wall_time_with_figures_s"]:.1f} s total; wrote {args.out}/results.csv, '
          f'timings.csv, summary.json and {len(summary["figures"])} figures')
    return 0


if __name__ == '__main__':
    # Call the importable module's main, not this __main__ copy's, so that what the
    # workers unpickle (run_task, StudyTask) resolves to dot_assign_ros.tools.studies.spec.
    from dot_assign_ros.tools.studies.cli import main as _main
    sys.exit(_main())
