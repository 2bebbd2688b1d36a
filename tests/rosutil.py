# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Test helpers: a real rclpy observer node in its own context, waiting with deadlines."""

from __future__ import annotations

import threading
import time

from dot_assign_ros.ros.background_node import BackgroundNode


def close(a, b, rel=1e-6):
    """|a − b| within ``rel`` of the larger magnitude."""
    return abs(a - b) <= rel * max(abs(a), abs(b), 1e-300)


def diagnostic_counter(messages, node: str, key: str) -> int:
    """The largest value of ``key`` that ``node`` reported on /diagnostics in ``messages``."""
    best = 0
    for msg in list(messages.get('/diagnostics', [])):
        for status in msg.status:
            if status.name == node:
                for kv in status.values:
                    if kv.key == key:
                        best = max(best, int(kv.value))
    return best


class Observer(BackgroundNode):
    """Subscribes to topics on ``domain_id`` and keeps every message, by topic.

    Spins in a background thread with its own ``rclpy.Context``; use
    :meth:`wait_for` to block on a condition with a deadline. ``report_ready(name)``
    (:meth:`BackgroundNode.report_ready`, after subscribing) makes a run started with
    ``GraphRun(..., ready_names=[name])`` publish its first step only once this observer
    listens, so no message of the run is missed.
    """

    def __init__(self, domain_id: int, name: str = 'observer'):
        super().__init__(domain_id, name)
        self.messages: dict = {}
        self._condition = threading.Condition()
        self.start()

    def subscribe(self, msg_type, topic: str, qos):
        self.messages.setdefault(topic, [])

        def keep(msg, topic=topic):
            with self._condition:
                self.messages[topic].append(msg)
                self._condition.notify_all()
        self.node.create_subscription(msg_type, topic, keep, qos)

    def publisher(self, msg_type, topic: str, qos):
        return self.node.create_publisher(msg_type, topic, qos)

    def wait_for(self, predicate, timeout: float) -> bool:
        """Wait until ``predicate(messages)`` is true; False at the deadline."""
        deadline = time.monotonic() + timeout
        with self._condition:
            while not predicate(self.messages):
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return False
                self._condition.wait(min(remaining, 0.1))
            return True


def unclean_exits(result) -> dict:
    """Non-zero exit codes of a GraphResult's processes that count as unclean.

    Not those of nodes whose exit watchdog ended a DDS teardown hang after their work
    (``result.teardown_ended``; docs/FAULTS.md: rclpy/Fast DDS, about one run in a hundred, the
    run succeeds with a note).
    """
    return {name: code for name, code in result.exit_codes.items()
            if code != 0 and name not in result.teardown_ended}


def timed_live_run(scenario, domain_id, log_dir, delay=0.1, world_lag=0.03):
    """The live graph on ``scenario`` with timed commands, and its ideal loop.

    sim_node holds each command from its stamp + ``delay`` (s; the controllers compensate
    it) and steps ``world_lag`` s behind its clock. Returns (GraphResult, the ideal loop's
    cost / optimum with the same delay (core.live_world.ideal_live_run), the logs).
    """
    from dot_assign_ros.core.live_world import ideal_live_run
    from dot_assign_ros.tools.runner import GraphRun
    ideal = ideal_live_run(scenario, delay, command_delay=delay).total_over_optimum
    run = GraphRun(scenario, timing='live', command_delay=delay, domain_id=domain_id,
                   command_timeout=30.0, log_dir=log_dir,
                   sim_parameters={'command_timing': 'stamp', 'command_latency': delay,
                                   'world_lag': world_lag})
    result = run.run(timeout=300)
    return result, ideal, {name: run.log_tail(name, 200) for name in run.processes}
