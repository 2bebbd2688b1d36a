# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Linear time-invariant vehicle models and their tracking weights.

A model is ``ẋ = A x + B u`` with a quadratic tracking weight ``Q`` on the
state error and ``R`` on the input. Positions are the state components named
by ``position_indices`` (metres, REP-103); every built-in has them first.

A model also names its tracked outputs ``C x`` (``output_names``, weight ``Q_e``),
which an agent tracks when its target is of a model with another state vector
(:mod:`dot_assign_ros.core.lqt`, output tracking); ``Q_self`` weighs the agent's own
state about its rest state there. By default C = I, Q_e = Q, Q_self = 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

__all__ = [
    'ModelError',
    'LinearModel',
    'double_integrator',
    'linearized_quadcopter',
    'BUILTIN_MODELS',
    'WORLD_POSITION_VELOCITY',
    'get_model',
    'model_from_dict',
    'model_to_dict',
    'is_stabilizable',
    'is_detectable',
    'INPUT_KINDS',
]


class ModelError(ValueError):
    """A model, or data given for one, is malformed or unusable."""


def _finite_matrix(name: str, value, shape=None) -> np.ndarray:
    array = np.array(value, dtype=float)
    if array.ndim != 2:
        raise ModelError(f'{name} must be a 2-D matrix, got shape {array.shape}')
    if shape is not None and array.shape != shape:
        raise ModelError(f'{name} must have shape {shape}, got {array.shape}')
    if not np.all(np.isfinite(array)):
        raise ModelError(f'{name} contains NaN or inf: {array.tolist()}')
    return array


def _check_psd(name: str, weight: np.ndarray) -> None:
    if not np.allclose(weight, weight.T):
        raise ModelError(f'{name} must be symmetric')
    if np.linalg.eigvalsh(weight).min() < -1e-9 * max(1.0, np.abs(weight).max()):
        raise ModelError(f'{name} must be positive semi-definite')


def _uncontrollable_mode(A: np.ndarray, B: np.ndarray, tol: float = 1e-9):
    """PBH test: an eigenvalue with Re(λ) ≥ 0 that B does not reach, or None."""
    n = A.shape[0]
    for lam in np.linalg.eigvals(A):
        if lam.real < -tol:
            continue
        pbh = np.hstack([A - lam * np.eye(n), B])
        if np.linalg.matrix_rank(pbh, tol=tol * max(1.0, np.abs(pbh).max())) < n:
            return lam
    return None


def _format_eigenvalue(lam) -> str:
    return f'{lam.real:g}' if abs(lam.imag) < 1e-12 else f'{lam:g}'


def is_stabilizable(A: np.ndarray, B: np.ndarray, tol: float = 1e-9) -> bool:
    """PBH test: every eigenvalue with Re(λ) ≥ 0 is controllable through B."""
    return _uncontrollable_mode(A, B, tol) is None


def is_detectable(A: np.ndarray, Q: np.ndarray, tol: float = 1e-9) -> bool:
    """PBH test on (Q^½, A): every mode with Re(λ) ≥ 0 is seen by the weight."""
    return is_stabilizable(A.T, Q.T, tol)


