# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Separation reported by the real graph (issue 22): /diagnostics, markers, summary, bag, table.

A lockstep lab-arena run (10 double integrators in 4 × 4 × 2 m, seed 0) with a safety
radius of 0.3 m that the graph violates with its safety filter off (controllers parameter
``safety_filter:=false``; docs/SAFETY.md: four approaches, closest 0.118 m). It is paced to
the wall clock so that markers_node, which draws a frame every 200 ms, is still running after
the approaches; an observer that the sim waits for hears every /diagnostics and /markers
message. The reference simulator's unfiltered run of
the same scenario says which pairs came inside the radius and how close.
"""

from __future__ import annotations

import re
import subprocess
import sys

from dot_assign_ros.core.scenario import builtin_scenario
from dot_assign_ros.core.separation import close_pairs
from dot_assign_ros.core.simulator import simulate
from dot_assign_ros.ros import qos
from dot_assign_ros.tools import analysis
from dot_assign_ros.tools.runner import ros_environment, RunStatus
import numpy as np
import pytest

from ..domains import hold_domain
from ..rosutil import close, diagnostic_counter, Observer, unclean_exits

RADIUS = 0.3
SEPARATION = '/sim: separation'
UNFILTERED = {'safety_filter': False}      # the controllers fly the LQT commands as they are


def _scenario():
    return builtin_scenario('lab', 10, seed=0, safety_radius=RADIUS, duration=2.0)


def _reference():
    """The unfiltered reference run and the agent pairs inside the radius at any step."""
    sc = _scenario()
    reference = simulate(sc, 'dyn', 'digital', safety_filter=False)
    inside = set()
    for step in reference.agent_trajectories[..., :3]:
        active = np.flatnonzero(np.all(np.isfinite(step), axis=1))
        inside.update((a, b) for a, b, _ in close_pairs(active, step[active], RADIUS))
    return reference, inside


@pytest.fixture(scope='module')
def violated(tmp_path_factory):
    """The run: its GraphResult, the observer's messages, its bag."""
    from diagnostic_msgs.msg import DiagnosticArray
    from dot_assign_ros.tools.runner import GraphRun
    from visualization_msgs.msg import MarkerArray
    root = tmp_path_factory.mktemp('separation')
    with hold_domain() as domain:
        observer = Observer(domain)
        try:
            observer.subscribe(DiagnosticArray, '/diagnostics', qos.DIAGNOSTICS)
            observer.subscribe(MarkerArray, '/markers', qos.DIAGNOSTICS)
            observer.report_ready('observer')
            run = GraphRun(_scenario(), 'dyn', domain_id=domain, real_time=True, markers=True,
                           bag=root / 'bag', log_dir=root / 'logs', ready_names=['observer'],
                           controller_parameters=UNFILTERED)
            result = run.run(timeout=180)
        finally:
            observer.close()
    assert result.status == RunStatus.SUCCEEDED, (result.message, run.log_tail('sim', 40))
    assert not unclean_exits(result), result.exit_codes
    return result, observer.messages, root / 'bag'


def test_the_summary_reports_the_reference_separation(violated):
    result, _, _ = violated
    reference, inside = _reference()
    s = result.summary
    assert s.safety_radius == RADIUS
    assert close(s.min_separation, reference.separation.min_separation, 1e-12)
    assert s.separation_violations == reference.separation.violations == 4
    assert len(inside) == 4
    assert s.min_separation < RADIUS


def _warnings(messages):
    from diagnostic_msgs.msg import DiagnosticStatus
    return [{kv.key: kv.value for kv in status.values} | {'message': status.message}
            for msg in messages['/diagnostics'] for status in msg.status
            if status.name == SEPARATION and status.level == DiagnosticStatus.WARN]


def test_diagnostics_warn_naming_every_pair_inside_the_radius(violated):
    """WARN statuses name the closest pair and its distance; together they name every pair."""
    result, messages, _ = violated
    reference, inside = _reference()
    names = _scenario().agent_names
    warnings = _warnings(messages)
    assert warnings, 'no WARN separation status on /diagnostics'
    named = {tuple(pair.split(' ')[0].split('/')) for w in warnings
             for pair in w['pairs'].split(', ')}
    assert named == {(names[a], names[b]) for a, b in inside}
    a, b = reference.separation.closest_agents
    closest = [w for w in warnings if w['closest_pair'] == f'{names[a]} {names[b]}']
    assert closest, warnings
    gap = float(closest[0]['closest_distance'])
    assert result.summary.min_separation <= gap < RADIUS
    assert closest[0]['message'].startswith(f'{names[a]} and {names[b]} {gap:.3f} m apart')
    assert all(float(w['safety_radius']) == RADIUS for w in warnings)
    _check_counts(messages, result.summary)


