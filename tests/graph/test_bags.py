# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Recording the graph into rosbag2 bags and analysing them from the bag alone.

The graph tests start real processes over Fast DDS (sim, assignment,
controllers, recorder), each run in its own ROS_DOMAIN_ID (150 and up) with
localhost-only discovery; one dyn (mcap) and one emd (sqlite3) run of the same
scenario are recorded once per module and shared. Bags are read back with
rosbags' AnyReader and with Foxglove's reader (``mcap_ros2``), analysed, and
compared with the live run's summary. The crash test kills one recorder
(SIGKILL) and interrupts another (SIGINT) in the middle of a real-time run.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
import shutil
import signal
import subprocess
import sys

from dot_assign_ros import bag_io
from dot_assign_ros.core.scenario import builtin_scenario
from dot_assign_ros.tools import analysis
import numpy as np
import pytest
from rosbags.highlevel import AnyReader
import yaml

from ..domains import hold_domain
from ..rosutil import close, unclean_exits
from ..unit.test_bags import _foxglove, _read_all, CLOCK, ROOT, STRING


SCENARIO = dict(model='double_integrator', agents=3, seed=2, duration=1.0)


def _scenario(**overrides):
    fields = dict(SCENARIO, **overrides)
    return builtin_scenario(fields.pop('model'), fields.pop('agents'), seed=fields.pop('seed'),
                            **fields)


# ------------------------------------------------------------------ the recorder on its own
def _metadata_counts(bag) -> dict:
    try:
        info = yaml.safe_load((Path(bag) / 'metadata.yaml').read_text())
    except (OSError, yaml.YAMLError):
        return {}
    return {t['topic_metadata']['name']: t['message_count']
            for t in info['rosbag2_bagfile_information']['topics_with_message_count']}


