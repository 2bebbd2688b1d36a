# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Separation measurement (core.separation) against brute force, and where runs report it."""

import dataclasses
import itertools
import math
import subprocess
import sys

from dot_assign_ros import msg_conversions as conv
from dot_assign_ros.core.fleet import fleet_from_dict, FleetError
from dot_assign_ros.core.run import RunSummary
from dot_assign_ros.core.scenario import lab_arena, paper_quadcopter, Scenario, ScenarioError
from dot_assign_ros.core.separation import (close_pairs, CloseSightings, closest_pair,
                                            condensed_distances, DENSE_LIMIT, pairs_within,
                                            SeparationMonitor,
                                            trajectory_separation)
from dot_assign_ros.core.simulator import simulate
from dot_assign_ros.tools.runner import GraphResult, RunStatus, separation_rows
import numpy as np
import pytest


def brute_closest(positions):
    best = (math.inf, -1, -1)
    for a, b in itertools.combinations(range(len(positions)), 2):
        d = float(np.linalg.norm(positions[a] - positions[b]))
        if d < best[0]:
            best = (d, a, b)
    return best


def brute_within(positions, radius):
    return [(a, b) for a, b in itertools.combinations(range(len(positions)), 2)
            if np.linalg.norm(positions[a] - positions[b]) < radius]


@pytest.mark.parametrize('k', [2, 3, 17, DENSE_LIMIT, DENSE_LIMIT + 1, 300])
def test_closest_pair_and_pairs_within_match_brute_force(k):
    """Both paths (pdist up to DENSE_LIMIT, the k-d tree above) against every pair."""
    rng = np.random.default_rng(k)
    positions = rng.uniform(0, [4, 4, 2], (k, 3))
    distance, a, b = closest_pair(positions)
    expected = brute_closest(positions)
    assert (a, b) == expected[1:]
    assert distance == pytest.approx(expected[0], rel=1e-12)
    radius = 0.4
    assert [tuple(p) for p in pairs_within(positions, radius)] == brute_within(positions,
                                                                               radius)


def test_a_pair_exactly_at_the_radius_is_not_within():
    positions = np.array([[0.0, 0, 0], [0.5, 0, 0]])
    assert len(pairs_within(positions, 0.5)) == 0
    assert len(pairs_within(positions, np.nextafter(0.5, 1))) == 1


def test_each_approach_counts_once():
    """Entering counts, staying inside does not, leaving and re-entering counts again."""
    monitor = SeparationMonitor(0.3)
    gaps = [1.0, 0.25, 0.2, 0.29, 0.5, 0.1, 0.1, 0.31]
    for t, gap in enumerate(gaps):
        monitor.observe([3, 7], np.array([[0.0, 0, 0], [gap, 0, 0]]), float(t))
    result = monitor.result()
    assert result.violations == 2
    assert result.min_separation == 0.1
    assert result.closest_agents == (3, 7)
    assert result.closest_time == 5.0


def test_an_agent_that_leaves_and_returns_inside_counts_again():
    """Pairs are by agent index: an inactive agent's pair is out; back inside is a new one."""
    monitor = SeparationMonitor(0.3)
    near = np.array([[0.0, 0, 0], [0.1, 0, 0], [5.0, 0, 0]])
    monitor.observe([0, 1, 2], near)
    monitor.observe([0, 2], near[[0, 2]])
    monitor.observe([0, 1, 2], near)
    assert monitor.violations == 2
    assert SeparationMonitor(0.0).observe([0, 1], near[:2]) == []


@pytest.mark.parametrize('k', [20, 40, DENSE_LIMIT + 1, 300])
def test_close_pairs_are_by_agent_index_with_distances_closest_first(k):
    """Both paths against brute force, mapped through the agent indices, sorted by distance."""
    rng = np.random.default_rng(100 + k)
    positions = rng.uniform(0, [4, 4, 2], (k, 3))
    agents = rng.permutation(np.arange(1000, 1000 + k))     # indices unrelated to rows
    found = close_pairs(agents, positions, 0.6)
    expected = sorted(((min(agents[a], agents[b]), max(agents[a], agents[b]),
                        float(np.linalg.norm(positions[a] - positions[b])))
                       for a, b in brute_within(positions, 0.6)), key=lambda p: p[2])
    assert found, 'the arena should hold close pairs'
    assert [p[:2] for p in found] == [p[:2] for p in expected]
    np.testing.assert_allclose([p[2] for p in found], [p[2] for p in expected], rtol=1e-12)
    assert close_pairs(agents, positions, 0.0) == []


