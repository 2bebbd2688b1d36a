"""The runner's own ROS node: hears the plan, the events and the summary of a run."""

from __future__ import annotations

import threading

from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import String

from . import msg_conversions as conv
from . import topics
from .background_node import BackgroundNode

__all__ = ['RunListener', 'READY_NAME']

READY_NAME = 'runner'


class RunListener(BackgroundNode):
    """A node in the graph's namespace on ``domain_id``, spun in a background thread."""

    def __init__(self, domain_id: int, namespace: str = ''):
        super().__init__(domain_id, 'dot_assign_run', namespace=namespace)
        self.summary = None
        self.summary_event = threading.Event()
        self.plans: list = []
        self.events: list = []
        self._lock = threading.Lock()
        self.reported_ready = False
        self.node.create_subscription(DiagnosticArray, topics.SUMMARY.name, self._on_summary,
                                      topics.SUMMARY.profile)
        self.node.create_subscription(DiagnosticArray, topics.PLAN.name, self._on_plan,
                                      topics.PLAN.profile)
        self.node.create_subscription(DiagnosticArray, topics.EVENTS.name, self._on_event,
                                      topics.EVENTS.profile)
        self.ready_pub = self.node.create_publisher(String, topics.READY.name,
                                                    topics.READY.profile)
        self.after_spin = self._report_ready
        self.start()

    def _report_ready(self):
        """Tell the sim (``wait_for: [runner]``) once the summary, event and plan topics
        match, so that nothing the run publishes is published before we listen."""
        if self.reported_ready:
            return
        if all(s.get_publisher_count() > 0 for s in self.node.subscriptions):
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
