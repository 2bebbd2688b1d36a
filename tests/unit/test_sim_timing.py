# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The sim's clock rules without ROS: start barrier, parameter changes, run clock, pacing."""

from dot_assign_ros.core.lockstep import LockstepWorld
from dot_assign_ros.core.run import LossRule, optimal_plan
from dot_assign_ros.core.scenario import builtin_scenario
from dot_assign_ros.core.sim_timing import parameter_change_problem, SimClock, StartBarrier
import numpy as np
import pytest


class FakeClock:
    """A clock (s) the test moves by hand."""

    def __init__(self, t=0.0):
        self.t = t

    def __call__(self):
        return self.t


def test_start_barrier_waits_for_every_name_or_the_timeout():
    clock = FakeClock(10.0)
    barrier = StartBarrier(['recorder', '', 'runner'], 5.0, clock)
    assert barrier.missing() == ['recorder', 'runner'] and not barrier.due()
    barrier.report('runner')
    barrier.report('stranger')
    assert barrier.missing() == ['recorder'] and not barrier.due()
    clock.t = 14.9
    assert not barrier.due()
    clock.t = 15.0
    assert barrier.due() and barrier.missing() == ['recorder']
    barrier.report('recorder')
    assert barrier.due() and barrier.missing() == []
    assert StartBarrier([''], 5.0, clock).due()          # nobody to wait for


@pytest.mark.parametrize('name, value, timing, real_time, words', [
    ('command_timeout', 0.0, 'lockstep', False, ['command_timeout', '> 0', '0.0']),
    ('command_timeout', float('inf'), 'live', False, ['finite']),
    ('command_timeout', 'soon', 'lockstep', False, ['number', "'soon'"]),
    ('real_time_factor', True, 'lockstep', True, ['number', 'True']),
    ('real_time_factor', 2.0, 'lockstep', False, ['no effect', 'real_time is false']),
    ('real_time_factor', 2.0, 'live', True, ['live', 'start-up']),
])
def test_parameter_changes_refused_say_why(name, value, timing, real_time, words):
    problem = parameter_change_problem(name, value, timing, real_time)
    assert problem is not None and all(w in problem for w in words), problem


@pytest.mark.parametrize('name, value, timing, real_time', [
    ('command_timeout', 0.5, 'lockstep', False), ('command_timeout', 3, 'live', False),
    ('real_time_factor', 4.0, 'lockstep', True)])
def test_parameter_changes_taken(name, value, timing, real_time):
    assert parameter_change_problem(name, value, timing, real_time) is None


def test_run_clock_on_the_wall_clock_runs_at_the_real_time_factor():
    node, wall = FakeClock(100.0), FakeClock(7.0)
    clock = SimClock(node, sim_time=False, real_time_factor=2.0, wall=wall)
    assert clock.now() == 0.0 and not clock.started and clock.rate == 2.0
    assert clock.since_start(100.25) == 0.25         # before the start: relative to now
    clock.start()
    node.t, wall.t = 100.5, 8.5
    assert clock.now() == 3.0 and clock.wall_elapsed() == 1.5
    assert clock.stamp(3.0) == 103.0 and clock.since_start(103.0) == 3.0
    assert clock.lag(2.0) == 0.5                     # (3 − 2) run s at 2 run s per s
    assert clock.tick_period(state_period=0.1, control_period=0.1) == 0.025


@pytest.mark.parametrize('sim_time, rate', [(False, 1.0), (False, 2.0), (True, 8.0)])
def test_run_clock_started_on_a_grid_puts_its_steps_on_the_clock_grid(sim_time, rate):
    """τ = 0 is the next multiple of the grid: the world's fine steps are the clock's k·h/4.

    Not the last one: the samples stamped before the start said the initial state.
    """
    node, wall = FakeClock(1797451520.0137), FakeClock(7.0)
    clock = SimClock(node, sim_time=sim_time, real_time_factor=rate, wall=wall)
    clock.start(grid=0.0025)
    assert clock.origin == pytest.approx(1797451520.015, abs=1e-6)
    assert clock.now() == pytest.approx(-0.0013, abs=1e-6)     # τ = 0 is 1.3 ms ahead
    assert clock.since_start(1797451520.02) == pytest.approx(2 * 0.0025, abs=1e-6)
    node.t += 0.5
    wall.t += 0.5 if sim_time else 0.5 / rate
    assert clock.now() == pytest.approx(0.4987, abs=1e-6)
    assert clock.stamp(clock.now()) == pytest.approx(node.t, abs=1e-6)


