# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Smoke test of the Monte Carlo study: a tiny run writes consistent results and figures."""

import csv
import json
import time

from dot_assign_ros import figures
from dot_assign_ros.studies import CSV_FIELDS, FIGURES, main, run_study
import numpy as np
import pytest

PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'
BUDGET_S = 30.0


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
    assert set(summary['figures']) == set(FIGURES)
    for name in summary['figures'].values():
        data = (out / name).read_bytes()
        assert len(data) > 1000, name
        assert data[:8] == PNG_SIGNATURE, name


def test_process_pool_gives_the_same_rows(study, tmp_path):
    # Two spawn workers (BLAS limited to one thread each) must reproduce the serial run.
    out, _, _ = study
    run_study(sizes=(3,), realizations=2, big=4, quad_realizations=1, mode='digital',
              workers=2, out_dir=tmp_path, progress=False)
    serial, pooled = _rows(out), _rows(tmp_path)
    assert len(pooled) == len(serial)
    for a, b in zip(serial, pooled):
        assert (a['model'], a['n'], a['seed'], a['policy']) == \
            (b['model'], b['n'], b['seed'], b['policy'])
        for key in ('total_cost', 'predicted_optimum', 'switches'):
            assert float(a[key]) == pytest.approx(float(b[key]), rel=1e-12), key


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
    # Pool results arrive in completion order; the figures must not depend on it.
    from dot_assign_ros.studies import _collect, RunSpec
    outputs = [{'spec': RunSpec('double_integrator', 2, 0, policy, 'digital', 'big', True),
                'row': {'predicted_optimum': 1.0}, 'series': {'policy': policy}}
               for policy in ('emd', 'dyn')]
    _, kept = _collect(outputs)
    assert list(kept['big']) == ['dyn', 'emd']
