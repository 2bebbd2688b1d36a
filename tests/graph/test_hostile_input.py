# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Hostile input from outside the project.

Files that are not scenarios, parameter changes through the standard parameter services, commands
and plans from strangers.

Files go through the real command line in a subprocess; parameters and messages
come from a separate rclpy process (this test process) on the graph's own
topics and services, default QoS, while a real graph runs.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from dot_assign_ros import msg_conversions as conv
from dot_assign_ros.core.scenario import builtin_scenario
from dot_assign_ros.ros import qos
from dot_assign_ros.tools.runner import GraphRun, RunStatus
from geometry_msgs.msg import AccelStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rosgraph_msgs.msg import Clock

# The bad-input run of test_faults, under a name pytest does not collect twice.
from .test_faults import _assert_equals_reference, _clock, _finish, _logs, _wait_until, BadInput
from .test_faults import test_bad_message_is_dropped_counted_and_changes_nothing as _bad_input_run
from ..rosutil import diagnostic_counter, Observer, unclean_exits
from ..unit.test_hostile_input import _alias_bomb, _run, FAST


def test_a_node_refuses_a_hostile_scenario_file(tmp_path, domain_id, monkeypatch):
    bad = tmp_path / 'bomb.yaml'
    bad.write_text(_alias_bomb())
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain_id))
    proc, took = _run(['dot_assign_ros.sim_node', '--ros-args', '-p', f'scenario:={bad}'])
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    assert proc.stderr.startswith('sim_node: '), proc.stderr[-2000:]
    assert 'aliases are not allowed' in proc.stderr, proc.stderr
    assert took < 2 * FAST, took


# ------------------------------------------------------------------- parameters at run time
def _call(observer, client, request, timeout: float = 20.0):
    """The response of a service call, spun by the observer's thread; fails on timeout."""
    done = threading.Event()
    future = client.call_async(request)
    future.add_done_callback(lambda _: done.set())
    assert done.wait(timeout), f'no response from {client.srv_name} within {timeout} s'
    return future.result()