@dataclass(frozen=True)
class LinearModel:
    """An LTI model ``ẋ = A x + B u`` with tracking weights.

    Parameters
    ----------
    name : str
        Identifier used in scenarios, parameters and messages.
    A : array (d, d)
    B : array (d, du)
    Q : array (d, d)
        Symmetric positive semi-definite weight on the state error ``x - y``.
    R : array (du, du)
        Symmetric positive definite weight on the input.
    position_indices : tuple of 3 ints
        State components that are the x, y, z position in metres.
    state_names, input_names : tuple of str
    input_limits : tuple of du floats > 0, optional
        Actuator limits: component k of a command is clamped to
        ``[-input_limits[k], input_limits[k]]`` (saturation; inf: unlimited).
        Empty (the default, and every built-in): no limits, the paper's setting.
    C : array (p, d), optional
        Tracked outputs ``C x`` (default I: the state itself).
    Q_e : array (p, p), optional
        Symmetric PSD weight on the output error ``C_a x − C_t y`` when this model's
        agent tracks a target of another state vector (default ``Q``).
    Q_self : array (d, d), optional
        Symmetric PSD weight on the agent's own state about its rest state x̄ in that
        case (default 0). It must not weigh a direction in which x̄ is free (e.g. yaw
        at hover), or the cost would depend on the choice of x̄.
    output_names : tuple of str, optional
        Names of the p outputs (default ``state_names``); two models' outputs are
        matched by these names.
    input_kind : str, optional
        What the inputs are physically (:data:`INPUT_KINDS`), which decides the command
        messages that can carry them: ``acceleration`` (m/s², rad/s²), ``velocity``
        (m/s, rad/s), ``wrench`` (thrust N and torques N·m) or ``other``. Default: by the
        input names, ``acceleration`` for ax ay az, ``wrench`` for f_t tau_x tau_y tau_z,
        else ``other``.
    """

    name: str
    A: np.ndarray
    B: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    position_indices: tuple = (0, 1, 2)
    state_names: tuple = field(default=())
    input_names: tuple = field(default=())
    input_limits: tuple = field(default=())
    C: np.ndarray | None = None
    Q_e: np.ndarray | None = None
    Q_self: np.ndarray | None = None
    output_names: tuple = field(default=())
    input_kind: str = ''

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ModelError(f'name must be a non-empty string, got {self.name!r}')
        A = _finite_matrix(f'{self.name}.A', self.A)
        d = A.shape[0]
        if A.shape != (d, d):
            raise ModelError(f'{self.name}.A must be square, got shape {A.shape}')
        B = _finite_matrix(f'{self.name}.B', self.B)
        if B.shape[0] != d:
            raise ModelError(f'{self.name}.B must have {d} rows, got shape {B.shape}')
        du = B.shape[1]
        Q = _finite_matrix(f'{self.name}.Q', self.Q, (d, d))
        R = _finite_matrix(f'{self.name}.R', self.R, (du, du))
        _check_psd(f'{self.name}.Q', Q)
        if not np.allclose(R, R.T):
            raise ModelError(f'{self.name}.R must be symmetric')
        if np.linalg.eigvalsh(R).min() <= 0:
            raise ModelError(f'{self.name}.R must be positive definite')
        C = np.eye(d) if self.C is None else _finite_matrix(f'{self.name}.C', self.C)
        if C.shape[1:] != (d,) or C.shape[0] < 1:
            raise ModelError(f'{self.name}.C must have shape (p, {d}) with p ≥ 1, got '
                             f'{C.shape}')
        p = C.shape[0]
        Q_e = Q if self.Q_e is None else _finite_matrix(f'{self.name}.Q_e', self.Q_e,
                                                        (p, p))
        Q_self = (np.zeros((d, d)) if self.Q_self is None
                  else _finite_matrix(f'{self.name}.Q_self', self.Q_self, (d, d)))
        for label, weight in (('Q_e', Q_e), ('Q_self', Q_self)):
            _check_psd(f'{self.name}.{label}', weight)
        positions = tuple(int(i) for i in self.position_indices)
        if len(positions) != 3 or not all(0 <= i < d for i in positions):
            raise ModelError(
                f'{self.name}.position_indices must be 3 indices into a {d}-state, '
                f'got {self.position_indices!r}')
        state_names = tuple(self.state_names) or tuple(f'x{i}' for i in range(d))
        input_names = tuple(self.input_names) or tuple(f'u{i}' for i in range(du))
        if len(state_names) != d:
            raise ModelError(f'{self.name}.state_names must have {d} names')
        if len(input_names) != du:
            raise ModelError(f'{self.name}.input_names must have {du} names')
        try:
            limits = tuple(float(v) for v in np.asarray(self.input_limits, dtype=float).ravel())
        except (TypeError, ValueError):
            limits = (math.nan,)
        if limits and (len(limits) != du or not all(v > 0 for v in limits)):
            raise ModelError(f'{self.name}.input_limits must be {du} numbers > 0 (inf: '
                             f'unlimited), got {list(self.input_limits)!r}')
        object.__setattr__(self, 'input_limits', limits)
        output_names = (tuple(self.output_names) if self.output_names
                        else state_names if self.C is None
                        else tuple(f'y{i}' for i in range(p)))
        if len(output_names) != p:
            raise ModelError(f'{self.name}.output_names must have {p} names (rows of C), '
                             f'got {len(output_names)}')
        input_kind = self.input_kind or _default_input_kind(input_names)
        if input_kind not in INPUT_KINDS:
            raise ModelError(f'{self.name}.input_kind = {self.input_kind!r} must be one of '
                             f'{list(INPUT_KINDS)}')
        object.__setattr__(self, 'input_kind', input_kind)
        lam = _uncontrollable_mode(A, B)
        if lam is not None:
            raise ModelError(f'model {self.name!r} is not stabilizable: (A, B) has an '
                             f'uncontrollable mode λ = {_format_eigenvalue(lam)} with '
                             'Re(λ) ≥ 0')
        lam = _uncontrollable_mode(A.T, Q.T)
        if lam is not None:
            raise ModelError(f'model {self.name!r} is not detectable: (Q, A) leaves the mode '
                             f'λ = {_format_eigenvalue(lam)} with Re(λ) ≥ 0 unweighted')
        for attr, value in (('A', A), ('B', B), ('Q', Q), ('R', R), ('C', C), ('Q_e', Q_e),
                            ('Q_self', Q_self)):
            if attr == 'Q_e' and value is Q:
                value = Q.copy()
            value.setflags(write=False)
            object.__setattr__(self, attr, value)
        object.__setattr__(self, 'position_indices', positions)
        object.__setattr__(self, 'state_names', state_names)
        object.__setattr__(self, 'input_names', input_names)
        object.__setattr__(self, 'output_names', output_names)

    @property
    def state_dim(self) -> int:
        return self.A.shape[0]

    @property
    def input_dim(self) -> int:
        return self.B.shape[1]

    def positions(self, states: np.ndarray) -> np.ndarray:
        """Positions (..., 3) in metres of states (..., d)."""
        return np.asarray(states)[..., list(self.position_indices)]

    def check_states(self, name: str, states) -> np.ndarray:
        """Validate a (k, d) or (d,) array of states, naming ``name`` in errors."""
        array = np.asarray(states, dtype=float)
        if array.shape[-1:] != (self.state_dim,) or array.ndim not in (1, 2):
            raise ModelError(f'{name} must have shape (k, {self.state_dim}) for model '
                             f'{self.name!r}, got {array.shape}')
        bad = ~np.isfinite(array)
        if bad.any():
            where = np.argwhere(bad)[0]
            raise ModelError(f'{name}{where.tolist()} is {array[tuple(where)]}: '
                             'states must be finite')
        return array

    def limit_inputs(self, u: np.ndarray):
        """Commands (k, du) clamped to ``input_limits``, and how many rows were clamped."""
        u = np.asarray(u, dtype=float)
        if not self.input_limits:
            return u, 0
        limits = np.asarray(self.input_limits)
        clamped = np.clip(u, -limits, limits)
        return clamped, int(np.any(clamped != u, axis=-1).sum())

    def safe_input(self) -> np.ndarray:
        """The command (du,) to hold when the policy has no fresh state to act on.

        The input of the model's trim: every model here is linear about it with the trim
        removed (ẋ = A x + B u holds at rest with u = 0), so it is zero: no acceleration
        for the double integrator, hover thrust and no torque for the quadcopter.
        """
        return np.zeros(self.input_dim)

    def equilibrium_residual(self, state: np.ndarray) -> float:
        """‖A g‖ relative to ‖A‖‖g‖: zero when ``g`` is a rest state with u = 0."""
        scale = np.linalg.norm(self.A) * max(np.linalg.norm(state), 1.0)
        return float(np.linalg.norm(self.A @ state) / max(scale, 1e-300))


