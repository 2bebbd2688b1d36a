# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The lab-arena safety study (dot-assign study --safety): its rows and its summary."""

import csv
import json
import subprocess
import sys

from dot_assign_ros.core.scenario import lab_arena
from dot_assign_ros.core.simulator import simulate
from dot_assign_ros.tools.studies.safety import (figure_from_csv, run_safety_study,
                                                 SAFETY_FIGURE)
import numpy as np
import pytest


def test_rows_are_the_reference_runs_and_the_summary_follows_from_them(tmp_path):
    summary = run_safety_study(sizes=(4,), seeds=2, radius=0.3, out_dir=tmp_path,
                               base_seed=10)
    with open(tmp_path / 'safety_results.csv') as stream:
        rows = list(csv.DictReader(stream))
    assert [(r['seed'], r['policy'], r['filter']) for r in rows] == [
        (s, p, f) for s in ('10', '11') for p in ('dyn', 'emd') for f in ('0', '1')]
    # Each row is the reference run it names (the study holds BLAS to one thread, this
    # process may not: to rounding).
    scenario = lab_arena(4, seed=11, safety_radius=0.3)
    emd = simulate(scenario, 'emd')
    row = rows[7]
    assert float(row['total_cost']) == pytest.approx(emd.total_cost, rel=1e-12)
    assert float(row['min_separation']) == pytest.approx(emd.separation.min_separation,
                                                         rel=1e-12)
    assert int(row['filtered_commands']) == emd.filtered_commands
    # The overhead statistics from the rows.
    overheads = [float(rows[k + 1]['total_cost']) / float(rows[k]['total_cost']) - 1
                 for k in (0, 4)]
    dyn = summary['sizes']['4']['dyn_cost_overhead']
    assert dyn['median'] == pytest.approx(np.median(overheads), rel=1e-12)
    assert dyn['worst'] == pytest.approx(max(overheads), rel=1e-12)
    on_disk = json.loads((tmp_path / 'safety_summary.json').read_text())
    assert on_disk['sizes'] == summary['sizes']
    # Its figure beside the CSV, and the same drawn again from the CSV alone.
    figure = tmp_path / SAFETY_FIGURE
    assert figure.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    again = figure_from_csv(tmp_path / 'safety_results.csv', 0.3, tmp_path / 'again.png')
    assert again.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and again.stat().st_size > 10_000


@pytest.mark.parametrize('args, words', [
    (['--safety-radius', '-1'], 'safety_radius must be finite and ≥ 0 (m), got -1.0'),
    (['--barrier-gains', '40', 'nan'], 'barrier gain alpha2 must be finite and > 0'),
])
def test_bad_safety_study_input_exits_2(tmp_path, args, words):
    done = subprocess.run([sys.executable, '-m', 'dot_assign_ros.tools.studies.cli', '--safety',
                           '--sizes', '3', '--realizations', '1', '--out', str(tmp_path),
                           *args], capture_output=True, text=True)
    assert done.returncode == 2, done.stderr
    assert words in done.stderr
