# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""A node is built with one timing strategy; no node module compares timings (issue 21)."""

from pathlib import Path
import re

from dot_assign_ros.core.kinds import Timing
import pytest

PACKAGE = Path(__file__).resolve().parents[2] / 'dot_assign_ros'
COMPARISON = re.compile(r'Timing\.|timing\s*[!=]=')


@pytest.mark.parametrize('path', sorted(PACKAGE.rglob('*_node.py')),
                         ids=lambda p: p.name)
def test_no_node_module_compares_timings(path):
    found = [f'{path.name}:{k}: {line.strip()}'
             for k, line in enumerate(path.read_text().splitlines(), 1)
             if COMPARISON.search(line)]
    assert found == []


@pytest.mark.parametrize('module', ['dot_assign_ros.sim_node',
                                    'dot_assign_ros.nodes.assignment_node',
                                    'dot_assign_ros.nodes.controller_node'])
def test_every_timing_has_one_strategy_that_names_it(module):
    import importlib
    timings = importlib.import_module(module).TIMINGS
    assert set(timings) == set(Timing)
    assert all(strategy.timing == timing for timing, strategy in timings.items())
    assert len(set(timings.values())) == len(Timing)
