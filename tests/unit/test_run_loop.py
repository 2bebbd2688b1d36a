# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The one run loop (core.run_loop): one optimum for every driver, and a replay's activity."""

from dot_assign_ros.core.kinds import EntityStatus
from dot_assign_ros.core.live_world import LiveRun
from dot_assign_ros.core.lockstep import LockstepRun
from dot_assign_ros.core.planning import make_plan, PlanOptions
from dot_assign_ros.core.run import LossRule, ReplanSchedule
from dot_assign_ros.core.run_loop import Activity, RunLoop
from dot_assign_ros.core.scenario import paper_double_integrator
from dot_assign_ros.core.simulator import simulate
import pytest


def _scenario(**fields):
    return paper_double_integrator(
        5, 4, seed=0, duration=3.0, capture_radius=5.0,
        events=[{'time': 0.2, 'type': 'agent_removed', 'agent': 1},
                {'time': 0.4, 'type': 'target_appears', 'target': 2}], **fields)


def test_every_driver_reports_the_one_optimum_computed_once():
    sc = _scenario()
    reference = simulate(sc, 'dyn', backend='pot')
    loop = RunLoop(sc)
    drivers = {'loop': loop.optimum, 'lockstep': LockstepRun(sc, LossRule()).optimum,
               'live': LiveRun(sc, LossRule()).optimum,
               'summary': reference.summary().predicted_optimum}
    assert drivers == dict.fromkeys(drivers, reference.predicted_optimum)
    # The dyn reference flies the optimum it reports: its first plan is that plan.
    assert reference.plans[0].assignment == loop.start_plan.assignment
    assert reference.plans[0].predicted_cost == loop.optimum


def test_the_reference_summary_is_the_loops():
    sc = _scenario()
    result = simulate(sc, 'emd')
    summary = result.summary()
    assert summary.total_cost == result.total_cost
    assert summary.agent_costs == result.cumulative_cost[-1].tolist()
    assert summary.steps == sc.num_steps and summary.duration == result.times[-1]
    assert summary.policy == 'emd' and summary.mode == 'digital'
    assert summary.plans == len(result.plans)
    assert summary.plan_ids == [plan.plan_id for plan in result.plans]
    assert summary.removed_agents == [1] == result.removed_agents
    assert summary.remaining_cost == result.remaining_cost


def test_activity_read_off_the_events_is_the_worlds():
    """A replay's who-is-active (from the reported events) equals the loop's world."""
    sc = _scenario()
    loop = RunLoop(sc)
    world = loop.world
    schedule = ReplanSchedule('dyn', sc.step_of(sc.replan_period))
    events, statuses = [], []
    for k in range(sc.num_steps + 1):
        events += loop.begin_step()
        statuses.append((list(world.agent_status), list(world.target_status)))
        if k == sc.num_steps:
            break
        if schedule.reason(k, world.time, loop.ledger.current, world.agent_status,
                           world.target_status):
            loop.adopt(loop.start_plan if k == 0 else make_plan(
                loop.pricing, 'dyn', world.time, **world.plan_inputs(),
                options=PlanOptions('pot', plan_id=k)))
        events += loop.step(world.policy_inputs())
    assert {e.kind for e in events} >= {'captured', 'removed', 'appeared'}
    activity = Activity(sc.num_agents, sc.num_targets, sc.control_period, events)
    for k, (agents, targets) in enumerate(statuses):
        assert activity.active_agents(k) == [i for i, s in enumerate(agents)
                                             if s == EntityStatus.ACTIVE], k
        assert [activity.target_active(j, k) for j in range(sc.num_targets)] == [
            s == EntityStatus.ACTIVE for s in targets], k


def test_a_loop_in_continuous_mode_steps_the_continuous_policy():
    sc = paper_double_integrator(3, seed=0, duration=0.2)
    loop = RunLoop(sc, 'continuous')
    loop.adopt(loop.start_plan)
    for _ in range(sc.num_steps):
        loop.step()
    summary = loop.summary()
    assert summary.mode == 'continuous' and summary.steps == sc.num_steps
    reference = simulate(sc, 'dyn', 'continuous')
    assert summary.total_cost == pytest.approx(reference.total_cost, rel=1e-12)