def test_the_monitor_keeps_the_pairs_inside_now_and_since_the_last_look():
    """``close`` is now; a pair in and out between two looks is still in the next look."""
    monitor = SeparationMonitor(0.3)
    far, near = [0.0, 0, 0], [0.1, 0, 0]
    # agent 2 comes within 0.1 m of agent 5 at t = 1 and leaves at t = 2; 5 and 9 at t = 2.
    for t, (p2, p9) in enumerate([([1.0, 0, 0], [3.0, 0, 0]), (near, [3.0, 0, 0]),
                                  ([1.0, 0, 0], [0.0, 0.2, 0])]):
        monitor.observe([2, 5, 9], np.array([p2, far, p9]), float(t))
    assert monitor.close == [(5, 9, pytest.approx(0.2))]
    assert monitor.time == 2.0
    look = monitor.since_last_look()
    assert [(a, b) for a, b, _, _ in look] == [(2, 5), (5, 9)]
    assert look[0][2:] == (pytest.approx(0.1), 1.0)
    assert monitor.since_last_look() == []          # forgotten once looked at
    monitor.observe([2, 5, 9], np.array([[1.0, 0, 0], far, [0.0, 0.25, 0]]), 3.0)
    assert [(a, b, t) for a, b, _, t in monitor.since_last_look()] == [(5, 9, 3.0)]
    assert monitor.violations == 2
    off = SeparationMonitor(0.0)
    off.observe([0, 1], np.array([far, near]))
    assert off.close == [] and off.since_last_look() == []


def test_sightings_judge_pairs_among_the_states_of_one_stamp():
    """A pair inside for one stamp is taken once; positions of different stamps never pair."""
    sightings = CloseSightings(0.3)
    sightings.hear(0, [0.0, 0, 0], 1.0)
    sightings.hear(1, [0.1, 0, 0], 1.0)          # inside at stamp 1.0
    sightings.hear(0, [0.0, 0, 0], 2.0)
    sightings.hear(1, [1.0, 0, 0], 2.0)          # apart at 2.0: stamp 1.0 was judged already
    sightings.hear(2, [0.05, 0, 0], 0.5)         # an old state: never judged with newer ones
    assert sightings.take() == [(0, 1)]
    assert sightings.take() == []
    sightings.hear(2, [0.05, 0, 0], 2.0)         # now at the newest stamp, near agent 0
    assert sightings.take() == [(0, 2)]
    sightings.forget(2)
    assert sightings.take() == []
    off = CloseSightings(0.0)
    off.hear(0, [0.0, 0, 0], 1.0)
    off.hear(1, [0.0, 0, 0], 1.0)
    assert off.take() == []
    with pytest.raises(ValueError, match='safety_radius'):
        CloseSightings(-1.0)


def test_trajectory_separation_skips_inactive_rows():
    positions = np.full((3, 3, 3), np.nan)
    positions[:, 0] = [0.0, 0, 0]
    positions[0, 1] = [0.05, 0, 0]      # agent 1 active only at step 0
    positions[:, 2] = [[1.0, 0, 0], [0.2, 0, 0], [0.5, 0, 0]]
    result = trajectory_separation(positions, 0.3, times=[0.0, 0.1, 0.2])
    assert result.min_separation == pytest.approx(0.05)
    assert result.closest_agents == (0, 1)
    assert result.violations == 2       # (0, 1) at step 0, (0, 2) at step 1


def recomputed(result, radius):
    """min separation and violations from a run's trajectories, pair by pair."""
    positions = result.agent_trajectories[..., :3]
    best, inside, violations = math.inf, set(), 0
    for step in positions:
        active = [i for i in range(len(step)) if np.all(np.isfinite(step[i]))]
        now = set()
        for a, b in itertools.combinations(active, 2):
            d = float(np.linalg.norm(step[a] - step[b]))
            best = min(best, d)
            if d < radius:
                now.add((a, b))
        violations += len(now - inside)
        inside = now
    return best, violations


