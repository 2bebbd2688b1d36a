# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Faults, bad input and event-driven re-planning, with real processes over Fast DDS.

* Bad messages from a real publisher during a run are logged, dropped and counted
  (``/diagnostics``) by the node that receives them, which keeps running; the run's
  result is still the reference simulator's.
* A controller process killed mid-run: its agent is marked lost after
  ``command_timeout``, the assignment node re-plans once over the others.
* The assignment node killed and restarted recovers the plan in force without
  re-assigning anyone; a late-joining controller gets its latched target; two runs
  in two domains never cross.
* Scheduled events (a target appears, an agent is removed) cause exactly one
  re-plan each, and nothing else does.
* SIGINT to ``dot-assign run`` at any moment stops everything, reports exit codes
  and leaves no process behind; consecutive runs leak neither processes nor memory.

Every wait has a deadline; the runs are 2–3 agents and ≤ 2 s of sim time.
"""

from __future__ import annotations

from dataclasses import dataclass
import json
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from dot_assign_ros import msg_conversions as conv
from dot_assign_ros.core.planning import Plan
from dot_assign_ros.core.scenario import builtin_scenario, Scenario
from dot_assign_ros.core.simulator import simulate
from dot_assign_ros.ros import _fastdds_shm
from dot_assign_ros.ros import qos
from dot_assign_ros.tools.runner import GraphRun, ros_environment, RunStatus
from geometry_msgs.msg import AccelStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rosgraph_msgs.msg import Clock

from ..rosutil import close, diagnostic_counter, Observer, unclean_exits

DIAGNOSTICS_QOS = 10


# ----------------------------------------------------------------------------- helpers
def _assert_equals_reference(result, scenario, policy='dyn'):
    """The graph's result is the reference simulator's (digital), to 1e-12."""
    reference = simulate(scenario, policy, 'digital')
    assert result.summary, f'no summary: {result.message}'
    assert result.summary.steps == scenario.num_steps
    assert result.final_assignment == reference.final_assignment
    assert close(result.total_cost, reference.total_cost, 1e-12), \
        (result.total_cost, reference.total_cost)
    np.testing.assert_allclose(result.agent_costs, reference.cumulative_cost[-1],
                               rtol=1e-12)
    assert result.switches == reference.switches
    assert result.lost_agents == []
    return reference


def _clock(messages) -> float:
    clocks = messages.get('/clock') or []
    return conv.stamp_to_seconds(clocks[-1].clock) if clocks else -1.0


def _finish(run: GraphRun, timeout: float = 120.0):
    """Wait for the summary, stop every process; the run's result."""
    try:
        finished = run.wait(timeout)
    finally:
        codes = run.stop()
    return run.result(RunStatus.SUCCEEDED if finished else RunStatus.FAILED, codes)


def _logs(run: GraphRun) -> str:
    return '\n'.join(f'--- {name}\n{run.log_tail(name, 20)}' for name in run.processes)


def _wait_until(predicate, timeout: float, interval: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(interval)
    return predicate()


def _processes_mentioning(text: str) -> list:
    """(pid, cmdline) of live processes whose command line contains ``text`` (a /proc scan)."""
    found = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cmdline = (entry / 'cmdline').read_bytes().replace(b'\0', b' ').decode(
                errors='replace')
            state = next((line for line in (entry / 'status').read_text().splitlines()
                          if line.startswith('State:')), '')
        except OSError:
            continue
        if text in cmdline and 'zombie' not in state:
            found.append((int(entry.name), cmdline))
    return found


def _rss_kib(pid='self') -> int:
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1])
    return 0


# -------------------------------------------------------------- bad input during a run
def _model(sc):
    return sc.models[sc.agent_models[0]]


def _odometry(sc, t, frame='map', child='agent_0/base_link', state=None):
    state = sc.agent_states[0] if state is None else state
    return conv.state_to_odometry(state, _model(sc), t, frame, child)


def _odometry_with(value):
    def make(sc, t):
        msg = _odometry(sc, t)
        msg.pose.pose.position.y = value
        return msg
    return make


def _command(sc, t, frame='map'):
    return conv.command_to_msg(np.zeros(3), _model(sc), t, frame)


def _command_with(field, value):
    def make(sc, t):
        msg = _command(sc, t)
        setattr(getattr(msg.accel, field), 'x', value)
        return msg
    return make


def _plan_naming_target_99(sc, t, only_agent=None):
    plan = Plan(policy='dyn', time=t, agents=[0, 1], targets=[0, 1, 99],
                assignment={0: 99, 1: 0}, unassigned_targets=[1], predicted_cost=1.0,
                pair_costs={0: 0.5, 1: 0.5}, cost_matrix_time=0.0, solve_time=0.0,
                plan_id=7)
    models = {0: sc.target_models[0], 1: sc.target_models[1], 99: sc.target_models[0]}
    return conv.plan_to_msg(plan, models, only_agent=only_agent)


@dataclass
class BadInput:
    name: str
    topic: str
    msg_type: type
    qos: object
    make: object               # (scenario, now) -> message
    node: str                  # the receiving node's fully qualified name
    reason: str                # its DropCounter reason
    policy: str = 'dyn'
    log: str = 'controllers_0'


CONTROLLER, SIM, ASSIGNMENT = '/agent_0/controller', '/sim', '/assignment'