#: What a model's inputs can be physically (:attr:`LinearModel.input_kind`).
INPUT_KINDS = ('acceleration', 'velocity', 'wrench', 'other')


def _default_input_kind(input_names: tuple) -> str:
    if input_names == ('ax', 'ay', 'az'):
        return 'acceleration'
    if input_names == ('f_t', 'tau_x', 'tau_y', 'tau_z'):
        return 'wrench'
    return 'other'


#: Output names of every built-in: world position (m) and velocity (m/s), REP-103.
WORLD_POSITION_VELOCITY = ('x', 'y', 'z', 'vx', 'vy', 'vz')


def double_integrator() -> LinearModel:
    """3-D double integrator of the paper: x y z vx vy vz, inputs ax ay az (m/s²).

    Its tracked outputs are its whole state (C = I, Q_e = Q).
    """
    A = np.zeros((6, 6))
    A[:3, 3:] = np.eye(3)
    B = np.zeros((6, 3))
    B[3:, :] = np.eye(3)
    return LinearModel(
        name='double_integrator', A=A, B=B,
        Q=np.diag([1e3, 1e3, 1e3, 0.0, 0.0, 0.0]), R=np.eye(3),
        state_names=WORLD_POSITION_VELOCITY, input_names=('ax', 'ay', 'az'))


