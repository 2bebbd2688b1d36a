# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The reference simulator against the closed-form optimum, and its bookkeeping."""

import json

from dot_assign_ros.core.planning import count_switches, Pricing
from dot_assign_ros.core.scenario import paper_double_integrator, paper_quadcopter
from dot_assign_ros.core.simulator import simulate
import numpy as np
import pytest

GENERATORS = {'double_integrator': paper_double_integrator, 'quadcopter': paper_quadcopter}


@pytest.mark.parametrize('seed', [0, 1, 2])
@pytest.mark.parametrize('name', sorted(GENERATORS))
def test_digital_dyn_run_accounts_for_the_optimum_to_round_off(name, seed):
    scenario = GENERATORS[name](5, seed=seed, duration=1.0)
    result = simulate(scenario, 'dyn', 'digital')
    assert result.captures == []
    assert result.remaining_cost > 0
    assert result.total_cost + result.remaining_cost == pytest.approx(result.predicted_optimum,
                                                                      rel=1e-9)
    assert len(result.plans) == 1 and result.switches == 0
    assert result.plans[0].time == 0.0
    # The accrued cost is monotone per agent and sums to the total.
    assert np.all(np.diff(result.cumulative_cost, axis=0) >= 0)
    assert result.cumulative_cost[-1].sum() == pytest.approx(result.total_cost, rel=1e-12)
    assert result.cumulative_cost[0].sum() == 0.0
    # predicted_optimum is the per-agent split of the plan.
    plan = result.plans[0]
    assert sum(plan.pair_costs.values()) == pytest.approx(result.predicted_optimum, rel=1e-12)


@pytest.mark.parametrize('name', sorted(GENERATORS))
def test_digital_dyn_run_with_unequal_sizes(name):
    for n, m in ((5, 3), (3, 5)):
        scenario = GENERATORS[name](n, m, seed=7, duration=0.5)
        result = simulate(scenario, 'dyn', 'digital', backend='scipy')
        assert result.total_cost + result.remaining_cost == pytest.approx(
            result.predicted_optimum, rel=1e-9)
        assert len(result.plans) == 1
        assigned = list(result.final_assignment.values())
        assert len(assigned) == n                    # every agent has a target
        counts = np.bincount(assigned, minlength=m)
        if n > m:
            assert counts.min() >= n // m and counts.max() <= -(-n // m)
        else:
            assert counts.max() == 1


@pytest.mark.parametrize('name', sorted(GENERATORS))
def test_continuous_dyn_run_accounts_for_the_continuous_optimum(name):
    scenario = GENERATORS[name](3, seed=5, duration=0.3)
    result = simulate(scenario, 'dyn', 'continuous')
    assert result.mode == 'continuous'
    assert len(result.plans) == 1 and result.switches == 0
    assert result.total_cost + result.remaining_cost == pytest.approx(result.predicted_optimum,
                                                                      rel=1e-6)
    # It priced with the continuous design: the digital optimum is a different number.
    digital = simulate(scenario, 'dyn', 'digital')
    assert digital.predicted_optimum > result.predicted_optimum * (1 + 1e-6)


@pytest.mark.parametrize('seed', [0, 1, 2, 3])
def test_emd_baseline_never_beats_dyn(seed):
    scenario = paper_double_integrator(10, seed=seed, duration=1.0, replan_period=0.1)
    pricing = Pricing(scenario.models, 'digital', scenario.control_period)
    dyn = simulate(scenario, 'dyn', pricing=pricing)
    emd = simulate(scenario, 'emd', pricing=pricing)
    assert pricing.riccati_solves == 1
    assert len(dyn.plans) == 1 and dyn.switches == 0
    # emd re-plans every 0.1 s: at t = 0, 0.1, ..., 0.9.
    assert [round(p.time, 9) for p in emd.plans] == [round(0.1 * k, 9) for k in range(10)]
    expected = sum(count_switches(a.assignment, b.assignment)
                   for a, b in zip(emd.plans, emd.plans[1:]))
    assert emd.switches == expected
    # Over [0, ∞) (accrued + cost-to-go of the final plan) dyn is optimal.
    assert (emd.total_cost + emd.remaining_cost
            >= (dyn.total_cost + dyn.remaining_cost) * (1 - 1e-9))
    assert emd.predicted_optimum == dyn.predicted_optimum
    if seed == 0:
        # Not vacuous: this draw does switch (12 switches, 21 % above the optimum).
        assert emd.switches > 0
        assert emd.total_cost + emd.remaining_cost > 1.1 * dyn.predicted_optimum