BAD_INPUTS = [
    BadInput('odom NaN', '/agent_0/odom', Odometry, qos.STATE, _odometry_with(math.nan),
             CONTROLLER, 'bad_state'),
    BadInput('odom inf', '/agent_0/odom', Odometry, qos.STATE, _odometry_with(math.inf),
             CONTROLLER, 'bad_state'),
    BadInput('odom frame_id odom', '/agent_0/odom', Odometry, qos.STATE,
             lambda sc, t: _odometry(sc, t, frame='odom'), CONTROLLER, 'bad_state'),
    BadInput('odom of unknown entity agent_99', '/agent_0/odom', Odometry, qos.STATE,
             lambda sc, t: _odometry(sc, t, child='agent_99/base_link'), CONTROLLER,
             'bad_state'),
    # CDR that no Odometry decodes from (a string length far past the end).
    BadInput('odom undecodable bytes', '/agent_0/odom', Odometry, qos.STATE,
             lambda sc, t: bytes([0, 1, 0, 0]) + bytes(8) + b'\xff\xff\xff\x7f',
             CONTROLLER, 'bad_state'),
    BadInput('odom stale stamp', '/agent_0/odom', Odometry, qos.STATE,
             lambda sc, t: _odometry(sc, 0.0), CONTROLLER, 'stale_stamp'),
    BadInput('odom future stamp', '/agent_0/odom', Odometry, qos.STATE,
             lambda sc, t: _odometry(sc, 1000.0), CONTROLLER, 'future_stamp'),
    BadInput('assigned_target naming target_99', '/agent_0/assigned_target', DiagnosticArray,
             qos.LATCHED, lambda sc, t: _plan_naming_target_99(sc, t, only_agent=0),
             CONTROLLER, 'unknown_entity'),
    BadInput('plan naming target_99', '/plan', DiagnosticArray, qos.PLANS,
             _plan_naming_target_99, SIM, 'unknown_entity', log='sim'),
    # The double integrator takes 3 inputs: an AccelStamped with an angular part is a
    # command of the wrong size. (A WrenchStamped on /agent_0/cmd cannot even be
    # delivered: DDS matches publishers and subscriptions by type, so it never arrives.)
    BadInput('cmd of the wrong size', '/agent_0/cmd', AccelStamped, qos.COMMAND,
             _command_with('angular', 0.5), SIM, 'bad_command', log='sim'),
    BadInput('cmd undecodable bytes', '/agent_0/cmd', AccelStamped, qos.COMMAND,
             lambda sc, t: bytes([0, 1, 0, 0]) + bytes(8) + b'\xff\xff\xff\x7f', SIM,
             'bad_command', log='sim'),
    BadInput('cmd NaN', '/agent_0/cmd', AccelStamped, qos.COMMAND,
             _command_with('linear', math.nan), SIM, 'bad_command', log='sim'),
    BadInput('cmd frame_id', '/agent_0/cmd', AccelStamped, qos.COMMAND,
             lambda sc, t: _command(sc, t, frame='agent_0/base_link'), SIM, 'bad_command',
             log='sim'),
    BadInput('cmd stale stamp', '/agent_0/cmd', AccelStamped, qos.COMMAND,
             lambda sc, t: _command(sc, 0.0), SIM, 'stale_or_future_stamp', log='sim'),
    BadInput('cmd future stamp', '/agent_0/cmd', AccelStamped, qos.COMMAND,
             lambda sc, t: _command(sc, 1000.0), SIM, 'stale_or_future_stamp', log='sim'),
    # Under emd the assignment node takes every state, every step.
    BadInput('assignment: odom NaN', '/agent_0/odom', Odometry, qos.STATE,
             _odometry_with(math.nan), ASSIGNMENT, 'bad_state', 'emd', 'assignment'),
    BadInput('assignment: odom stale stamp', '/agent_0/odom', Odometry, qos.STATE,
             lambda sc, t: _odometry(sc, 0.0), ASSIGNMENT, 'stale_stamp', 'emd',
             'assignment'),
    BadInput('assignment: odom future stamp', '/agent_0/odom', Odometry, qos.STATE,
             lambda sc, t: _odometry(sc, 1000.0), ASSIGNMENT, 'future_stamp', 'emd',
             'assignment'),
]


@pytest.mark.parametrize('bad', BAD_INPUTS,
                         ids=[b.name.replace(': ', '-').replace(' ', '-') for b in BAD_INPUTS])
