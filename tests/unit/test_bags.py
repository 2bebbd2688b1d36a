# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""rosbag2 bags without a graph: the crash-safe writer, its recovery, its metadata.

The recorded runs and their analysis: tests/graph/test_bags.py.
"""

from __future__ import annotations

import os
from pathlib import Path
import shutil
import sqlite3
import subprocess
import sys
import tracemalloc

from dot_assign_ros import bag_io
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader, Writer
import yaml


ROOT = Path(__file__).resolve().parents[2]
STRING = 'std_msgs/msg/String'
CLOCK = 'rosgraph_msgs/msg/Clock'


def _read_all(path):
    """{topic: [(bag timestamp, message)]} and {topic: type} of a bag, via AnyReader."""
    messages, types = {}, {}
    with AnyReader([Path(path)]) as reader:
        for connection in reader.connections:
            types[connection.topic] = connection.msgtype
        for connection, timestamp, raw in reader.messages():
            messages.setdefault(connection.topic, []).append(
                (timestamp, reader.deserialize(raw, connection.msgtype)))
    return messages, types


def _foxglove(file):
    """(topic, decoded message) of every message, by Foxglove's reader (mcap + mcap-ros2)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    with open(file, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        return [(channel.topic, msg) for _, channel, _, msg in reader.iter_decoded_messages()]


def _serialize(msgtype, **fields):
    store = bag_io.typestore()
    return store.serialize_cdr(store.types[msgtype](**fields), msgtype)


def _clock(k: int) -> bytes:
    store = bag_io.typestore()
    stamp = store.types['builtin_interfaces/msg/Time'](sec=k // 100, nanosec=(k % 100) * 10**7)
    return _serialize(CLOCK, clock=stamp)


# ------------------------------------------------------------------ the writer, no ROS
def test_analysis_and_bag_io_import_no_rclpy():
    code = ('import sys; import dot_assign_ros.tools.analysis, dot_assign_ros.bag_io; '
            'assert not [m for m in sys.modules if m.split(".")[0] == "rclpy"]')
    done = subprocess.run([sys.executable, '-c', code], cwd=ROOT, capture_output=True,
                          text=True, env=dict(os.environ, PYTHONPATH=str(ROOT)), timeout=120)
    assert done.returncode == 0, done.stderr


def test_message_stamps_come_from_the_cdr():
    assert bag_io.message_stamp_ns(CLOCK, _clock(1234)) == 12_340_000_000
    assert bag_io.stamp_field('nav_msgs/msg/Odometry')
    assert bag_io.stamp_field('diagnostic_msgs/msg/DiagnosticArray')
    assert not bag_io.stamp_field(STRING)
    assert bag_io.message_stamp_ns(STRING, _serialize(STRING, data='x' * 40)) is None


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_metadata_is_what_rosbags_writes(tmp_path, storage):
    """Checkpoints write metadata.yaml themselves (fast); it must equal Writer.close's."""
    qos = [bag_io.qos_from_rmw(1, 1, 1, 1, 2**63 - 1, 2**63 - 1, 1, 2**63 - 1)]
    ours = bag_io.BagWriter(tmp_path / 'ours', storage)
    ours.add_topic('/clock', CLOCK, qos)
    theirs = Writer(tmp_path / 'theirs', version=9, storage_plugin=bag_io.STORAGES[storage])
    theirs.open()
    connection = theirs.add_connection('/clock', CLOCK, typestore=bag_io.typestore(),
                                       offered_qos_profiles=qos)
    for k in (3, 7, 5):
        ours.write('/clock', _clock(k), k * 10**7)
        theirs.write(connection, k * 10**7, _clock(k))
    ours.close()
    theirs.close()

    def load(name):
        info = yaml.safe_load((tmp_path / name / 'metadata.yaml').read_text())[
            'rosbag2_bagfile_information']
        info['relative_file_paths'] = info['files'][0]['path'] = None
        return info
    ours_info, theirs_info = load('ours'), load('theirs')
    # The one difference: ros_distro says what rosbag2 on Jazzy writes, not 'rosbags'.
    assert (ours_info.pop('ros_distro'), theirs_info.pop('ros_distro')) == ('jazzy', 'rosbags')
    assert ours_info == theirs_info
    with Reader(tmp_path / 'ours') as reader:
        assert reader.ros_distro == 'jazzy'
    if storage == 'sqlite3':
        with sqlite3.connect(bag_io.storage_file(tmp_path / 'ours')[0]) as conn:
            assert conn.execute('SELECT ros_distro FROM schema').fetchall() == [('jazzy',)]


_KILLED_WRITER = """
import os, sys
from dot_assign_ros import bag_io
store = bag_io.typestore()
Clock, Time = store.types['rosgraph_msgs/msg/Clock'], store.types['builtin_interfaces/msg/Time']
text = store.serialize_cdr(store.types['std_msgs/msg/String'](data='x' * 2000),
                           'std_msgs/msg/String')
writer = bag_io.BagWriter(sys.argv[1], sys.argv[2])
writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
writer.add_topic('/text', 'std_msgs/msg/String')
for k in range(1000):
    clock = Clock(clock=Time(sec=k // 100, nanosec=(k % 100) * 10**7))
    writer.write('/clock', store.serialize_cdr(clock, 'rosgraph_msgs/msg/Clock'), k * 10**7)
    writer.write('/text', text, k * 10**7)
    if k % 100 == 99:
        writer.checkpoint()
    if k == 549:
        os._exit(9)      # like SIGKILL: no close, no atexit, no flush
"""


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_killed_writer_leaves_a_bag_that_opens(tmp_path, storage):
    bag = tmp_path / 'bag'
    done = subprocess.run([sys.executable, '-c', _KILLED_WRITER, str(bag), storage],
                          cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)), timeout=120)
    assert done.returncode == 9
    messages, _ = _read_all(bag)          # opens as is: no recovery step
    # Everything up to the last checkpoint (after k = 499), nothing of the lost 50 steps.
    assert len(messages['/clock']) == len(messages['/text']) == 500
    assert [t for t, _ in messages['/clock']] == [k * 10**7 for k in range(500)]
    if storage == 'mcap':
        assert len(_foxglove(bag_io.storage_file(bag)[0])) == 1000
    recovered = bag_io.recover_bag(bag, tmp_path / 'recovered')
    assert bag_io.bag_is_complete(recovered)
    again, _ = _read_all(recovered)
    assert {k: len(v) for k, v in again.items()} == {'/clock': 500, '/text': 500}


