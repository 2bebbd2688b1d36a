# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The names a run is configured and reported with, each defined once.

Every enum is a :class:`enum.StrEnum`: a member equals its value (``Policy.DYN ==
'dyn'``), so parameters, YAML and messages keep plain strings.
"""

from __future__ import annotations

import enum

__all__ = ['Policy', 'Mode', 'Timing', 'CommandTiming', 'Backend',
           'PlanBackend', 'Executor', 'Storage',
           'EntityStatus', 'EventKind', 'RunStatus', 'values']


class Policy(enum.StrEnum):
    """Who plans how: exact LQT cost once (``dyn``) or distance every period (``emd``)."""

    DYN = 'dyn'
    EMD = 'emd'


class Mode(enum.StrEnum):
    """How the world is stepped: ZOH at the control period, or the continuous policy."""

    DIGITAL = 'digital'
    CONTINUOUS = 'continuous'


class Timing(enum.StrEnum):
    """How the graph keeps time: ``lockstep`` with our simulator, or ``live``.

    ``lockstep``: step by step with our simulator, each step waiting for every command
    (deterministic). ``live``: every node on its own clock and timers against any world's
    states, nobody waiting.
    """

    LOCKSTEP = 'lockstep'
    LIVE = 'live'


class CommandTiming(enum.StrEnum):
    """When a live world holds a command: from its ``arrival``, or from its ``stamp``.

    ``arrival``: as most worlds and robots do, from when it arrives (+ the injected
    latency). ``stamp``: a timed command, held from its stamp + the latency, or from when
    it comes if the world is past that; the world then holds each command exactly over
    the interval its controller designed it for.
    """

    ARRIVAL = 'arrival'
    STAMP = 'stamp'


class Backend(enum.StrEnum):
    """Assignment solver: POT's ``ot.emd`` or scipy's ``linear_sum_assignment``."""

    POT = 'pot'
    SCIPY = 'scipy'


class PlanBackend(enum.StrEnum):
    """What plans take: a dense :class:`Backend`, the certified sparse solver, or ``auto``.

    The sparse solver works on the cost's low-rank factors; ``auto`` takes it when it
    applies and the problem is large.
    """

    POT = 'pot'
    SCIPY = 'scipy'
    SPARSE = 'sparse'
    AUTO = 'auto'


class Executor(enum.StrEnum):
    """rclpy executor of a node process."""

    EVENTS = 'events'
    SINGLE = 'single'


class Storage(enum.StrEnum):
    """rosbag2 storage plugin of a recording."""

    MCAP = 'mcap'
    SQLITE3 = 'sqlite3'


class EntityStatus(enum.StrEnum):
    """Where an agent or target stands in the world."""

    ACTIVE = 'active'
    CAPTURED = 'captured'
    LOST = 'lost'
    REMOVED = 'removed'
    PENDING = 'pending'


class EventKind(enum.StrEnum):
    """What changed the active sets during a run."""

    CAPTURED = 'captured'
    LOST = 'lost'
    REMOVED = 'removed'
    APPEARED = 'appeared'


class RunStatus(enum.StrEnum):
    """How a run of the graph ended."""

    SUCCEEDED = 'succeeded'       # the sim finished and every process exited 0
    FAILED = 'failed'             # a process failed or the summary never came
    CANCELED = 'canceled'         # stopped by the user (SIGINT) before the end


def values(kind) -> tuple:
    """The string values of an enum, in definition order: ``('dyn', 'emd')``."""
    return tuple(member.value for member in kind)