def test_bad_message_is_dropped_counted_and_changes_nothing(domain_id, bad):
    # Real time, so the run lasts its sim duration; the assignment node's diagnostics
    # timer runs on sim time (1 s), so emd runs get 2 s.
    scenario = builtin_scenario('double_integrator', 2, seed=21,
                                duration=2.0 if bad.policy == 'emd' else 1.0)
    observer = Observer(domain_id)
    try:
        observer.subscribe(Clock, '/clock', qos.CLOCK)
        observer.subscribe(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        publisher = observer.publisher(bad.msg_type, bad.topic, bad.qos)
        # The sim's first step waits until the observer hears /clock and /diagnostics: a
        # fresh machine once took the whole 1 s run to match them (no clock heard).
        observer.report_ready('observer')
        run = GraphRun(scenario, bad.policy, domain_id=domain_id, real_time=True,
                       ready_names=['observer'])
        run.start()
        try:
            assert observer.wait_for(lambda m: _clock(m) >= 0.2, 90.0), _logs(run)
            assert _wait_until(lambda: publisher.get_subscription_count() > 0, 10.0)
            publisher.publish(bad.make(scenario, _clock(observer.messages)))
            key = f'dropped_{bad.reason}'
            assert observer.wait_for(lambda m: diagnostic_counter(m, bad.node, key) > 0, 30.0), \
                _logs(run)
            # One bad message, counted once, in the node's total too.
            assert diagnostic_counter(observer.messages, bad.node, key) == 1
            assert diagnostic_counter(observer.messages, bad.node, 'dropped_total') >= 1
        finally:
            result = _finish(run)
    finally:
        observer.close()
    assert result.status == RunStatus.SUCCEEDED, result.message + _logs(run)
    assert not unclean_exits(result), result.exit_codes
    _assert_equals_reference(result, scenario, bad.policy)
    log = (run.log_dir / f'{bad.log}.log').read_text()
    assert f'dropped message ({bad.reason}, #1)' in log, log[-3000:]
    if bad.node == SIM:
        assert result.summary.dropped_messages >= 1


# --------------------------------------------------------------------------- faults
def test_killed_controller_is_lost_and_the_rest_replanned_once(domain_id):
    scenario = builtin_scenario('double_integrator', 3, seed=8, duration=2.0)
    observer = Observer(domain_id)
    try:
        observer.subscribe(Clock, '/clock', qos.CLOCK)
        observer.subscribe(DiagnosticArray, '/plan', qos.PLANS)
        # command_timeout longer than Fast DDS's heartbeat period (3 s): a kill -9 may cost
        # a sample the surviving controllers send or get, which its repair brings late (the
        # CI once lost all three agents with 1 s).
        run = GraphRun(scenario, 'dyn', domain_id=domain_id, real_time=True,
                       controller_processes=scenario.num_agents, command_timeout=5.0)
        run.start()
        try:
            assert observer.wait_for(lambda m: _clock(m) >= 0.5, 90.0), _logs(run)
            # The sim time before the kill: kill_process also cleans Fast DDS's shared
            # memory, which may take a while.
            killed_at = _clock(observer.messages)
            assert run.kill_process('controllers_1', signal.SIGKILL) == -signal.SIGKILL
            finished = run.wait(60.0)
            assert observer.wait_for(lambda m: len(m['/plan']) >= 2, 10.0)
        finally:
            codes = run.stop()
        plans = [conv.msg_to_plan(m)[0] for m in observer.messages['/plan']]
    finally:
        observer.close()
    assert finished, run._failure + _logs(run)
    result = run.result(RunStatus.SUCCEEDED, codes)
    # The killed process does not fail the run; every other process exits 0.
    assert result.status == RunStatus.SUCCEEDED, result.message
    assert codes.pop('controllers_1') == -signal.SIGKILL
    assert set(codes.values()) == {0}, codes
    assert result.summary.steps == scenario.num_steps
    assert result.lost_agents == [1]
    lost = [e for e in result.events if e.kind == 'lost']
    assert [e.agent for e in lost] == [1] and lost[0].time >= killed_at
    # Exactly two plans: the initial one and one re-plan without agent_1, made after it
    # was lost; agent_1's target went back into the pool.
    assert [p.plan_id for p in plans] == [0, 1], plans
    assert plans[0].agents == [0, 1, 2]
    assert plans[1].agents == [0, 2] and 1 not in plans[1].assignment
    assert plans[1].time >= lost[0].time
    assert plans[1].targets == [0, 1, 2]
    assert result.summary.plans == 2
    assert 1 not in result.final_assignment
    sim_log = (run.log_dir / 'sim.log').read_text()
    assert "from ['agent_1'] within 5.0 s: marking them lost" in sim_log


@pytest.mark.parametrize('stopped', ['sim', 'every node'])
def test_a_stall_stopped_from_outside_loses_no_agent_and_the_run_equals_the_reference(
        domain_id, stopped):
    """kill -STOP for longer than command_timeout, then kill -CONT: a stall loses nobody.

    'every node' is a stalled machine: on kill -CONT the sim's deadline check may come
    before the controllers have sent the step's commands. The stall must not count against
    them. A stopped process may cost a sample that Fast DDS repairs only at a later
    heartbeat (period 3 s), or, with every process stopped, not at all: 1 s lost agents that
    way, 6 s lost two in a CI dry run of 2026-12-16, and 12 s lost one in one of four dry
    runs of 2026-12-22 (no command for 12 s after the resume). So for every node the test
    claims what holds: the stall counts against nobody, and an agent whose sample never
    comes is lost only after a full command_timeout of the sim's own running time after the
    resume; with nobody lost the run equals the reference. (docs/FAULTS.md)
    """
    scenario = builtin_scenario('double_integrator', 3, seed=8, duration=2.0)
    observer = Observer(domain_id)
    try:
        observer.subscribe(Clock, '/clock', qos.CLOCK)
        run = GraphRun(scenario, 'dyn', domain_id=domain_id, real_time=True,
                       controller_processes=scenario.num_agents, command_timeout=12.0)
        run.start()
        try:
            assert observer.wait_for(lambda m: _clock(m) >= 0.5, 90.0), _logs(run)
            names = ['sim'] if stopped == 'sim' else [
                name for name in run.processes if name != 'recorder']
            pids = [str(run.supervisor.processes[name].pid) for name in names]
            subprocess.run(['kill', '-STOP', *pids], check=True)
            try:
                time.sleep(13.0)           # the fault itself: 13 s > command_timeout
            finally:
                subprocess.run(['kill', '-CONT', *pids], check=True)
            result = _finish(run)
        finally:
            run.stop()
    finally:
        observer.close()
    assert result.status == RunStatus.SUCCEEDED, result.message + _logs(run)
    assert not unclean_exits(result), result.exit_codes
    sim_log = (run.log_dir / 'sim.log').read_text()
    stalled = [_log_time(line) for line in sim_log.splitlines()
               if 'the sim itself did not run for' in line]
    assert stalled, sim_log[-3000:]
    lost = [_log_time(line) for line in sim_log.splitlines() if 'marking them lost' in line]
    if stopped == 'sim' or not lost:
        assert not lost, sim_log[-3000:]
        _assert_equals_reference(result, scenario)
    else:
        # The loss rule waited the whole timeout after the resume (the stall is not in it).
        assert min(lost) - stalled[0] >= 12.0 - 0.1, sim_log[-3000:]
        assert result.summary.lost_agents, result.summary


def _log_time(line: str) -> float:
    """The wall time (s) of an rclpy log line ``[LEVEL] [seconds.nanoseconds] [node]: …``."""
    return float(line.split('] [', 1)[1].split(']', 1)[0])


def test_restarted_assignment_node_recovers_the_plan(domain_id):
    # Long enough that the new instance (seconds to import and start: rclpy, scipy,
    # python-control with matplotlib; over 6 s on a busy 2-core machine) joins before the end.
    scenario = builtin_scenario('double_integrator', 3, seed=9, duration=12.0)
    observer = Observer(domain_id)
    try:
        observer.subscribe(Clock, '/clock', qos.CLOCK)
        observer.subscribe(DiagnosticArray, '/plan', qos.PLANS)
        run = GraphRun(scenario, 'dyn', domain_id=domain_id, real_time=True)
        run.start()
        try:
            assert observer.wait_for(lambda m: _clock(m) >= 0.3 and m['/plan'], 90.0), \
                _logs(run)
            assert run.kill_process('assignment', signal.SIGKILL) == -signal.SIGKILL
            log = run.log_dir / 'assignment.log'
            first_instance = log.read_text()
            run.start_process('assignment')
            # The new instance republishes the plan it recovered from /sim/active_plan.
            assert observer.wait_for(lambda m: len(m['/plan']) >= 2, 60.0), _logs(run)
            recovered_at = _clock(observer.messages)
            assert recovered_at < scenario.duration, 'restart the node before the end'
            result = _finish(run)
        finally:
            run.stop()
        plans = [conv.msg_to_plan(m)[0] for m in observer.messages['/plan']]
    finally:
        observer.close()
    assert result.status == RunStatus.SUCCEEDED, result.message + _logs(run)
    assert run.restarted == {'assignment': [-signal.SIGKILL]}
    assert not unclean_exits(result), result.exit_codes
    # Nobody re-assigned: every /plan message is plan 0, with the same assignment.
    assert {p.plan_id for p in plans} == {0} and len(plans) >= 2
    assert all(p.assignment == plans[0].assignment for p in plans)
    assert result.summary.plans == 1 and result.switches == 0
    second_instance = log.read_text()[len(first_instance):]
    assert 'recovered plan 0' in second_instance, second_instance
    assert 'plan 0 at t' not in second_instance      # it did not plan anew
    _assert_equals_reference(result, scenario)


def test_late_joining_controller_gets_its_target(domain_id):
    scenario = builtin_scenario('double_integrator', 2, seed=10, duration=0.4)
    observer = Observer(domain_id)
    try:
        observer.subscribe(DiagnosticArray, '/plan', qos.PLANS)
        observer.subscribe(Clock, '/clock', qos.CLOCK)
        # The sim's clock of step 0 goes out once: the run waits until the observer listens.
        observer.report_ready('observer')
        run = GraphRun(scenario, 'dyn', domain_id=domain_id, controller_processes=2,
                       deferred=['controllers_1'], ready_names=['observer'])
        run.start()
        try:
            assert 'controllers_1' not in run.processes
            assert observer.wait_for(lambda m: m['/plan'], 90.0), _logs(run)
            # The sim holds step 0 for agent_1's command (startup_timeout).
            assert _clock(observer.messages) == 0.0
            run.start_process('controllers_1')
            result = _finish(run)
        finally:
            run.stop()
    finally:
        observer.close()
    assert result.status == RunStatus.SUCCEEDED, result.message + _logs(run)
    assert not unclean_exits(result), result.exit_codes
    assert len(result.plans) == 1
    _assert_equals_reference(result, scenario)


def test_two_runs_in_two_domains_never_cross(domain_id):
    other_domain = domain_id + 100
    first = builtin_scenario('double_integrator', 2, seed=12, duration=0.6)
    second = builtin_scenario('double_integrator', 3, seed=13, duration=0.4)
    runs = [GraphRun(first, 'dyn', domain_id=domain_id),
            GraphRun(second, 'dyn', domain_id=other_domain)]
    results = []
    try:
        for run in runs:
            run.start()
        for run in runs:
            results.append(_finish(run))
    finally:
        for run in runs:
            run.stop()
    for run, scenario, result in zip(runs, (first, second), results):
        assert result.status == RunStatus.SUCCEEDED, result.message + _logs(run)
        assert result.summary.scenario == scenario.name
        assert result.summary.agents == scenario.num_agents
        assert len(result.plans) == 1 and len(result.plans[0].agents) == scenario.num_agents
        _assert_equals_reference(result, scenario)


# --------------------------------------------------------------------------- events
def _event_scenario() -> Scenario:
    """3 agents, 4 targets: target_3 appears at 0.2 s, agent_0 is removed at 0.3 s."""
    base = builtin_scenario('double_integrator', 3, targets=4, seed=35, duration=0.5)
    data = base.to_dict()
    data['events'] = [{'time': 0.2, 'type': 'target_appears', 'target': 3},
                      {'time': 0.3, 'type': 'agent_removed', 'agent': 0}]
    return Scenario.from_dict(data)


def test_events_replan_once_each_and_nothing_else_does(domain_id):
    scenario = _event_scenario()
    reference = simulate(scenario, 'dyn', 'digital')
    assert [p.time for p in reference.plans] == [0.0, 0.2, 0.3]
    # Seed 35: target_3 draws agent_1 away from target_2, agent_0's removal sends it back.
    assert reference.switches == 2, 'pick a seed where both re-plans change something'
    observer = Observer(domain_id)
    try:
        observer.subscribe(DiagnosticArray, '/plan', qos.PLANS)
        # The sim's first step waits until the observer hears /plan: a lockstep run of
        # 0.5 s sim time can end (and its plans go with the stopped nodes) before an
        # observer that started with it has matched them.
        observer.report_ready('observer')
        run = GraphRun(scenario, 'dyn', domain_id=domain_id, ready_names=['observer'])
        result = run.run(timeout=120)
        assert observer.wait_for(lambda m: len(m['/plan']) >= 3, 10.0)
        plans = [conv.msg_to_plan(m)[0] for m in observer.messages['/plan']]
    finally:
        observer.close()
    assert result.status == RunStatus.SUCCEEDED, result.message + _logs(run)
    # One plan at t = 0 and one at each event, none in between, each valid until the next.
    assert [(p.plan_id, p.time) for p in plans] == [(0, 0.0), (1, 0.2), (2, 0.3)]
    assert [p.valid_until for p in plans] == [0.2, 0.3, math.inf]
    assert plans[0].agents == [0, 1, 2] and plans[0].targets == [0, 1, 2]
    assert plans[1].agents == [0, 1, 2] and plans[1].targets == [0, 1, 2, 3]
    assert plans[2].agents == [1, 2] and plans[2].targets == [0, 1, 2, 3]
    for plan, expected in zip(plans, reference.plans):
        assert plan.assignment == expected.assignment
        assert close(plan.predicted_cost, expected.predicted_cost, 1e-9)
    assert result.summary.plans == 3
    assert result.summary.removed_agents == [0]
    _assert_equals_reference(result, scenario)


# ------------------------------------------------------------------ clean shutdown
@pytest.fixture
def cli_processes():
    """Kills any ``dot-assign run`` a failed test left running (and its graph)."""
    started = []
    yield started
    for proc, log_dir in started:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        for pid, _ in _processes_mentioning(str(log_dir)):
            os.kill(pid, signal.SIGKILL)


def _start_cli(tmp_path, domain_id, *extra):
    log_dir = tmp_path / 'logs'
    argv = [sys.executable, '-m', 'dot_assign_ros.cli', 'run', '--agents', '2', '--seed', '3',
            '--duration', '2.0', '--real-time', '--domain-id', str(domain_id),
            '--log-dir', str(log_dir), *extra]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            stdin=subprocess.DEVNULL)
    return proc, log_dir


