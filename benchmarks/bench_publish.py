#!/usr/bin/env python3
# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Publishing one state through a real publisher: rclpy messages against the codec's bytes.

    python benchmarks/bench_publish.py [--domain-id 97] [--repeats 5000] [--rounds 7]

A publisher of ``nav_msgs/Odometry`` with the sim's QoS (``topics.ODOM.profile``), matched by a
raw subscriber in another process that spins (so every sample is delivered over Fast DDS, as in
the graph). Per message, for the double integrator's state (6 values), a new stamp every 200
messages (a 100v100 step stamps its 200 states with one time):

* **rclpy message**: ``msg_conversions.state_to_odometry(..., out=msg)`` into one reused
  message and ``publish(msg)`` (rclpy serializes it): what ``sim_outputs`` did before.
* **codec bytes**: ``StateEncoder.encode`` (``ros.channels``: the state checked, the stamp,
  the fixed-layout encoder) and ``publish(bytes)``: what ``sim_outputs`` does now.
* the same two without the conversion (a ready message / ready bytes published), to show
  where the time goes.

And the intake of one received Odometry (no ROS graph needed): ``StateChannel.to_state`` on
the bytes (the codec's reader, what the controllers and the assignment node do now) against
rosbags' ``deserialize_cdr`` + ``to_state`` (what they did before).

The rounds are interleaved, so every case sees the same load. Prints a markdown table of µs
per message (process CPU time and wall time, median and best of ``--rounds`` rounds of
``--repeats`` messages) and writes ``benchmarks/results/publish.json``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
from pathlib import Path
import statistics
import subprocess
import sys
import time

HERE = Path(__file__).resolve().parent
if str(HERE.parent) not in sys.path:
    sys.path.insert(0, str(HERE.parent))

TOPIC = '/bench_publish/agent_0/odom'
LISTENER = f"""
import rclpy
from nav_msgs.msg import Odometry
from dot_assign_ros.ros import qos
rclpy.init()
node = rclpy.create_node('bench_publish_listener')
count = [0]
node.create_subscription(Odometry, {TOPIC!r}, lambda d: count.__setitem__(0, count[0] + 1),
                         qos.STATE_IN, raw=True)
print('ready', flush=True)
try:
    rclpy.spin(node)
except Exception:
    pass
"""


def per_message_us(function, repeats: int) -> tuple:
    """(wall, CPU) µs per call of one round of ``repeats`` calls."""
    start, cpu = time.perf_counter(), time.process_time()
    for k in range(repeats):
        function(k)
    return ((time.perf_counter() - start) / repeats * 1e6,
            (time.process_time() - cpu) / repeats * 1e6)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--domain-id', type=int,
                        default=int(os.environ.get('ROS_DOMAIN_ID', '97')))
    parser.add_argument('--repeats', type=int, default=5000)
    parser.add_argument('--rounds', type=int, default=7)
    parser.add_argument('--out', default=str(HERE / 'results' / 'publish.json'))
    args = parser.parse_args(argv)
    os.environ['ROS_DOMAIN_ID'] = str(args.domain_id)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

    import numpy as np
    from nav_msgs.msg import Odometry
    import rclpy

    from dot_assign_ros import msg_conversions as conv
    from dot_assign_ros.core.models import get_model
    from dot_assign_ros.ros import topics
    from dot_assign_ros.ros.channels import StateChannel, StateEncoder

    listener = subprocess.Popen([sys.executable, '-c', LISTENER], stdout=subprocess.PIPE,
                                text=True, env=os.environ)
    rclpy.init()
    try:
        assert listener.stdout.readline().strip() == 'ready'
        node = rclpy.create_node('bench_publish')
        publisher = node.create_publisher(Odometry, TOPIC, topics.ODOM.profile)
        deadline = time.monotonic() + 60
        while publisher.get_subscription_count() == 0:
            if time.monotonic() > deadline:
                raise RuntimeError('the listener never matched')
            time.sleep(0.05)
        model = get_model('double_integrator')
        channel = StateChannel(model)
        encoder = StateEncoder('agent_0', channel, 'map')
        x = np.array([12.5, -3.0, 400.0, 1500.0, -20.0, 3.5])
        msg = Odometry()
        ready_msg = conv.state_to_odometry(x, model, 1.24, 'map', 'agent_0/base_link')
        ready_bytes = encoder.encode(x, 1.24)[0]

        # A new stamp every 200 messages: a 100v100 step stamps its 200 states with one time.
        def rclpy_message(k):
            publisher.publish(conv.state_to_odometry(x, model, (k // 200) * 0.02, 'map',
                                                     'agent_0/base_link', out=msg))

        def codec_bytes(k):
            publisher.publish(encoder.encode(x, (k // 200) * 0.02)[0])

        from dot_assign_ros.bag_io import typestore
        store = typestore()
        child, odometry = 'agent_0/base_link', 'nav_msgs/msg/Odometry'
        cases = [
            ('publish: rclpy message: state_to_odometry(out=) + publish(msg)', rclpy_message),
            ('publish: codec bytes: StateEncoder.encode + publish(bytes)', codec_bytes),
            ('publish: publish(msg) of a ready message', lambda k: publisher.publish(ready_msg)),
            ('publish: publish(bytes) of ready bytes', lambda k: publisher.publish(ready_bytes)),
            ('intake: rosbags deserialize_cdr + to_state (before)',
             lambda k: channel.to_state(store.deserialize_cdr(ready_bytes, odometry), 'map',
                                        child)),
            ('intake: to_state(bytes), the codec reader (now)',
             lambda k: channel.to_state(ready_bytes, 'map', child)),
        ]
        for _, function in cases:
            per_message_us(function, 200)                 # warm up
        walls, cpus = [[] for _ in cases], [[] for _ in cases]
        for _ in range(args.rounds):
            for k, (_, function) in enumerate(cases):
                wall, cpu = per_message_us(function, args.repeats)
                walls[k].append(wall)
                cpus[k].append(cpu)
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
        listener.terminate()
        listener.wait(10)
    rows = []
    print('| Odometry (double integrator), one message | CPU µs median | wall median | '
          'wall best |')
    print('|---|---|---|---|')
    for (name, _), wall, cpu in zip(cases, walls, cpus):
        rows.append(dict(case=name, cpu_median_us=statistics.median(cpu),
                         wall_median_us=statistics.median(wall), wall_best_us=min(wall)))
        print(f'| {name} | {statistics.median(cpu):.2f} | {statistics.median(wall):.2f} | '
              f'{min(wall):.2f} |')
    record = dict(date=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds'),
                  command=' '.join(['python', *sys.argv]), repeats=args.repeats,
                  rounds=args.rounds, loadavg=os.getloadavg(), rows=rows)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(record, indent=2))
    print(f'load average {record["loadavg"]}; wrote {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
