#!/usr/bin/env python3
# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""What taking a command with its publisher's GID costs, per message.

    python benchmarks/bench_attributed.py [--messages 3000] [--executor events]
        [--mode decoded|attributed|both]

One process, two nodes (``/agent_0/controller`` publishing AccelStamped on
``/agent_0/cmd``, ``/sim`` subscribing), a private domain. Each message is
published and spun until its callback ran, one at a time (as lockstep does), for

* ``subscribe_decoded``: an rclpy raw subscription, decoded with rosbags (before);
* ``subscribe_attributed`` + ``PublisherGate.verdict``: the Waitable that takes
  the message through rcl with its rmw message info (now).

Prints µs per message (publish → callback, best of 3 rounds).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import sys
import time

HERE = Path(__file__).resolve().parent
if str(HERE.parent) not in sys.path:
    sys.path.insert(0, str(HERE.parent))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--messages', type=int, default=3000)
    parser.add_argument('--executor', default='events', choices=('events', 'single'))
    parser.add_argument('--mode', default='both', choices=('decoded', 'attributed', 'both'))
    parser.add_argument('--domain-id', type=int,
                        default=int(os.environ.get('BENCH_DOMAIN', '88')))
    args = parser.parse_args(argv)

    from geometry_msgs.msg import AccelStamped
    import rclpy
    from rclpy.node import Node

    from dot_assign_ros.ros import qos
    from dot_assign_ros.ros.channels import subscribe_decoded
    from dot_assign_ros.ros.executors import make_executor
    from dot_assign_ros.ros.gated_intake import PublisherGate
    from dot_assign_ros.ros.publisher_identity import subscribe_attributed

    if args.mode == 'both':
        import subprocess
        for mode in ('decoded', 'attributed'):
            subprocess.run([sys.executable, __file__, '--mode', mode, '--messages',
                            str(args.messages), '--executor', args.executor, '--domain-id',
                            str(args.domain_id)], check=True)
        return 0

    rclpy.init(domain_id=args.domain_id)
    sim = Node('sim')
    controller = Node('controller', namespace='/agent_0')
    publisher = controller.create_publisher(AccelStamped, '/agent_0/cmd', qos.COMMAND)
    gate = PublisherGate(sim, '/agent_0/cmd', '/agent_0/controller')
    received = []
    if args.mode == 'decoded':
        subscribe_decoded(sim, AccelStamped, '/agent_0/cmd', received.append, qos.COMMAND)
    else:
        gate = PublisherGate(sim, '/agent_0/cmd', '/agent_0/controller')
        subscribe_attributed(sim, AccelStamped, '/agent_0/cmd',
                             lambda msg, gid: received.append(gate.verdict(gid)),
                             qos.COMMAND)
    executor = make_executor(args.executor)
    executor.add_node(sim)
    executor.add_node(controller)
    deadline = time.monotonic() + 20.0
    while publisher.get_subscription_count() < 1 and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    msg = AccelStamped()
    msg.header.frame_id = 'map'

    def one_round() -> float:
        received.clear()
        start = time.perf_counter()
        for k in range(args.messages):
            publisher.publish(msg)
            while len(received) < k + 1:
                executor.spin_once(timeout_sec=1.0)
        return (time.perf_counter() - start) / args.messages

    one_round()
    best = min(one_round() for _ in range(3))
    if args.mode == 'attributed':
        assert all(v is True for v in received), 'the gate refused its own publisher'
    executor.shutdown()
    sim.destroy_node()
    controller.destroy_node()
    rclpy.shutdown()
    print(f'{args.mode:>10}: {1e6 * best:.1f} µs per message, publish to callback '
          f'({args.executor} executor)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