def _interrupt_and_check(proc, log_dir, deadline=30.0):
    proc.send_signal(signal.SIGINT)
    try:
        out, err = proc.communicate(timeout=deadline)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        pytest.fail(f'dot-assign run did not stop within {deadline} s:\n{out}\n{err}')
    leftovers = _processes_mentioning(str(log_dir))
    for pid, _ in leftovers:
        os.kill(pid, signal.SIGKILL)
    assert not leftovers, leftovers
    return proc.returncode, out, err


@pytest.mark.parametrize('moment', ['at once', 'spawning', 'starting up', 'mid-run',
                                    'while stopping'])
def test_sigint_stops_everything(tmp_path, domain_id, cli_processes, moment):
    proc, log_dir = _start_cli(tmp_path, domain_id)
    cli_processes.append((proc, log_dir))
    if moment == 'spawning':
        # The runner is starting the graph's processes (the sim comes last).
        assert _wait_until(lambda: any(log_dir.glob('*.log')), 30.0, interval=0.002)
    elif moment == 'starting up':
        # The graph's processes exist but are still coming up. The sim is spawned last, and
        # its log file is opened just before: wait for the process itself.
        assert _wait_until(lambda: any('dot_assign_ros.sim_node' in cmdline for _, cmdline
                                       in _processes_mentioning(str(log_dir))), 30.0,
                           interval=0.01)
    elif moment == 'mid-run':
        observer = Observer(domain_id)
        try:
            observer.subscribe(Clock, '/clock', qos.CLOCK)
            assert observer.wait_for(lambda m: 0.3 <= _clock(m) < 1.5, 90.0)
        finally:
            observer.close()
    elif moment == 'while stopping':
        # The summary is out: the runner, which hears it too, is about to stop the graph
        # or is stopping it when the interrupt comes.
        observer = Observer(domain_id)
        try:
            observer.subscribe(DiagnosticArray, '/sim/summary', qos.LATCHED)
            assert observer.wait_for(lambda m: m['/sim/summary'], 90.0)
        finally:
            observer.close()
    code, out, err = _interrupt_and_check(proc, log_dir)
    if moment == 'at once':
        # Before the interpreter has run a line of dot-assign it dies of the signal
        # (the shell shows 130 for both); from then on it exits 130 itself.
        assert code in (130, -signal.SIGINT), (code, out, err)
        return
    if moment == 'while stopping' and code == 0:
        assert 'succeeded' in out, out       # it had finished before the signal came
    else:
        assert code == 130, (code, out, err)
        assert 'status' in out and 'canceled' in out, out
    # It says how each process it started ended (while spawning, maybe none yet).
    assert 'exit codes' in out, out
    if moment != 'spawning':
        assert 'sim=' in out and 'assignment=' in out, out
    # Its own output has no traceback (after it, a failed run appends each log's tail,
    # where a node interrupted while still importing shows one).
    assert 'Traceback' not in err.partition('--- ')[0], err
    if moment == 'mid-run':
        assert 'sim=0' in out and 'assignment=0' in out and 'controllers_0=0' in out, out


