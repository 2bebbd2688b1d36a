# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The executors a node process spins on, and the spin loop."""

from __future__ import annotations

from ..core.kinds import Executor, values

__all__ = ['STALL_LOOKS', 'make_executor', 'spin_until']


# A gap between a node's periodic checks this many periods long is the node's own stall
# (core.run.StallWatch): what arrived meanwhile is still queued, and no one is lost for it.
STALL_LOOKS = 5


def make_executor(name: str = Executor.EVENTS):
    """The executor called ``name``: ``events`` or ``single``.

    ``events``: rclpy.experimental.EventsExecutor (C++, several times less overhead per
    callback); ``single``: rclpy's SingleThreadedExecutor.
    """
    if name == Executor.EVENTS:
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    if name == Executor.SINGLE:
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor()
    raise ValueError(f'executor must be one of {values(Executor)}, got {name!r}')


def spin_until(executor, done=lambda: False, stop=None):
    """Spin until ROS shuts down, ``done()`` or ``stop`` (a :class:`StopRequest`).

    Uses ``spin_once`` in a loop: on this rclpy, ``EventsExecutor.spin()`` stops
    dispatching and ignores SIGINT once nodes create subscriptions from callbacks.
    """
    import rclpy
    while rclpy.ok() and not stop and not done():
        executor.spin_once(timeout_sec=0.1)
