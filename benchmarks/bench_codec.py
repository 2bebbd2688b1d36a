#!/usr/bin/env python3
# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The fixed-layout codec (``msg_codec``) against rclpy and rosbags, per message.

    python benchmarks/bench_codec.py [--repeats 5000] [--rounds 9] [--only MESSAGE ...]

For the double integrator's Odometry (position and velocity patched) and the quadcopter's
12-value JointState, in one process (no ROS context):

* **encode**: a state vector (numpy) and a stamp to the bytes a publisher sends.
  Codec: ``Encoder.encode`` on numpy slices, and on ``.tolist()`` values; rclpy:
  ``msg_conversions.state_to_odometry`` / ``state_to_joint_state`` into a reused message and
  ``rclpy.serialization.serialize_message`` (what ``publish`` of a message serializes).
* **decode**: received bytes to fields, and to the state vector. Codec: ``Layout.decode``
  (+ the state); rclpy: ``deserialize_message`` (+ ``odometry_to_state`` /
  ``joint_state_to_state``); rosbags: ``deserialize_cdr`` (what the controllers use today) (+
  the same conversion).
* **the sim's command intake**: one agent's received command (the double integrator's
  AccelStamped, the quadcopter's WrenchStamped) to its input and step. Codec: what sim_node
  does now, ``ros.channels.CommandChannel.to_command`` on the bytes (the fixed-layout reader,
  ``msg_conversions.command_fields_to_command``, the frame check) + ``stamp_to_step``;
  rosbags: what it did before, ``deserialize_cdr`` + ``msg_to_command`` + the frame check +
  ``stamp_to_step`` (``CommandChannel.to_command`` on the message); rclpy:
  ``deserialize_message`` + the same.

The rounds are interleaved (round r of every case, then round r + 1), so on a shared
machine every case sees the same load. Prints a markdown table of µs per call, the process
CPU time (``time.process_time``, which a busy machine inflates least) and the wall time
(median and best of ``--rounds`` rounds of ``--repeats`` calls), and writes
``benchmarks/results/codec.json``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
from pathlib import Path
import statistics
import sys
import time

HERE = Path(__file__).resolve().parent
if str(HERE.parent) not in sys.path:
    sys.path.insert(0, str(HERE.parent))


def per_call_us(function, repeats: int) -> tuple:
    """(wall, CPU) µs per call of one round of ``repeats`` calls."""
    start, cpu = time.perf_counter(), time.process_time()
    for _ in range(repeats):
        function()
    return ((time.perf_counter() - start) / repeats * 1e6,
            (time.process_time() - cpu) / repeats * 1e6)


def cases():
    """(message, operation, implementation, function) for every timed case."""
    import numpy as np
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState

    from dot_assign_ros import msg_codec
    from dot_assign_ros import msg_conversions as conv
    from dot_assign_ros.bag_io import typestore
    from dot_assign_ros.core.models import get_model

    store = typestore()
    t, stamp = 1.24, (1, 240_000_000)
    di, quad = get_model('double_integrator'), get_model('quadcopter')
    x = np.array([12.5, -3.0, 400.0, 1500.0, -20.0, 3.5])
    q = np.linspace(-3.0, 3.0, 12)

    odometry = msg_codec.layout('nav_msgs/msg/Odometry')
    odo_encoder = odometry.encoder(('position', 'linear'), frame_id='map',
                                   child_frame_id='agent_0/base_link')
    odo_msg = conv.state_to_odometry(x, di, t, 'map', 'agent_0/base_link')
    odo_bytes = odo_encoder.encode(stamp, x[:3], x[3:])
    assert deserialize_message(odo_bytes, Odometry) == odo_msg

    joint = msg_codec.layout('sensor_msgs/msg/JointState')
    js_encoder = joint.encoder(('position',), frame_id='map', name=quad.state_names,
                               position=np.zeros(12))
    js_msg = conv.state_to_joint_state(q, quad, t, 'map')
    js_bytes = js_encoder.encode(stamp, q)
    assert deserialize_message(js_bytes, JointState) == js_msg
    names = tuple(quad.state_names)
    odo_reader = odometry.reader(('position', 'linear'), frame_id='map',
                                 child_frame_id='agent_0/base_link')
    js_reader = joint.reader(('position',), frame_id='map', name=quad.state_names,
                             position=np.zeros(12))

    def codec_odometry_state(data):
        fields = odometry.decode(data)
        return np.concatenate([fields['position'], fields['linear']])

    def codec_odometry_reader_state(data):
        fields = odo_reader.read(data)
        return np.concatenate([fields['position'], fields['linear']])

    def codec_joint_state(data, read=joint.decode):
        fields = read(data)
        if fields['name'] != names or any(fields[key].size for key in ('velocity', 'effort')
                                          if key in fields):
            raise ValueError('not this model')
        return fields['position'].copy()

    odo_type, js_type = 'nav_msgs/msg/Odometry', 'sensor_msgs/msg/JointState'
    return command_cases(store, t) + [
        ('Odometry', 'encode', 'codec (numpy slices)',
         lambda: odo_encoder.encode(stamp, x[:3], x[3:])),
        ('Odometry', 'encode', 'codec (.tolist())',
         lambda: odo_encoder.encode(stamp, x[:3].tolist(), x[3:].tolist())),
        ('Odometry', 'encode', 'rclpy: state_to_odometry(out=) + serialize_message',
         lambda: serialize_message(conv.state_to_odometry(x, di, t, 'map', 'agent_0/base_link',
                                                          out=odo_msg))),
        ('Odometry', 'decode', 'codec: Layout.decode', lambda: odometry.decode(odo_bytes)),
        ('Odometry', 'decode', 'codec: Reader.read (position, linear)',
         lambda: odo_reader.read(odo_bytes)),
        ('Odometry', 'decode', 'rclpy: deserialize_message',
         lambda: deserialize_message(odo_bytes, Odometry)),
        ('Odometry', 'decode', 'rosbags: deserialize_cdr',
         lambda: store.deserialize_cdr(odo_bytes, odo_type)),
        ('Odometry', 'decode to state', 'codec', lambda: codec_odometry_state(odo_bytes)),
        ('Odometry', 'decode to state', 'codec Reader',
         lambda: codec_odometry_reader_state(odo_bytes)),
        ('Odometry', 'decode to state', 'rclpy + odometry_to_state',
         lambda: conv.odometry_to_state(deserialize_message(odo_bytes, Odometry), di)),
        ('Odometry', 'decode to state', 'rosbags + odometry_to_state',
         lambda: conv.odometry_to_state(store.deserialize_cdr(odo_bytes, odo_type), di)),
        ('JointState', 'encode', 'codec (numpy)', lambda: js_encoder.encode(stamp, q)),
        ('JointState', 'encode', 'codec (.tolist())',
         lambda: js_encoder.encode(stamp, q.tolist())),
        ('JointState', 'encode', 'rclpy: state_to_joint_state(out=) + serialize_message',
         lambda: serialize_message(conv.state_to_joint_state(q, quad, t, 'map', out=js_msg))),
        ('JointState', 'decode', 'codec: Layout.decode', lambda: joint.decode(js_bytes)),
        ('JointState', 'decode', 'codec: Reader.read', lambda: js_reader.read(js_bytes)),
        ('JointState', 'decode', 'rclpy: deserialize_message',
         lambda: deserialize_message(js_bytes, JointState)),
        ('JointState', 'decode', 'rosbags: deserialize_cdr',
         lambda: store.deserialize_cdr(js_bytes, js_type)),
        ('JointState', 'decode to state', 'codec', lambda: codec_joint_state(js_bytes)),
        ('JointState', 'decode to state', 'codec Reader',
         lambda: codec_joint_state(js_bytes, js_reader.read)),
        ('JointState', 'decode to state', 'rclpy + joint_state_to_state',
         lambda: conv.joint_state_to_state(deserialize_message(js_bytes, JointState), quad)),
        ('JointState', 'decode to state', 'rosbags + joint_state_to_state',
         lambda: conv.joint_state_to_state(store.deserialize_cdr(js_bytes, js_type), quad)),
    ]


def command_cases(store, t: float) -> list:
    """The sim's intake of one command, for each command type it takes."""
    import numpy as np
    from geometry_msgs.msg import AccelStamped, WrenchStamped
    from rclpy.serialization import deserialize_message

    from dot_assign_ros import msg_codec
    from dot_assign_ros import msg_conversions as conv
    from dot_assign_ros.core.models import get_model
    from dot_assign_ros.ros.channels import (COMMAND_INTAKE_FIELDS, CommandChannel,
                                             CommandEncoder)

    period = 0.02
    cases = []
    for model_name, kind, u in (('double_integrator', AccelStamped, [0.5, -1.25, 3.0]),
                                ('quadcopter', WrenchStamped, [9.81, 0.01, -0.02, 0.003])):
        model = get_model(model_name)
        channel = CommandChannel(model, 'agent_0')
        data = CommandEncoder(model).encode(np.array(u), t, channel.frame)
        type_name = conv.ros_type_name(kind)
        assert deserialize_message(data, kind) == conv.command_to_msg(u, model, t,
                                                                      channel.frame)

        def codec(data=data, channel=channel):
            u, stamp = channel.to_command(data)
            return u, conv.stamp_to_step(stamp, period)

        def decoded(decode, channel=channel):
            u, stamp = channel.to_command(decode())
            return u, conv.stamp_to_step(stamp, period)
        assert codec()[0].tobytes() == np.array(u).tobytes() and codec()[1] == 62
        cases += [
            (kind.__name__, 'sim intake', 'codec: CommandChannel.to_command + stamp_to_step',
             codec),
            (kind.__name__, 'sim intake', 'codec: Reader.read alone',
             lambda data=data, read=msg_codec.layout(type_name).reader(
                 COMMAND_INTAKE_FIELDS[type_name], frame_id=channel.frame).read: read(data)),
            (kind.__name__, 'sim intake',
             'rosbags: deserialize_cdr + msg_to_command + frame + stamp_to_step',
             lambda data=data, name=type_name, f=decoded: f(
                 lambda: store.deserialize_cdr(data, name))),
            (kind.__name__, 'sim intake', 'rosbags: deserialize_cdr alone',
             lambda data=data, name=type_name: store.deserialize_cdr(data, name)),
            (kind.__name__, 'sim intake',
             'rclpy: deserialize_message + msg_to_command + frame + stamp_to_step',
             lambda data=data, kind=kind, f=decoded: f(
                 lambda: deserialize_message(data, kind))),
        ]
    return cases


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeats', type=int, default=5000)
    parser.add_argument('--rounds', type=int, default=9)
    parser.add_argument('--only', nargs='+', metavar='MESSAGE',
                        help='time only these messages (Odometry JointState AccelStamped '
                             'WrenchStamped)')
    parser.add_argument('--out', default=str(HERE / 'results' / 'codec.json'))
    args = parser.parse_args(argv)
    timed = [case for case in cases() if not args.only or case[0] in args.only]
    for _, _, _, function in timed:
        function()                                   # warm up
    walls, cpus = [[] for _ in timed], [[] for _ in timed]
    for _ in range(args.rounds):                     # interleaved: every case sees the load
        for k, (_, _, _, function) in enumerate(timed):
            wall, cpu = per_call_us(function, args.repeats)
            walls[k].append(wall)
            cpus[k].append(cpu)
    rows = []
    print('| message | operation | implementation | CPU µs/call median | wall median | '
          'wall best |')
    print('|---|---|---|---|---|---|')
    for (message, operation, name, _), wall, cpu in zip(timed, walls, cpus):
        rows.append(dict(message=message, operation=operation, implementation=name,
                         cpu_median_us=statistics.median(cpu),
                         wall_median_us=statistics.median(wall), wall_best_us=min(wall)))
        print(f'| {message} | {operation} | {name} | {statistics.median(cpu):.2f} | '
              f'{statistics.median(wall):.2f} | {min(wall):.2f} |')
    niced = ['nice', '-n', str(os.nice(0))] if os.nice(0) else []
    record = dict(date=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds'),
                  command=' '.join([*niced, 'python', *sys.argv]), repeats=args.repeats,
                  rounds=args.rounds, loadavg=os.getloadavg(), rows=rows)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(record, indent=2))
    print(f'load average {record["loadavg"]}; wrote {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
