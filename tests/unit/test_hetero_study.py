# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The mixed-swarm Monte Carlo (``dot-assign study --mixed``) on a one-worker cluster."""

import csv

from dot_assign_ros.core.scenario import builtin_scenario
from dot_assign_ros.core.simulator import simulate
from dot_assign_ros.tools.studies.cli import main
from dot_assign_ros.tools.studies.stats import format_table
from dot_assign_ros.tools.studies.study import run_study
import pytest


@pytest.mark.numerics
def test_mixed_study_rows_and_excess_equal_direct_runs(tmp_path):
    summary = run_study(sizes=[], realizations=0, big=0, quad_realizations=0, mode='digital',
                        workers=1, out_dir=tmp_path, progress=False, figures=True,
                        mixed_realizations=2, mixed_size=3, seed=5)
    with open(tmp_path / 'results.csv') as stream:
        rows = list(csv.DictReader(stream))
    assert sorted((r['model'], r['seed'], r['policy']) for r in rows) == sorted(
        (model, str(seed), policy) for model in ('mixed', 'quadcopter') for seed in (5, 6)
        for policy in ('dyn', 'emd'))
    excess = []
    for seed in (5, 6):
        scenario = builtin_scenario('mixed', 3, seed=seed)
        dyn, emd = simulate(scenario, 'dyn'), simulate(scenario, 'emd')
        row = next(r for r in rows if r['model'] == 'mixed' and r['seed'] == str(seed)
                   and r['policy'] == 'dyn')
        # Both processes run the core on one BLAS thread (core/__init__.py): bit for bit.
        assert float(row['total_cost']) == dyn.total_cost
        excess.append(100 * (emd.total_cost - dyn.total_cost) / dyn.total_cost)
    mixed = summary['mixed']
    assert mixed['runs'] == 2 and mixed['n'] == 3
    assert mixed['excess_pct']['mean'] == pytest.approx(sum(excess) / 2, rel=1e-12)
    assert summary['mixed_reference']['runs'] == 2
    assert summary['mixed_reference']['model'] == 'quadcopter'
    assert set(summary['figures']) == {'mixed_excess_histogram', 'mixed_cumulative_cost'}
    assert (tmp_path / 'mixed_3v3_excess_histogram.png').stat().st_size > 1000
    assert 'mixed 3v3 | 2 |' in format_table(summary)


def test_mixed_study_options_are_checked(capsys):
    with pytest.raises(SystemExit):
        main(['--mixed', '-1'])
    assert 'must be ≥ 0, got -1' in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(['--mixed-size', '0'])
    assert 'must be ≥ 1' in capsys.readouterr().err
