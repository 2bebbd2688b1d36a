# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The Monte Carlo study: a tiny run writes consistent results and figures.

It gives the same rows, bit for bit, in this process, on a LocalCluster, on a real `dask scheduler`
with two `dask worker` processes, and when one of those workers is killed mid-study.
"""

import csv
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from dot_assign_ros.tools import figures
from dot_assign_ros.tools.studies.cli import main
from dot_assign_ros.tools.studies.cluster import StudyCluster, StudyError
from dot_assign_ros.tools.studies.figures import FIGURES
from dot_assign_ros.tools.studies.spec import CSV_FIELDS, TIMING_FIELDS
from dot_assign_ros.tools.studies.study import run_study
import numpy as np
import pytest

PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'
BUDGET_S = 180.0     # a hang guard (shared 2-core machine); speed targets live in benchmarks/


@pytest.fixture(scope='module')
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp('study')
    start = time.perf_counter()
    summary = run_study(sizes=(3,), realizations=2, big=4, quad_realizations=1,
                        mode='digital', workers=1, out_dir=out, progress=False)
    return out, summary, time.perf_counter() - start


def _rows(out):
    with open(out / 'results.csv', newline='') as stream:
        reader = csv.DictReader(stream)
        assert tuple(reader.fieldnames) == CSV_FIELDS
        return list(reader)


def test_finishes_within_budget(study):
    _, _, elapsed = study
    assert elapsed < BUDGET_S, f'tiny study took {elapsed:.1f} s (budget {BUDGET_S} s)'


def test_csv_has_one_row_per_run(study):
    out, _, _ = study
    rows = _rows(out)
    # (2 realizations of 3v3 + one 4v4 + one quad 5v5) × (dyn, emd)
    assert len(rows) == (2 + 1 + 1) * 2
    keys = {(r['model'], int(r['n']), int(r['seed']), r['policy']) for r in rows}
    assert len(keys) == len(rows)
    assert {('double_integrator', 3, s, p) for s in (0, 1) for p in ('dyn', 'emd')} <= keys
    assert ('double_integrator', 4, 0, 'emd') in keys
    assert ('quadcopter', 5, 0, 'dyn') in keys


def test_dyn_runs_reach_the_predicted_optimum_without_switching(study):
    out, _, _ = study
    for row in _rows(out):
        if row['policy'] != 'dyn':
            continue
        achieved = float(row['total_cost']) + float(row['remaining_cost'])
        optimum = float(row['predicted_optimum'])
        assert achieved == pytest.approx(optimum, rel=1e-9), row
        assert int(row['switches']) == 0
        assert int(row['replans']) == 1


def test_emd_never_beats_dyn(study):
    out, _, _ = study
    rows = _rows(out)
    by_run = {(r['model'], r['n'], r['seed'], r['policy']): r for r in rows}
    for (model, n, seed, policy), row in by_run.items():
        if policy == 'emd':
            dyn = by_run[(model, n, seed, 'dyn')]
            emd_total = float(row['total_cost']) + float(row['remaining_cost'])
            assert emd_total >= float(dyn['predicted_optimum']) * (1 - 1e-9)
            assert int(row['replans']) == 50      # every 0.1 s over 5 s


def test_summary_json_matches_csv(study):
    out, summary, _ = study
    on_disk = json.loads((out / 'summary.json').read_text())
    assert on_disk['config']['mode'] == 'digital'
    group = on_disk['double_integrator']['3']
    assert group['runs'] == 2
    rows = [r for r in _rows(out) if r['n'] == '3']
    totals = {(r['seed'], r['policy']): float(r['total_cost']) for r in rows}
    excess = [100 * (totals[(s, 'emd')] - totals[(s, 'dyn')]) / totals[(s, 'dyn')]
              for s in ('0', '1')]
    assert group['excess_pct']['mean'] == pytest.approx(np.mean(excess))
    assert group['excess_pct']['median'] == pytest.approx(np.median(excess))
    assert group['dyn_switches']['max'] == 0
    assert on_disk['big']['n'] == 4
    assert on_disk['quadcopter']['runs'] == 1
    assert summary['figures'] == on_disk['figures']


def test_every_figure_is_a_png(study):
    out, summary, _ = study
    # No mixed realizations in this study: every figure but the mixed swarms' two
    # (tests/unit/test_hetero_study.py checks those).
    assert set(summary['figures']) == {key for key in FIGURES if not key.startswith('mixed_')}
    for name in summary['figures'].values():
        data = (out / name).read_bytes()
        assert len(data) > 1000, name
        assert data[:8] == PNG_SIGNATURE, name


def test_timings_are_kept_apart_one_per_row(study):
    out, _, _ = study
    with open(out / 'timings.csv', newline='') as stream:
        reader = csv.DictReader(stream)
        assert tuple(reader.fieldnames) == CSV_FIELDS[:4] + TIMING_FIELDS
        timings = list(reader)
    rows = _rows(out)
    assert [t['seed'] for t in timings] == [r['seed'] for r in rows]
    assert all(float(t['wall_time']) > 0 for t in timings)


@pytest.mark.numerics
def test_local_cluster_processes_give_identical_rows(study, tmp_path):
    # Two LocalCluster worker processes (one BLAS thread each) reproduce the in-process
    # run bit for bit, in the same order.
    out, _, _ = study
    summary = run_study(sizes=(3,), realizations=2, big=4, quad_realizations=1,
                        mode='digital', workers=2, out_dir=tmp_path, progress=False,
                        figures=False)
    assert summary['config']['workers'] == 2 and summary['figures'] == {}
    assert (tmp_path / 'results.csv').read_bytes() == (out / 'results.csv').read_bytes()


def test_figure_functions_take_plain_arrays(tmp_path):
    times = np.linspace(0.0, 1.0, 11)
    cumulative = np.cumsum(np.ones((11, 2)), axis=0)
    trajectories = np.random.default_rng(0).normal(size=(11, 2, 6))
    trajectories[:3, 1] = np.nan                      # an entity that appears later
    fig = figures.cumulative_cost_figure({'Dyn': (times, cumulative)}, optimum=22.0)
    fig2 = figures.trajectory_comparison_figure(
        {'Dyn': (trajectories, trajectories)}, projection='xy', assignments={'Dyn': {0: 1}})
    for index, f in enumerate((fig, fig2)):
        path = figures.save_figure(f, tmp_path / f'f{index}.png')
        assert path.read_bytes()[:8] == PNG_SIGNATURE


def test_command_line_rejects_bad_sizes(capsys):
    with pytest.raises(SystemExit):
        main(['--sizes', '0'])
    assert 'must be ≥ 1' in capsys.readouterr().err


def test_kept_series_are_ordered_dyn_then_emd():
    # Results arrive in completion order; the figures must not depend on it.
    from dot_assign_ros.tools.studies.figures import collect
    from dot_assign_ros.tools.studies.spec import RunSpec
    outputs = [{'spec': RunSpec('double_integrator', 2, 0, policy, 'digital', 'big', True),
                'row': {'predicted_optimum': 1.0}, 'series': {'policy': policy}}
               for policy in ('emd', 'dyn')]
    _, kept = collect(outputs)
    assert list(kept[()]['big']) == ['dyn', 'emd']


@pytest.mark.parametrize('count, workers', [(0, 2), (1, 2), (7, 1), (604, 2), (604, 16)])
def test_batches_keep_every_task_in_order_and_end_in_single_runs(count, workers):
    from dot_assign_ros.tools.studies.cluster import batches
    parts = batches(range(count), workers)
    assert [t for part in parts for t in part] == list(range(count))
    sizes = [len(part) for part in parts]
    assert all(1 <= size <= 8 for size in sizes)
    assert sizes == sorted(sizes, reverse=True)            # guided: large first, then smaller
    assert sizes[-2 * workers:] == [1] * min(count, 2 * workers)


def test_grid_multiplies_the_runs_and_its_default_point_reproduces_the_study(study, tmp_path):
    out, _, _ = study
    summary = run_study(sizes=(3,), realizations=2, big=4, quad_realizations=0,
                        mode='digital', workers=1, out_dir=tmp_path, progress=False,
                        grid={'capture_radius': [0.0, 300.0]})
    with open(tmp_path / 'results.csv', newline='') as stream:
        reader = csv.DictReader(stream)
        assert reader.fieldnames[:5] == ['model', 'n', 'seed', 'policy', 'capture_radius']
        gridded = list(reader)
    plain_di = [r for r in _rows(out) if r['model'] == 'double_integrator']
    assert len(gridded) == 2 * len(plain_di)
    # capture_radius 0 is the built-in default: those rows are the plain study's, exactly.
    at_zero = [{k: v for k, v in r.items() if k != 'capture_radius'}
               for r in gridded if r['capture_radius'] == '0.0']
    assert at_zero == plain_di
    points = summary['grid']['points']
    assert [p['values'] for p in points] == [{'capture_radius': 0.0},
                                             {'capture_radius': 300.0}]
    plain = json.loads((out / 'summary.json').read_text())['double_integrator']['3']
    assert points[0]['double_integrator']['3']['excess_pct'] == plain['excess_pct']
    # Agents that capture their targets stop accruing cost: at 300 m some run changed.
    wide = [r for r in gridded if r['capture_radius'] == '300.0']
    assert [r['total_cost'] for r in wide] != [r['total_cost'] for r in at_zero]
    # The Monte Carlo figures show both points; the single-run ones are drawn per point.
    assert {'excess_histogram', 'switches', 'big_cumulative_cost[capture_radius=0]',
            'big_cumulative_cost[capture_radius=300]'} <= set(summary['figures'])
    for name in summary['figures'].values():
        assert (tmp_path / name).read_bytes()[:8] == PNG_SIGNATURE, name
    assert 'di_4v4_cumulative_cost__capture_radius_300.png' in summary['figures'].values()


@pytest.mark.parametrize('item, named', [
    ('rate=1,2', "'rate'"),
    ('control_period=0.02,fast', "'fast'"),
    ('capture_radius', 'FIELD=V1,V2'),
    ('duration=5,nan', "'nan'"),
])
def test_bad_grid_items_are_refused_by_name(item, named, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(['--grid', item, '--no-progress'])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert named in err and '--grid' in err, err


def test_grid_value_that_no_scenario_accepts_is_refused_before_running(tmp_path, capsys):
    # 0.015 s is not a whole number of the 0.02 s control period: refused, naming both.
    code = main(['--grid', 'replan_period=0.1,0.015', '--sizes', '3', '--realizations', '1',
                 '--big', '0', '--quad', '0', '--out', str(tmp_path), '--no-progress'])
    assert code == 2
    err = capsys.readouterr().err
    assert 'replan_period=0.015' in err and 'control_period' in err, err
    assert not (tmp_path / 'results.csv').exists()


def test_unreachable_scheduler_is_a_clear_error():
    with pytest.raises(StudyError, match='cannot reach the Dask scheduler at'):
        with StudyCluster(scheduler='tcp://127.0.0.1:9', connect_timeout=2.0):
            pass


SMALL_STUDY = ['--sizes', '3', '--realizations', '2', '--big', '4', '--quad', '1',
               '--mode', 'digital', '--no-progress', '--no-figures']
DEADLINE_S = 120.0


def _dask(command, *args, log):
    """Start ``dask scheduler|worker ARGS`` (the venv's `dask` CLI) in its own session."""
    dask_cli = Path(sys.executable).with_name('dask')
    argv = ([str(dask_cli), command] if dask_cli.exists()
            else [sys.executable, '-m', f'distributed.cli.dask_{command}'])
    return subprocess.Popen(argv + list(args), stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)


def _stop(process):
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGTERM)
        try:
            process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait(timeout=30)