def test_recorder_alone_discovers_topics_and_keeps_the_cdr(tmp_path, domain_id):
    """``ros2 run dot_assign_ros recorder BAG`` beside any graph.

    It finds the topics, gets a latched sample published before it started, and stores rclpy's CDR
    bytes.
    """
    import time

    from dot_assign_ros import msg_conversions as conv
    from dot_assign_ros.ros import qos
    from dot_assign_ros.tools.runner import ros_environment
    from geometry_msgs.msg import AccelStamped
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    from ..rosutil import Observer

    domain = domain_id
    bag = tmp_path / 'alone'
    observer = Observer(domain, name='publisher')
    latched = observer.publisher(String, '/latched', qos.LATCHED)
    stream = observer.publisher(AccelStamped, '/stream', qos.COMMAND)
    skipped = observer.publisher(String, '/skip_me', qos.COMMAND)
    latched.publish(String(data='published before the recorder started'))
    recorder = subprocess.Popen(
        [sys.executable, '-m', 'dot_assign_ros.nodes.recorder_node', str(bag),
         '--exclude', '^/skip', '--ros-args',
         '-p', 'discovery_period:=0.1', '-p', 'checkpoint_period:=0.1'],
        env=dict(ros_environment(domain), PYTHONPATH=str(ROOT)), cwd=ROOT,
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    sent = []
    try:
        deadline = time.monotonic() + 60
        k = 0
        while time.monotonic() < deadline:
            counts = _metadata_counts(bag)
            if counts.get('/stream', 0) >= 5 and '/latched' in counts:
                break
            msg = AccelStamped()
            msg.header.stamp = conv.to_stamp(0.02 * k)
            msg.header.frame_id = 'map'
            msg.accel.linear.x = float(k)
            stream.publish(msg)
            skipped.publish(String(data='not recorded'))
            sent.append(serialize_message(msg))
            k += 1
            observer.wait_for(lambda m: False, timeout=0.05)     # pace the loop
        else:
            pytest.fail(f'the recorder never listed the topics: {_metadata_counts(bag)}')
        recorder.send_signal(signal.SIGINT)
        output, _ = recorder.communicate(timeout=30)
    finally:
        if recorder.poll() is None:
            recorder.kill()
        observer.close()
    assert recorder.returncode == 0, output.decode(errors='replace')
    messages, types = _read_all(bag)
    assert types == {'/latched': STRING, '/stream': 'geometry_msgs/msg/AccelStamped'}
    assert [m.data for _, m in messages['/latched']] == ['published before the recorder '
                                                         'started']
    with AnyReader([bag]) as reader:
        raw = [data for c, _, data in reader.messages() if c.topic == '/stream']
    assert raw and all(data in sent for data in raw)          # rclpy's bytes, unchanged
    stamps = [t for t, _ in messages['/stream']]
    assert stamps == sorted(stamps) and all(
        t == m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for t, m in messages['/stream'])


# ------------------------------------------------------------------ recorded graph runs
@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    """One dyn run into mcap and one emd run into sqlite3, same scenario."""
    from dot_assign_ros.tools.runner import GraphRun
    root = tmp_path_factory.mktemp('bags')
    runs = {}
    for policy, storage in (('dyn', 'mcap'), ('emd', 'sqlite3')):
        bag = root / f'{policy}_{storage}'
        with hold_domain() as domain:
            run = GraphRun(
                _scenario(), policy, domain_id=domain, bag=bag,
                bag_storage=storage, log_dir=root / f'{policy}_logs')
            result = run.run(timeout=120)
        assert result.status.value == 'succeeded', (result.message, run.log_tail('recorder'))
        assert not unclean_exits(result), result.exit_codes
        runs[policy] = (bag, storage, result)
    return runs


EXPECTED_TYPES = {
    '/clock': CLOCK, '/plan': 'diagnostic_msgs/msg/DiagnosticArray',
    '/sim/status': 'diagnostic_msgs/msg/DiagnosticArray',
    '/sim/active_plan': 'diagnostic_msgs/msg/DiagnosticArray',
    '/sim/summary': 'diagnostic_msgs/msg/DiagnosticArray', '/sim/scenario': STRING,
    '/agent_0/odom': 'nav_msgs/msg/Odometry', '/agent_0/cmd': 'geometry_msgs/msg/AccelStamped',
    '/agent_0/assigned_target': 'diagnostic_msgs/msg/DiagnosticArray',
    '/target_2/odom': 'nav_msgs/msg/Odometry', '/target_2/goal': 'nav_msgs/msg/Odometry',
}


@pytest.mark.parametrize('policy', ['dyn', 'emd'])
def test_bag_holds_every_topic_with_counts_of_the_steps(recorded, policy):
    bag, storage, result = recorded[policy]
    sc = _scenario()
    K = sc.num_steps
    assert bag_io.storage_file(bag)[1] == storage and bag_io.bag_is_complete(bag)
    messages, types = _read_all(bag)
    for topic, msgtype in EXPECTED_TYPES.items():
        assert types.get(topic) == msgtype, topic
    # /clock: every step t_0..t_{K-1} and the end t_K; one command per agent per step;
    # states at every step the world was stepped from.
    assert [t for t, _ in messages['/clock']] == [round(k * sc.control_period * 1e9)
                                                  for k in range(K + 1)]
    for i in range(sc.num_agents):
        assert len(messages[f'/agent_{i}/cmd']) == K
        assert len(messages[f'/agent_{i}/odom']) == K
    for j in range(sc.num_targets):
        assert len(messages[f'/target_{j}/odom']) == K
        assert len(messages[f'/target_{j}/goal']) == 1
    assert len(messages['/sim/status']) == K
    assert len(messages['/sim/summary']) == len(messages['/sim/scenario']) == 1
    plans = result.summary.plans
    assert len(messages['/sim/active_plan']) == len(messages['/plan']) == plans
    # Bag timestamps are the messages' own sim-time stamps (header.stamp).
    for topic in ('/agent_0/odom', '/agent_1/cmd', '/sim/status', '/plan'):
        for timestamp, msg in messages[topic]:
            assert timestamp == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
    # metadata.yaml agrees with the storage.
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    counted = {t['topic_metadata']['name']: t['message_count']
               for t in info['topics_with_message_count']}
    assert counted == {topic: len(v) for topic, v in messages.items()}
    assert info['version'] == 9 and info['storage_identifier'] == storage
    offered = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles']
               for t in info['topics_with_message_count']}
    assert offered['/plan'][0]['durability'] == 'transient_local'
    assert offered['/clock'][0]['durability'] == 'volatile'


