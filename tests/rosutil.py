"""Test helpers: a real rclpy observer node in its own context, waiting with deadlines."""

from __future__ import annotations

import threading
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node


class Observer:
    """Subscribes to topics on ``domain_id`` and keeps every message, by topic.

    Spins in a background thread with its own ``rclpy.Context``; use
    :meth:`wait_for` to block on a condition with a deadline.
    """

    def __init__(self, domain_id: int, name: str = 'observer'):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node(name, context=self.context, start_parameter_services=False)
        self.messages: dict = {}
        self._condition = threading.Condition()
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # noqa: BLE001 - context shut down under us
                if not self.context.ok():
                    return
                raise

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

    def close(self):
        rclpy.try_shutdown(context=self.context)
        self._thread.join(timeout=5.0)
        self.executor.shutdown()
        self.node.destroy_node()