def test_a_runner_killed_from_outside_leaves_no_graph_running(
        tmp_path, domain_id, cli_processes):
    """kill -9 of ``dot-assign run`` itself: its nodes see it gone and stop on their own."""
    from dot_assign_ros import bag_io
    from rosbags.highlevel import AnyReader
    bag = tmp_path / 'bag'
    log_dir = tmp_path / 'logs'
    proc = _start_cli_until(cli_processes, log_dir, domain_id, 0.3, '--agents', '2', '--seed',
                            '3', '--duration', '60.0', '--real-time', '--bag', str(bag))
    graph = _processes_mentioning(str(log_dir))
    assert len(graph) >= 4, graph            # sim, assignment, controllers, recorder
    os.kill(proc.pid, signal.SIGKILL)        # the runner: nothing of ours can stop them now
    proc.communicate(timeout=30)
    deadline = time.monotonic() + 30.0
    while _processes_mentioning(str(log_dir)) and time.monotonic() < deadline:
        time.sleep(0.1)
    left = _processes_mentioning(str(log_dir))
    assert left == [], left
    for name in ('sim', 'assignment', 'controllers_0', 'recorder'):
        log = (log_dir / f'{name}.log').read_text()
        assert f'the supervising process (pid {proc.pid}) is gone' in log, (name, log[-2000:])
    assert bag_io.bag_is_complete(bag)
    with AnyReader([bag]) as reader:
        topics = {c.topic for c in reader.connections}
        clocks = sum(1 for c, _, _ in reader.messages() if c.topic == '/clock')
    assert {'/clock', '/plan', '/agent_0/odom'} <= topics, topics
    assert clocks > 0


