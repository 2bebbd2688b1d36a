# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""sim_node in live mode, from outside: the node against the core's LiveWorld."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time

from dot_assign_ros.core.live_world import LiveWorld
from dot_assign_ros.core.lockstep import LockstepWorld
from dot_assign_ros.core.run import LossRule, optimal_plan
from dot_assign_ros.core.scenario import builtin_scenario
import numpy as np
import pytest

from ..rosutil import timed_live_run, unclean_exits
from ..unit.test_sim_live import _free_cost, _scenario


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
        run = LockstepWorld(sc, LossRule())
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
    pricing = LiveWorld(sc, LossRule()).control_pricing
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
    # The first state that shows it is a sample after the fine step it was applied on: at
    # most a state period and a fine step later (measured 21.6 ms at a 20 ms period).
    delay = moving[0] - sent
    period = sc.control_period
    assert age - 1e-6 <= delay <= age + 2 * period, (delay, age)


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
    the ideal loop with the same delay costs (core.live_world.ideal_live_run: 1.43x): with
    no command late within 50 % of it (measured 0.98-1.03x in four runs on an idle machine,
    1.23x at load 6). A late command kicks the
    loop: then the run only stays stable (within 3x).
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
        assert 0.9 < over_ideal < 1.5, (over_ideal, ideal, s)
    else:
        assert over_ideal < 3, (over_ideal, ideal, s)
    assert '2.54 ms later than its tick' in logs['controllers_0'], logs['controllers_0']
