# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Full states from poses: a Kalman filter on each entity's own known linear model.

A motion capture system gives a pose (position, orientation) per rigid body at its own
rate, with noise and dropped frames; the LQT needs the whole state. Every model here is
known and linear, so a Kalman filter estimates the rest (DESIGN-NOTES *Pose-only states*):

* an agent moves as ``ẋ = A x + B (u + w)``, ``u`` the commands it was sent, held from
  their action times (:class:`~.live.CommandHistory`);
* a target as ``ẏ = A_cl (y − g) + B w`` under its regulator
  (:class:`~.lqt.TargetRegulator`);
* ``w`` is a white input disturbance of spectral density ``diag(q²)`` (``q``: the fleet's
  ``process_noise``, input units/√Hz).

A pose at stamp s measures the position rows (``model.position_indices``) and, where the
model has them, the attitude angles ψ θ φ (the quadcopter's), each with white noise of the
fleet's ``measurement_noise`` (m, rad). Between stamps the mean moves exactly as
:func:`~.live.propagate_agent` / :func:`~.live.propagate_target` carry a state (the same
code); the covariance by ``Φ P Φᵀ + Q_d(τ)`` with ``Φ = e^{A τ}`` and the exact discrete
process noise ``Q_d(τ) = ∫₀^τ e^{A t} B W Bᵀ e^{Aᵀ t} dt`` from one Van Loan exponential
(:func:`~.lqt.van_loan`). A dropped frame is only a longer gap.
"""

from __future__ import annotations

import math

import numpy as np

from .live import (CommandHistory, Exponentials, NewestStates, propagate_agent,
                   propagate_target)
from .lqt import TargetRegulator, van_loan
from .models import LinearModel, ModelError

__all__ = ['EstimationError', 'ATTITUDE_STATES', 'SETTLING_POSES', 'pose_rows',
           'check_pose_observable', 'discrete_process_noise', 'PoseFilter', 'EstimatedStates',
           'agent_filter', 'target_filter']

#: State names a pose's orientation measures (ZYX Euler angles: yaw, pitch, roll, rad).
ATTITUDE_STATES = ('psi', 'theta', 'phi')

#: Standard deviation (state units) of the state components a first pose does not measure.
INITIAL_UNMEASURED_STD = 10.0

#: Poses a filter takes before its estimate is planned on (:meth:`EstimatedStates.settled`):
#: from rest at 10 (INITIAL_UNMEASURED_STD), a double integrator's velocity is known to
#: ≈ 2√3 σ / (n^1.5 Δt) after n poses Δt apart: 8 mm/s at 3 mm and 120 Hz.
SETTLING_POSES = 30


class EstimationError(ModelError):
    """A pose or a model the filter cannot use (the message names the value)."""


def pose_rows(model: LinearModel) -> tuple:
    """(rows, angles) of ``model``'s state that a pose measures.

    ``rows``: the position indices, then the indices of the states named ψ θ φ
    (:data:`ATTITUDE_STATES`, in that order) that the model has; ``angles`` (bool per
    row): which are angles (their innovations are wrapped to (−π, π]).
    """
    names = tuple(model.state_names)
    attitude = tuple(names.index(n) for n in ATTITUDE_STATES if n in names)
    rows = tuple(model.position_indices) + attitude
    return rows, tuple([False] * 3 + [True] * len(attitude))


def _unobservable_mode(A: np.ndarray, C: np.ndarray, tol: float = 1e-9):
    """PBH test: (λ, eigenvector) of a mode of A that C does not see, or None."""
    n = A.shape[0]
    eigenvalues, vectors = np.linalg.eig(A)
    for lam in eigenvalues:
        pbh = np.vstack([A - lam * np.eye(n), C])
        _, s, vh = np.linalg.svd(pbh)
        if s[-1] <= tol * max(1.0, s[0]):
            return lam, vh[-1].conj()
    return None


def check_pose_observable(model: LinearModel, A: np.ndarray | None = None,
                          what: str = '') -> None:
    """EstimationError unless poses determine ``model``'s whole state through ``A``.

    ``A`` (d, d) defaults to ``model.A`` (an agent); a target's filter passes its closed
    loop. The error names the mode and the states it moves (e.g. a yaw that no pose row
    sees: give the model a state named ``psi``, or weigh it out of the model).
    """
    A = model.A if A is None else np.asarray(A, dtype=float)
    rows, _ = pose_rows(model)
    found = _unobservable_mode(A, np.eye(model.state_dim)[list(rows)])
    if found is None:
        return
    lam, vector = found
    moved = [model.state_names[k] for k in np.flatnonzero(np.abs(vector) > 1e-6)]
    seen = ','.join(model.state_names[k] for k in rows)
    raise EstimationError(
        f'{what or "model " + repr(model.name)}: a pose ({seen}) cannot estimate the state '
        f'of model {model.name!r}: the mode λ = {complex(lam).real:g} moving '
        f'{",".join(moved)} is not observable from it')


def discrete_process_noise(A: np.ndarray, B: np.ndarray, density: np.ndarray,
                           tau: float) -> tuple:
    """(Φ, Q_d) of ``ẋ = A x + B w`` over ``tau`` s, w white with density diag(density²).

    Φ = e^{A τ} (d, d), Q_d = ∫₀^τ e^{A t} B W Bᵀ e^{Aᵀ t} dt (d, d): Van Loan's exponential
    (:func:`~.lqt.van_loan`) of the dual system (Aᵀ with the noise as its state weight).
    """
    d = A.shape[0]
    S = B @ np.diag(np.asarray(density, dtype=float) ** 2) @ B.T
    Phi_T, _, Q_d = van_loan(A.T, np.zeros((d, 0)), S, np.zeros((0, 0)), abs(float(tau)))
    return Phi_T.T, Q_d


class _Dynamics:
    """What one entity's filter propagates: an agent under commands, a target to its goal."""

    def __init__(self, model, A, propagate, exponentials, density):
        self.model, self.A, self.propagate = model, A, propagate
        self.exponentials, self.density = exponentials, density

    def step(self, tau: float):
        # Memoized like the propagation's exponentials: poses at a fixed rate repeat τ.
        return self.exponentials.cached(
            'noise', self, tau,
            lambda dyn, h: discrete_process_noise(dyn.A, dyn.model.B, dyn.density, h))


class PoseFilter:
    """Kalman filter of one entity's full state (d,) from stamped poses.

    Build one with :meth:`for_agent` or :meth:`for_target`. :meth:`update` takes a pose
    (position (3,), then the attitude angles of :func:`pose_rows`) at its stamp;
    :attr:`stamp`, :attr:`state`, :attr:`covariance` are the posterior at the newest
    stamp, what a node keeps as the entity's newest state (and carries to its tick or plan
    time as it carries any state, :mod:`~.live`); :meth:`predict` is the estimate at
    another time.

    Parameters
    ----------
    measurement_noise : (float, float)
        Standard deviations of the position (m) and attitude (rad) measurements.
    process_noise : array (du,)
        Spectral density of the input disturbance per input (input units/√Hz).
    """

    def __init__(self, dynamics: _Dynamics, measurement_noise, rest: np.ndarray):
        model = dynamics.model
        self.dynamics = dynamics
        self.rows, angles = pose_rows(model)
        self.angles = np.array(angles)
        position_std, angle_std = (float(v) for v in measurement_noise)
        if not (position_std > 0 and angle_std > 0 and math.isfinite(position_std)
                and math.isfinite(angle_std)):
            raise EstimationError(f'measurement_noise = {tuple(measurement_noise)} must be '
                                  'finite standard deviations > 0 (m, rad)')
        self.R = np.diag(np.where(self.angles, angle_std, position_std) ** 2)
        self.C = np.eye(model.state_dim)[list(self.rows)]
        self.rest = np.asarray(rest, dtype=float)
        self.stamp: float | None = None
        self.state: np.ndarray | None = None
        self.covariance: np.ndarray | None = None
        self.poses = 0                           # poses taken

    @classmethod
    def for_agent(cls, model: LinearModel, history: CommandHistory, measurement_noise,
                  process_noise, exponentials: Exponentials | None = None) -> 'PoseFilter':
        """A filter of an agent driven by the commands in ``history`` (held from acting)."""
        check_pose_observable(model)
        exponentials = Exponentials() if exponentials is None else exponentials

        def propagate(x, t0, t):
            return propagate_agent(model, x, t0, t, history, exponentials)
        return cls(_Dynamics(model, model.A, propagate, exponentials,
                             _density(model, process_noise)),
                   measurement_noise, np.zeros(model.state_dim))

    @classmethod
    def for_target(cls, regulator: TargetRegulator, goal: np.ndarray, measurement_noise,
                   process_noise, exponentials: Exponentials | None = None) -> 'PoseFilter':
        """A filter of a target regulating to ``goal`` (d,)."""
        model = regulator.model
        check_pose_observable(model, regulator.A_cl)
        exponentials = Exponentials() if exponentials is None else exponentials
        goal = np.asarray(goal, dtype=float)

        def propagate(y, t0, t):
            return propagate_target(regulator, y, goal, t0, t, exponentials)
        return cls(_Dynamics(model, regulator.A_cl, propagate, exponentials,
                             _density(model, process_noise)),
                   measurement_noise, goal)

    def predict(self, t: float) -> tuple:
        """(state (d,), covariance (d, d)) at ``t`` ≥ :attr:`stamp`, the filter unchanged."""
        if self.stamp is None:
            raise EstimationError('no pose yet: nothing to predict from')
        tau = t - self.stamp
        if tau < 0:
            raise EstimationError(f'cannot predict back to {t!r} s from the newest pose at '
                                  f'{self.stamp!r} s')
        if tau == 0:
            return self.state.copy(), self.covariance.copy()
        Phi, Q_d = self.dynamics.step(tau)
        return (self.dynamics.propagate(self.state, self.stamp, t),
                Phi @ self.covariance @ Phi.T + Q_d)

    def update(self, stamp: float, pose) -> None:
        """Take a pose (len(rows),) stamped ``stamp`` s: predict to it, then correct.

        Raises EstimationError (the filter unchanged; a node counts a dropped message) for
        a non-finite stamp or pose, a pose of the wrong length, or a stamp not after the
        newest one.
        """
        z = np.asarray(pose, dtype=float)
        if z.shape != (len(self.rows),):
            raise EstimationError(f'pose has shape {z.shape}, model '
                                  f'{self.dynamics.model.name!r} measures {len(self.rows)} '
                                  'values (position, then attitude ψ θ φ it has)')
        if not np.all(np.isfinite(z)) or not math.isfinite(stamp):
            raise EstimationError(f'pose {z.tolist()} at {stamp!r} s is not finite')
        if self.stamp is not None and stamp <= self.stamp:
            raise EstimationError(f'pose stamped {stamp!r} s is not after the newest, '
                                  f'{self.stamp!r} s')
        if self.stamp is None:
            self._start(float(stamp), z)
            self.poses = 1
            return
        x, P = self.predict(float(stamp))
        innovation = z - self.C @ x
        innovation[self.angles] = _wrapped(innovation[self.angles])
        S = self.C @ P @ self.C.T + self.R
        K = np.linalg.solve(S, self.C @ P).T                       # P Cᵀ S⁻¹ (S symmetric)
        I_KC = np.eye(len(x)) - K @ self.C
        P = I_KC @ P @ I_KC.T + K @ self.R @ K.T                   # Joseph form
        self.stamp, self.state, self.covariance = float(stamp), x + K @ innovation, \
            0.5 * (P + P.T)
        self.poses += 1

    def _start(self, stamp: float, z: np.ndarray) -> None:
        """The first pose: measured rows as measured, the rest at rest (a wide prior)."""
        x = self.rest.copy()
        x[list(self.rows)] = z
        variance = np.full(len(x), INITIAL_UNMEASURED_STD ** 2)
        variance[list(self.rows)] = np.diag(self.R)
        self.stamp, self.state, self.covariance = stamp, x, np.diag(variance)


def _density(model: LinearModel, process_noise) -> np.ndarray:
    q = np.asarray(process_noise, dtype=float).ravel()
    if q.shape != (model.input_dim,) or not np.all(np.isfinite(q)) or np.any(q <= 0):
        raise EstimationError(f'process_noise = {q.tolist()} must be {model.input_dim} '
                              f'finite numbers > 0 (one per input of model {model.name!r})')
    return q


def _wrapped(angles: np.ndarray) -> np.ndarray:
    """Angles (rad) on (−π, π]: a measured attitude is the model's up to whole turns."""
    return np.pi - np.mod(np.pi - angles, 2 * np.pi)


class EstimatedStates:
    """The newest states of pose-only entities: each pose through the entity's filter.

    Keyed the way :class:`~.live.NewestStates` is (``'own'``, an index, ``('agent', i)``),
    and feeding one: :meth:`offer` takes a pose, updates the key's :class:`PoseFilter` and
    offers its posterior at the pose's stamp to ``store``. So whatever reads ``store`` (the
    live propagation to a tick or a plan time) reads estimates as it reads full states; a
    dropped frame is only a longer gap to carry over.
    """

    def __init__(self, store: NewestStates):
        self.store = store
        self.filters: dict = {}

    def track(self, key, pose_filter: PoseFilter) -> None:
        """Estimate ``key`` with ``pose_filter`` (replacing its filter, if any)."""
        self.filters[key] = pose_filter

    def __contains__(self, key) -> bool:
        return key in self.filters

    def settled(self, key) -> bool:
        """Whether ``key``'s estimate may be planned on: not estimated, or past settling.

        A filter starts from rest with a wide prior (the first pose does not see the
        velocities): its first :data:`SETTLING_POSES` poses only steer it.
        """
        pose_filter = self.filters.get(key)
        return pose_filter is None or pose_filter.poses >= SETTLING_POSES

    def offer(self, key, stamp: float, pose) -> bool:
        """Update ``key``'s filter with ``pose`` at ``stamp`` s; False if not newer.

        A pose not after the filter's newest leaves it unchanged (False, as
        :meth:`NewestStates.offer` refuses one); a non-finite or misshapen pose raises
        :class:`EstimationError`, the filter unchanged.
        """
        pose_filter = self.filters[key]
        if pose_filter.stamp is not None and stamp <= pose_filter.stamp:
            return False
        pose_filter.update(stamp, pose)
        return self.store.offer(key, pose_filter.stamp, pose_filter.state)


def agent_filter(member, model: LinearModel, history: CommandHistory,
                 exponentials: Exponentials | None = None) -> PoseFilter:
    """A pose-only fleet agent's filter: ``model`` under the commands in ``history``.

    ``member``: a :class:`~.fleet.Member` (its ``measurement_noise``, ``process_noise``).
    """
    return PoseFilter.for_agent(model, history, member.measurement_noise,
                                member.process_noise, exponentials)


def target_filter(member, regulator: TargetRegulator, goal: np.ndarray,
                  exponentials: Exponentials | None = None) -> PoseFilter:
    """A pose-only fleet target's filter: its model under ``regulator`` to ``goal`` (d,)."""
    return PoseFilter.for_target(regulator, goal, member.measurement_noise,
                                 member.process_noise, exponentials)
