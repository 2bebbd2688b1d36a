# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Mixed swarms in the scenario, the world and the reference simulator.

Quadcopters (12 states, 4 inputs) and double integrators (6 states, 3 inputs) on
both sides: rows zero-padded to the side's widest model, each model class stepped
on its own columns. Oracles: every agent of a mixed run follows exactly the
trajectory of a 1-vs-1 run of its own pair (no padding involved); a Dyn run
without captures reproduces the predicted optimum Σ C[i, σ(i)] (digital: to
round-off, continuous: to the integration error); the plan is optimal against
brute force over the block-structured cost matrix, whose blocks are each pair's
own design.
"""

import dataclasses
import itertools

from dot_assign_ros.core.models import get_model
from dot_assign_ros.core.planning import make_plan, PlanOptions, PlanSide, Pricing
from dot_assign_ros.core.scenario import (builtin_scenario, load_scenario, own_states,
                                          paper_swarm, Scenario, ScenarioError)
from dot_assign_ros.core.simulator import simulate
import numpy as np
import pytest

DI, QUAD = 'double_integrator', 'quadcopter'


@pytest.fixture(scope='module')
def mixed():
    return builtin_scenario('mixed', 4, seed=2, duration=0.5)


def test_mixed_builtin_holds_both_models_on_both_sides(mixed):
    assert mixed.agent_models == [QUAD, QUAD, DI, DI]
    assert mixed.target_models == [QUAD, QUAD, DI, DI]
    assert mixed.agent_states.shape == mixed.target_states.shape == (4, 12)
    assert not mixed.agent_states[2:, 6:].any() and not mixed.target_goals[2:, 6:].any()
    assert mixed.control_period == 0.01
    odd = builtin_scenario('mixed', 3, 5, seed=1)
    assert odd.agent_models == [QUAD, QUAD, DI] and odd.target_models.count(QUAD) == 3


def test_mixed_yaml_round_trip_keeps_each_row_at_its_models_length(mixed, tmp_path):
    data = mixed.to_dict()
    assert [len(row) for row in data['agent_states']] == [12, 12, 6, 6]
    again = Scenario.from_yaml(mixed.to_yaml(tmp_path / 'mixed.yaml'))
    assert again.to_dict() == data
    for field in ('agent_states', 'target_states', 'target_goals'):
        np.testing.assert_array_equal(getattr(again, field), getattr(mixed, field))


def test_mixed_rows_of_the_wrong_length_or_with_padding_values_are_refused(mixed):
    data = mixed.to_dict()
    data['agent_states'][2] = data['agent_states'][2] + [1.0]
    with pytest.raises(ScenarioError, match=r'agent_states\[2\] has 7 values; model '
                       r"'double_integrator' has 6 states"):
        Scenario.from_dict(data)
    padded = mixed.target_states.copy()
    padded[3, 8] = 2.5
    with pytest.raises(ScenarioError, match=r'target_states\[3\]\[8\] is 2.5: model '
                       r"'double_integrator' has 6 states"):
        dataclasses.replace(mixed, target_states=padded)


def test_a_pair_that_cannot_be_priced_is_refused_naming_it(mixed):
    blind = dataclasses.replace(get_model(QUAD), name='blind_quad', Q_self=np.zeros((12, 12)))
    models = dict(mixed.models, blind_quad=blind)
    with pytest.raises(ScenarioError, match=r"agent model 'blind_quad' → target model "
                       r"'double_integrator' is not detectable"):
        dataclasses.replace(mixed, models=models,
                            agent_models=['blind_quad', QUAD, DI, DI])


def test_mixed_cost_matrix_is_each_pairs_design_and_the_plan_is_optimal(mixed):
    pricing = Pricing(mixed.models, 'digital', mixed.control_period)
    x, y, g = mixed.agent_states, mixed.target_states, mixed.target_goals
    C = pricing.cost_matrix(mixed.agent_models, x, mixed.target_models, y, g)
    for i, j in itertools.product(range(4), range(4)):
        a, t = mixed.models[mixed.agent_models[i]], mixed.models[mixed.target_models[j]]
        lqt = pricing.pair(a.name, t.name)
        alone = lqt.pair_costs(own_states(a, x[[i]]), own_states(t, y[[j]]),
                               own_states(t, g[[j]]))
        np.testing.assert_allclose(C[i, j], alone[0], rtol=1e-12)
    brute = min(sum(C[i, p[i]] for i in range(4)) for p in itertools.permutations(range(4)))
    plan = make_plan(pricing, 'dyn', 0.0, PlanSide.of(range(4), mixed.agent_models, x),
                     PlanSide.of(range(4), mixed.target_models, y, g), PlanOptions('pot'))
    np.testing.assert_allclose(plan.predicted_cost, brute, rtol=1e-9)
    # The sparse solver's factors, one block per model pair, from the same padded rows.
    factors = pricing.cost_factors(mixed.agent_models, x, mixed.target_models, y, g)
    np.testing.assert_allclose(factors.dense(), C, rtol=1e-9)
    # Only the double integrators active: still padded rows, cut to their own columns.
    np.testing.assert_allclose(pricing.cost_matrix([DI, DI], x[2:], [DI, QUAD], y[[2, 0]],
                                                   g[[2, 0]]), C[np.ix_([2, 3], [2, 0])],
                               rtol=1e-12)


@pytest.mark.parametrize('mode, tolerance', [('digital', 1e-9), ('continuous', 1e-6)])
def test_mixed_dyn_run_reproduces_the_predicted_optimum(mixed, mode, tolerance):
    result = simulate(dataclasses.replace(mixed, duration=1.0), 'dyn', mode)
    assert result.total_cost > 0 and result.switches == 0
    assert (result.total_cost + result.remaining_cost) == pytest.approx(
        result.predicted_optimum, rel=tolerance)


@pytest.mark.parametrize('mode', ['digital', 'continuous'])
def test_each_agent_of_a_mixed_run_flies_its_own_pairs_1v1_run(mixed, mode):
    result = simulate(mixed, 'dyn', mode)
    assert sorted(result.final_assignment) == [0, 1, 2, 3]
    for i, j in result.final_assignment.items():
        a, t = mixed.models[mixed.agent_models[i]], mixed.models[mixed.target_models[j]]
        alone = Scenario(name='pair', models={a.name: a, t.name: t}, agent_models=[a.name],
                         target_models=[t.name],
                         agent_states=own_states(a, mixed.agent_states[[i]]),
                         target_states=own_states(t, mixed.target_states[[j]]),
                         target_goals=own_states(t, mixed.target_goals[[j]]),
                         duration=mixed.duration, control_period=mixed.control_period)
        single = simulate(alone, 'dyn', mode)
        rtol = 1e-12 if mode == 'digital' else 1e-7
        scale = np.abs(single.agent_trajectories).max()
        np.testing.assert_allclose(own_states(a, result.agent_trajectories[:, i]),
                                   single.agent_trajectories[:, 0], rtol=rtol, atol=rtol * scale)
        np.testing.assert_allclose(own_states(t, result.target_trajectories[:, j]),
                                   single.target_trajectories[:, 0], rtol=rtol,
                                   atol=rtol * np.abs(single.target_trajectories).max())
        np.testing.assert_allclose(result.cumulative_cost[:, i], single.cumulative_cost[:, 0],
                                   rtol=1e-7 if mode == 'continuous' else 1e-12)
    assert not result.agent_trajectories[:, 2:, 6:].any()          # the padding stays zero


def test_mixed_emd_run_and_captures_and_events(mixed):
    events = [{'time': 0.2, 'type': 'agent_removed', 'agent': 3},
              {'time': 0.1, 'type': 'target_appears', 'target': 1}]
    scenario = dataclasses.replace(mixed, capture_radius=30.0, events=events)
    dyn, emd = simulate(scenario, 'dyn'), simulate(scenario, 'emd')
    assert dyn.removed_agents == [3] and emd.removed_agents == [3]
    assert np.isnan(dyn.agent_trajectories[-1, 3]).all()
    assert np.isnan(dyn.target_trajectories[0, 1]).all()
    assert len(emd.plans) > len(dyn.plans) >= 2
    assert emd.total_cost > 0 and dyn.total_cost > 0
    for result in (dyn, emd):
        assert len(result.captures) == 3, result.captures
        assert len({c.agent for c in result.captures}) == 3
        for capture in result.captures:
            k = scenario.step_of(capture.time)
            in_force = [p for p in result.plans if p.time <= capture.time + 1e-9][-1]
            assert in_force.assignment[capture.agent] == capture.target, (capture, in_force)
            # Not within the radius earlier under that plan (positions: columns 0-2 of both
            # models; a pair passing close while not assigned is no capture) ...
            since = slice(scenario.step_of(in_force.time), k)
            gap = np.linalg.norm(result.agent_trajectories[since, capture.agent, :3]
                                 - result.target_trajectories[since, capture.target, :3],
                                 axis=1)
            assert gap.min() > scenario.capture_radius, (capture, gap.min())
            # ... and from the capture on the pair is out of the world and accrues no cost.
            assert np.isnan(result.agent_trajectories[k:, capture.agent]).all()
            assert np.isnan(result.target_trajectories[k:, capture.target]).all()
            assert result.cumulative_cost[k, capture.agent] > \
                result.cumulative_cost[k - 1, capture.agent]
            np.testing.assert_array_equal(result.cumulative_cost[k:, capture.agent],
                                          result.cumulative_cost[k, capture.agent])


def test_mixed_plan_swarm_for_the_plan_command():
    swarm = paper_swarm('mixed', 7, 5, seed=4)
    assert swarm['agent_models'] == [QUAD] * 4 + [DI] * 3
    assert swarm['target_models'] == [QUAD] * 3 + [DI] * 2
    assert swarm['agent_states'].shape == (7, 12)
    assert load_scenario('mixed').agent_models.count(QUAD) == 3