def test_run_clock_under_sim_time_follows_the_node_clock():
    node, wall = FakeClock(50.0), FakeClock(0.0)
    clock = SimClock(node, sim_time=True, real_time_factor=8.0, wall=wall)
    assert clock.rate == 1.0
    clock.start()
    node.t, wall.t = 52.5, 100.0
    assert clock.now() == 2.5 and clock.stamp(1.0) == 51.0
    assert clock.tick_period(state_period=0.5, control_period=0.1) == 0.1


def test_run_clock_frozen_samples_go_out_once_per_state_period():
    node = FakeClock(3.0)
    clock = SimClock(node, sim_time=False, real_time_factor=2.0, wall=FakeClock())
    stamps = []
    for t in np.arange(3.0, 4.0, 0.01):
        node.t = float(t)
        stamp = clock.frozen_sample(state_period=0.2)     # 0.1 s of the node's clock
        if stamp is not None:
            stamps.append(stamp)
    assert stamps[0] == 3.0 and len(stamps) == 10, stamps
    assert np.all(np.diff(stamps) >= 0.1 - 1e-9)


def _lockstep(clock):
    sc = builtin_scenario('double_integrator', 2, seed=1, duration=1.0, capture_radius=0.0)
    run = LockstepWorld(sc, LossRule(), clock=clock)
    run.begin_step()
    assert run.take_plan(optimal_plan(run.pricing, run.world.plan_inputs())) is not None
    return run, sc


def _step(run):
    for i in run.world.active_agents():
        run.take_command(i, run.world.step_index, np.zeros(run.world.input_dim))
    assert run.ready()
    run.advance()
    run.begin_step()
    run.adopt()


def test_lockstep_pacing_holds_each_step_until_its_wall_time():
    wall = FakeClock(20.0)
    run, sc = _lockstep(wall)
    h = sc.control_period
    assert run.pace_due(2.0)                           # step 0 is due at the start
    _step(run)
    wall.t = 20.0 + h / 2 - 1e-6
    assert not run.pace_due(2.0)
    wall.t = 20.0 + h / 2
    assert run.pace_due(2.0)
    # Slower from now on: the current step stays due now, the next one a full step later.
    run.repace(2.0, 0.5)
    assert run.pace_due(0.5)
    _step(run)
    wall.t += 2 * h - 1e-6
    assert not run.pace_due(0.5)
    wall.t += 1e-6
    assert run.pace_due(0.5)


def test_lockstep_wants_only_current_commands_of_active_agents():
    run, _ = _lockstep(FakeClock())
    assert run.wants_command(0, 0) and not run.wants_command(0, 1)
    run.world.mark_lost([1])
    assert not run.wants_command(1, 0)


def test_loss_rule_clock_leaves_out_gaps_between_looks_longer_than_max_check_gap():
    rule = LossRule(1.0, 5.0, max_check_gap=0.25)
    assert [rule.observe(t) for t in (10.0, 10.05, 10.30)] == [10.0, 10.05, 10.30]
    assert rule.observe(13.30) == 10.30            # a 3 s stall of the checker itself
    assert rule.observe(13.35) == pytest.approx(10.35)
    rule.scale_check_gap(2.0)                          # looks on a clock half as fast
    assert rule.observe(13.75) == pytest.approx(10.75)   # a 0.4 s gap is no stall now
    assert rule.observe(0.0) == pytest.approx(-3.0)     # a clock stepped back: no gap
    assert rule.unobserved == 3.0
    assert LossRule().observe(1e6) == 1e6 and LossRule().max_check_gap == float('inf')
    with pytest.raises(ValueError, match='max_check_gap'):
        LossRule(max_check_gap=0.0)


def test_lockstep_stall_of_the_sim_itself_loses_no_agent_whose_command_waits_queued():
    wall = FakeClock(20.0)
    sc = builtin_scenario('double_integrator', 2, seed=1, duration=1.0, capture_radius=0.0)
    run = LockstepWorld(sc, LossRule(1.0, 1.0, max_check_gap=0.25), clock=wall)
    run.begin_step()
    assert run.take_plan(optimal_plan(run.pricing, run.world.plan_inputs())) is not None
    _step(run)                                      # step 1 commandable at wall 20.0
    wall.t = 20.2
    assert run.overdue() == []
    wall.t = 23.2                                   # the sim did not run for 3 s ...
    assert run.overdue() == []
    # ... while both commands waited in its queue: taken now, the step goes on.
    _step(run)
    # A silent agent is still lost once command_timeout of the sim's running time passed.
    run.take_command(0, run.world.step_index, np.zeros(run.world.input_dim))
    for t in np.arange(23.25, 24.2, 0.05):
        wall.t = float(t)
        assert run.overdue() == [], t
    wall.t = 24.25
    assert [e.agent for e in run.overdue()] == [1]
    assert run.lost == [1]