def linearized_quadcopter(mass: float = 0.1, Ixx: float = 0.00062, Iyy: float = 0.00113,
                          Izz: float | None = None, g: float = 9.81) -> LinearModel:
    """Linearized quadcopter of the paper (Sabatino 2015), hover trim removed.

    States ``x y z ψ θ φ u v w p q r`` (m, rad, m/s, rad/s); inputs
    ``f_t τx τy τz`` (N, N·m), thrust measured from the hover trim.

    Tracked outputs (``C``, 6 × 12): world position and velocity ``x y z vx vy vz``,
    the same outputs as the double integrator's state. At the linearization (hover,
    level, ψ = 0) the body velocity ``u v w`` is the world velocity to first order, and
    the linear model says so exactly (ẋ = u, ẏ = v, ż = w), so C picks the rows
    x y z u v w. ``Q_e`` weighs the position error as the paper's Q does (10³ per axis,
    velocities 0). The yaw angle ψ is free at hover (any ψ is a rest state) and no output
    sees it, so output tracking needs ``Q_self`` on the yaw rate r (weight 1, which puts
    the yaw-rate pole at 1/Izz ≈ 635 rad/s): without it the yaw double integrator
    (ψ̇ = r, ṙ = τz / Izz) is a mode the cost cannot see. ψ itself stays unweighted, so
    the hover rest state x̄ is free in ψ and the cost does not depend on it.
    """
    if Izz is None:
        Izz = 0.9 * (Ixx + Iyy)
    A = np.zeros((12, 12))
    A[0, 6] = A[1, 7] = A[2, 8] = 1.0      # ẋ = u, ẏ = v, ż = w
    A[3, 11] = A[4, 10] = A[5, 9] = 1.0    # ψ̇ = r, θ̇ = q, φ̇ = p
    A[6, 4] = -g                           # u̇ = −g θ
    A[7, 5] = g                            # v̇ = g φ
    B = np.zeros((12, 4))
    B[8, 0] = -1.0 / mass                  # ẇ = −f_t / m
    B[9, 1] = 1.0 / Ixx
    B[10, 2] = 1.0 / Iyy
    B[11, 3] = 1.0 / Izz
    return LinearModel(
        name='quadcopter', A=A, B=B,
        Q=np.diag([1e3] * 6 + [0.0] * 6), R=np.eye(4),
        state_names=('x', 'y', 'z', 'psi', 'theta', 'phi', 'u', 'v', 'w', 'p', 'q', 'r'),
        input_names=('f_t', 'tau_x', 'tau_y', 'tau_z'),
        C=np.eye(12)[[0, 1, 2, 6, 7, 8]], Q_e=np.diag([1e3] * 3 + [0.0] * 3),
        Q_self=np.diag([0.0] * 11 + [1.0]), output_names=WORLD_POSITION_VELOCITY)


#: The output-tracking fields of :class:`LinearModel` (all optional in a scenario).
OUTPUT_FIELDS = ('C', 'Q_e', 'Q_self', 'output_names')

BUILTIN_MODELS = {
    'double_integrator': double_integrator,
    'quadcopter': linearized_quadcopter,
}