def test_foxglove_reader_decodes_every_message(recorded):
    bag, _, _ = recorded['dyn']
    file, storage = bag_io.storage_file(bag)
    assert storage == 'mcap'
    with AnyReader([bag]) as reader:
        expected = reader.message_count
    decoded = {}
    for topic, msg in _foxglove(file):
        decoded.setdefault(topic, []).append(msg)
    assert sum(len(v) for v in decoded.values()) == expected
    clock = [m.clock.sec + 1e-9 * m.clock.nanosec for m in decoded['/clock']]
    assert np.allclose(clock, np.arange(len(clock)) * _scenario().control_period)
    assert decoded['/agent_0/odom'][0].header.frame_id == 'map'
    assert yaml.safe_load(decoded['/sim/scenario'][0].data)['name'] == _scenario().name


@pytest.mark.parametrize('policy', ['dyn', 'emd'])
def test_analysis_equals_the_live_summary(recorded, policy):
    bag, _, result = recorded[policy]
    found = analysis.analyze_bag(bag)
    assert found.complete and found.steps_analyzed == _scenario().num_steps
    assert found.policy == policy and not found.recovered_from
    assert close(found.total_cost, result.total_cost), (found.total_cost, result.total_cost)
    np.testing.assert_allclose(found.final_costs, result.agent_costs, rtol=1e-6)
    assert found.switches == result.switches
    assert found.plans == result.summary.plans
    assert found.captures == len(result.captures)
    assert close(found.assignment_time, result.summary.assignment_time, 1e-9)
    assert close(found.predicted_optimum, result.predicted_optimum, 1e-9)
    assert found.final_assignment == result.final_assignment
    differences = found.live_differences()
    assert differences['total_cost'] <= 1e-6 and differences['agent_costs'] <= 1e-6
    assert np.all(np.diff(found.agent_costs, axis=0) >= 0)
    # Separation recomputed from the recorded odometry: the sim's own (issue 22).
    assert close(found.min_separation, result.summary.min_separation, 1e-12)
    assert found.separation_violations == result.summary.separation_violations
    if policy == 'emd':
        assert found.switches > 0, 'this scenario should make EMD switch'


# What only the live sim knows (its clocks, intake and safety filter counts), not a rule of
# the run a replay re-derives.
_SIM_ONLY = {'wall_time', 'real_time_factor', 'stepping_wall_time', 'steps_per_second',
             'dropped_messages', 'timing', 'late_commands', 'sim_lag_median', 'sim_lag_max',
             'command_age_median', 'command_age_max', 'filtered_commands',
             'infeasible_commands'}


@pytest.mark.parametrize('policy', ['dyn', 'emd'])
def test_the_replayed_run_loop_gives_the_live_summary_bit_for_bit(recorded, policy):
    """A lockstep bag replayed through the core's RunLoop: the sim's own summary, exactly."""
    bag, _, result = recorded[policy]
    found = analysis.analyze_bag(bag)
    live, replayed = result.summary.as_dict(), found.replayed.as_dict()
    assert live['timing'] == 'lockstep'
    # The bag holds no state at t_K (the last published is step K - 1's), so the cost-to-go
    # from the end is not in it: the replay says NaN rather than guess.
    assert math.isnan(replayed.pop('remaining_cost')) and live.pop('remaining_cost') > 0
    assert {k: v for k, v in replayed.items() if k not in _SIM_ONLY} == {
        k: v for k, v in live.items() if k not in _SIM_ONLY}


