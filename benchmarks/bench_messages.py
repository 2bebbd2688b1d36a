#!/usr/bin/env python3
# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Per-message costs in Python: building, filling, converting and decoding messages.

    python benchmarks/bench_messages.py [--repeats 5000]

What one lockstep step pays per message, measured in one process (no ROS
context needed except for the publish case, which uses a private domain):

* building an empty ``nav_msgs/Odometry`` / ``geometry_msgs/AccelStamped``;
* ``msg_conversions.state_to_odometry`` / ``command_to_msg`` into a new message
  and refilling one (``out=``), as the simulator and controllers do;
* converting received CDR bytes to a message: rclpy
  (``rclpy.serialization.deserialize_message``, what a normal subscription
  does) against rosbags' decoder (what the controllers' raw state
  subscriptions use), for Odometry, the quadcopter's 12-value JointState and
  AccelStamped, on the bytes a raw subscription in this process received;
* ``odometry_to_state`` on an rclpy message and on a rosbags one;
* one ``Publisher.publish`` of an Odometry with one subscriber in the process.

Prints a markdown table (µs per call, best of 3 rounds) and writes
``benchmarks/results/messages.json``.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import sys
import time

HERE = Path(__file__).resolve().parent
if str(HERE.parent) not in sys.path:
    sys.path.insert(0, str(HERE.parent))


def per_call_us(function, repeats: int) -> float:
    """Best of 3 rounds of ``repeats`` calls, in µs per call."""
    function()
    best = float('inf')
    for _ in range(3):
        start = time.perf_counter()
        for _ in range(repeats):
            function()
        best = min(best, (time.perf_counter() - start) / repeats)
    return best * 1e6


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeats', type=int, default=5000)
    parser.add_argument('--domain-id', type=int,
                        default=int(os.environ.get('BENCH_DOMAIN', '87')))
    parser.add_argument('--out', default=str(HERE / 'results' / 'messages.json'))
    args = parser.parse_args(argv)

    from geometry_msgs.msg import AccelStamped
    from nav_msgs.msg import Odometry
    import numpy as np
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    from dot_assign_ros import msg_conversions as conv
    from dot_assign_ros.bag_io import typestore
    from dot_assign_ros.core.models import get_model

    model = get_model('double_integrator')
    state = np.array([12.5, -3.0, 400.0, 1500.0, -20.0, 3.5])
    u = np.array([0.5, -1.0, 2.0])
    odometry = conv.state_to_odometry(state, model, 1.24, 'map', 'agent_0/base_link')
    command = conv.command_to_msg(u, model, 1.24, 'agent_0/base_link')
    joint_state = conv.state_to_joint_state(np.linspace(-3.0, 3.0, 12),
                                            get_model('quadcopter'), 1.24, 'map')
    store = typestore()
    types = {'Odometry': (Odometry, 'nav_msgs/msg/Odometry', odometry),
             'JointState': (JointState, 'sensor_msgs/msg/JointState', joint_state),
             'AccelStamped': (AccelStamped, 'geometry_msgs/msg/AccelStamped', command)}

    os.environ['ROS_DOMAIN_ID'] = str(args.domain_id)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    import rclpy
    from dot_assign_ros.ros import qos
    rows = []
    cdr = {}
    rclpy.init()
    try:
        node = rclpy.create_node('bench_messages')
        for name, (msg_type, _, msg) in types.items():
            publisher = node.create_publisher(msg_type, f'/bench/{name}', qos.STATE)
            node.create_subscription(msg_type, f'/bench/{name}',
                                     lambda data, name=name: cdr.setdefault(name, data),
                                     qos.STATE_IN, raw=True)
            deadline = time.monotonic() + 10.0
            while name not in cdr and time.monotonic() < deadline:
                if publisher.get_subscription_count():
                    publisher.publish(msg)
                rclpy.spin_once(node, timeout_sec=0.05)
            if name not in cdr:
                raise RuntimeError(f'no {name} came back on /bench/{name} within 10 s')
            if name == 'Odometry':
                rows.append(dict(case='Publisher.publish(Odometry), 1 subscriber',
                                 us=per_call_us(lambda: publisher.publish(msg), args.repeats)))
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
    decoded = store.deserialize_cdr(cdr['Odometry'], 'nav_msgs/msg/Odometry')

    cases = [
        ('Odometry() (empty)', Odometry),
        ('AccelStamped() (empty)', AccelStamped),
        ('state_to_odometry, new message',
         lambda: conv.state_to_odometry(state, model, 1.24, 'map', 'agent_0/base_link')),
        ('state_to_odometry, out= (refill)',
         lambda: conv.state_to_odometry(state, model, 1.24, 'map', 'agent_0/base_link',
                                        out=odometry)),
        ('command_to_msg, new message',
         lambda: conv.command_to_msg(u, model, 1.24, 'agent_0/base_link')),
        ('command_to_msg, out= (refill)',
         lambda: conv.command_to_msg(u, model, 1.24, 'agent_0/base_link', out=command)),
    ]
    for name, (msg_type, typename, _) in types.items():
        data = cdr[name]
        cases.append((f'{name} from CDR, rclpy',
                      lambda data=data, msg_type=msg_type: deserialize_message(data,
                                                                               msg_type)))
        cases.append((f'{name} from CDR, rosbags',
                      lambda data=data, typename=typename: store.deserialize_cdr(data,
                                                                                 typename)))
    cases += [
        ('odometry_to_state, rclpy message', lambda: conv.odometry_to_state(odometry, model)),
        ('odometry_to_state, rosbags message', lambda: conv.odometry_to_state(decoded, model)),
    ]
    rows += [dict(case=name, us=per_call_us(function, args.repeats)) for name, function in cases]

    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(dict(repeats=args.repeats, rows=rows), indent=2))
    print('| per message | µs |\n|---|---|')
    for row in rows:
        print(f'| {row["case"]} | {row["us"]:.1f} |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