@pytest.mark.parametrize('seed', range(6))
def test_the_reference_reports_the_separation_of_its_trajectories(seed):
    """Without the filter: min_separation and violations equal those recomputed by hand."""
    scenario = lab_arena(10, seed=seed, safety_radius=0.3)
    result = simulate(scenario, safety_filter=False)
    best, violations = recomputed(result, 0.3)
    summary = result.summary()
    assert summary.min_separation == pytest.approx(best, rel=1e-12)
    assert summary.separation_violations == violations
    assert summary.safety_radius == 0.3
    assert (summary.filtered_commands, summary.infeasible_commands) == (0, 0)


def test_captured_agents_leave_the_count():
    """Only active agents count: a capture ends an agent's pairs (as the trajectories say)."""
    scenario = lab_arena(6, seed=3, capture_radius=0.2, duration=3.0)
    result = simulate(scenario)
    assert result.captures, 'the scenario should capture something'
    best, _ = recomputed(result, 0.0)
    assert result.separation.min_separation == pytest.approx(best, rel=1e-12)


def test_summary_round_trips_the_separation_fields():
    scenario = lab_arena(4, seed=1, safety_radius=0.3, duration=0.5)
    summary = dataclasses.replace(simulate(scenario).summary(), filtered_commands=3,
                                  infeasible_commands=1)
    back = conv.msg_to_summary(conv.summary_to_msg(summary))
    for key in ('safety_radius', 'min_separation', 'separation_violations',
                'filtered_commands', 'infeasible_commands'):
        assert getattr(back, key) == getattr(summary, key), key


def test_a_summary_from_before_separation_still_reads():
    summary = RunSummary('old', 'dyn', 'digital', 1, 1, 1, 0.02, 1.0, 1.0, 0.0, 0, 1,
                         agent_costs=[1.0])
    msg = conv.summary_to_msg(summary)
    head = msg.status[0]
    head.values = [kv for kv in head.values if kv.key not in
                   ('safety_radius', 'min_separation', 'separation_violations',
                    'filtered_commands', 'infeasible_commands')]
    back = conv.msg_to_summary(msg)
    assert math.isnan(back.min_separation)
    assert (back.safety_radius, back.separation_violations, back.infeasible_commands) == (0, 0, 0)


def test_the_report_table_shows_the_separation():
    """``dot-assign run``'s table: the closest approach, violations of r, the filter's counts."""
    scenario = lab_arena(10, seed=0, safety_radius=0.3, duration=2.0)
    summary = simulate(scenario, safety_filter=False).summary()
    result = GraphResult(RunStatus.SUCCEEDED, scenario.name, 'dyn', summary,
                         predicted_optimum=summary.predicted_optimum)
    rows = dict(separation_rows(summary))
    assert rows == {'min separation': f'{summary.min_separation:.6g} m, '
                                      f'{summary.separation_violations} violations of '
                                      'safety_radius 0.3 m'}
    assert summary.separation_violations == 4           # docs/SAFETY.md
    assert f'min separation     {summary.min_separation:.6g} m' in result.report()
    filtered = dataclasses.replace(summary, filtered_commands=40, infeasible_commands=1)
    assert dict(separation_rows(filtered))['safety filter'] == ('40 commands filtered, '
                                                                '1 infeasible')
    off = dataclasses.replace(summary, safety_radius=0.0, separation_violations=0)
    assert dict(separation_rows(off)) == {'min separation': f'{summary.min_separation:.6g} m'}


# ------------------------------------------------------------------ the radius as input
def lab_data(**fields):
    data = lab_arena(3, seed=0).to_dict()
    data.update(fields)
    return data


@pytest.mark.parametrize('value, words', [(-0.1, 'safety_radius must be ≥ 0, got -0.1'),
                                          (math.nan, 'safety_radius must be finite, got nan'),
                                          (math.inf, 'safety_radius must be finite, got inf'),
                                          ('0.3', "safety_radius must be a number, got '0.3'")])
def test_a_bad_radius_is_refused_naming_it(value, words):
    with pytest.raises(ScenarioError, match=words):
        Scenario.from_dict(lab_data(safety_radius=value))


def test_the_radius_round_trips_through_yaml(tmp_path):
    scenario = lab_arena(3, seed=0, safety_radius=0.25)
    assert Scenario.from_yaml(scenario.to_yaml(tmp_path / 's.yaml')).safety_radius == 0.25


