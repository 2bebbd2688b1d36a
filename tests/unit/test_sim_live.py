# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""sim_node's live mode: the core's LiveRun against oracles, then the node from outside.

The oracles: with no command the run's exact cost is the closed form
z̃₀ᵀ Q₁(T) z̃₀ of the free closed loop over the horizon T (checked against solve_ivp
too), whatever the timing; commands held over whole control periods give the lockstep
world's cost to round-off, however finely the live world is integrated.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time

from dot_assign_ros.core.live_world import ideal_live_run, LiveRun, sample_times
from dot_assign_ros.core.lockstep import LockstepRun
from dot_assign_ros.core.lqt import van_loan
from dot_assign_ros.core.run import LossRule, optimal_plan
from dot_assign_ros.core.scenario import builtin_scenario
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ..rosutil import timed_live_run, unclean_exits


def _scenario(n=2, duration=1.0, **overrides):
    return builtin_scenario('double_integrator', n, seed=3, duration=duration,
                            capture_radius=0.0, **overrides)


def _started(sc, **options):
    run = LiveRun(sc, LossRule(100.0, 100.0), **options)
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
    lockstep = LockstepRun(sc, LossRule(100.0, 100.0))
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
        LiveRun(sc, LossRule(), command_timing='soon')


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
    run = LiveRun(sc, LossRule(0.3, 0.5))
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
    run = LiveRun(sc, LossRule(0.3, 0.5, max_check_gap=0.25))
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
    run = LiveRun(_scenario(), LossRule(), state_period=0.05)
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
            LiveRun(sc, LossRule(), **options)


# ------------------------------------------------------------------ the node, from outside
def _ros_env(domain_id):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), PYTHONUNBUFFERED='1')
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    return env


class _World:
    """A live sim_node process, and in this process the assignment and agent_0's controller.

    Nodes by those names, so that the sim's publisher gates take them.
    """

    def __init__(self, domain_id, tmp_path, sc, **parameters):
        from geometry_msgs.msg import AccelStamped
        from nav_msgs.msg import Odometry
        from diagnostic_msgs.msg import DiagnosticArray
        from dot_assign_ros.ros import qos
        from ..rosutil import Observer
        path = tmp_path / 'scenario.yaml'
        sc.to_yaml(path)
        argv = [sys.executable, '-m', 'dot_assign_ros.sim_node', '--ros-args',
                '-p', f'scenario:={path}', '-p', 'timing:=live',
                '-p', 'startup_timeout:=60.0', '-p', 'command_timeout:=60.0']
        for name, value in parameters.items():
            argv += ['-p', f'{name}:={value}']
        self.log = open(tmp_path / 'sim.log', 'w')
        self.proc = subprocess.Popen(argv, env=_ros_env(domain_id), stdout=self.log,
                                     stderr=subprocess.STDOUT)
        self.observer = Observer(domain_id, 'assignment')
        self.planner = self.observer.publisher(DiagnosticArray, '/plan', qos.PLANS)
        from dot_assign_ros.ros.background_node import BackgroundNode
        self.controller = BackgroundNode(domain_id, 'controller', 'agent_0').start()
        self.command_pub = self.controller.node.create_publisher(
            AccelStamped, '/agent_0/cmd', qos.COMMAND)
        self.observer.subscribe(Odometry, '/agent_0/odom', qos.STATE_IN)
        self.observer.subscribe(DiagnosticArray, '/sim/summary', qos.LATCHED)
        self.scenario = sc

    def plan(self):
        from dot_assign_ros import msg_conversions as conv
        from dot_assign_ros.core.planning import Pricing
        sc = self.scenario
        pricing = Pricing(sc.models, 'digital', sc.control_period)
        run = LockstepRun(sc, LossRule())
        plan = optimal_plan(pricing, run.world.plan_inputs())
        assert self.observer.wait_for(lambda m: m['/agent_0/odom'], 60.0), self.tail()
        self.planner.publish(conv.plan_to_msg(plan, sc.target_models))
        return plan

    def summary(self, timeout=60.0):
        from dot_assign_ros import msg_conversions as conv
        assert self.observer.wait_for(lambda m: m['/sim/summary'], timeout), self.tail()
        return conv.msg_to_summary(self.observer.messages['/sim/summary'][-1])

    def tail(self):
        if not self.log.closed:
            self.log.flush()
        return self.log.name + ':\n' + open(self.log.name).read()[-3000:]

    def close(self):
        try:
            # It exits by itself once its summary is delivered (exit_when_done).
            code = self.proc.wait(30)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
            self.controller.close()
            self.observer.close()
            self.log.close()
        return code


