# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Shared fixtures: an isolated ROS domain per test, localhost-only discovery.

Tests are laid out by layer: ``tests/unit`` never starts a ROS graph (no rclpy node, no
node process), ``tests/graph`` does. Everything under ``tests/graph`` is marked ``graph``
here, so ``pytest -m "not graph" tests`` (``make unit``) is the inner loop and
``pytest tests`` (``make test``, CI) runs both.
"""

import os
from pathlib import Path
import signal

import pytest

from .domains import hold_domain

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')

# The tests interrupt the processes they start (SIGINT, as Ctrl-C would). A pytest run as a
# background job of a non-interactive shell starts with SIGINT ignored, and its children
# would inherit that; a handler, unlike SIG_IGN, is reset to the default across exec.
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture
def domain_id():
    """A ROS_DOMAIN_ID held for this test alone (:func:`hold_domain`)."""
    with hold_domain() as domain:
        yield domain


GRAPH_TESTS = Path(__file__).resolve().parent / 'graph'


def pytest_collection_modifyitems(config, items):
    """Mark every test under ``tests/graph`` ``graph``."""
    for item in items:
        if GRAPH_TESTS in Path(item.path).resolve().parents:
            item.add_marker(pytest.mark.graph)


def pytest_terminal_summary(terminalreporter):
    """Say loudly, at the end, which areas were skipped and why (one line per reason)."""
    reasons: dict = {}
    for report in terminalreporter.stats.get('skipped', []):
        if isinstance(report.longrepr, tuple):
            reason = report.longrepr[2].removeprefix('Skipped: ')
        else:
            reason = str(report.longrepr)
        reasons[reason] = reasons.get(reason, 0) + 1
    if reasons:
        terminalreporter.write_sep('!', f'{sum(reasons.values())} tests SKIPPED', red=True)
        for reason, count in sorted(reasons.items()):
            terminalreporter.write_line(f'{count:5d} skipped: {reason}', yellow=True)