# ------------------------------------------------------------------------- leaks
def test_consecutive_runs_leak_no_processes_and_little_memory(domain_id):
    scenario = builtin_scenario('double_integrator', 2, seed=15, duration=0.2)
    rss = []
    for _ in range(3):
        run = GraphRun(scenario, 'dyn', domain_id=domain_id)
        result = run.run(timeout=120)
        assert result.status == RunStatus.SUCCEEDED, result.message + _logs(run)
        assert _processes_mentioning(str(run.log_dir)) == []
        assert all(p.poll() is not None for p in run.processes.values())
        rss.append(_rss_kib())
    # The first run imports rclpy and builds a context; later ones add next to nothing.
    assert rss[-1] - rss[0] < 50 * 1024, rss


def test_sigint_mid_run_leaves_a_readable_bag(tmp_path, domain_id, cli_processes):
    from dot_assign_ros import bag_io
    from rosbags.highlevel import AnyReader
    bag = tmp_path / 'bag'
    proc, log_dir = _start_cli(tmp_path, domain_id, '--bag', str(bag))
    cli_processes.append((proc, log_dir))
    observer = Observer(domain_id)
    try:
        observer.subscribe(Clock, '/clock', qos.CLOCK)
        assert observer.wait_for(lambda m: 0.3 <= _clock(m) < 1.5, 90.0)
        interrupted_at = _clock(observer.messages)
    finally:
        observer.close()
    code, out, err = _interrupt_and_check(proc, log_dir)
    assert code == 130, (code, out, err)
    assert 'recorder=0' in out and 'sim=0' in out, out
    assert bag_io.bag_is_complete(bag)
    with AnyReader([bag]) as reader:
        clock = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()
                 if c.topic == '/clock']
        topics = {c.topic for c in reader.connections}
    assert {'/clock', '/plan', '/agent_0/odom', '/agent_0/cmd'} <= topics, topics
    times = [conv.stamp_to_seconds(c.clock) for c in clock]
    assert times and times == sorted(times) and times[0] == 0.0
    # It holds the run up to the interrupt at least (the recorder stops first and alone,
    # draining, while the rest of the graph goes on until it is stopped too).
    assert times[-1] >= interrupted_at, (interrupted_at, times[-1])


# ------------------------------------------------- processes that die from outside
def _cli_argv(log_dir, domain_id, *extra):
    return [sys.executable, '-m', 'dot_assign_ros.cli', 'run', '--domain-id', str(domain_id),
            '--log-dir', str(log_dir), '--json', *extra]


def _start_cli_until(cli_processes, log_dir, domain_id, sim_time: float, *extra):
    """``dot-assign run --json *extra``, registered for cleanup, once /clock is at ``sim_time``."""
    proc = subprocess.Popen(_cli_argv(log_dir, domain_id, *extra), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)
    cli_processes.append((proc, log_dir))
    observer = Observer(domain_id)
    try:
        observer.subscribe(Clock, '/clock', qos.CLOCK)
        assert observer.wait_for(lambda m: _clock(m) >= sim_time, 180.0), proc.poll()
    finally:
        observer.close()
    return proc