@pytest.fixture
def live_world(domain_id, tmp_path):
    worlds = []

    def make(sc, **parameters):
        worlds.append(_World(domain_id, tmp_path, sc, **parameters))
        return worlds[-1]
    yield make
    for world in worlds:
        code = world.close()
        assert code == 0, f'exit {code}; ' + world.tail()


def _odometry_series(world):
    from dot_assign_ros import msg_conversions as conv
    msgs = list(world.observer.messages['/agent_0/odom'])
    stamps = np.array([conv.stamp_to_seconds(m.header.stamp) for m in msgs])
    vx = np.array([m.twist.twist.linear.x for m in msgs])
    return stamps, vx


def _first_motion(world, accel):
    """Publish accel on agent_0 once the world runs.

    Returns (command stamp, first stamp with velocity).
    """
    from geometry_msgs.msg import AccelStamped
    from dot_assign_ros import msg_conversions as conv
    count = len(world.observer.messages['/agent_0/odom'])
    assert world.observer.wait_for(lambda m: len(m['/agent_0/odom']) > count + 3, 30.0)
    cmd = AccelStamped()
    stamp = world.controller.node.get_clock().now()
    cmd.header.stamp = stamp.to_msg()
    cmd.header.frame_id = 'map'
    cmd.accel.linear.x = accel
    world.command_pub.publish(cmd)
    world.summary()
    stamps, vx = _odometry_series(world)
    moving = stamps[np.abs(vx - vx[0]) > 1e-9]
    return conv.stamp_to_seconds(cmd.header.stamp), moving


def test_live_states_at_state_rate_drops_and_zero_command_cost(live_world):
    """States at 30 Hz (not a multiple of the 50 Hz control rate) with stamp jitter.

    Every command is dropped, so the exact cost is the free closed loop's.
    """
    sc = _scenario(duration=2.0)
    world = live_world(sc, state_rate=30.0, state_jitter=0.005, command_drop=1.0)
    plan = world.plan()
    _, moving = _first_motion(world, 1.0)
    assert len(moving) == 0, 'a dropped command moved the agent'
    summary = world.summary()
    assert summary.timing == 'live' and summary.duration == pytest.approx(sc.duration)
    pricing = LiveRun(sc, LossRule()).control_pricing
    assert summary.total_cost == pytest.approx(_free_cost(sc, plan, pricing), rel=1e-9)
    assert summary.lost_agents == [] and summary.sim_lag_max < 0.5
    stamps, _ = _odometry_series(world)
    assert np.all(np.diff(stamps) > 0), 'stamps must increase'
    # The running part: stamps within the world's 2 s; 30 Hz (with jitter, some missed
    # under load): the median gap is one period.
    running = stamps[stamps >= stamps[-1] - sc.duration + 0.05]
    gaps = np.diff(running)
    assert np.median(gaps) == pytest.approx(1 / 30, abs=0.004), gaps
    assert len(running) >= 0.7 * 30 * sc.duration
    assert abs(stamps[-1] - time.time()) < 30.0, 'stamps are on the wall clock'


def test_a_world_that_diverges_reports_its_cost_instead_of_crashing(live_world):
    """A state past float range is logged and not published; the run ends with its summary.

    The command is finite, so the world accepts it, and drives the velocity to inf.
    """
    sc = _scenario(duration=2.0)
    world = live_world(sc)
    world.plan()
    _first_motion(world, 1e308)          # v = a·t passes 1.8e308 about a second later
    summary = world.summary()
    assert not math.isfinite(summary.total_cost), summary
    assert 'not published' in world.tail() and 'the world diverged' in world.tail()


def test_live_command_latency_delays_the_effect(live_world):
    sc = _scenario(duration=2.0)
    world = live_world(sc, command_latency=0.4)
    world.plan()
    sent, moving = _first_motion(world, 1.0)
    assert len(moving), world.tail()
    # The world holds the command from its arrival + 0.4 s; its age when applied (the
    # summary's, one command) includes the transport, which a loaded machine stretches.
    age = world.summary().command_age_median
    assert age >= 0.4, age
    # The first state that shows it is the first sample at or after it was applied.
    delay = moving[0] - sent
    period = sc.control_period
    assert age - 1e-6 <= delay <= age + period + 1e-6, (delay, age)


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