def test_torn_mcap_tail_is_recovered(tmp_path):
    """A kill while a checkpoint writes its tail leaves no footer.

    recover_bag reads every complete chunk, whatever byte the file ends at.
    """
    bag = tmp_path / 'bag'
    with bag_io.BagWriter(bag, 'mcap') as writer:
        writer.add_topic('/clock', CLOCK)
        for k in range(300):
            writer.write('/clock', _clock(k), k * 10**7)
            if k % 50 == 49:
                writer.checkpoint()
    file, _ = bag_io.storage_file(bag)
    data = file.read_bytes()
    previous = 0
    for cut in list(range(len(data) // 3, len(data), max(1, len(data) // 40))) + [len(data) - 1]:
        torn = tmp_path / f'torn_{cut}'
        torn.mkdir()
        (torn / file.name).write_bytes(data[:cut])
        shutil.copy(bag / 'metadata.yaml', torn / 'metadata.yaml')
        assert not bag_io.bag_is_complete(torn)
        out = bag_io.recover_bag(torn, tmp_path / f'out_{cut}')
        count = len(_read_all(out)[0].get('/clock', []))
        assert previous <= count <= 300 and count % 50 == 0
        previous = count
    assert previous == 300          # cut inside the final summary: every chunk survives


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_writer_memory_stays_bounded(tmp_path, storage):
    """31 MiB through the writer: Python memory stays near one chunk, not the bag."""
    blob = _serialize(STRING, data='y' * 16_000)
    writer = bag_io.BagWriter(tmp_path / 'bag', storage)
    writer.add_topic('/big', STRING)
    tracemalloc.start()
    try:
        for k in range(2048):
            writer.write('/big', blob, k * 10**6)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    writer.close()
    assert writer.stats.bytes > 30 * 2**20
    assert peak < 4 * bag_io.CHUNK_BYTES, peak
    assert writer.stats.checkpoints >= 32
