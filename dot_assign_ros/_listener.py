"""The runner's own ROS node: hears the plan, the events and the summary of a run.

Like every node of the graph it drops and counts a message it cannot decode (a
malformed ``/plan`` from another publisher, say) and keeps listening.
"""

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
        self.dropped: dict = {}           # reason → messages dropped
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
            except Exception as err:  # noqa: BLE001 - shutting down under us, or a bug
                if not self.context.ok():
                    return
                # The thread is the run's only ear: a callback that fails on one message
                # must not leave the runner waiting for a summary nobody hears.
                self._drop('callback_error', f'{type(err).__name__}: {err}')

    def _report_ready(self):
        """Tell the sim (``wait_for: [runner]``) once the summary, event and plan topics
        match, so that nothing the run publishes is published before we listen."""
        if self.reported_ready:
            return
        if all(s.get_publisher_count() > 0 for s in self.node.subscriptions
               if s.topic_name in ('/sim/summary', '/sim/captures', '/plan')):
            self.ready_pub.publish(String(data=READY_NAME))
            self.reported_ready = True

    def _drop(self, reason: str, detail: str):
        with self._lock:
            n = self.dropped[reason] = self.dropped.get(reason, 0) + 1
        if n <= 5 or n % 100 == 0:
            self.node.get_logger().warning(f'dropped message ({reason}, #{n}): {detail}')

    def _on_summary(self, msg):
        try:
            summary = conv.msg_to_summary(msg)
        except conv.ConversionError as err:
            self._drop('bad_summary', str(err))
            return
        with self._lock:
            self.summary = summary
        self.summary_event.set()

    def _on_plan(self, msg):
        try:
            plan, _ = conv.msg_to_plan(msg)
        except conv.ConversionError as err:
            self._drop('bad_plan', str(err))
            return
        with self._lock:
            if all(p.plan_id != plan.plan_id for p in self.plans):
                self.plans.append(plan)

    def adopted_plans(self) -> list:
        """The plans the sim adopted, in order: those of the summary's ``plan_ids`` (a
        plan the sim dropped, heard on ``/plan`` all the same, is not one); before the
        summary, every plan heard."""
        with self._lock:
            plans, summary = list(self.plans), dict(self.summary)
        if 'plan_ids' not in summary:
            return plans
        by_id = {p.plan_id: p for p in plans}
        ids = [int(k) for k in summary['plan_ids'].split(',') if k]
        return [by_id[k] for k in ids if k in by_id]

    def _on_event(self, msg):
        try:
            event = conv.msg_to_event(msg)
        except conv.ConversionError as err:
            self._drop('bad_event', str(err))
            return
        with self._lock:
            self.events.append(event)

    def close(self):
        if self.context.ok():
            rclpy.try_shutdown(context=self.context)
        self._thread.join(timeout=5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.destroy()          # the DDS participant, now rather than at exit