def _emd_oracle(scenario, exponent):
    """The EMD plan at t = 0 by brute force over every permutation: {agent: target}."""
    from itertools import permutations
    p, q = scenario.agent_states[:, :3], scenario.target_states[:, :3]
    distance = np.linalg.norm(p[:, None, :] - q[None, :, :], axis=2) ** exponent
    rows = np.arange(len(p))
    best = min(permutations(range(len(q))), key=lambda s: distance[rows, list(s)].sum())
    return dict(enumerate(best))


def test_emd_exponent_is_used():
    """α = 1 and α = 2 plan the brute-force optimum of their own distance cost."""
    base = paper_double_integrator(7, seed=2, duration=0.2)
    one = simulate(base, 'emd')
    two = simulate(paper_double_integrator(7, seed=2, duration=0.2, emd_exponent=2), 'emd')
    assert one.plans[0].policy == two.plans[0].policy == 'emd'
    assert one.plans[0].assignment == _emd_oracle(base, 1)
    assert two.plans[0].assignment == _emd_oracle(base, 2)
    # Not vacuous: on this draw the two exponents pick different pairs.
    assert one.plans[0].assignment != two.plans[0].assignment
    # Both are valid plans; their LQT prices are those of their own assignments.
    for result in (one, two):
        plan = result.plans[0]
        assert sorted(plan.assignment.values()) == list(range(7))
        assert plan.predicted_cost >= result.predicted_optimum * (1 - 1e-12)


@pytest.mark.parametrize('name,radius', [('double_integrator', 5.0), ('quadcopter', 1.0)])
def test_captures_deactivate_the_pair_and_stop_its_cost(name, radius):
    """n = m under dyn: pairs evolve independently, so captures match the pairs run alone.

    Each capture happens exactly when the same pair, run without captures, first comes
    within the radius.
    """
    scenario = GENERATORS[name](4, seed=0, duration=3.0, capture_radius=radius)
    result = simulate(scenario, 'dyn')
    free = simulate(GENERATORS[name](4, seed=0, duration=3.0), 'dyn')
    assert len(result.captures) >= 2
    assert len(result.plans) == 1                      # no orphans when n = m
    sigma = free.plans[0].assignment
    assert result.plans[0].assignment == sigma
    model = scenario.models[scenario.agent_models[0]]
    captured = {c.agent: c for c in result.captures}
    for i, j in sigma.items():
        gaps = np.linalg.norm(model.positions(free.agent_trajectories[:, i])
                              - model.positions(free.target_trajectories[:, j]), axis=1)
        inside = np.flatnonzero(gaps <= radius)
        if i not in captured:
            assert inside.size == 0
            continue
        capture = captured[i]
        k = scenario.step_of(capture.time)
        assert capture.target == j
        assert k == inside[0] and k > 0
        assert result.times[k] == pytest.approx(capture.time)
        # Identical up to the capture, then the pair's cost stops growing.
        np.testing.assert_array_equal(result.cumulative_cost[:k + 1, i],
                                      free.cumulative_cost[:k + 1, i])
        assert result.cumulative_cost[k, i] > result.cumulative_cost[k - 1, i]
        np.testing.assert_array_equal(result.cumulative_cost[k:, i], result.cumulative_cost[k, i])
        assert free.cumulative_cost[-1, i] > result.cumulative_cost[k, i]
        # Both leave the world (NaN while inactive) from the capture on.
        assert not np.isnan(result.agent_trajectories[k - 1, i]).any()
        assert np.all(np.isnan(result.agent_trajectories[k:, i]))
        assert np.all(np.isnan(result.target_trajectories[k:, j]))
    assert len({c.target for c in result.captures}) == len(result.captures)
    # A captured pair has no cost-to-go left.
    assert set(result.final_assignment) == set(sigma) - set(captured)
    # The summary is JSON-ready, captures included.
    summary = json.loads(json.dumps(result.summary().as_dict()))
    assert len(summary['captures']) == len(result.captures)
    assert summary['captures'][0]['target'] == result.captures[0].target