def test_starts_closer_than_the_radius_are_refused_naming_the_agents():
    data = lab_data()
    data['agent_states'][2][:3] = [data['agent_states'][0][0] + 0.1,
                                   *data['agent_states'][0][1:3]]
    with pytest.raises(ScenarioError, match=r'agent_states: agent_0 and agent_2 are 0\.1 m '
                                            r'apart, closer than safety_radius = 0\.3 m'):
        Scenario.from_dict({**data, 'safety_radius': 0.3})
    Scenario.from_dict({**data, 'safety_radius': 0.05})


def test_goals_closer_than_the_radius_are_refused_naming_the_targets():
    data = lab_data()
    data['target_goals'][1][:3] = [data['target_goals'][2][0], data['target_goals'][2][1],
                                   data['target_goals'][2][2] + 0.2]
    with pytest.raises(ScenarioError, match=r'target_goals: target_1 and target_2 are 0\.2 m '
                                            r'apart, closer than safety_radius = 0\.3 m'):
        Scenario.from_dict({**data, 'safety_radius': 0.3})


def test_the_quadcopter_with_a_radius_is_refused_naming_why():
    with pytest.raises(ScenarioError, match=r"model 'quadcopter': its position has relative "
                                            r'degree x 4, y 4, z 2'):
        paper_quadcopter(2, seed=0, safety_radius=0.3)
    paper_quadcopter(2, seed=0, safety_radius=0.0)


FLEET = {'agents': [{'name': 'cf1', 'model': 'double_integrator'},
                    {'name': 'cf2', 'model': 'double_integrator'}],
         'targets': [{'name': 't1', 'model': 'double_integrator', 'goal': [0, 0, 1, 0, 0, 0]},
                     {'name': 't2', 'model': 'double_integrator',
                      'goal': [0.1, 0, 1, 0, 0, 0]}]}


def test_a_fleet_takes_a_radius_and_refuses_bad_ones():
    assert fleet_from_dict(FLEET).safety_radius == 0.0
    assert fleet_from_dict({**FLEET, 'safety_radius': 0.05}).safety_radius == 0.05
    with pytest.raises(FleetError, match='safety_radius must be finite and ≥ 0 \\(m\\), got -1'):
        fleet_from_dict({**FLEET, 'safety_radius': -1})
    with pytest.raises(FleetError, match='safety_radius must be finite and ≥ 0 \\(m\\), got nan'):
        fleet_from_dict({**FLEET, 'safety_radius': math.nan})
    with pytest.raises(FleetError, match=r'targets t1 and t2: their goals are 0\.1 m apart'):
        fleet_from_dict({**FLEET, 'safety_radius': 0.3})
    quads = {**FLEET, 'agents': [{'name': 'q1', 'model': 'quadcopter'}]}
    with pytest.raises(FleetError, match=r"agent q1: model 'quadcopter': its position has "
                                         'relative degree'):
        fleet_from_dict({**quads, 'safety_radius': 0.05})


@pytest.mark.parametrize('args, words', [
    (['--safety-radius', '-0.5'], 'safety_radius must be ≥ 0, got -0.5'),
    (['--safety-radius', 'nan'], 'safety_radius must be finite, got nan'),
    (['--model', 'quadcopter', '--agents', '2', '--safety-radius', '0.3'],
     "model 'quadcopter': its position has relative degree"),
    (['--model', 'lab', '--agents', '3', '--safety-radius', '0.3', '--barrier-gains', '0',
      '40'], 'barrier gain alpha1 must be finite and > 0'),
    (['--model', 'lab', '--agents', '3', '--safety-radius', '0.3', '--mode', 'continuous'],
     "the safety filter changes held commands: it needs mode 'digital'"),
])
def test_the_cli_exits_2_naming_the_bad_radius(args, words):
    done = subprocess.run([sys.executable, '-m', 'dot_assign_ros.cli', 'reference',
                           '--duration', '0.1', *args], capture_output=True, text=True)
    assert done.returncode == 2, done.stderr
    assert words in done.stderr


def test_condensed_distances_are_pdist_bit_for_bit():
    """The world's per-step distances are scipy's pdist, value for value, in its order."""
    from scipy.spatial.distance import pdist
    rng = np.random.default_rng(12)
    for k in (2, 3, 10, 57, DENSE_LIMIT):
        for scale in (1e-3, 1.0, 1e4):
            positions = rng.normal(0, scale, (k, 3))
            assert np.array_equal(condensed_distances(positions), pdist(positions)), (k, scale)
