# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The one run loop (core.run_loop): one optimum for every driver, and a replay through it."""

from dot_assign_ros.core.kinds import EntityStatus
from dot_assign_ros.core.live_world import LiveWorld
from dot_assign_ros.core.lockstep import LockstepWorld
from dot_assign_ros.core.planning import make_plan, PlanOptions
from dot_assign_ros.core.replay import Recording, replay
from dot_assign_ros.core.run import LossRule, ReplanSchedule
from dot_assign_ros.core.run_loop import Activity, RunLoop
from dot_assign_ros.core.scenario import paper_double_integrator
from dot_assign_ros.core.simulator import simulate
import numpy as np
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
    drivers = {'loop': loop.optimum, 'lockstep': LockstepWorld(sc, LossRule()).optimum,
               'live': LiveWorld(sc, LossRule()).optimum,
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


def _record_lockstep_run(sc, lose=None):
    """A lockstep run of ``sc`` (dyn-planned by the test, LQT commands) and what a bag keeps.

    ``lose``: (step, agent) the run marks lost at that step.
    """
    run = LockstepWorld(sc, LossRule(), clock=lambda: 0.0)
    world, loop = run.world, run.loop
    schedule = ReplanSchedule('emd', sc.step_of(sc.replan_period))
    own = {name: model.state_dim for name, model in sc.models.items()}
    agent_states = [{} for _ in range(sc.num_agents)]
    target_states = [{} for _ in range(sc.num_targets)]
    commands, adoptions, events = {}, [], []

    def keep_states(k):
        for i, name in enumerate(world.agent_models):
            agent_states[i][k] = world.x[i, :own[name]].copy()
        for j, name in enumerate(world.target_models):
            target_states[j][k] = world.y[j, :own[name]].copy()
    for k in range(sc.num_steps):
        events += run.begin_step()
        keep_states(k)
        if lose is not None and lose[0] == k:
            events += loop.mark_lost([lose[1]])
        run.adopt()
        if schedule.reason(k, world.time, loop.ledger.current, world.agent_status,
                           world.target_status):
            run.take_plan(make_plan(loop.pricing, 'emd', world.time, **world.plan_inputs(),
                                    options=PlanOptions('pot', plan_id=k)))
        if loop.ledger.current is not None and (not adoptions or adoptions[-1][1].plan_id
                                                != loop.ledger.current.plan_id):
            adoptions.append((k, loop.ledger.current))
        u = world.policy_inputs()
        for i in world.active_agents():
            commands[i, k] = u[i].copy()
            run.take_command(i, k, u[i])
        assert run.ready()
        events += run.advance()
    events += run.begin_step()
    keep_states(sc.num_steps)
    goals = {j: sc.target_goals[j, :own[name]] for j, name in enumerate(sc.target_models)}
    return run, Recording(agent_states, target_states, goals, adoptions, events), commands


# What only a driver knows (wall clocks, dropped messages) is not the run's rules.
_DRIVER_FIELDS = {'wall_time', 'real_time_factor', 'stepping_wall_time', 'steps_per_second',
                  'dropped_messages'}


@pytest.mark.parametrize('lose', [None, (30, 3)])
def test_replaying_a_recorded_lockstep_run_gives_its_summary_bit_for_bit(lose):
    """The replay drives the same RunLoop over the recorded states: the same summary."""
    sc = _scenario(replan_period=0.2)
    run, recording, commands = _record_lockstep_run(sc, lose)
    replayed = replay(sc, recording, sc.num_steps, lambda i, k: commands.get((i, k)))
    assert replayed.complete and replayed.steps_analyzed == sc.num_steps
    live = run.summary().as_dict()
    again = replayed.loop.summary().as_dict()
    assert {k: v for k, v in again.items() if k not in _DRIVER_FIELDS} == {
        k: v for k, v in live.items() if k not in _DRIVER_FIELDS}
    assert live['switches'] > 0 and live['captures'] and live['removed_agents'] == [1]
    assert live['lost_agents'] == ([] if lose is None else [lose[1]])
    assert replayed.final_assignment == live['final_assignment']
    assert replayed.agent_costs[-1].tolist() == live['agent_costs']


def test_a_replay_stops_its_costs_at_a_step_that_lacks_a_command():
    sc = _scenario(replan_period=0.2)
    run, recording, commands = _record_lockstep_run(sc)
    del commands[0, 10]
    replayed = replay(sc, recording, sc.num_steps, lambda i, k: commands.get((i, k)))
    assert replayed.steps_analyzed == 10 and replayed.missing == ['agent_0 command']
    assert np.isnan(replayed.agent_costs[11:]).all()
    # The costs up to there, the plans, events and separation are still the run's.
    live = run.summary()
    summary = replayed.loop.summary()
    assert (summary.switches, summary.plans, summary.captures, summary.min_separation) == (
        live.switches, live.plans, live.captures, live.min_separation)
    assert summary.total_cost == float(replayed.agent_costs[10].sum()) < live.total_cost