def _copy_bag(source, target, keep):
    """Copy a bag message by message, keeping those with ``keep(topic, timestamp)``."""
    with AnyReader([Path(source)]) as reader, bag_io.BagWriter(target, 'mcap') as writer:
        for c in reader.connections:
            writer.add_topic(c.topic, c.msgtype, c.ext.offered_qos_profiles, c.msgdef.data,
                             c.digest)
        for c, timestamp, raw in reader.messages():
            if keep(c.topic, timestamp):
                writer.write(c.topic, raw, timestamp)


def test_analysis_solves_commands_missing_from_the_bag(recorded, tmp_path):
    """A command the recorder missed is solved from the next state: same totals."""
    bag, _, result = recorded['emd']
    gaps = tmp_path / 'gaps'
    dropped = {('/agent_0/cmd', 0), ('/agent_1/cmd', 0), ('/agent_2/cmd', 17 * 20_000_000)}
    _copy_bag(bag, gaps, lambda topic, t: (topic, t) not in dropped)
    found = analysis.analyze_bag(gaps)
    assert found.complete and any('3 command(s)' in note for note in found.notes)
    assert close(found.total_cost, result.total_cost), (found.total_cost, result.total_cost)
    np.testing.assert_allclose(found.final_costs, result.agent_costs, rtol=1e-6)
    # No state after the last step: a command missing there cannot be solved for.
    K = _scenario().num_steps
    last = tmp_path / 'no_last'
    _copy_bag(bag, last, lambda topic, t: (topic, t) != ('/agent_1/cmd', (K - 1) * 20_000_000))
    cut = analysis.analyze_bag(last)
    assert not cut.complete and cut.steps_analyzed == K - 1


def test_analysis_without_the_scenario_topic_infers_built_in_models(recorded, tmp_path):
    bag, _, result = recorded['dyn']
    bare = tmp_path / 'bare'
    _copy_bag(bag, bare, lambda topic, t: topic != '/sim/scenario')
    found = analysis.analyze_bag(bare)
    assert found.scenario_source == 'inferred' and found.complete
    assert found.control_period == _scenario().control_period
    assert close(found.total_cost, result.total_cost)


def test_analyze_command_compares_dyn_and_emd(recorded, tmp_path, capsys):
    dyn, emd = recorded['dyn'][0], recorded['emd'][0]
    out = tmp_path / 'figures'
    assert analysis.main([str(dyn), str(emd), '--out', str(out)]) == 0
    table = capsys.readouterr().out
    header = table.splitlines()[0].split()
    assert header == ['Dyn', 'EMD']
    totals = next(line for line in table.splitlines() if line.startswith('total cost'))
    assert f'{recorded["dyn"][2].total_cost:.9g}' in totals
    assert f'{recorded["emd"][2].total_cost:.9g}' in totals
    assert 'excess over Dyn' in table
    for name in ('cumulative_cost.png', 'trajectories_3d.png', 'trajectories_xy.png'):
        assert (out / name).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n', name
    report = json.loads((out / 'analysis.json').read_text())
    assert [r['policy'] for r in report] == ['dyn', 'emd']
    assert report[1]['switches'] == recorded['emd'][2].switches


