# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The runner's own ROS node: hears the plan, the events and the summary of a run.

And the controllers' safety-filter counts on ``/diagnostics``, which only they know.

Like every node of the graph it drops and counts a message it cannot decode (a
malformed ``plan`` from another publisher, say) and keeps listening.
"""

from __future__ import annotations

import threading

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from . import topics
from .background_node import BackgroundNode
from .. import msg_conversions as conv

__all__ = ['RunListener', 'READY_NAME']

READY_NAME = 'runner'

_REPORTS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                      reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)


class RunListener(BackgroundNode):
    """A node in the graph's namespace on ``domain_id``, spun in a background thread."""

    def __init__(self, domain_id: int, namespace: str = '', filter_counts: bool = False):
        super().__init__(domain_id, 'dot_assign_run', namespace=namespace)
        self.summary = None               # core.run.RunSummary once it came
        self.summary_event = threading.Event()
        self.plans: list = []
        self.events: list = []
        self.dropped: dict = {}           # reason → messages dropped
        self.namespace = namespace
        self.filter_counts: dict = {}     # controller → (filtered, infeasible), newest
        self.reported_after_summary: set = set()   # controllers heard since the summary
        self._lock = threading.Lock()
        run = [self.node.create_subscription(DiagnosticArray, topic.name, callback,
                                             topic.profile)
               for topic, callback in ((topics.SUMMARY, self._on_summary),
                                       (topics.PLAN, self._on_plan),
                                       (topics.EVENTS, self._on_event))]
        if filter_counts:
            # Only for a run whose controllers filter (the counts are theirs alone); best
            # effort: the reports repeat every second, and a reader that never answers a
            # writer keeps no tie to a process that dies.
            self.node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS.name,
                                          self._on_diagnostics, _REPORTS)
        # The sim (``wait_for: [runner]``) steps once the summary, event and plan topics
        # match: then nothing the run publishes is published before we listen. Not
        # /diagnostics: the filter counts come once a second, long after the start.
        self.report_ready(READY_NAME, run)
        # The thread is the run's only ear: a callback that fails on one message must
        # not leave the runner waiting for a summary nobody hears.
        self.on_error = lambda err: self._drop('callback_error', f'{type(err).__name__}: {err}')
        self.start()

    def _drop(self, reason: str, detail: str):
        with self._lock:
            n = self.dropped[reason] = self.dropped.get(reason, 0) + 1
        text = f'dropped message ({reason}, #{n}): {detail}'
        if n == 1:
            self.node.get_logger().warning(text)
        else:
            self.node.get_logger().warning(text, throttle_duration_sec=1.0)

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
        """The plans the sim adopted, in order.

        Those of the summary's ``plan_ids`` (a plan the sim dropped, heard on ``plan`` all the
        same, is not one); before the summary, every plan heard.
        """
        with self._lock:
            plans, summary = list(self.plans), self.summary
        if summary is None:
            return plans
        by_id = {p.plan_id: p for p in plans}
        return [by_id[k] for k in summary.plan_ids if k in by_id]

    def _on_diagnostics(self, msg):
        ended = self.summary_event.is_set()
        prefix = f'{self.namespace.rstrip("/")}/' if self.namespace else '/'
        for status in msg.status:
            if not status.name.startswith(prefix):
                continue                  # another graph's, in another namespace
            values = {kv.key: kv.value for kv in status.values}
            try:
                counts = (int(values['filtered_commands']), int(values['infeasible_commands']))
            except (KeyError, ValueError):
                continue
            with self._lock:
                self.filter_counts[status.name] = counts
                if ended:
                    self.reported_after_summary.add(status.name)

    def final_filter_counts(self, controllers: int):
        """(filtered, infeasible) commands over the run's ``controllers`` filtering controllers.

        None until every one of them has reported since the summary came (each reports
        once a second; its counts are final once the run has ended).
        """
        with self._lock:
            if len(self.reported_after_summary) < controllers:
                return None
            counts = list(self.filter_counts.values())
        return sum(c[0] for c in counts), sum(c[1] for c in counts)

    def _on_event(self, msg):
        try:
            event = conv.msg_to_event(msg)
        except conv.ConversionError as err:
            self._drop('bad_event', str(err))
            return
        with self._lock:
            self.events.append(event)