@pytest.fixture(scope='module')
def dask_cluster(tmp_path_factory):
    """A real `dask scheduler` and two `dask worker` processes (with nannies) on 127.0.0.1.

    On free ports; yields (address, log directory).
    """
    import distributed
    root = tmp_path_factory.mktemp('dask')
    scheduler_file = root / 'scheduler.json'
    processes = []
    logs = []
    try:
        log = open(root / 'scheduler.log', 'w')
        logs.append(log)
        processes.append(_dask('scheduler', '--host', '127.0.0.1', '--port', '0',
                               '--no-dashboard', '--dashboard-address', '127.0.0.1:0',
                               '--scheduler-file', str(scheduler_file), log=log))
        deadline = time.monotonic() + DEADLINE_S
        while not scheduler_file.exists() or not scheduler_file.read_text().strip():
            assert processes[0].poll() is None, (root / 'scheduler.log').read_text()
            assert time.monotonic() < deadline, 'the dask scheduler wrote no address'
            time.sleep(0.1)
        address = json.loads(scheduler_file.read_text())['address']
        assert address.startswith('tcp://127.0.0.1:'), address
        for index in range(2):
            log = open(root / f'worker{index}.log', 'w')
            logs.append(log)
            processes.append(_dask('worker', address, '--host',
                                   '127.0.0.1', '--nthreads', '1', '--no-dashboard',
                                   '--name', f'worker{index}', log=log))
        with distributed.Client(address, timeout=DEADLINE_S) as client:
            client.wait_for_workers(2, timeout=DEADLINE_S)
        yield address, root
    finally:
        for process in reversed(processes):
            _stop(process)
        for log in logs:
            log.close()