# ------------------------------------------------------------------ crash safety
def test_killed_and_interrupted_recorders_leave_bags_that_open(tmp_path, domain_id):
    """A real-time run with two recorders: SIGKILL one at t ≈ 1.2 s, SIGINT the other at t ≈ 2 s.

    Both bags open as they are and hold the run up to then.
    """
    from dot_assign_ros.ros import qos
    from dot_assign_ros.tools.runner import GraphRun
    from rosgraph_msgs.msg import Clock

    from ..rosutil import Observer

    class TwoRecorders(GraphRun):
        def _ready_names(self):     # the sim waits for both recorders
            return '[runner, recorder, recorder_b]'

    domain = domain_id
    logs = tmp_path / 'logs'
    killed, interrupted = tmp_path / 'killed', tmp_path / 'interrupted'
    second = [sys.executable, '-m', 'dot_assign_ros.nodes.recorder_node', str(interrupted),
              '--storage', 'sqlite3', '--ros-args', '--params-file', str(logs / 'params.yaml'),
              '-p', 'use_sim_time:=true', '-p', 'ready_name:=recorder_b',
              '-p', 'drain_timeout:=0.5']
    run = TwoRecorders(_scenario(duration=3.0), 'dyn', domain_id=domain, real_time=True,
                       bag=killed, bag_storage='mcap', log_dir=logs,
                       extra_processes=[('recorder_b', second)])
    observer = Observer(domain)
    observer.subscribe(Clock, '/clock', qos.CLOCK)

    def sim_time(messages):
        clock = messages['/clock']
        return clock[-1].clock.sec + 1e-9 * clock[-1].clock.nanosec if clock else 0.0
    try:
        run.start()
        assert observer.wait_for(lambda m: sim_time(m) >= 1.2, timeout=90)
        t_kill = sim_time(observer.messages)
        assert run.kill_process('recorder', signal.SIGKILL) == -signal.SIGKILL
        assert observer.wait_for(lambda m: sim_time(m) >= 2.0, timeout=30)
        t_interrupt = sim_time(observer.messages)
        assert run.kill_process('recorder_b', signal.SIGINT, timeout=30) == 0
        assert run.wait(timeout=90), run.log_tail('sim')
    finally:
        codes = run.stop()
        observer.close()
    assert {k: v for k, v in codes.items() if k != 'recorder'} == dict.fromkeys(
        [k for k in codes if k != 'recorder'], 0), codes
    period = _scenario().control_period

    # SIGKILL: nothing written at exit, but the last checkpoint made the bag complete.
    assert bag_io.bag_is_complete(killed)
    messages, _ = _read_all(killed)
    clock = [t / 1e9 for t, _ in messages['/clock']]
    assert clock == pytest.approx([k * period for k in range(len(clock))])
    # Checkpoints every 0.5 s of wall time = 0.5 s of sim time in real-time mode, plus
    # whatever the recorder trailed the sim by.
    print(f'killed at t = {t_kill:.3f} s; bag ends at t = {clock[-1]:.3f} s')
    assert t_kill - 1.0 <= clock[-1] <= t_kill + 0.1, (clock[-1], t_kill)
    assert '/sim/summary' not in messages
    assert len(_foxglove(bag_io.storage_file(killed)[0])) == sum(map(len, messages.values()))

    # SIGINT: closed cleanly after draining (at most drain_timeout = 0.5 s).
    assert bag_io.bag_is_complete(interrupted)
    messages_b, _ = _read_all(interrupted)
    clock_b = [t / 1e9 for t, _ in messages_b['/clock']]
    assert clock_b == pytest.approx([k * period for k in range(len(clock_b))])
    print(f'interrupted at t = {t_interrupt:.3f} s; bag ends at t = {clock_b[-1]:.3f} s')
    assert t_interrupt - 1.0 <= clock_b[-1] <= t_interrupt + 1.0, (clock_b[-1], t_interrupt)
    info = yaml.safe_load((interrupted / 'metadata.yaml').read_text())
    assert info['rosbag2_bagfile_information']['message_count'] == sum(
        map(len, messages_b.values()))

    # Both analyse up to where they end, and agree where both have data.
    a, b = analysis.analyze_bag(killed), analysis.analyze_bag(interrupted)
    assert not a.complete and not b.complete and a.steps_analyzed < b.steps_analyzed
    assert a.steps_analyzed >= len(clock) - 2
    common = a.steps_analyzed
    np.testing.assert_array_equal(a.agent_costs[:common + 1], b.agent_costs[:common + 1])
    assert math.isfinite(a.total_cost) and a.total_cost > 0

    # Had the kill come while a checkpoint wrote its tail, the file would end torn:
    # analyze_bag then recovers it first and finds the same run.
    torn = tmp_path / 'torn'
    shutil.copytree(killed, torn)
    file, _ = bag_io.storage_file(torn)
    file.write_bytes(file.read_bytes()[:-200])
    c = analysis.analyze_bag(torn)
    assert c.recovered_from == str(torn) and c.steps_analyzed == a.steps_analyzed
    np.testing.assert_array_equal(c.agent_costs[:common + 1], a.agent_costs[:common + 1])
