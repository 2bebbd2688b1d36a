# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Live timing: states that arrive at any stamp, carried exactly to the time they are used.

In ``live`` timing (:class:`~dot_assign_ros.core.kinds.Timing`) a node holds the newest
state of each entity with the time it was measured, and uses it at another time t (a
controller's tick, a plan's time). The models are known and linear, so the state is
carried to t exactly:

* an agent under the commands it held since the stamp (zero-order hold; the exact ZOH
  step of :func:`~dot_assign_ros.core.lqt.zoh_discretize` over each held interval);
* a target under its LQR regulator, ``y(t) = g + e^{A_cl (t − t₀)} (y₀ − g)``
  (:meth:`~dot_assign_ros.core.lqt.TargetRegulator.transition`).

Both hold for t before the stamp too (a state stamped slightly ahead of the reader's
clock is carried back).

A command does not act when it is computed: it reaches the world some time later (the
network, the world's own step). :class:`LiveController` compensates that delay: it
carries both states to the time its command will act, the agent under the commands it
sent before (each held from when it acts), so that the digital LQT command is the one
for the states at the start of the interval it holds over.
"""

from __future__ import annotations

import bisect
from collections import OrderedDict
import math

import numpy as np

from .lqt import TargetRegulator, zoh_discretize
from .models import LinearModel

__all__ = ['NewestStates', 'CommandHistory', 'Exponentials', 'LiveController',
           'propagate_agent', 'propagate_target', 'closed_loop_preview']


class NewestStates:
    """The newest stamped state of each entity; older or equal stamps are refused.

    Keys are whatever the caller names entities by; times are seconds on the
    reader's clock.
    """

    def __init__(self):
        self.states: dict = {}            # key → (stamp s, state (d,))

    def offer(self, key, stamp: float, state: np.ndarray) -> bool:
        """Keep ``state`` stamped ``stamp`` unless ``key`` has one as new; False if refused."""
        newest = self.states.get(key)
        if newest is not None and stamp <= newest[0]:
            return False
        self.states[key] = (float(stamp), np.asarray(state, dtype=float))
        return True

    def newest(self, key):
        """(stamp, state) or None."""
        return self.states.get(key)

    def stamp(self, key) -> float | None:
        newest = self.states.get(key)
        return None if newest is None else newest[0]

    def age(self, key, now: float) -> float:
        """Seconds since ``key``'s newest stamp (inf if none)."""
        newest = self.states.get(key)
        return float('inf') if newest is None else now - newest[0]


class CommandHistory:
    """The commands one agent held, by the time each took effect (zero-order hold).

    Before the first command the agent holds ``initial`` (du,) (its model's
    :meth:`~dot_assign_ros.core.models.LinearModel.safe_input`). ``keep`` s of history
    are kept behind the newest command (at least the command in force then).
    """

    def __init__(self, initial: np.ndarray, keep: float = 10.0):
        self.initial = np.asarray(initial, dtype=float)
        self.keep = float(keep)
        self.times: list = []
        self.commands: list = []

    def hold(self, t: float, u: np.ndarray) -> None:
        """The agent holds ``u`` from ``t`` on (t not before the newest: else ignored)."""
        if self.times and t < self.times[-1]:
            return
        if self.times and t == self.times[-1]:
            self.commands[-1] = np.asarray(u, dtype=float)
            return
        self.times.append(float(t))
        self.commands.append(np.asarray(u, dtype=float))
        cut = bisect.bisect_right(self.times, t - self.keep) - 1
        if cut > 0:
            del self.times[:cut], self.commands[:cut]

    def at(self, t: float) -> np.ndarray:
        """The command held at ``t``."""
        k = bisect.bisect_right(self.times, t) - 1
        return self.initial if k < 0 else self.commands[k]

    def switches_between(self, a: float, b: float) -> list:
        """Times strictly between ``a`` < ``b`` at which the held command changed."""
        lo, hi = bisect.bisect_right(self.times, a), bisect.bisect_left(self.times, b)
        return self.times[lo:hi]


class Exponentials:
    """The exact exponentials of the propagation, memoized by interval length.

    ``zoh(model, τ)`` is :func:`~dot_assign_ros.core.lqt.zoh_discretize` and
    ``transition(regulator, τ)`` :meth:`TargetRegulator.transition`, each computed once
    per (object, τ) among the ``size`` most recent. Controllers that share one instance
    and tick together reuse them: the states a simulator publishes carry one stamp per
    sample, and the ticks and command switches of one process are common, so the
    intervals of a tick are the same few for every agent (a 6×6 ``expm`` costs about
    100 µs; 100 agents at 20 Hz needed 3 a tick each). Intervals that differ (a world
    stamping each entity on its own) are computed each, exactly as without the memo.
    """

    def __init__(self, size: int = 256):
        self.size = int(size)
        self._memo: OrderedDict = OrderedDict()     # (kind, id(obj), τ) → (obj, value)

    def zoh(self, model: LinearModel, tau: float):
        """(Φ (d, d), Γ (d, du)) of ``model``'s ZOH step over ``tau`` s."""
        return self._get('zoh', model, tau, zoh_discretize)

    def transition(self, regulator: TargetRegulator, tau: float) -> np.ndarray:
        """e^{A_cl τ} (d, d) of ``regulator``'s closed loop."""
        return self._get('transition', regulator, tau, lambda r, h: r.transition(h))

    def cached(self, kind: str, obj, tau: float, compute):
        """``compute(obj, τ)``, once per (``kind``, object, τ) among the recent ones.

        For other exponentials of the same kind of use (the Kalman filter's process
        noise, :mod:`~.estimation`).
        """
        return self._get(kind, obj, tau, compute)

    def _get(self, kind, obj, tau, compute):
        # Keyed by identity, with the object kept in the entry so that its id is not reused.
        key = (kind, id(obj), float(tau))
        found = self._memo.get(key)
        if found is not None:
            self._memo.move_to_end(key)
            return found[1]
        value = compute(obj, float(tau))
        self._memo[key] = (obj, value)
        if len(self._memo) > self.size:
            self._memo.popitem(last=False)
        return value


def propagate_agent(model: LinearModel, x: np.ndarray, t0: float, t: float,
                    history: CommandHistory,
                    exponentials: Exponentials | None = None) -> np.ndarray:
    """The agent's state (d,) at ``t`` from ``x`` (d,) at ``t0``, under ``history``.

    Exact for the linear model with the commands piecewise constant as ``history``
    says: one ZOH step ``x ← Φ(τ) x + Γ(τ) u`` per held interval (τ < 0 when t < t0).
    ``exponentials`` memoizes the steps (:class:`Exponentials`).
    """
    x = np.asarray(x, dtype=float)
    if t == t0:
        return x.copy()
    lo, hi = min(t0, t), max(t0, t)
    edges = [lo, *history.switches_between(lo, hi), hi]
    if t < t0:
        edges.reverse()
    for a, b in zip(edges[:-1], edges[1:]):
        Phi, Gamma = (zoh_discretize(model, b - a) if exponentials is None
                      else exponentials.zoh(model, b - a))
        x = Phi @ x + Gamma @ history.at(min(a, b))
    return x


def propagate_target(regulator: TargetRegulator, y: np.ndarray, goal: np.ndarray,
                     t0: float, t: float,
                     exponentials: Exponentials | None = None) -> np.ndarray:
    """The target's state (d,) at ``t`` from ``y`` (d,) at ``t0`` under its regulator.

    The regulator drives it to ``goal`` (d,), g: ``g + e^{A_cl (t − t0)} (y − g)``.
    """
    y, goal = np.asarray(y, dtype=float), np.asarray(goal, dtype=float)
    if t == t0:
        return y.copy()
    E = (regulator.transition(t - t0) if exponentials is None
         else exponentials.transition(regulator, t - t0))
    return goal + E @ (y - goal)


def closed_loop_preview(lqt, regulator: TargetRegulator, x: np.ndarray, y: np.ndarray,
                        goal: np.ndarray, steps: int,
                        exponentials: Exponentials | None = None) -> list:
    """The digital closed loop's next ``steps`` periods from agent ``x`` and target ``y``.

    Returns ``[(k h, x_k (d_a,), u_k (du,)), …]`` for k = 1 … steps (h = ``lqt.period``):
    the agent's predicted state at k h under the policy held over each period, and the
    command the policy gives there (what a setpoint-tracking flight stack is sent as
    look-ahead points). ``lqt``: the pair's :class:`~.lqt.DigitalLQT`; ``goal`` (d_t,).
    """
    exponentials = Exponentials() if exponentials is None else exponentials
    h = lqt.period
    Phi, Gamma = exponentials.zoh(lqt.agent_model, h)
    x, y, goal = (np.asarray(v, dtype=float) for v in (x, y, goal))
    points = []
    u = lqt.control(x[None], y[None], goal[None])[0]
    for k in range(1, int(steps) + 1):
        x = Phi @ x + Gamma @ u
        y = propagate_target(regulator, y, goal, 0.0, h, exponentials)
        u = lqt.control(x[None], y[None], goal[None])[0]
        points.append((k * h, x, u))
    return points


class LiveController:
    """One agent's digital LQT policy on states of any stamp, its command delay compensated.

    A command computed at tick t is taken to act from t + ``command_delay`` (s, ≥ 0: the
    expected time from the tick to the world holding it). :meth:`command` carries the
    agent's newest state to that time under the commands already sent, each held from
    its own tick + ``command_delay`` (:func:`propagate_agent`), and the target's under its
    regulator (:func:`propagate_target`), and returns the policy's command there. With
    ``command_delay`` = 0 the states are carried to the tick (no compensation).

    Parameters
    ----------
    model : LinearModel
        The agent's model; before its first command it holds ``model.safe_input()``.
    command_delay : float
        Expected command delay (s).
    keep : float
        Seconds of command history kept (≥ the oldest state age that is still used).
    exponentials : Exponentials, optional
        Shared with the other controllers that tick at the same times (default: its own).
    """

    def __init__(self, model: LinearModel, command_delay: float = 0.0, keep: float = 10.0,
                 exponentials: Exponentials | None = None):
        if not (math.isfinite(command_delay) and command_delay >= 0):
            raise ValueError(f'command_delay must be finite and >= 0 s, got {command_delay}')
        self.model = model
        self.command_delay = float(command_delay)
        self.history = CommandHistory(model.safe_input(), keep=keep)
        self.exponentials = Exponentials() if exponentials is None else exponentials

    def command(self, t: float, lqt, regulator: TargetRegulator, own, target,
                goal: np.ndarray) -> np.ndarray:
        """The command u (du,) to send at tick ``t`` (s).

        ``own``, ``target``: (stamp s, state (d,)) of the agent and of its target;
        ``lqt``: the pair's digital design; ``regulator``: the target's; ``goal`` (d,).
        """
        x, y = self.carried(t, regulator, own, target, goal)
        return lqt.control(x[None], y[None], np.asarray(goal, dtype=float)[None])[0]

    def carried(self, t: float, regulator: TargetRegulator, own, target, goal) -> tuple:
        """(x, y): the agent's and the target's states when tick ``t``'s command acts.

        What :meth:`command` decides on (t + ``command_delay``); ``target`` None: y None.
        """
        acts = t + self.command_delay
        x = propagate_agent(self.model, own[1], own[0], acts, self.history, self.exponentials)
        y = None if target is None else propagate_target(regulator, target[1], goal,
                                                         target[0], acts, self.exponentials)
        return x, y

    def sent(self, t: float, u: np.ndarray) -> None:
        """Record that ``u`` (du,) went out at tick ``t``: held from t + command_delay."""
        self.history.hold(t + self.command_delay, u)