def _study_command(out, *extra):
    return [sys.executable, '-m', 'dot_assign_ros.cli', 'study', *SMALL_STUDY, '--out',
            str(out), *extra]


def _workers_that_ran(out) -> set:
    with open(out / 'timings.csv', newline='') as stream:
        return {row['worker'] for row in csv.DictReader(stream)}


@pytest.mark.numerics
def test_study_on_a_dask_scheduler_gives_the_local_rows(study, dask_cluster, tmp_path):
    local, _, _ = study
    address, root = dask_cluster
    done = subprocess.run(_study_command(tmp_path, '--scheduler', address),
                          capture_output=True, text=True, timeout=DEADLINE_S)
    assert done.returncode == 0, done.stderr
    assert f'scheduler {address} (2 workers)' in done.stdout
    assert (tmp_path / 'results.csv').read_bytes() == (local / 'results.csv').read_bytes()
    ran_on = _workers_that_ran(tmp_path)
    assert ran_on and all(w.startswith('tcp://127.0.0.1:') for w in ran_on), ran_on
    assert json.loads((tmp_path / 'summary.json').read_text())['config']['scheduler'] == \
        address


def _alive(pid) -> bool:
    """Whether ``pid`` runs (a zombie its nanny has not reaped yet does not)."""
    try:
        state = Path(f'/proc/{pid}/stat').read_text().rpartition(')')[2].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state != 'Z'