def _cli_result(out: str) -> dict:
    """The JSON result of ``dot-assign run --json``: stdout is the JSON alone."""
    return json.loads(out)


def _pid_of(log_dir, module: str, *args: str) -> int:
    """The pid of the run's process running ``module`` with ``args`` (a /proc scan)."""
    found = [pid for pid, cmdline in _processes_mentioning(str(log_dir))
             if module in cmdline and ' '.join(args) in cmdline]
    assert len(found) == 1, (module, args, _processes_mentioning(str(log_dir)))
    return found[0]


def _own_shm_files(pid: int) -> list:
    """The /dev/shm files Fast DDS made for process ``pid`` that exist now.

    Found by the lock files it holds.
    """
    return [path for lock in _fastdds_shm.owned_lock_files(pid)
            for path in _fastdds_shm.files_of(lock) if path.exists()]


@pytest.fixture
def other_runs_segment():
    """A Fast DDS segment of another run on this machine.

    Its owner holds the flock on its ``_el`` file (this test does, as Fast DDS would). The runner
    must leave it.
    """
    import fcntl
    name = f'fastrtps_{os.getpid():08x}{time.monotonic_ns() % 10**8:08x}'
    files = [_fastdds_shm.SHM_DIR / name, _fastdds_shm.SHM_DIR / f'{name}_el']
    for path in files:
        path.write_bytes(b'')
    lock = os.open(files[1], os.O_RDONLY)
    fcntl.flock(lock, fcntl.LOCK_EX)
    yield files
    os.close(lock)
    for path in files:
        path.unlink(missing_ok=True)


@pytest.mark.parametrize('processes', [1, 2])
def test_controllers_killed_from_outside_are_lost_and_leave_no_shared_memory(
        tmp_path, domain_id, cli_processes, other_runs_segment, processes):
    log_dir = tmp_path / 'logs'
    proc = _start_cli_until(cli_processes, log_dir, domain_id, 0.5, '--agents', '4', '--seed',
                            '5', '--duration', '2.0', '--real-time', '--processes',
                            str(processes), '--command-timeout', '1.0')
    # Killed: the process hosting agents 1 and 3 (of 2 processes), or all agents (of 1).
    victim, agents = ('controllers_1', ['1', '3']) if processes == 2 else \
        ('controllers_0', ['0', '1', '2', '3'])
    pid = _pid_of(log_dir, 'dot_assign_ros.nodes.controller_node', '--agents', *agents,
                  '--executor')
    own = _own_shm_files(pid)
    assert own, 'Fast DDS made no shared-memory files for the controllers'
    # The files of every process of the run, the runner's too: a killed process also
    # leaves its peers' ports behind (they count it as a user until the end).
    run_files = [path for p in [proc.pid] + [p for p, _ in _processes_mentioning(str(log_dir))]
                 for path in _own_shm_files(p)]
    os.kill(pid, signal.SIGKILL)        # from outside: not GraphRun.kill_process
    out, err = proc.communicate(timeout=90)
    result = _cli_result(out)
    assert proc.returncode == 0, (proc.returncode, out, err)
    assert result['status'] == 'succeeded', result
    assert result['exit_codes'].pop(victim) == -signal.SIGKILL
    assert set(result['exit_codes'].values()) == {0}, result['exit_codes']
    assert result['died'] == {victim: -signal.SIGKILL}
    assert f'{victim} died mid-run (exit -9): its agents were lost' in result['message']
    assert result['steps'] == 100
    assert sorted(result['lost_agents']) == sorted(int(a) for a in agents)
    # What the killed process left in /dev/shm is gone, and only that: another run's
    # segment stays.
    assert [path for path in own if path.exists()] == [], own
    assert len(run_files) > len(own)
    assert [path for path in run_files if path.exists()] == [], run_files
    assert all(path.exists() for path in other_runs_segment)
    assert not _processes_mentioning(str(log_dir))


def test_a_dead_sim_fails_the_run_clearly(domain_id):
    scenario = builtin_scenario('double_integrator', 2, seed=6, duration=3.0)
    observer = Observer(domain_id)
    run = GraphRun(scenario, 'dyn', domain_id=domain_id, real_time=True)
    try:
        observer.subscribe(Clock, '/clock', qos.CLOCK)
        run.start()
        try:
            assert observer.wait_for(lambda m: _clock(m) >= 0.3, 180.0), _logs(run)
            sim = run.processes['sim']
            own = _own_shm_files(sim.pid)
            os.kill(sim.pid, signal.SIGKILL)
            finished = run.wait(30.0)
        finally:
            codes = run.stop()
    finally:
        observer.close()
    assert not finished
    result = run.result(RunStatus.FAILED, codes)
    assert result.status == RunStatus.FAILED
    assert result.message == ('the simulator died before the end of the run (exit -9): '
                              'the run failed'), result.message
    assert codes.pop('sim') == -signal.SIGKILL and set(codes.values()) == {0}, codes
    assert own and [path for path in own if path.exists()] == [], own


