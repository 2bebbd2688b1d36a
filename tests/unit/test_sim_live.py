# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""sim_node's live mode: the core's LiveWorld against oracles (the node: tests/graph).

The oracles: with no command the run's exact cost is the closed form
z̃₀ᵀ Q₁(T) z̃₀ of the free closed loop over the horizon T (checked against solve_ivp
too), whatever the timing; commands held over whole control periods give the lockstep
world's cost to round-off, however finely the live world is integrated.
"""

from __future__ import annotations

import subprocess
import sys

from dot_assign_ros.core.live_world import ideal_live_run, LiveWorld, sample_times
from dot_assign_ros.core.lockstep import LockstepWorld
from dot_assign_ros.core.lqt import van_loan
from dot_assign_ros.core.run import LossRule, optimal_plan
from dot_assign_ros.core.scenario import builtin_scenario
import numpy as np
import pytest
from scipy.integrate import solve_ivp


def _scenario(n=2, duration=1.0, **overrides):
    return builtin_scenario('double_integrator', n, seed=3, duration=duration,
                            capture_radius=0.0, **overrides)


def _started(sc, **options):
    run = LiveWorld(sc, LossRule(100.0, 100.0), **options)
    plan = optimal_plan(run.control_pricing, run.world.plan_inputs())
    assert run.take_plan(plan, 0.7)             # the first plan starts the world at 0
    return run, plan


def _free_cost(sc, plan, pricing):
    """Closed form of Σ ∫₀ᵀ eᵀQe dt with u = 0: z̃₀ᵀ Q₁(T) z̃₀ per pair (Van Loan)."""
    total = 0.0
    for i, j in plan.assignment.items():
        lqt = pricing.pair(sc.agent_models[i], sc.target_models[j])
        z = lqt.shifted(sc.agent_states[[i]], sc.target_states[[j]], sc.target_goals[[j]])[0]
        _, _, W = van_loan(lqt.F, lqt.G, lqt.Q_z, lqt.agent_model.R, sc.duration)
        n = lqt.F.shape[0]
        total += float(z @ W[:n, :n] @ z)
    return total


def test_zero_commands_cost_the_closed_form():
    sc = _scenario()
    run, plan = _started(sc)
    events, adopted = run.advance_to(5.0)
    assert run.finished and adopted[0].plan_id == plan.plan_id and not events
    summary = run.summary(1.0)
    expected = _free_cost(sc, plan, run.control_pricing)
    assert summary.total_cost == pytest.approx(expected, rel=1e-9)
    assert summary.timing == 'live' and summary.steps == sc.num_steps
    # The closed form itself against numerical integration of one pair.
    lqt = run.control_pricing.pair(sc.agent_models[0], sc.target_models[plan.assignment[0]])
    z0 = lqt.shifted(sc.agent_states[[0]], sc.target_states[[plan.assignment[0]]],
                     sc.target_goals[[plan.assignment[0]]])[0]
    sol = solve_ivp(lambda _t, s: np.append(lqt.F @ s[:-1], s[:-1] @ lqt.Q_z @ s[:-1]),
                    (0.0, sc.duration), np.append(z0, 0.0), method='DOP853', rtol=1e-11,
                    atol=1e-9)
    assert summary.agent_costs[0] == pytest.approx(sol.y[-1, -1], rel=1e-8)


def test_commands_held_per_control_period_match_lockstep():
    sc = _scenario(duration=0.4)
    rng = np.random.default_rng(7)
    u = rng.normal(size=(sc.num_steps, sc.num_agents, 3))
    live, plan = _started(sc, substeps=5)
    lockstep = LockstepWorld(sc, LossRule(100.0, 100.0))
    lockstep.take_plan(plan)
    h = sc.control_period
    for k in range(sc.num_steps):
        lockstep.begin_step()
        lockstep.adopt()
        for i in range(sc.num_agents):
            lockstep.take_command(i, k, u[k, i])
            live.take_command(i, u[k, i], stamp=k * h, at=k * h)
        lockstep.advance()
    live.advance_to(sc.duration)
    assert live.finished and lockstep.finished
    np.testing.assert_allclose(live.world.cumulative_cost, lockstep.world.cumulative_cost,
                               rtol=1e-9)
    np.testing.assert_allclose(live.world.x, lockstep.world.x, rtol=1e-9, atol=1e-12)
    assert live.summary(1.0).command_age_median == pytest.approx(0.0, abs=1e-12)


def test_ideal_controllers_in_the_live_loop_fly_the_optimum():
    sc = _scenario(n=3, duration=2.0)
    on_time = ideal_live_run(sc, latency=0.0)
    assert on_time.total_cost + on_time.remaining_cost == pytest.approx(
        on_time.predicted_optimum, rel=1e-9)
    late = ideal_live_run(sc, latency=0.005)
    assert late.total_cost > 1.001 * on_time.total_cost
    assert late.command_age_median == pytest.approx(0.005, abs=1e-12)


def test_delay_compensation_restores_the_quadcopter():
    """Delay compensation brings the quadcopter back to the optimum's neighbourhood.

    Its 100 Hz design diverges with one period of command delay; the controllers'
    compensation (core.live.LiveController) brings it back, also with states at half rate
    and 30 ms old.
    """
    sc = builtin_scenario('quadcopter', 2, seed=0, duration=1.0, control_period=0.01)
    ratio = {}
    for name, options in (('late', {'latency': 0.01}),
                          ('compensated', {'latency': 0.01, 'command_delay': 0.01}),
                          ('old_states', {'latency': 0.01, 'command_delay': 0.01,
                                          'state_period': 0.02, 'state_delay': 0.03})):
        s = ideal_live_run(sc, **options)
        ratio[name] = (s.total_cost + s.remaining_cost) / s.predicted_optimum
    # Measured: 6.4e37, 1.037, 1.157.
    assert ratio['late'] > 1e6 and ratio['compensated'] < 1.1 and ratio['old_states'] < 1.25, \
        ratio


def test_delays_the_graph_measured_reproduce_its_blow_up():
    """States 100 ms old at 25 Hz, commands acting 300 ms after their tick (as measured).

    These are the delays the loaded graph measured: uncompensated, the double
    integrators' cost explodes; compensated, what is left is the cost of starting late.
    """
    sc = _scenario(n=3, duration=2.0)
    delays = {'latency': 0.3, 'state_delay': 0.1, 'state_period': 0.04}
    late = ideal_live_run(sc, **delays)
    compensated = ideal_live_run(sc, command_delay=0.3, **delays)
    ratios = [(s.total_cost + s.remaining_cost) / s.predicted_optimum
              for s in (late, compensated)]
    assert ratios[0] > 100 and ratios[1] < ratios[0] / 20, ratios


def test_latency_and_drop_have_their_effect():
    sc = _scenario(duration=1.0)
    accel = np.array([1.0, 0.0, 0.0])
    for latency, drop, moves_from in ((0.0, 0.0, 0.1), (0.05, 0.0, 0.15), (0.0, 1.0, None)):
        run, _ = _started(sc, command_latency=latency, command_drop=drop)
        run.take_command(0, accel, stamp=0.1, at=0.1)
        run.advance_to(0.3)
        vx = run.world.x[0, 3] - sc.agent_states[0, 3]
        if moves_from is None:
            assert vx == 0.0 and run.dropped['command'] == 1
        else:
            assert vx == pytest.approx(accel[0] * (0.3 - moves_from), rel=1e-9)
            assert run.command_ages == [pytest.approx(latency, abs=1e-12)]


def test_stamp_timing_holds_a_command_from_its_stamp_and_a_late_one_from_arrival():
    """command_timing stamp: held from stamp + latency; one the world is past, on arrival.

    A world stepped behind its clock (sim_node world_lag) takes a command that came
    after its stamp + latency on time if it has not stepped there yet.
    """
    sc = _scenario(duration=1.0)
    accel = np.array([1.0, 0.0, 0.0])
    run, _ = _started(sc, command_latency=0.05, command_timing='stamp')
    run.advance_to(0.12)
    run.take_command(0, accel, stamp=0.1, at=0.16)          # the world at 0.12: from 0.15
    run.advance_to(0.2)
    run.take_command(1, accel, stamp=0.1, at=0.2)           # the world at 0.2: late
    run.advance_to(0.3)
    vx = run.world.x[:, 3] - sc.agent_states[:, 3]
    np.testing.assert_allclose(vx, [0.15, 0.1], rtol=1e-9)
    assert run.late_commands == 1
    assert run.command_ages == [pytest.approx(0.05), pytest.approx(0.1)]
    arrival, _ = _started(sc, command_latency=0.05)          # the default: from arrival
    arrival.take_command(0, accel, stamp=0.1, at=0.12)
    arrival.advance_to(0.3)
    assert arrival.world.x[0, 3] - sc.agent_states[0, 3] == pytest.approx(0.13, rel=1e-9)
    with pytest.raises(ValueError, match='soon'):
        LiveWorld(sc, LossRule(), command_timing='soon')


def test_states_between_fine_steps_are_exact():
    sc = _scenario()
    command = [0.5, -0.2, 0.1]
    run, _ = _started(sc, substeps=2)         # fine step 0.01 s
    run.take_command(1, command, stamp=0.0, at=0.0)
    run.advance_to(0.137)
    assert run.world.time == pytest.approx(0.13)
    x, y = run.states_at(0.137)
    fine, _ = _started(sc, substeps=20)       # 0.137 s is on this one's grid
    fine.take_command(1, command, stamp=0.0, at=0.0)
    fine.advance_to(0.137)
    assert fine.world.time == pytest.approx(0.137)
    np.testing.assert_allclose(x, fine.world.x, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(y, fine.world.y, rtol=1e-9, atol=1e-12)


def test_states_between_fine_steps_hold_the_command_due_at_the_step_before():
    """A command due on the fine step just before a sample time acts in the sample."""
    sc = _scenario()
    run, _ = _started(sc, substeps=2)         # fine step 0.01 s
    run.take_command(1, [0.5, -0.2, 0.1], stamp=0.13, at=0.13)
    run.advance_to(0.137)
    x, _ = run.states_at(0.137)
    fine, _ = _started(sc, substeps=20)
    fine.take_command(1, [0.5, -0.2, 0.1], stamp=0.13, at=0.13)
    fine.advance_to(0.137)
    np.testing.assert_allclose(x, fine.world.x, rtol=1e-9, atol=1e-12)
    assert x[1, 3] != sc.agent_states[1, 3]


def test_silent_agent_is_lost_and_stale_commands_refused():
    from dot_assign_ros.core.lockstep import Refused
    sc = _scenario(duration=2.0)
    run = LiveWorld(sc, LossRule(0.3, 0.5))
    run.take_plan(optimal_plan(run.control_pricing, run.world.plan_inputs()), 0.0)
    run.take_command(0, [0, 0, 0], stamp=0.30, at=0.30)
    with pytest.raises(Refused, match='older'):
        run.take_command(0, [0, 0, 0], stamp=0.29, at=0.31)
    run.advance_to(0.45)
    assert run.overdue(0.45) == []
    lost = run.overdue(0.51)               # agent_1 never commanded: startup_timeout
    assert [e.agent for e in lost] == [1]
    assert [e.agent for e in run.overdue(0.51)] == []
    assert [e.agent for e in run.overdue(0.55)] == []
    assert [e.agent for e in run.overdue(0.61)] == [0]    # 0.31 s after its last command
    with pytest.raises(Refused, match='lost'):
        run.take_command(0, [0, 0, 0], stamp=0.6, at=0.6)


def test_live_stall_of_the_sim_itself_loses_no_agent_whose_command_waits_queued():
    sc = _scenario(duration=4.0)
    run = LiveWorld(sc, LossRule(0.3, 0.5, max_check_gap=0.25))
    run.take_plan(optimal_plan(run.control_pricing, run.world.plan_inputs()), 0.0)
    for t in np.arange(0.05, 0.45, 0.05):
        run.take_command(0, [0, 0, 0], stamp=t, at=t)
        run.take_command(1, [0, 0, 0], stamp=t, at=t)
        assert run.overdue(t) == []
    # The sim stalls 2 s; its first look after it comes before the queued commands.
    assert run.overdue(2.4) == []
    for t in (2.4, 2.45, 2.5, 2.55, 2.6, 2.65):    # agent_1 stays silent
        run.take_command(0, [0, 0, 0], stamp=t, at=t)
        assert run.overdue(t) == [], t
    run.take_command(0, [0, 0, 0], stamp=2.7, at=2.7)
    assert [e.agent for e in run.overdue(2.7)] == [1]    # 0.3 s of running time
    assert run.lost == [1]


def test_due_samples_are_taken_once_and_missed_ones_counted():
    run = LiveWorld(_scenario(), LossRule(), state_period=0.05)
    assert run.due_sample(0.0) == 0.0 and run.due_sample(0.04) is None
    assert run.due_sample(0.051) == pytest.approx(0.05)
    assert run.due_sample(0.21) == pytest.approx(0.2) and run.skipped_samples == 2


def test_sample_times_and_bad_parameters():
    rng = np.random.default_rng(0)
    times = sample_times(0.04, 0.015, 200, rng)
    assert np.all(np.diff(times) > 0) and times[0] >= 0
    assert np.max(np.abs(times - 0.04 * np.arange(200))) <= 0.015
    with pytest.raises(ValueError, match='state_jitter'):
        sample_times(0.04, 0.02, 5, rng)
    sc = _scenario()
    for options, field in (({'substeps': 0}, 'substeps'),
                           ({'command_latency': -1.0}, 'command_latency'),
                           ({'command_drop': 1.5}, 'command_drop')):
        with pytest.raises(ValueError, match=field):
            LiveWorld(sc, LossRule(), **options)


def test_runner_starts_the_graph_live_with_markers(tmp_path):
    from dot_assign_ros.tools.runner import GraphRun
    sc = _scenario(n=3)
    run = GraphRun(sc, timing='live', markers=True, log_dir=tmp_path,
                   sim_parameters={'state_rate': 25.0, 'command_latency': 0.01})
    commands = run.commands()
    assert set(commands) == {'sim', 'assignment', 'controllers_0', 'markers'}
    for name in ('sim', 'assignment', 'controllers_0'):
        assert 'timing:=live' in commands[name], name
        assert 'use_sim_time:=true' not in commands[name], name   # all on the wall clock
    assert {'state_rate:=25.0', 'command_latency:=0.01'} <= set(commands['sim'])
    assert commands['markers'][2] == 'dot_assign_ros.nodes.markers_node'
    with pytest.raises(ValueError, match='timing'):
        GraphRun(sc, timing='free', log_dir=tmp_path)
    lockstep = GraphRun(sc, log_dir=tmp_path).commands()
    assert 'markers' not in lockstep and 'timing:=lockstep' in lockstep['sim']


@pytest.mark.parametrize('option', ['--state-rate', '--command-delay'])
def test_cli_live_options_need_timing_live(option):
    proc = subprocess.run([sys.executable, '-m', 'dot_assign_ros.cli', 'run', '--agents', '2',
                           option, '0.05'], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and f'{option} needs --timing live' in proc.stderr, proc