def get_model(name: str) -> LinearModel:
    """A built-in model by name."""
    try:
        return BUILTIN_MODELS[name]()
    except KeyError:
        raise ModelError(f'unknown model {name!r}; built-ins are '
                         f'{sorted(BUILTIN_MODELS)}') from None


def model_from_dict(name: str, spec) -> LinearModel:
    """Build a model from a scenario entry: a built-in name or a dict of matrices.

    A dict may name ``base`` (a built-in) and override any of its fields, or give
    ``A, B, Q, R`` and optionally ``position_indices``, ``state_names``, ``input_names``
    and the output-tracking fields ``C``, ``Q_e``, ``Q_self``, ``output_names``
    (defaults: C = I, Q_e = Q, Q_self = 0, outputs named as the states).
    """
    if isinstance(spec, str):
        if spec not in BUILTIN_MODELS:
            raise ModelError(f'{name} = {spec!r} is not a built-in model; built-ins '
                             f'are {sorted(BUILTIN_MODELS)}')
        model = get_model(spec)
        return model if name == spec else _renamed(model, name)
    if not isinstance(spec, dict):
        raise ModelError(f'models.{name} must be a built-in name or a mapping, got {spec!r}')
    known = {'base', 'A', 'B', 'Q', 'R', 'position_indices', 'state_names', 'input_names',
             'input_limits', 'input_kind', *OUTPUT_FIELDS}
    unknown = set(spec) - known
    if unknown:
        raise ModelError(f'models.{name} has unknown fields {sorted(unknown)}')
    if 'base' in spec:
        base = get_model(spec['base'])
        fields = {'A': base.A, 'B': base.B, 'Q': base.Q, 'R': base.R,
                  'position_indices': base.position_indices,
                  'state_names': base.state_names, 'input_names': base.input_names,
                  **{k: getattr(base, k) for k in OUTPUT_FIELDS}}
        if 'input_names' not in spec:
            fields['input_kind'] = base.input_kind
    else:
        missing = {'A', 'B', 'Q', 'R'} - set(spec)
        if missing:
            raise ModelError(f'models.{name} is missing {sorted(missing)}')
        fields = {}
    fields.update({k: v for k, v in spec.items() if k != 'base'})
    return LinearModel(name=name, **fields)


def _renamed(model: LinearModel, name: str) -> LinearModel:
    return LinearModel(name=name, A=model.A, B=model.B, Q=model.Q, R=model.R,
                       position_indices=model.position_indices,
                       state_names=model.state_names, input_names=model.input_names,
                       input_limits=model.input_limits, input_kind=model.input_kind,
                       **{k: getattr(model, k) for k in OUTPUT_FIELDS})


def model_to_dict(model: LinearModel):
    """The inverse of :func:`model_from_dict`: a built-in name or plain lists.

    Output-tracking fields are written only where they differ from their defaults.
    """
    if model.name in BUILTIN_MODELS:
        builtin = get_model(model.name)
        if (all(np.array_equal(getattr(builtin, k), getattr(model, k))
                for k in ('A', 'B', 'Q', 'R', 'C', 'Q_e', 'Q_self'))
                and builtin.output_names == model.output_names
                and builtin.input_kind == model.input_kind
                and not model.input_limits):
            return model.name
    spec = {'A': model.A.tolist(), 'B': model.B.tolist(), 'Q': model.Q.tolist(),
            'R': model.R.tolist(), 'position_indices': list(model.position_indices),
            'state_names': list(model.state_names), 'input_names': list(model.input_names)}
    if model.input_limits:
        spec['input_limits'] = list(model.input_limits)
    d = model.state_dim
    if not np.array_equal(model.C, np.eye(d)):
        spec['C'] = model.C.tolist()
    if not np.array_equal(model.Q_e, model.Q):
        spec['Q_e'] = model.Q_e.tolist()
    if np.any(model.Q_self):
        spec['Q_self'] = model.Q_self.tolist()
    if model.output_names != model.state_names:
        spec['output_names'] = list(model.output_names)
    if model.input_kind != _default_input_kind(model.input_names):
        spec['input_kind'] = model.input_kind
    return spec