# ------------------------------------------------------- the runner's own listener
_OUTSIDE_PLAN_PUBLISHER = """
import sys
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.duration import Duration
from dot_assign_ros.core.scenario import builtin_scenario
from dot_assign_ros.ros import qos
from tests.graph.test_faults import _plan_naming_target_99
rclpy.init(domain_id=int(sys.argv[1]))
node = rclpy.create_node('outsider')
pub = node.create_publisher(DiagnosticArray, '/plan', qos.PLANS)
deadline = node.get_clock().now() + Duration(seconds=30)
# The sim and the runner's listener listen on /plan.
while pub.get_subscription_count() < 2 and node.get_clock().now() < deadline:
    rclpy.spin_once(node, timeout_sec=0.05)
sc = builtin_scenario('double_integrator', 2, seed=22)
pub.publish(DiagnosticArray())                   # no status: not a plan
pub.publish(_plan_naming_target_99(sc, 0.5))     # a plan, which the sim drops
print('acked' if pub.wait_for_all_acked(Duration(seconds=20)) else 'not acked', flush=True)
node.destroy_node()
rclpy.shutdown()
"""


def test_malformed_plan_from_another_process_leaves_the_runner_listening(domain_id):
    scenario = builtin_scenario('double_integrator', 2, seed=22, duration=2.0)
    observer = Observer(domain_id)
    run = GraphRun(scenario, 'dyn', domain_id=domain_id, real_time=True)
    try:
        observer.subscribe(Clock, '/clock', qos.CLOCK)
        observer.subscribe(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        run.start()
        try:
            assert observer.wait_for(lambda m: _clock(m) >= 0.2, 180.0), _logs(run)
            outsider = subprocess.run(
                [sys.executable, '-c', _OUTSIDE_PLAN_PUBLISHER, str(domain_id)],
                capture_output=True, text=True, timeout=60,
                cwd=Path(__file__).resolve().parents[2], env=run._env)
            assert outsider.stdout.strip() == 'acked', outsider.stdout + outsider.stderr
            # A controller's diagnostics, stamped in sim time like everything else.
            assert observer.wait_for(lambda m: any(
                s.name == CONTROLLER for d in m['/diagnostics'] for s in d.status), 30.0)
            finished = run.wait(60.0)
        finally:
            codes = run.stop()
    finally:
        observer.close()
    assert finished, run._failure + _logs(run)
    result = run.result(RunStatus.SUCCEEDED, codes)
    assert result.status == RunStatus.SUCCEEDED, result.message
    assert set(codes.values()) == {0}, codes
    # The listener dropped and counted the malformed one and heard the summary; the
    # plan the sim dropped is not among the run's plans.
    assert result.listener_dropped == {'bad_plan': 1}, result.listener_dropped
    assert len(result.plans) == result.summary.plans == 1
    assert [p.plan_id for p in result.plans] == [0]
    assert 'dropped message (unknown_entity, #1)' in (run.log_dir / 'sim.log').read_text()
    _assert_equals_reference(result, scenario)
    sim_end = result.summary.duration
    stamps = [conv.stamp_to_seconds(d.header.stamp) for d in observer.messages['/diagnostics']
              if any(s.name == CONTROLLER for s in d.status)]
    assert stamps and all(0.0 <= t <= sim_end for t in stamps), (stamps, sim_end)


# ------------------------------------------------------------- stopping cleanly
def test_sigterm_mid_lockstep_stops_every_node_cleanly(domain_id):
    # emd: the assignment node takes every state every step, so a signal is likely to
    # land while rclpy converts a message for a callback, or while the sim publishes.
    scenario = builtin_scenario('double_integrator', 4, seed=12, duration=30.0)
    observer = Observer(domain_id)
    run = GraphRun(scenario, 'emd', domain_id=domain_id)
    try:
        observer.subscribe(Clock, '/clock', qos.CLOCK)
        run.start()
        try:
            assert observer.wait_for(lambda m: _clock(m) >= 0.3, 180.0), _logs(run)
            for proc in run.processes.values():          # from outside, all at once
                os.killpg(proc.pid, signal.SIGTERM)
            for name, proc in run.processes.items():
                try:
                    proc.wait(20.0)
                except subprocess.TimeoutExpired:
                    pytest.fail(f'{name} ignored SIGTERM for 20 s\n{_logs(run)}')
        finally:
            codes = run.stop()
    finally:
        observer.close()
    assert codes == {name: 0 for name in codes}, (codes, _logs(run))
    for name in codes:
        log = (run.log_dir / f'{name}.log').read_text()
        for bad in ('[FATAL]', 'Traceback', 'context is invalid', 'Unable to convert'):
            assert bad not in log, f'{name}.log:\n{log[-3000:]}'


def test_nodes_started_alone_exit_when_the_run_ends(tmp_path, domain_id):
    scenario = builtin_scenario('double_integrator', 2, seed=9, duration=0.3)
    path = tmp_path / 'scenario.yaml'
    scenario.to_yaml(path)
    params = ['--ros-args', '-p', f'scenario:={path}']
    argv = {'sim': ['dot_assign_ros.sim_node', *params],
            'assignment': ['dot_assign_ros.nodes.assignment_node', *params,
                           '-p', 'use_sim_time:=true'],
            'controllers': ['dot_assign_ros.nodes.controller_node', '--agents', '0', '1', *params]}
    env = ros_environment(domain_id)
    procs = {name: subprocess.Popen([sys.executable, '-m', *args], env=env,
                                    stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                    stdin=subprocess.DEVNULL, text=True)
             for name, args in argv.items()}
    outputs = {}
    try:
        for name, proc in procs.items():
            try:
                outputs[name] = proc.communicate(timeout=150)[0]
            except subprocess.TimeoutExpired:
                pytest.fail(f'{name} still running after the run ended')
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
    assert {n: p.returncode for n, p in procs.items()} == {n: 0 for n in procs}, outputs
    assert 'done: 15 steps' in outputs['sim'], outputs['sim']