def test_capture_of_a_shared_target_replans_for_the_orphan():
    """4 agents on 3 targets: when a shared target is captured its other agent re-plans.

    (A capture that orphans nobody needs no plan; one that takes the last target leaves
    the orphan unassigned.)
    """
    scenario = paper_double_integrator(4, 3, seed=0, duration=3.0, capture_radius=5.0)
    result = simulate(scenario, 'dyn')
    assert len(result.plans) >= 2
    first = result.plans[0]
    shared = {t for t in first.assignment.values()
              if list(first.assignment.values()).count(t) > 1}
    assert len(shared) == 1, first.assignment
    for plan in result.plans[1:]:
        captured = {c.target for c in result.captures if c.time <= plan.time + 1e-9}
        before = [c for c in result.captures if abs(c.time - plan.time) < 1e-9]
        assert before, f'plan at {plan.time} s follows no capture'
        # Each re-plan leaves out the captured targets and their capturing agents ...
        assert not captured & set(plan.targets)
        assert not {c.agent for c in result.captures if c.time <= plan.time + 1e-9} \
            & set(plan.agents)
        # ... and gives every agent it plans for (the orphan) a target still flying, while
        # any is left.
        assert set(plan.assignment) == (set(plan.agents) if plan.targets else set())
        assert set(plan.assignment.values()) <= set(plan.targets)
    orphans = [a for a, t in first.assignment.items() if t in shared
               and a not in {c.agent for c in result.captures}]
    assert orphans, 'the shared target should leave an agent without its target'
    for agent in orphans:
        later = [p for p in result.plans[1:] if agent in p.agents]
        assert later and later[0].assignment[agent] != first.assignment[agent]


def test_agent_removed_triggers_exactly_one_replan_at_the_event():
    scenario = paper_double_integrator(
        5, seed=3, duration=1.0,
        events=[{'time': 0.4, 'type': 'agent_removed', 'agent': 2}])
    result = simulate(scenario, 'dyn')
    assert [p.time for p in result.plans] == [0.0, pytest.approx(0.4)]
    assert result.removed_agents == [2]
    assert 2 not in result.plans[1].agents and 2 not in result.final_assignment
    k = scenario.step_of(0.4)
    np.testing.assert_array_equal(result.cumulative_cost[k:, 2], result.cumulative_cost[k, 2])
    assert np.all(np.isnan(result.agent_trajectories[k:, 2]))
    assert not np.isnan(result.agent_trajectories[k - 1, 2]).any()
    # The re-plan over the four remaining agents left one target free.
    assert len(result.plans[1].unassigned_targets) == 1


def test_target_appears_triggers_exactly_one_replan_at_the_event():
    scenario = paper_double_integrator(
        4, 5, seed=1, duration=1.0,
        events=[{'time': 0.6, 'type': 'target_appears', 'target': 4}])
    result = simulate(scenario, 'dyn')
    assert [p.time for p in result.plans] == [0.0, pytest.approx(0.6)]
    assert 4 not in result.plans[0].targets and 4 in result.plans[1].targets
    k = scenario.step_of(0.6)
    assert np.all(np.isnan(result.target_trajectories[:k, 4]))
    # It enters with its scenario state.
    np.testing.assert_array_equal(result.target_trajectories[k, 4], scenario.target_states[4])
    assert result.switches == count_switches(result.plans[0].assignment,
                                             result.plans[1].assignment)


def test_two_events_make_two_extra_plans():
    scenario = paper_quadcopter(
        4, 4, seed=2, duration=0.5,
        events=[{'time': 0.2, 'type': 'target_appears', 'target': 0},
                {'time': 0.1, 'type': 'agent_removed', 'agent': 1}])
    result = simulate(scenario, 'dyn')
    assert [p.time for p in result.plans] == [0.0, pytest.approx(0.1), pytest.approx(0.2)]
    assert len(result.plans[0].targets) == 3
    assert len(result.plans[2].targets) == 4 and len(result.plans[2].agents) == 3


@pytest.mark.parametrize('policy', ['dyn', 'emd'])
def test_runs_are_reproducible(policy):
    scenario = paper_quadcopter(4, 3, seed=9, duration=0.5, capture_radius=0.5)
    a, b = simulate(scenario, policy), simulate(scenario, policy)
    for key in ('times', 'cumulative_cost', 'agent_trajectories', 'target_trajectories'):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
    assert a.total_cost == b.total_cost and a.remaining_cost == b.remaining_cost
    assert [p.assignment for p in a.plans] == [p.assignment for p in b.plans]
    assert a.captures == b.captures and a.switches == b.switches
    assert a.final_assignment == b.final_assignment


def test_bad_policy_and_mode_are_refused():
    scenario = paper_double_integrator(2, seed=0, duration=0.1)
    with pytest.raises(ValueError, match='policy'):
        simulate(scenario, 'greedy')
    with pytest.raises(ValueError, match='mode'):
        simulate(scenario, 'dyn', 'analog')