KILL_STUDY = ['--sizes', '5', '--realizations', '8', '--big', '0', '--quad', '0',
              '--mode', 'digital', '--no-progress', '--no-figures']


@pytest.mark.numerics
def test_a_worker_killed_mid_study_has_its_tasks_rerun(dask_cluster, tmp_path):
    import distributed
    address, root = dask_cluster
    reference = tmp_path / 'local'
    assert main([*KILL_STUDY, '--workers', '1', '--out', str(reference)]) == 0
    env = dict(os.environ, DASK_SCHEDULER_ADDRESS=address)      # the study's only pointer
    out = tmp_path / 'cluster'
    with distributed.Client(address, timeout=DEADLINE_S) as client:
        pids = client.run(os.getpid)
        assert len(pids) == 2
        study_process = subprocess.Popen(
            [sys.executable, '-m', 'dot_assign_ros.cli', 'study', *KILL_STUDY, '--out',
             str(out)], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            deadline = time.monotonic() + DEADLINE_S
            victim = None
            while victim is None:
                assert study_process.poll() is None, study_process.communicate()
                assert time.monotonic() < deadline, 'no worker ever got a study task'
                busy = [w for w, keys in client.processing().items()
                        if any(str(k).startswith('dot-assign-study-') for k in keys)]
                victim = busy[0] if busy else None
                if victim is None:
                    time.sleep(0.01)
            os.kill(pids[victim], signal.SIGKILL)          # from outside, mid-task
            stdout, stderr = study_process.communicate(timeout=DEADLINE_S)
        finally:
            if study_process.poll() is None:
                study_process.kill()
                study_process.wait(timeout=30)
        assert study_process.returncode == 0, stderr
        assert not _alive(pids[victim])
        assert victim not in client.scheduler_info(n_workers=-1)['workers']
    assert (out / 'results.csv').read_bytes() == (reference / 'results.csv').read_bytes()
    assert len(_rows(out)) == 16