def _check_counts(messages, summary):
    """The separation statuses' running counts end at the summary's."""
    statuses = [{kv.key: kv.value for kv in status.values}
                for msg in messages['/diagnostics'] for status in msg.status
                if status.name == SEPARATION]
    assert close(min(float(v['min_separation']) for v in statuses), summary.min_separation,
                 1e-12)
    assert (diagnostic_counter(messages, SEPARATION, 'separation_violations')
            == summary.separation_violations)


def test_markers_join_the_pairs_inside_the_radius_in_red(violated):
    from visualization_msgs.msg import Marker
    _, messages, _ = violated
    reference, inside = _reference()
    shown = set()
    for msg in messages['/markers']:
        spheres = {(m.pose.position.x, m.pose.position.y, m.pose.position.z): m.id
                   for m in msg.markers if m.ns == 'agents' and m.action == Marker.ADD}
        for line in (m for m in msg.markers if m.ns == 'separation'
                     and m.action == Marker.ADD):
            assert line.type == Marker.LINE_LIST and line.color.r == 1.0
            ends = [spheres[(p.x, p.y, p.z)] for p in line.points]
            shown.update(tuple(sorted(ends[k:k + 2])) for k in range(0, len(ends), 2))
    assert shown, 'no separation line on /markers'
    assert shown <= inside, (shown, inside)
    assert tuple(reference.separation.closest_agents) in shown
    # Cleared when no pair is inside (the run ends with every pair apart).
    last = [m for m in messages['/markers'][-1].markers if m.ns == 'separation']
    assert [m.action for m in last] == [Marker.DELETE]


def test_the_bag_analysis_gives_the_summary_separation(violated):
    result, _, bag = violated
    found = analysis.analyze_bag(bag)
    assert found.complete
    assert close(found.min_separation, result.summary.min_separation, 1e-12)
    assert found.separation_violations == result.summary.separation_violations == 4


def test_the_printed_table_shows_the_separation(tmp_path):
    """``dot-assign run`` in its own domain prints the reference's closest approach."""
    reference, _ = _reference()
    with hold_domain() as domain:
        out = subprocess.run(
            [sys.executable, '-m', 'dot_assign_ros.cli', 'run', '--model', 'lab', '--agents',
             '10', '--seed', '0', '--duration', '2', '--safety-radius', str(RADIUS),
             '--no-safety-filter',
             '--domain-id', str(domain), '--log-dir', str(tmp_path / 'logs'),
             '--timeout', '180'],
            capture_output=True, text=True, timeout=300, stdin=subprocess.DEVNULL,
            env=ros_environment(domain))
    assert out.returncode == 0, out.stderr[-3000:]
    row = re.search(r'^min separation +(\S+) m, (\d+) violations of safety_radius (\S+) m$',
                    out.stdout, re.MULTILINE)
    assert row, out.stdout
    assert close(float(row[1]), reference.separation.min_separation, 1e-5)
    assert int(row[2]) == reference.separation.violations
    assert float(row[3]) == RADIUS


def test_live_timing_warns_of_the_pairs_it_counts(tmp_path):
    """Live (the world on the wall clock): WARNs come; the counts end at the summary's."""
    from diagnostic_msgs.msg import DiagnosticArray
    from dot_assign_ros.tools.runner import GraphRun
    with hold_domain() as domain:
        observer = Observer(domain)
        try:
            observer.subscribe(DiagnosticArray, '/diagnostics', qos.DIAGNOSTICS)
            observer.report_ready('observer')
            run = GraphRun(_scenario(), 'dyn', domain_id=domain, timing='live',
                           command_timeout=30.0, log_dir=tmp_path / 'logs',
                           ready_names=['observer'], controller_parameters=UNFILTERED)
            result = run.run(timeout=180)
        finally:
            observer.close()
    assert result.status == RunStatus.SUCCEEDED, (result.message, run.log_tail('sim', 40))
    s = result.summary
    assert s.timing == 'live' and s.safety_radius == RADIUS
    assert s.separation_violations >= 1 and s.min_separation < RADIUS, s
    warnings = _warnings(observer.messages)
    assert warnings, 'no WARN separation status on /diagnostics'
    names = _scenario().agent_names
    assert all(s.min_separation <= float(w['closest_distance']) < RADIUS for w in warnings)
    assert all(w['closest_pair'].split(' ')[0] in names for w in warnings)
    _check_counts(observer.messages, s)
