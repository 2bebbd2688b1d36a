# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""What a controller commands (core.commanding), for both timings.

The nodes that fly it: tests/graph/test_graph.py (lockstep, equal to the reference
simulator) and tests/graph/test_live.py (live).
"""

from __future__ import annotations

import math

from dot_assign_ros.core.commanding import (Act, AWAITING_STATE_AFTER_PLAN, decide_command,
                                            NO_PLAN, NO_TARGET, ORDINARY)
from dot_assign_ros.core.models import get_model
from dot_assign_ros.core.planning import Plan
import numpy as np
import pytest

MODELS = ['double_integrator', 'quadcopter']
GOAL = np.arange(6.0)


def _plan(assignment, time=1.0, valid_until=math.inf):
    return Plan(policy='dyn', time=time, agents=sorted(assignment), targets=[0],
                assignment=assignment, unassigned_targets=[], predicted_cost=1.0,
                pair_costs={}, cost_matrix_time=0, solve_time=0, valid_until=valid_until)


def _decide(model, plan, t=2.0, own=(2.0, np.zeros(6)), states=None, goals=None, **options):
    states = {0: (2.0, np.ones(6))} if states is None else states
    goals = {0: GOAL} if goals is None else goals
    return decide_command(model, plan, 0, t, own, states.get, goals.get, **options)


@pytest.mark.parametrize('name', MODELS)
@pytest.mark.parametrize('waits', [True, False])
def test_no_target_is_the_models_safe_command_in_both_timings(name, waits):
    model = get_model(name)
    decision = _decide(model, _plan({1: 0}), waits=waits)
    assert decision.act is Act.SAFE and decision.reason == NO_TARGET
    assert decision.target is None
    assert np.array_equal(decision.u, model.safe_input())
    assert np.array_equal(decision.u, np.zeros(model.input_dim))    # the trim: zero


@pytest.mark.parametrize('plan', [None, _plan({0: 0}, time=3.0), _plan({0: 0}, valid_until=2.0)],
                         ids=['none', 'later', 'expired'])
def test_no_plan_in_force_waits_in_lockstep_and_is_safe_live(plan):
    model = get_model('double_integrator')
    waiting = _decide(model, plan, waits=True)
    assert waiting.act is Act.WAIT and waiting.reason == NO_PLAN and waiting.u is None
    live = _decide(model, plan, waits=False)
    assert live.act is Act.SAFE and live.reason == NO_PLAN
    assert np.array_equal(live.u, model.safe_input())
    assert {NO_PLAN, NO_TARGET} == ORDINARY


@pytest.mark.parametrize('reason,inputs', [
    ('no_state', dict(own=None)),
    ('no_target_state', dict(states={})),
    ('no_goal', dict(goals={})),
])
def test_a_missing_input_waits_or_gives_the_safe_command(reason, inputs):
    model = get_model('double_integrator')
    waiting = _decide(model, _plan({0: 0}), waits=True, **inputs)
    assert (waiting.act, waiting.reason, waiting.target) == (Act.WAIT, reason, 0)
    live = _decide(model, _plan({0: 0}), waits=False, **inputs)
    assert (live.act, live.reason, live.target) == (Act.SAFE, reason, 0)
    assert np.array_equal(live.u, model.safe_input())


def test_the_policy_with_every_input_in_and_its_inputs_returned():
    model = get_model('double_integrator')
    y = np.ones(6)
    for waits in (True, False):
        decision = _decide(model, _plan({0: 0}), states={0: (2.0, y)}, waits=waits)
        assert (decision.act, decision.reason, decision.target) == (Act.POLICY, None, 0)
        assert decision.target_state[1] is y and decision.goal is GOAL
        assert decision.u is None


@pytest.mark.parametrize('stale,reason', [('own', 'stale_state'),
                                          ('target', 'stale_target_state')])
def test_a_state_older_than_the_timeout_gives_the_safe_command_with_its_age(stale, reason):
    model = get_model('double_integrator')
    old = (1.25, np.zeros(6))
    inputs = dict(own=old) if stale == 'own' else dict(states={0: old})
    decision = _decide(model, _plan({0: 0}), waits=False, state_timeout=0.5, **inputs)
    assert (decision.act, decision.reason, decision.age) == (Act.SAFE, reason, 0.75)
    fresh = _decide(model, _plan({0: 0}), waits=False, state_timeout=0.75, **inputs)
    assert fresh.act is Act.POLICY                     # as old as the timeout: still used


def test_the_first_policy_command_waits_for_states_since_fresh_since():
    model = get_model('double_integrator')
    before = _decide(model, _plan({0: 0}), waits=False, fresh_since=2.5)
    assert (before.act, before.reason) == (Act.SAFE, AWAITING_STATE_AFTER_PLAN)
    assert np.array_equal(before.u, model.safe_input())
    assert _decide(model, _plan({0: 0}), waits=False, fresh_since=2.0).act is Act.POLICY
    assert _decide(model, _plan({0: 0}), waits=False).act is Act.POLICY
