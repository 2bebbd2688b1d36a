# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""make_plan's typed input: PlanSide refuses sides whose parts disagree, naming the part."""

from dot_assign_ros.core.planning import make_plan, PlanOptions, PlanSide, Pricing
from dot_assign_ros.core.scenario import builtin_scenario
import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment


def test_plan_side_picks_rows_and_normalizes_types():
    states = np.arange(12.0).reshape(4, 3)
    side = PlanSide.of(np.array([3, 1]), ['a', 'b', 'c', 'd'], states, states + 100)
    assert side.indices == (3, 1) and type(side.indices[0]) is int
    assert side.models == ('d', 'b') and len(side) == 2
    np.testing.assert_array_equal(side.states, states[[3, 1]])
    np.testing.assert_array_equal(side.goals, states[[3, 1]] + 100)
    assert PlanSide([], [], np.zeros((0, 6))).goals is None


@pytest.mark.parametrize('args, words', [
    (([0, 1], ['a'], np.zeros((2, 3))), ['models', '1 names', '2 indices']),
    (([0, 1], ['a', 'b'], np.zeros((3, 3))), ['states', '(3, 3)', '(2, d)']),
    (([0, 1], ['a', 'b'], np.zeros(6)), ['states', '(6,)']),
    (([0, 1], ['a', 'b'], np.zeros((2, 3)), np.zeros((2, 2))), ['goals', '(2, 2)', '(2, 3)']),
])
def test_plan_side_names_the_bad_part(args, words):
    with pytest.raises(ValueError) as err:
        PlanSide(*args)
    assert all(w in str(err.value) for w in words), err.value


def test_make_plan_needs_the_targets_goals_and_matches_scipy():
    sc = builtin_scenario('double_integrator', 5, 7, seed=2)
    pricing = Pricing(sc.models, 'digital', sc.control_period)
    agents = PlanSide(range(5), sc.agent_models, sc.agent_states)
    with pytest.raises(ValueError, match='goals'):
        make_plan(pricing, 'dyn', 0.0, agents, PlanSide(range(7), sc.target_models,
                                                        sc.target_states))
    targets = PlanSide(range(7), sc.target_models, sc.target_states, sc.target_goals)
    plan = make_plan(pricing, 'dyn', 0.0, agents, targets, PlanOptions('pot', plan_id=4))
    C = pricing.cost_matrix(list(agents.models), agents.states, list(targets.models),
                            targets.states, targets.goals)
    rows, cols = linear_sum_assignment(C)
    assert plan.plan_id == 4 and len(plan.unassigned_targets) == 2
    assert plan.predicted_cost == pytest.approx(C[rows, cols].sum(), rel=1e-12)
