"""The runner's own ROS node: hears the plan, the events and the summary of a run."""

from __future__ import annotations

import threading

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import String

from . import msg_conversions as conv
from . import qos

__all__ = ['RunListener', 'READY_NAME']

READY_NAME = 'runner'


class RunListener:
    """Spins a private rclpy context on ``domain_id`` in a background thread."""

    def __init__(self, domain_id: int):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node('dot_assign_run', context=self.context,
                         start_parameter_services=False)
        self.summary: dict = {}
        self.summary_event = threading.Event()
        self.plans: list = []
        self.events: list = []
        self._lock = threading.Lock()
        self.node.create_subscription(DiagnosticArray, '/sim/summary', self._on_summary,
                                      qos.LATCHED)
        self.node.create_subscription(DiagnosticArray, '/plan', self._on_plan, qos.PLANS)
        self.node.create_subscription(DiagnosticArray, '/sim/captures', self._on_event,
                                      qos.EVENTS)
        self.ready_pub = self.node.create_publisher(String, '/sim/ready', qos.EVENTS)
        self.reported_ready = False
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.1)
                self._report_ready()
            except Exception:  # noqa: BLE001 - shutting down under us
                if not self.context.ok():
                    return
                raise

    def _report_ready(self):
        """Tell the sim (``wait_for: [runner]``) once the summary, event and plan topics
        match, so that nothing the run publishes is published before we listen."""
        if self.reported_ready:
            return
        if all(s.get_publisher_count() > 0 for s in self.node.subscriptions
               if s.topic_name in ('/sim/summary', '/sim/captures', '/plan')):
            self.ready_pub.publish(String(data=READY_NAME))
            self.reported_ready = True

    def _on_summary(self, msg):
        with self._lock:
            self.summary = conv.msg_to_summary(msg)
        self.summary_event.set()

    def _on_plan(self, msg):
        plan, _ = conv.msg_to_plan(msg)
        with self._lock:
            if all(p.plan_id != plan.plan_id for p in self.plans):
                self.plans.append(plan)

    def _on_event(self, msg):
        with self._lock:
            self.events.append(conv.msg_to_event(msg))

    def close(self):
        if self.context.ok():
            rclpy.try_shutdown(context=self.context)
        self._thread.join(timeout=5.0)
        self.executor.shutdown()
        self.node.destroy_node()
