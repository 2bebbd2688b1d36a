# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""How a simulator's run meets the clocks, without ROS: what ``sim_node`` asks.

* :class:`StartBarrier` — the first step waits for the named listeners (a recorder,
  the runner) to report ready, at most ``startup_timeout`` wall seconds;
* :func:`parameter_change_problem` — which run-time parameter changes a sim takes;
* :class:`SimClock` — a live world's run time τ read off its node's clock, the clock
  stamps of run times, and the t = 0 samples it publishes before the first plan.

Real-time pacing of a lockstep run is :meth:`core.lockstep.LockstepWorld.pace_due`.
"""

from __future__ import annotations

import math
import time

from .kinds import Timing
from .run import positive_seconds_problem

__all__ = ['StartBarrier', 'parameter_change_problem', 'SimClock']


class StartBarrier:
    """The run's start, once every name in ``wait_for`` reported ready.

    Or ``timeout`` wall seconds after ``clock()`` was first read, then without the missing ones.
    """

    def __init__(self, wait_for, timeout: float, clock=time.monotonic):
        self.wait_for = [name for name in wait_for if name]
        self.timeout = float(timeout)
        self.clock = clock
        self.created_at = clock()
        self.ready: set = set()

    def report(self, name: str) -> None:
        """``name`` is listening."""
        self.ready.add(name)

    def missing(self) -> list:
        """The names in ``wait_for`` not ready yet."""
        return [name for name in self.wait_for if name not in self.ready]

    def due(self) -> bool:
        """Whether the run may start now: nobody missing, or the timeout passed."""
        return not self.missing() or self.clock() - self.created_at >= self.timeout


def parameter_change_problem(name: str, value, timing: str, real_time: bool) -> str | None:
    """Why a sim refuses to set run-time parameter ``name`` to ``value``, or None.

    Which parameters are run-time is the sim's schema (``ros/parameter_schema.py``).

    Both must be finite and > 0; ``real_time_factor`` paces only a lockstep sim with
    ``real_time`` on (a live sim reads it at start-up).
    """
    problem = positive_seconds_problem(name, value)
    if problem is None and name == 'real_time_factor':
        if Timing(timing) == Timing.LIVE:
            problem = 'real_time_factor of a live sim is read at start-up'
        elif not real_time:
            problem = ('real_time_factor has no effect: this sim steps in lockstep '
                       '(real_time is false)')
    return problem


class SimClock:
    """Run time τ (s) of a live world, read off its node's clock.

    τ is 0 until :meth:`start` (the first plan), then ``clock() − origin`` under sim
    time, else ``real_time_factor`` × the wall seconds since the start.

    Parameters
    ----------
    clock : callable
        The node's clock (s): ``/clock`` under sim time, else the system clock.
    sim_time : bool
        Whether ``clock`` is sim time.
    real_time_factor : float
        Run seconds per wall second without sim time (> 0).
    wall : callable
        The wall clock (s), ``time.monotonic`` by default.
    """

    def __init__(self, clock, sim_time: bool, real_time_factor: float, wall=time.monotonic):
        self.clock, self.wall = clock, wall
        self.sim_time = bool(sim_time)
        self.real_time_factor = float(real_time_factor)
        self.origin = None            # clock s at τ = 0
        self.wall_origin = None       # wall s at τ = 0
        self._next_frozen = -math.inf

    @property
    def rate(self) -> float:
        """Run seconds per second of the node's clock."""
        return 1.0 if self.sim_time else self.real_time_factor

    @property
    def started(self) -> bool:
        return self.origin is not None

    def start(self, grid: float = 0.0) -> None:
        """τ = 0 is now, or the first multiple of ``grid`` s of the clock from now on.

        A world stepped at ``grid`` then has its steps on the multiples of ``grid`` of
        the clock, where controllers that tick on the multiples of their period stamp
        their commands. τ is negative until then (less than ``grid``): the world, held
        still until its start, is still at its initial state, which the samples stamped
        before now said, and which a start before now would contradict.
        """
        now, wall = self.clock(), self.wall()
        ahead = (-now) % grid if grid > 0 else 0.0
        self.origin, self.wall_origin = now + ahead, wall + ahead / self.rate

    def now(self) -> float:
        """Run time τ (s) now: 0 until :meth:`start`."""
        if not self.started:
            return 0.0
        if self.sim_time:
            return self.clock() - self.origin
        return self.real_time_factor * (self.wall() - self.wall_origin)

    def stamp(self, tau: float) -> float:
        """The clock time (s) of run time ``tau``."""
        return (self.origin or 0.0) + tau

    def since_start(self, stamp: float) -> float:
        """A clock stamp (s) as run time: relative to now until the world starts."""
        return stamp - (self.origin if self.started else self.clock())

    def wall_elapsed(self) -> float:
        """Wall seconds since :meth:`start`."""
        return self.wall() - self.wall_origin

    def lag(self, tau: float) -> float:
        """Seconds of the node's clock by which now is past run time ``tau``."""
        return (self.now() - tau) / self.rate

    def tick_period(self, state_period: float, control_period: float) -> float:
        """Seconds of the node's clock between ticks.

        Two per state period (each due sample goes out), at least one per control period.
        """
        return min(state_period / 2, control_period) / self.rate

    def frozen_sample(self, state_period: float) -> float | None:
        """Before the start: the clock stamp (s) of a t = 0 sample due now, or None.

        One goes out per state period.
        """
        now = self.clock()
        if now < self._next_frozen:
            return None
        self._next_frozen = now + state_period / self.rate
        return now
