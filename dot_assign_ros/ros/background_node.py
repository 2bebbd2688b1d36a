# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""An rclpy node in its own context, spun in a background thread.

What the runner's listener and the tests' observer share: a private
``rclpy.Context`` on one ROS domain, a SingleThreadedExecutor spinning in a daemon
thread, the report on ``sim/ready`` that lets a run wait for them
(:meth:`BackgroundNode.report_ready`), and a clean :meth:`close`.
"""

from __future__ import annotations

import threading

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import String

from . import topics

__all__ = ['BackgroundNode']


class BackgroundNode:
    """``node`` on ``domain_id``, spun by a daemon thread once :meth:`start` is called.

    ``on_error(err)`` (optional) takes an exception a callback raised, which otherwise
    ends the thread. Create subscriptions and publishers before :meth:`start`.
    """

    def __init__(self, domain_id: int, name: str, namespace: str = ''):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node(name, namespace=namespace or None, context=self.context,
                         start_parameter_services=False)
        self.on_error = None
        self._ready_name = None
        self._ready_pub = None
        self._ready_subscriptions = None
        self._closed = False
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)

    def start(self):
        self._thread.start()
        return self

    def report_ready(self, name: str, subscriptions=None):
        """Publish ``name`` once on ``sim/ready`` as soon as every subscription has a publisher.

        A sim started with ``wait_for`` naming ``name`` (``GraphRun(..., ready_names=[name])``;
        the runner's own listener is ``runner``) publishes its first step only then, so
        nothing the run publishes goes out before this node listens. Call it once its
        subscriptions are made; the spinning thread checks after every spin.
        ``subscriptions``: only these must have a publisher (default: all of the node's).
        """
        if self._ready_pub is None:
            self._ready_pub = self.node.create_publisher(String, topics.READY.name,
                                                         topics.READY.profile)
        self._ready_name = name
        self._ready_subscriptions = None if subscriptions is None else list(subscriptions)

    def _report_ready(self):
        name = self._ready_name
        watched = (self.node.subscriptions if self._ready_subscriptions is None
                   else self._ready_subscriptions)
        if name is not None and all(s.get_publisher_count() > 0 for s in watched):
            self._ready_pub.publish(String(data=name))
            self._ready_name = None

    def _spin(self):
        while self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
                self._report_ready()
            except Exception as err:  # noqa: BLE001 - shutting down under us, or a bug
                if not self.context.ok():
                    return
                if self.on_error is None:
                    raise
                self.on_error(err)

    def close(self):
        """Shut the context down, stop the thread, destroy the node and the participant.

        Closing it again does nothing.
        """
        if self._closed:
            return
        self._closed = True
        if self.context.ok():
            rclpy.try_shutdown(context=self.context)
        # The executor first: its wait loop ends on the executor's own shutdown, and a CI dry
        # run hung for good in destroy_node while the spin thread still waited (join gave up).
        self.executor.shutdown(timeout_sec=5.0)
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        if self._thread.is_alive():
            return                      # never destroy what a live wait set may hold: exit will
        self.node.destroy_node()
        self.context.destroy()          # the DDS participant, now rather than at exit