def _set(observer, client, name, value):
    """``ros2 param set /sim name value``: the SetParameters call; its one result."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    results = _call(observer, client, request).results
    assert len(results) == 1
    return results[0]


def _events(messages, kind: str) -> int:
    return sum(1 for m in messages.get('/sim/captures', [])
               if conv.msg_to_event(m).kind == kind)


def _wall_to_advance(observer, span: float, timeout: float) -> float:
    """Wall seconds the sim clock takes to advance ``span`` s of sim time from now.

    The window opens a step after the clock last seen, never at a fixed sim time: the
    parameter calls before it can take any share of the run on a loaded machine.
    """
    with observer._condition:
        start = _clock(observer.messages) + 0.1
    assert observer.wait_for(lambda m: _clock(m) >= start, timeout)
    began = time.monotonic()
    assert observer.wait_for(lambda m: _clock(m) >= start + span, timeout)
    return time.monotonic() - began


def test_run_time_parameters_take_effect_and_bad_values_are_refused(domain_id):
    """What ``ros2 param set /sim …`` does, from a separate rclpy process."""
    from rcl_interfaces.srv import SetParameters
    # 20 Hz: at twice real time the lockstep graph needs 40 steps/s, well inside what it
    # runs unpaced here (at 50 Hz, 100 steps/s, a busy CI machine held it to 0.84 s per s).
    scenario = builtin_scenario('double_integrator', 2, seed=3, duration=10.0,
                                control_period=0.05)
    observer = Observer(domain_id)
    try:
        observer.subscribe(Clock, '/clock', qos.CLOCK)
        observer.subscribe(DiagnosticArray, '/sim/captures', qos.EVENTS)
        client = observer.node.create_client(SetParameters, '/sim/set_parameters')
        run = GraphRun(scenario, 'dyn', domain_id=domain_id, real_time=True)
        run.start()
        try:
            assert observer.wait_for(lambda m: _clock(m) >= 0.2, 90.0), _logs(run)
            assert client.wait_for_service(timeout_sec=20.0)
            # Refused, with the reason: bad values, a wrong type, a start-up parameter.
            for name, value, reason in (
                    ('command_timeout', -1.0, 'command_timeout must be finite and > 0'),
                    ('command_timeout', math.inf, 'command_timeout must be finite'),
                    ('real_time_factor', 0.0, 'real_time_factor must be finite and > 0'),
                    ('real_time_factor', 10, 'type'),
                    ('scenario', 'quadcopter', 'read-only'),
                    ('real_time', False, 'read-only')):
                result = _set(observer, client, name, value)
                assert not result.successful, (name, value)
                assert reason in result.reason, (name, value, result.reason)
            # Accepted and in force: a shorter command timeout; pacing at 1/4, then 2x
            # (lockstep tops out near 6x here: 2x is within reach on a loaded machine).
            assert _set(observer, client, 'command_timeout', 1.0).successful
            paced = {}
            for factor, span in ((1.0, 1.0), (0.25, 0.5), (2.0, 1.0)):  # (factor, sim s)
                if factor != 1.0:
                    result = _set(observer, client, 'real_time_factor', factor)
                    assert result.successful, result.reason
                paced[factor] = _wall_to_advance(observer, span, 30.0) / span
            # Wall seconds per sim second: 1, 4, 0.5 nominally (measured 1.58, 3.99, 0.54
            # at load average 31). Pacing can fall behind, never run ahead: the lower
            # bounds hold on any machine, less two steps of granularity (the clock message
            # that opens a window and the one that closes it each arrive up to a step late).
            period = scenario.control_period
            windows = ((1.0, 1.0), (0.25, 0.5), (2.0, 1.0))
            floor = {f: (span - 2 * period) / f / span for f, span in windows}
            assert all(paced[f] > floor[f] for f in paced), (paced, floor)
            # ... and each factor is in force: at 1/4 slower than the 1x window fell
            # behind to, and at 2x faster than pacing at 1x can ever go (lockstep alone
            # runs several times real time here).
            assert paced[0.25] > 1.5 * paced[1.0], paced
            assert paced[2.0] < 0.9, paced
            # A stopped controllers process: lost after the new timeout, not the old 5 s.
            controllers = run.processes['controllers_0']
            os.kill(controllers.pid, signal.SIGSTOP)
            stopped = time.monotonic()
            try:
                assert observer.wait_for(lambda m: _events(m, 'lost') == 2, 30.0), _logs(run)
                lost_after = time.monotonic() - stopped
            finally:
                os.kill(controllers.pid, signal.SIGCONT)
            # Lost after the new 1 s (never before it), not the old 5 s.
            assert 0.9 < lost_after < 4.5, lost_after
        finally:
            result = _finish(run)
    finally:
        observer.close()
    assert result.status == RunStatus.SUCCEEDED, result.message + _logs(run)
    assert not unclean_exits(result), result.exit_codes
    assert sorted(result.lost_agents) == [0, 1]
    log = (run.log_dir / 'sim.log').read_text()
    assert 'refused parameter change: parameter command_timeout must be finite and > 0, ' \
           'got -1.0' in log, log[-3000:]


def _plan_sharing_target_0(sc, t):
    from dot_assign_ros.core.planning import Plan
    plan = Plan(policy='dyn', time=t, agents=[0, 1], targets=[0, 1], assignment={0: 0, 1: 0},
                unassigned_targets=[1], predicted_cost=1.0, pair_costs={0: 0.5, 1: 0.5},
                cost_matrix_time=0.0, solve_time=0.0, plan_id=7)
    return conv.plan_to_msg(plan, list(sc.target_models))


def test_a_plan_sharing_a_target_is_dropped_and_changes_nothing(domain_id):
    """The issue's plan (0:0, 1:0 over 2 agents, 2 targets) on /plan from a separate process.

    The sim drops and counts it; the run is the reference simulator's.
    """
    _bad_input_run(domain_id, BadInput('plan sharing target_0', '/plan', DiagnosticArray,
                                       qos.PLANS, _plan_sharing_target_0, '/sim',
                                       'over_capacity', log='sim'))


# --------------------------------------------------------- commands and plans from strangers
def _commands_for_steps(agent: int, value: float, steps: int = 10):
    """AccelStamped of ``value`` for ``agent`` stamped for the next ``steps`` steps.

    One of them is for the step the sim is at when they arrive. Latest step first: a default-QoS
    publisher keeps the last 10, so the current step's must come last.
    """
    def make(sc, t):
        model = sc.models[sc.agent_models[agent]]
        k = int(round(t / sc.control_period))
        return [conv.command_to_msg(np.full(3, value), model, (k + s) * sc.control_period,
                                    'map') for s in reversed(range(steps))]
    return make


def _diagnostic_status(messages, name: str):
    return [s for m in messages.get('/diagnostics', []) for s in m.status if s.name == name]


@pytest.mark.parametrize('value', [1e6, 1.7e308])
def test_commands_from_a_stranger_are_dropped_and_flagged(domain_id, value):
    """The issue's takeover: a well-formed AccelStamped on /agent_1/cmd from a separate process.

    The command is for the current step. The sim takes only agent_1's controller's
    commands: it drops and counts the stranger's, flags the second publisher on
    /diagnostics, and the run is the reference simulator's (nobody died, nothing changed).
    """
    scenario = builtin_scenario('double_integrator', 2, seed=21, duration=1.0)
    observer = Observer(domain_id, name='intruder')
    try:
        observer.subscribe(Clock, '/clock', qos.CLOCK)
        observer.subscribe(DiagnosticArray, '/diagnostics', 10)
        publisher = observer.publisher(AccelStamped, '/agent_1/cmd', 10)   # default QoS
        observer.report_ready('intruder')    # the 1 s run waits until it listens
        run = GraphRun(scenario, 'dyn', domain_id=domain_id, real_time=True,
                       ready_names=['intruder'])
        run.start()
        try:
            assert observer.wait_for(lambda m: _clock(m) >= 0.2, 90.0), _logs(run)
            assert _wait_until(lambda: publisher.get_subscription_count() > 0, 10.0)
            for msg in _commands_for_steps(1, value)(scenario, _clock(observer.messages)):
                publisher.publish(msg)
            flagged = '/sim: /agent_1/cmd'
            assert observer.wait_for(lambda m: _diagnostic_status(m, flagged), 30.0), \
                _logs(run)
            assert observer.wait_for(
                lambda m: diagnostic_counter(m, '/sim', 'dropped_foreign_publisher') >= 1, 30.0), \
                _logs(run)
        finally:
            result = _finish(run)
    finally:
        observer.close()
    assert result.status == RunStatus.SUCCEEDED, result.message + _logs(run)
    assert not unclean_exits(result), result.exit_codes
    _assert_equals_reference(result, scenario)
    status = _diagnostic_status(observer.messages, flagged)[-1]
    assert status.message == "foreign publishers ['/intruder']", status.message
    values = {kv.key: kv.value for kv in status.values}
    assert values['foreign_publishers'] == '1' and int(values['dropped_foreign_publisher']) >= 1
    log = (run.log_dir / 'sim.log').read_text()
    assert 'a second publisher on /agent_1/cmd: /intruder (only /agent_1/controller' in log
    assert 'dropped message (foreign_publisher, #1)' in log, log[-3000:]


def test_a_flood_from_a_stranger_displaces_no_command(domain_id):
    """A stranger floods /agent_1/cmd (default QoS) faster than the sim can take the samples.

    For 0.3 s of sim time (3 s of wall at most) a separate process publishes AccelStamped
    for agent_1 as fast as it can. With a KEEP_LAST reader queue the flood would push
    agent_1's own command out before the callback took it, and the agent would be lost
    for want of a command; the sim's reader keeps every sample (:data:`qos.COMMAND_IN`),
    so every foreign one is dropped and counted and the run is the reference simulator's.
    """
    scenario = builtin_scenario('double_integrator', 2, seed=21, duration=1.0)
    observer = Observer(domain_id, name='flooder')
    published = 0
    try:
        observer.subscribe(Clock, '/clock', qos.CLOCK)
        observer.subscribe(DiagnosticArray, '/diagnostics', 10)
        publisher = observer.publisher(AccelStamped, '/agent_1/cmd', 10)   # default QoS
        observer.report_ready('flooder')    # the 1 s run waits until it listens
        run = GraphRun(scenario, 'dyn', domain_id=domain_id, real_time=True,
                       ready_names=['flooder'])
        run.start()
        try:
            assert observer.wait_for(lambda m: _clock(m) >= 0.2, 90.0), _logs(run)
            assert _wait_until(lambda: publisher.get_subscription_count() > 0, 10.0)
            start, deadline = _clock(observer.messages), time.monotonic() + 3.0
            while _clock(observer.messages) < start + 0.3 and time.monotonic() < deadline:
                for msg in _commands_for_steps(1, 1e6, steps=5)(scenario,
                                                                _clock(observer.messages)):
                    publisher.publish(msg)
                    published += 1
            assert observer.wait_for(
                lambda m: diagnostic_counter(m, '/sim', 'dropped_foreign_publisher') >= 100,
                30.0), _logs(run)
        finally:
            result = _finish(run)
    finally:
        observer.close()
    assert published >= 1000, published
    assert result.status == RunStatus.SUCCEEDED, result.message + _logs(run)
    assert not unclean_exits(result), result.exit_codes
    _assert_equals_reference(result, scenario)


def _plan(sc, t, assignment, only_agent=None):
    from dot_assign_ros.core.planning import Plan
    plan = Plan(policy='dyn', time=t, agents=sorted(assignment), targets=list(range(2)),
                assignment=assignment,
                unassigned_targets=sorted(set(range(2)) - set(assignment.values())),
                predicted_cost=1.0, pair_costs={i: 0.5 for i in assignment},
                cost_matrix_time=0.0, solve_time=0.0, plan_id=99)
    return conv.plan_to_msg(plan, list(sc.target_models), only_agent=only_agent)


STRANGER_PLANS = [
    # A valid assignment (each agent on the other's target): only the publisher is wrong.
    BadInput('valid plan from a stranger', '/plan', DiagnosticArray, qos.PLANS,
             lambda sc, t: _plan(sc, t, {0: 1, 1: 0}), '/sim', 'foreign_publisher',
             log='sim'),
    BadInput('valid assigned_target from a stranger', '/agent_0/assigned_target',
             DiagnosticArray, qos.LATCHED, lambda sc, t: _plan(sc, t, {0: 1, 1: 0}, 0),
             '/agent_0/controller', 'foreign_publisher'),
]


@pytest.mark.parametrize('bad', STRANGER_PLANS, ids=[b.name.replace(' ', '-')
                                                     for b in STRANGER_PLANS])
def test_plans_from_a_stranger_are_dropped(domain_id, bad):
    _bad_input_run(domain_id, bad)


def test_a_controller_survives_states_that_overflow_its_command(domain_id, monkeypatch):
    """States of ±1.7e308 (finite, so they pass every check) make the LQT command -inf.

    The controller logs and counts it, sends nothing for that step, and commands the next step as
    usual. Its plan comes from a node named /assignment, the one publisher the controller takes
    plans from.
    """
    sc = builtin_scenario('double_integrator', 1, seed=2)
    model = sc.models[sc.agent_models[0]]
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain_id))
    log = []
    proc = subprocess.Popen(
        [sys.executable, '-m', 'dot_assign_ros.nodes.controller_node', '--ros-args', '-r',
         '__ns:=/agent_0', '-p', 'agents:=1', '-p', 'seed:=2'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    planner = Observer(domain_id, name='assignment')
    try:
        planner.subscribe(AccelStamped, '/agent_0/cmd', qos.COMMAND)
        plan_pub = planner.publisher(DiagnosticArray, '/agent_0/assigned_target', qos.LATCHED)
        goal_pub = planner.publisher(Odometry, '/target_0/goal', qos.LATCHED)
        own_pub = planner.publisher(Odometry, '/agent_0/odom', qos.STATE)
        target_pub = planner.publisher(Odometry, '/target_0/odom', qos.STATE)
        from dot_assign_ros.core.planning import Plan
        plan = Plan(policy='dyn', time=0.0, agents=[0], targets=[0], assignment={0: 0},
                    unassigned_targets=[], predicted_cost=1.0, pair_costs={0: 1.0},
                    cost_matrix_time=0.0, solve_time=0.0, plan_id=0)
        plan_pub.publish(conv.plan_to_msg(plan, list(sc.target_models), only_agent=0))
        goal_pub.publish(conv.state_to_odometry(sc.target_goals[0], model, 0.0, 'map',
                                                'target_0/goal'))
        assert _wait_until(lambda: own_pub.get_subscription_count() > 0
                           and target_pub.get_subscription_count() > 0, 60.0)
        huge = np.zeros(6)
        huge[0] = 1.7e308
        period = sc.control_period

        def send_states(step, own, target):
            t = step * period
            target_pub.publish(conv.state_to_odometry(target, model, t, 'map',
                                                      'target_0/base_link'))
            own_pub.publish(conv.state_to_odometry(own, model, t, 'map',
                                                   'agent_0/base_link'))
        # Step 0 overflows. Latched plan and goal may still be on their way: resend
        # step 0's states until the controller has logged the unsendable command.

        def logged(text):
            return any(text in line for line in log)

        reader = threading.Thread(target=lambda: log.extend(iter(proc.stdout.readline, '')),
                                  daemon=True)
        reader.start()
        deadline = time.monotonic() + 60.0
        while not logged('unsendable_command') and time.monotonic() < deadline:
            send_states(0, huge, -huge)
            _wait_until(lambda: logged('unsendable_command'), 0.5)
        assert logged('dropped message (unsendable_command, #1): step 0'), ''.join(log)
        assert proc.poll() is None, ''.join(log)
        # Step 1: sane states, and the command comes.
        send_states(1, sc.agent_states[0], sc.target_states[0])
        assert planner.wait_for(lambda m: m['/agent_0/cmd'], 30.0), ''.join(log)
        cmd = planner.messages['/agent_0/cmd'][0]
        assert conv.stamp_to_step(cmd.header.stamp, period) == 1
        assert np.isfinite(conv.msg_to_command(cmd, model)).all()
    finally:
        planner.close()
        proc.send_signal(signal.SIGINT)
        try:
            code = proc.wait(30.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            code = proc.wait()
    assert code == 0, (code, ''.join(log))