def test_runner_runs_the_graph_live_with_one_command_delay(tmp_path, domain_id):
    """A whole live run through the runner: the sim free-running, the tasking nodes on timers.

    ``command_delay`` reaches the controllers and the assignment node alike (it is how
    the assignment carries an agent's state under the commands it heard).
    """
    from dot_assign_ros.tools.runner import GraphRun, RunStatus
    sc = _scenario(n=3, duration=3.0)
    with pytest.raises(ValueError, match='command_delay'):
        GraphRun(sc, command_delay=0.02, log_dir=tmp_path)            # lockstep
    with pytest.raises(ValueError, match='command_delay'):
        GraphRun(sc, timing='live', command_delay=-0.1, log_dir=tmp_path)
    run = GraphRun(sc, timing='live', command_delay=0.02, domain_id=domain_id,
                   command_timeout=30.0, log_dir=tmp_path)
    commands = run.commands()
    for name in ('assignment', 'controllers_0'):
        assert 'command_delay:=0.02' in commands[name], name
    assert not any('command_delay' in arg for arg in commands['sim'])
    result = run.run(timeout=300)
    logs = {name: run.log_tail(name, 200) for name in run.processes}
    assert result.status == RunStatus.SUCCEEDED, (result.message, logs)
    assert not unclean_exits(result), (result.exit_codes, logs)
    assert 'command_delay 0.02 s' in logs['assignment'], logs['assignment']
    assert result.summary.plans >= 1 and math.isfinite(result.total_cost), result.summary
    assert 'Traceback' not in ''.join(logs.values()), logs


def test_timed_commands_fly_the_quadcopter_live_as_the_ideal_loop_does(tmp_path, domain_id):
    """With timed commands on time the live graph flies the quadcopter as the ideal loop does.

    Its 100 Hz design tolerates 2.54 ms of unmodeled command delay
    (DigitalLQT.delay_margin): on this machine's scheduling only a world that holds
    timed commands keeps it (command_timing stamp, 0.1 s after each tick, compensated;
    the world stepped 30 ms behind its clock, so that a command the sim's busy executor
    takes late still acts on time).

    The controllers tick on the multiples of 10 ms and the sim steps on the multiples of
    2.5 ms, so each command is held exactly over its own period: the graph costs what
    the ideal loop with the same delay costs (core.live_world.ideal_live_run: 1.43x), to
    within 10 % when no command came late (measured 0.98-1.03x in four runs). A late
    command kicks the loop: then the run only stays stable (within 3x).
    """
    from dot_assign_ros.tools.runner import RunStatus
    sc = builtin_scenario('quadcopter', 2, seed=0, duration=2.0, control_period=0.01)
    result, ideal, logs = timed_live_run(sc, domain_id, tmp_path)
    assert result.status == RunStatus.SUCCEEDED, (result.message, logs)
    s = result.summary
    print(f'late {s.late_commands} of {2 * sc.num_steps}; cost / ideal '
          f'{result.total_cost / result.predicted_optimum / ideal:.4f}')
    assert s.command_age_median == pytest.approx(0.1, abs=1e-5), s
    commands = 2 * sc.num_steps
    assert s.late_commands < 0.1 * commands, (s.late_commands, logs)
    # Each late command is held from when it came, not its period: a kick to the loop
    # (measured here, four runs: none late, cost 0.98 to 1.03 x the ideal's; held from
    # their arrival instead, the same run cost 1.6e50 x the optimum). Before the
    # controllers waited for a state measured after the first plan, the held-still
    # world's last state carried forward made it 1.0 to 34 x.
    over_ideal = result.total_cost / result.predicted_optimum / ideal
    if s.late_commands == 0:
        assert 0.9 < over_ideal < 1.1, (over_ideal, ideal, s)
    else:
        assert over_ideal < 3, (over_ideal, ideal, s)
    assert '2.54 ms later than its tick' in logs['controllers_0'], logs['controllers_0']


@pytest.mark.parametrize('option', ['--state-rate', '--command-delay'])
def test_cli_live_options_need_timing_live(option):
    proc = subprocess.run([sys.executable, '-m', 'dot_assign_ros.cli', 'run', '--agents', '2',
                           option, '0.05'], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and f'{option} needs --timing live' in proc.stderr, proc
