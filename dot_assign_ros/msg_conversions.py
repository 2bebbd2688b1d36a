# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Pure conversions between model states, inputs and sim time and ROS 2 messages.

Nothing here builds a node or needs ``rclpy.init``; it imports only message classes
(and no rclpy). The topics are laid out in docs/TOPICS.md. Units are REP-103
(m, s, rad, N, N·m); states are in the world frame ``map`` (REP-105).

Every float a message field holds round-trips bit-exactly (Python float →
float64 field → float). Bad input raises :class:`ConversionError` naming the
field and the value.

What Odometry can hold
----------------------
* The double integrator (and any model whose ``state_names`` are exactly
  ``x y z vx vy vz``) exactly: position, and ``twist.linear`` = velocity. The body
  frame of a point mass is aligned with the world, so body velocity = world velocity
  (REP-105 puts the twist in ``child_frame_id``); orientation is the identity.
* The quadcopter ``x y z ψ θ φ u v w p q r`` only up to the Euler branch: the
  attitude is stored as a quaternion, from which :func:`odometry_to_state` returns the
  principal angles ψ, φ ∈ (−π, π], θ ∈ [−π/2, π/2]. The linearized model's angles are
  plain states that may leave those ranges (the paper draws attitudes in U(−2π, 2π)),
  so the graph sends the exact state on ``/<entity>/state`` as a
  ``sensor_msgs/JointState`` (:func:`state_to_joint_state`: stamped, one named
  ``position`` per state) and Odometry is a view of the same physical pose.
* Any other model: Odometry is a view only (position, identity orientation, zero
  twist) and cannot be converted back; its exact state also travels as a JointState
  on ``/<entity>/state``.
"""

from __future__ import annotations

from fractions import Fraction
import functools
import math
import re

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import AccelStamped, WrenchStamped
from nav_msgs.msg import Odometry
import numpy as np
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState

from .core import kinds
from .core.estimation import ATTITUDE_STATES
from .core.kinds import EntityStatus, EventKind, Policy
from .core.run import RunEvent, RunSummary
from .core.scenario import agent_name, target_name
from .core.world import WorldStatus

__all__ = [
    'ConversionError',
    'ros_type_name',
    'is_message_of',
    'to_stamp',
    'stamp_parts',
    'stamp_to_seconds',
    'stamp_to_step',
    'odometry_is_exact',
    'odometry_fields',
    'state_to_odometry',
    'odometry_fields_to_state',
    'odometry_to_state',
    'joint_state_position',
    'state_to_joint_state',
    'joint_state_fields_to_state',
    'joint_state_to_state',
    'pose_to_measurement',
    'pose_fields_to_measurement',
    'command_message_type',
    'command_fields',
    'command_to_msg',
    'msg_to_command',
    'point_to_array',
    'set_vector',
    'entity_index',
    'plan_to_msg',
    'msg_to_plan',
    'sim_status_to_msg',
    'msg_to_sim_status',
    'event_to_msg',
    'msg_to_event',
    'summary_to_msg',
    'msg_to_summary',
]

POINT_MASS_STATES = ('x', 'y', 'z', 'vx', 'vy', 'vz')
QUADCOPTER_STATES = ('x', 'y', 'z', 'psi', 'theta', 'phi', 'u', 'v', 'w', 'p', 'q', 'r')
ACCEL_INPUTS = ('ax', 'ay', 'az')
WRENCH_INPUTS = ('f_t', 'tau_x', 'tau_y', 'tau_z')

STEP_TOLERANCE = 1e-6
"""Largest distance (s) of a stamp from a step boundary that :func:`stamp_to_step` accepts."""

QUATERNION_NORM_TOLERANCE = 1e-6

_NS_PER_S = 10 ** 9
_MAX_SEC = 2 ** 31 - 1  # Time.sec is int32


class ConversionError(ValueError):
    """A value or message cannot be converted; the message names the field."""


# --- helpers ---------------------------------------------------------------------------

def _finite(name: str, value) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ConversionError(f'{name} is {value}')
    return value


def _vector(name: str, values, size: int, expected: str) -> np.ndarray:
    """Validate a (size,) vector of finite floats; ``expected`` ends the size error."""
    array = np.asarray(values, dtype=float)
    if array.ndim != 1 or array.shape[0] != size:
        count = array.shape[0] if array.ndim == 1 else f'shape {array.shape}'
        raise ConversionError(f'{name} has {count} values, {expected}')
    if not np.isfinite(array).all():
        bad = np.flatnonzero(~np.isfinite(array))[0]
        raise ConversionError(f'{name}[{bad}] is {array[bad]}')
    return array


def _states(name: str, values, model) -> np.ndarray:
    return _vector(name, values, model.state_dim,
                   f'model {model.name!r} has {model.state_dim} states')


def ros_type_name(msg_type) -> str:
    """'nav_msgs/msg/Odometry' for ``nav_msgs.msg.Odometry``."""
    package = msg_type.__module__.split('.')[0]
    return f'{package}/msg/{msg_type.__name__}'


def is_message_of(msg, msg_type) -> bool:
    """Whether ``msg`` is a ``msg_type``.

    An rclpy message, or the dataclass rosbags decodes one into (same fields, ``__msgtype__`` = the
    ROS type name).
    """
    return (isinstance(msg, msg_type)
            or getattr(type(msg), '__msgtype__', None) == ros_type_name(msg_type))


def _set_xyz(vector, values) -> None:
    vector.x, vector.y, vector.z = (values.tolist() if isinstance(values, np.ndarray)
                                    else map(float, values))


def set_vector(vector, values) -> None:
    """Set the x y z of a Vector3 or Point from 3 floats (..., a (3,) array)."""
    _set_xyz(vector, values)


def _finite_fields(message, axes: str, name: str) -> list:
    """The float fields ``axes`` of ``message``, checked finite (errors name the field)."""
    values = [float(getattr(message, axis)) for axis in axes]
    if not all(map(math.isfinite, values)):
        axis = next(a for a, v in zip(axes, values) if not math.isfinite(v))
        raise ConversionError(f'{name}.{axis} is {values[axes.index(axis)]}')
    return values


def point_to_array(point, name: str = 'point') -> np.ndarray:
    """The (3,) float array of a Point or Vector3, checked finite.

    Parameters
    ----------
    point : geometry_msgs.msg.Point or Vector3
    name : str
        Field name used in errors, e.g. ``'Odometry.pose.pose.position'``.
    """
    return np.array(_finite_fields(point, 'xyz', name))


def _finite_axes(name: str, values, axes: str) -> np.ndarray:
    """A copy of the floats ``values`` (one per letter of ``axes``), checked finite.

    The error names the field: ``Odometry.pose.pose.position.y is nan``.
    """
    array = np.array(values, dtype=float)
    if not np.isfinite(array).all():
        k = int(np.flatnonzero(~np.isfinite(array))[0])
        raise ConversionError(f'{name}.{axes[k]} is {float(array[k])}')
    return array


def _quaternion_to_array(q, name: str) -> np.ndarray:
    """(4,) x y z w of a Quaternion, checked finite and of unit norm."""
    return _unit_quaternion(name, (q.x, q.y, q.z, q.w))


def _unit_quaternion(name: str, values) -> np.ndarray:
    """(4,) x y z w, checked finite and of unit norm."""
    return _check_unit_norm(name, _finite_axes(name, values, 'xyzw'))


def _check_unit_norm(name: str, array: np.ndarray) -> np.ndarray:
    """``array``, a finite quaternion (4,), if its norm is 1 within the tolerance."""
    norm = math.sqrt(float(array @ array))
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise ConversionError(f'{name} has norm {norm}, must be 1 within '
                              f'{QUATERNION_NORM_TOLERANCE}')
    return array


def _zyx_angles(quaternion: np.ndarray) -> np.ndarray:
    """Principal ZYX Euler angles (ψ, θ, φ) (rad) of a unit quaternion (x y z w).

    Not ``Rotation.as_euler('ZYX')``: scipy treats every attitude within about 1e-7 rad
    of θ = ±π/2 as gimbal lock, sets φ = 0 and warns, which moves the rotation by up to
    about 2e-7. Here ψ comes from the first column of R = Rz(ψ) Ry(θ) Rx(φ), and θ, φ
    from Rz(ψ)ᵀ R = Ry(θ) Rx(φ), so the angles reproduce R to rounding error everywhere
    (at gimbal lock ψ is whatever the rounding gives, φ makes up the rest).
    """
    R = Rotation.from_quat(quaternion).as_matrix()
    psi = math.atan2(R[1, 0], R[0, 0])
    c, s = math.cos(psi), math.sin(psi)
    theta = math.atan2(-R[2, 0], c * R[0, 0] + s * R[1, 0])
    phi = math.atan2(s * R[0, 2] - c * R[1, 2], c * R[1, 1] - s * R[0, 1])
    # atan2 returns [−π, π]; the branch is (−π, π].
    psi, phi = (a + 2 * math.pi if a <= -math.pi else a for a in (psi, phi))
    return np.array([psi, theta, phi])


def _is_quadcopter(model) -> bool:
    # By state names, so a renamed copy (``{'base': 'quadcopter'}``) is one too.
    return tuple(model.state_names) == QUADCOPTER_STATES


# --- stamps ----------------------------------------------------------------------------

def to_stamp(seconds: float) -> Time:
    """Sim time ``seconds`` (s, finite, ≥ 0) as a Time, rounded to the nearest ns."""
    sec, nanosec = stamp_parts(seconds)
    return Time(sec=sec, nanosec=nanosec)


def _set_stamp(stamp: Time, seconds: float) -> None:
    stamp.sec, stamp.nanosec = stamp_parts(seconds)


def stamp_parts(seconds: float) -> tuple:
    """(sec, nanosec) of sim time ``seconds`` (s, finite, ≥ 0), rounded to the nearest ns.

    What :func:`to_stamp` puts in a Time, and what a fixed-layout encoder
    (:meth:`msg_codec.Encoder.encode`) takes as the stamp. :class:`ConversionError` for a
    negative or non-finite time or one past Time.sec's int32.
    """
    return _stamp_parts(float(seconds))


@functools.lru_cache(maxsize=64)   # a step stamps every entity's message with one time
def _stamp_parts(value: float) -> tuple:
    if not math.isfinite(value) or value < 0:
        raise ConversionError(f'stamp seconds is {value}: must be finite and >= 0')
    ns = round(Fraction(value) * _NS_PER_S)  # exact, unlike value * 1e9
    sec, nanosec = divmod(ns, _NS_PER_S)
    if sec > _MAX_SEC:
        raise ConversionError(f'stamp seconds is {value}: Time.sec holds at most {_MAX_SEC}')
    return sec, nanosec


def _stamp_ns(stamp) -> int:
    if not 0 <= stamp.nanosec < _NS_PER_S:
        raise ConversionError(f'Time.nanosec is {stamp.nanosec}: must be in [0, 10**9)')
    return stamp.sec * _NS_PER_S + stamp.nanosec


def stamp_to_seconds(stamp) -> float:
    """Seconds (s) of a ``builtin_interfaces.msg.Time``, correctly rounded to a float."""
    return _stamp_ns(stamp) / _NS_PER_S  # int / int: correctly rounded


def stamp_to_step(stamp, period: float) -> int:
    """Index k of the step ``t_k = k * period`` that ``stamp`` marks.

    Raises :class:`ConversionError` if the stamp is negative or more than
    ``STEP_TOLERANCE`` (1 µs) from the nearest ``k * period``.
    """
    period = float(period)
    if not math.isfinite(period) or period <= 0:
        raise ConversionError(f'period is {period}: must be finite and > 0')
    ns = _stamp_ns(stamp)
    if ns < 0:
        raise ConversionError(f'stamp is {ns / _NS_PER_S} s: steps start at 0')
    t = ns / _NS_PER_S
    k = round(t / period)
    offset = abs(t - k * period)
    if offset > STEP_TOLERANCE:
        raise ConversionError(f'stamp {t!r} s is {offset:.3g} s off step {k} of period '
                              f'{period!r} s (tolerance {STEP_TOLERANCE} s)')
    return k


# --- odometry --------------------------------------------------------------------------

def odometry_is_exact(model) -> bool:
    """True when Odometry holds every state of ``model`` exactly (states x y z vx vy vz)."""
    return tuple(model.state_names) == POINT_MASS_STATES


def state_to_odometry(state, model, stamp_seconds: float, frame_id: str = 'map',
                      child_frame_id: str = '', out: Odometry | None = None) -> Odometry:
    """The Odometry view of one state.

    Parameters
    ----------
    state : array (d,)
        State of ``model`` (m, rad, m/s, rad/s).
    model : LinearModel
    stamp_seconds : float
        Sim time (s) for ``header.stamp``.
    frame_id, child_frame_id : str
        World frame of the pose; body frame of the twist (REP-105).
    out : Odometry, optional
        An empty Odometry, or one this function filled before for the same model, to fill
        and return instead of a new one (a publisher that sends an entity's state every
        step reuses one: building an Odometry costs more than filling it).

    Returns
    -------
    nav_msgs.msg.Odometry
        Point mass: position x y z, identity orientation, ``twist.linear`` = vx vy vz.
        Quadcopter: position x y z, orientation the unit quaternion (x y z w) of the ZYX
        Euler angles (yaw ψ about z, pitch θ about y, roll φ about x),
        ``twist.linear`` = body velocity u v w, ``twist.angular`` = body rates p q r.
        Other models: position from ``model.position_indices``, identity orientation,
        zero twist. Covariances are zero.
    """
    position, orientation, linear, angular = odometry_fields(state, model)
    msg = Odometry() if out is None else out
    _set_stamp(msg.header.stamp, stamp_seconds)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    pose, twist = msg.pose.pose, msg.twist.twist
    pose.position.x, pose.position.y, pose.position.z = position
    o = pose.orientation
    o.x, o.y, o.z, o.w = orientation
    twist.linear.x, twist.linear.y, twist.linear.z = linear
    twist.angular.x, twist.angular.y, twist.angular.z = angular
    return msg


_IDENTITY = (0.0, 0.0, 0.0, 1.0)
_ZERO = (0.0, 0.0, 0.0)


def odometry_fields(state, model) -> tuple:
    """The float fields of the Odometry view of ``state`` (d,), as state_to_odometry sets them.

    Returns
    -------
    position, orientation, linear, angular : list of float
        ``pose.pose.position`` (3,) (m), ``pose.pose.orientation`` (4,) x y z w,
        ``twist.twist.linear`` (3,) (m/s) and ``twist.twist.angular`` (3,) (rad/s), as
        :func:`state_to_odometry` documents them per model; in the order of the leaf fields
        of a fixed-layout Odometry encoder (``msg_codec``: ``position``, ``orientation``,
        ``linear``, ``angular``). :class:`ConversionError` names a non-finite state
        (``state[4] is nan``).
    """
    x = _states('state', state, model)
    if odometry_is_exact(model):
        return x[0:3].tolist(), _IDENTITY, x[3:6].tolist(), _ZERO
    if _is_quadcopter(model):
        q = Rotation.from_euler('ZYX', x[3:6]).as_quat()
        q /= np.linalg.norm(q)
        return x[0:3].tolist(), q.tolist(), x[6:9].tolist(), x[9:12].tolist()
    return np.asarray(model.positions(x), dtype=float).tolist(), _IDENTITY, _ZERO, _ZERO


def odometry_to_state(msg: Odometry, model) -> np.ndarray:
    """The state (d,) of ``model`` held by an Odometry; inverse of :func:`state_to_odometry`.

    For the quadcopter the Euler angles come back on the principal branch
    ψ, φ ∈ (−π, π], θ ∈ [−π/2, π/2]: the same physical attitude, but not the
    linearized model's angles when those lie outside the branch (use the exact
    ``state`` topic, :func:`joint_state_to_state`, for those). Inside the branch the
    angles are recovered to rounding error times 1/cos θ; at θ = ±π/2 (gimbal lock) only
    ψ − φ or ψ + φ is determined, and the angles returned are one valid split of it.

    Raises :class:`ConversionError` for non-finite fields, a quaternion whose norm is
    not 1 within 1e-6, or a model Odometry cannot hold. Covariances are ignored.
    """
    p, o = msg.pose.pose.position, msg.pose.pose.orientation
    v, w = msg.twist.twist.linear, msg.twist.twist.angular
    return odometry_fields_to_state((p.x, p.y, p.z), (o.x, o.y, o.z, o.w), (v.x, v.y, v.z),
                                    (w.x, w.y, w.z), model)


#: (field, axes, index of its first float) of the 13 floats odometry_fields_to_state checks.
_ODOMETRY_LEAVES = (('Odometry.pose.pose.position', 'xyz', 0),
                    ('Odometry.pose.pose.orientation', 'xyzw', 3),
                    ('Odometry.twist.twist.linear', 'xyz', 7),
                    ('Odometry.twist.twist.angular', 'xyz', 10))
_POSITION_LINEAR = np.array([0, 1, 2, 7, 8, 9])


def odometry_fields_to_state(position, orientation, linear, angular, model) -> np.ndarray:
    """The state (d,) of ``model`` from an Odometry's float fields (:func:`odometry_to_state`).

    ``position`` (3,), ``orientation`` (4,) x y z w, ``linear`` (3,), ``angular`` (3,):
    the message's leaf fields however they were read (an rclpy or rosbags message, or the
    arrays a fixed-layout reader gives, ``msg_codec``). Checked as :func:`odometry_to_state`
    says, with the same errors (``Odometry.pose.pose.position.y is nan``); the state is a
    new array, never a view of the fields.
    """
    values = np.concatenate([position, orientation, linear, angular], dtype=float)
    if values.shape != (13,):
        raise ConversionError(f'Odometry fields have {values.size} floats, must have 3 + 4 + 3 '
                              '+ 3 (position, orientation, linear, angular)')
    finite = np.isfinite(values)
    bad = -1 if finite.all() else int(np.flatnonzero(~finite)[0])
    if 0 <= bad < 7:                      # checked in the order of the fields
        name, axes, first = _ODOMETRY_LEAVES[0 if bad < 3 else 1]
        raise ConversionError(f'{name}.{axes[bad - first]} is {float(values[bad])}')
    _check_unit_norm('Odometry.pose.pose.orientation', values[3:7])
    if bad >= 7:
        name, axes, first = _ODOMETRY_LEAVES[2 if bad < 10 else 3]
        raise ConversionError(f'{name}.{axes[bad - first]} is {float(values[bad])}')
    if odometry_is_exact(model):
        return values[_POSITION_LINEAR]
    if _is_quadcopter(model):
        return np.concatenate([values[0:3], _zyx_angles(values[3:7]), values[7:13]])
    raise ConversionError(
        f'Odometry cannot hold the state of model {model.name!r} '
        f'({",".join(model.state_names)}); read its JointState state topic')


# --- exact state -----------------------------------------------------------------------

def state_to_joint_state(state, model, stamp_seconds: float,
                         frame_id: str = 'map', out: JointState | None = None) -> JointState:
    """The exact state (d,) as a JointState (the ``/<entity>/state`` topic).

    Parameters
    ----------
    state : array (d,)
        State of ``model`` (m, rad, m/s, rad/s), finite.
    model : LinearModel
    stamp_seconds : float
        Sim time (s) for ``header.stamp``.
    frame_id : str
        World frame the state is expressed in (REP-105).
    out : JointState, optional
        An empty JointState, or one this function filled before for the same model, to
        fill and return instead of a new one.

    Returns
    -------
    sensor_msgs.msg.JointState
        ``name`` = ``model.state_names`` in order, ``position`` = the d state values
        (every state, not only positions: JointState is used as a named float64 vector
        with a header), ``velocity`` and ``effort`` empty.
    """
    position = joint_state_position(state, model)
    msg = JointState() if out is None else out
    _set_stamp(msg.header.stamp, stamp_seconds)
    msg.header.frame_id = frame_id
    if out is None or not msg.name:
        msg.name = [str(name) for name in model.state_names]
    msg.position = position
    return msg


def joint_state_position(state, model) -> list:
    """``JointState.position`` for ``state`` (d,): its d floats, checked finite (``state[k]``)."""
    return _states('state', state, model).tolist()


def joint_state_to_state(msg: JointState, model) -> np.ndarray:
    """The state (d,) in a JointState; inverse of :func:`state_to_joint_state`, bit-exact.

    Checks that ``position`` has d values, that ``name`` is ``model.state_names`` in
    order, that ``velocity`` and ``effort`` are empty (the whole state is in
    ``position``, so a filled ``velocity`` means a sender that splits the state
    differently; it is rejected, not ignored), and that the values are finite. The
    header is not checked (read ``msg.header.stamp`` for the time). A model is known
    only by its state names, so a renamed copy (``{'base': 'quadcopter'}``) reads
    the same messages as its base.
    """
    return joint_state_fields_to_state(msg.name, msg.position, msg.velocity, msg.effort, model)


def joint_state_fields_to_state(name, position, velocity, effort, model) -> np.ndarray:
    """The state (d,) from a JointState's fields (:func:`joint_state_to_state`).

    ``name`` (strings), ``position``, ``velocity``, ``effort`` (floats): the message's fields
    however they were read (an rclpy or rosbags message, or what a fixed-layout reader gives,
    ``msg_codec``). Checked as :func:`joint_state_to_state` says, with its errors; the state
    is a new array, never a view of ``position``.
    """
    d = model.state_dim
    if len(position) != d:
        raise ConversionError(f'JointState.position has {len(position)} values, '
                              f'model {model.name!r} has {d} states')
    names, expected = list(name), [str(n) for n in model.state_names]
    if names != expected:
        if len(names) != d:
            detail = f' has {len(names)} names'
        else:
            k = next(k for k, (a, b) in enumerate(zip(names, expected)) if a != b)
            detail = f'[{k}] is {names[k]!r}, expected {expected[k]!r}'
        raise ConversionError(f'JointState.name{detail}: model {model.name!r} has states '
                              f'{",".join(expected)}')
    for field_name, values in (('velocity', velocity), ('effort', effort)):
        count = len(values)
        if count:
            raise ConversionError(f'JointState.{field_name} has {count} values, must be '
                                  'empty: the state is all in JointState.position')
    return _states('JointState.position', np.array(position, dtype=float), model)


# --- poses -----------------------------------------------------------------------------

def pose_to_measurement(msg, model) -> np.ndarray:
    """What a ``geometry_msgs/PoseStamped`` measures of ``model``'s state.

    The rows of :func:`~.core.estimation.pose_rows`: the position (3,) (m), then the
    attitude angles ψ θ φ the model has (rad; the principal ZYX angles of the unit
    quaternion, as :func:`odometry_to_state`; the filter wraps the innovations, so the
    branch does not matter). Raises :class:`ConversionError` for non-finite fields or a
    quaternion whose norm is not 1 within 1e-6. The header is not checked.
    """
    p, q = msg.pose.position, msg.pose.orientation
    return pose_fields_to_measurement((p.x, p.y, p.z), (q.x, q.y, q.z, q.w), model)


def pose_fields_to_measurement(position, orientation, model) -> np.ndarray:
    """:func:`pose_to_measurement` of a PoseStamped's float fields, however they were read.

    ``position`` (3,) x y z, ``orientation`` (4,) x y z w (a message's, or the arrays of a
    fixed-layout reader, ``msg_codec``); the same checks and errors
    (``PoseStamped.pose.position.x is nan``).
    """
    position = _finite_axes('PoseStamped.pose.position', position, 'xyz')
    quaternion = _unit_quaternion('PoseStamped.pose.orientation', orientation)
    names = tuple(model.state_names)
    present = [k for k, name in enumerate(ATTITUDE_STATES) if name in names]
    if not present:
        return position
    return np.concatenate([position, _zyx_angles(quaternion)[present]])


# --- commands --------------------------------------------------------------------------

def command_message_type(model):
    """Command message class of ``model``, chosen by its input names.

    ``AccelStamped`` for inputs ax ay az (m/s²), ``WrenchStamped`` for inputs
    f_t tau_x tau_y tau_z (N, N·m); :class:`ConversionError` for any other model.
    """
    inputs = tuple(model.input_names)
    if inputs == ACCEL_INPUTS:
        return AccelStamped
    if inputs == WRENCH_INPUTS:
        return WrenchStamped
    raise ConversionError(f'no command message for model {model.name!r} with inputs '
                          f'{",".join(inputs)}; known: {",".join(ACCEL_INPUTS)} '
                          f'(AccelStamped), {",".join(WRENCH_INPUTS)} (WrenchStamped)')


def command_to_msg(u, model, stamp_seconds: float, frame_id: str, out=None):
    """The command message for input ``u`` (du,) of ``model``, stamped ``stamp_seconds`` s.

    AccelStamped: ``accel.linear`` = (ax, ay, az), ``accel.angular`` = 0.
    WrenchStamped: ``wrench.force`` = (0, 0, f_t), ``wrench.torque`` = (τx, τy, τz).
    ``out``, a message this function filled before for the same model, is filled again
    and returned instead of a new one.
    """
    kind = command_message_type(model)
    fields = command_fields(u, model)
    msg = kind() if out is None else out
    _set_stamp(msg.header.stamp, stamp_seconds)
    msg.header.frame_id = frame_id
    if kind is AccelStamped:
        _set_xyz(msg.accel.linear, fields[0])
    else:
        _set_xyz(msg.wrench.force, fields[0])
        _set_xyz(msg.wrench.torque, fields[1])
    return msg


def command_fields(u, model) -> tuple:
    """The float fields of the command for input ``u`` (du,), as :func:`command_to_msg` sets them.

    ``(accel.linear,)`` = ((ax, ay, az),) for AccelStamped (``accel.angular`` stays 0);
    ``(wrench.force, wrench.torque)`` = ((0, 0, f_t), (τx, τy, τz)) for WrenchStamped; lists of
    floats. :class:`ConversionError` names a non-finite or missing component
    (``AccelStamped: command[1] is nan``).
    """
    kind = command_message_type(model)
    array = _vector(f'{kind.__name__}: command', u, model.input_dim,
                    f'model {model.name!r} takes {model.input_dim}')
    if kind is AccelStamped:
        return (array.tolist(),)
    return [0.0, 0.0, float(array[0])], array[1:4].tolist()


def msg_to_command(msg, model) -> np.ndarray:
    """The input (du,) of ``model`` in a command message; inverse of :func:`command_to_msg`.

    Checks the message type, that every component is finite, and that components the
    model has no input for are zero (AccelStamped ``accel.angular``; WrenchStamped
    ``force.x``, ``force.y``).
    """
    kind = command_message_type(model)
    if not is_message_of(msg, kind):
        raise ConversionError(f'command is {type(msg).__name__}, model {model.name!r} '
                              f'takes {kind.__name__}')
    if kind is AccelStamped:
        u = point_to_array(msg.accel.linear, 'AccelStamped.accel.linear')
        _require_zero('AccelStamped.accel.angular', msg.accel.angular, 'xyz', model)
        return u
    force = point_to_array(msg.wrench.force, 'WrenchStamped.wrench.force')
    torque = point_to_array(msg.wrench.torque, 'WrenchStamped.wrench.torque')
    _require_zero('WrenchStamped.wrench.force', msg.wrench.force, 'xy', model)
    return np.concatenate([force[2:], torque])


def _require_zero(name: str, vector, axes: str, model) -> None:
    for axis in axes:
        value = _finite(f'{name}.{axis}', getattr(vector, axis))
        if value != 0.0:
            raise ConversionError(f'{name}.{axis} is {value}: model {model.name!r} has no '
                                  'input for it, must be 0')


# ---------------------------------------------------------------- plans and world status
# Plans, the sim's status, events and the run summary travel as
# diagnostic_msgs/DiagnosticArray: readable with `ros2 topic echo`, common_interfaces only.
# Numbers are written with repr(), so floats round-trip exactly.

PLAN_STATUS = 'plan'
SIM_STATUS = 'sim'
SUMMARY_STATUS = 'summary'
CAPTURE_STATUS = 'capture'
ENTITY_PREFIXES = ('agent', 'target')
INACTIVE_STATUSES = tuple(s.value for s in EntityStatus if s != EntityStatus.ACTIVE)
"""Entity statuses a sim status message lists (every entity not listed is 'active')."""

_INDEX = re.compile(r'(0|[1-9][0-9]*)')


def _key_values(values: dict) -> list:
    return [KeyValue(key=str(k), value=_format(v)) for k, v in values.items()]


def _format(value) -> str:
    if isinstance(value, (float, np.floating)):
        return repr(float(value))  # repr(np.float64(x)) is 'np.float64(x)' in numpy 2
    if isinstance(value, np.integer):
        return str(int(value))
    if isinstance(value, (list, tuple)):
        return ','.join(_format(v) for v in value)
    return str(value)


def _values(status) -> dict:
    return {kv.key: kv.value for kv in status.values}


def _text(values: dict, key: str, where: str) -> str:
    try:
        return values[key]
    except KeyError:
        raise ConversionError(f'{where}: missing value {key!r}') from None


def _float(values: dict, key: str, where: str, allow_inf: bool = False,
           allow_nan: bool = False) -> float:
    """The float of ``values[key]``: finite unless ``allow_inf`` / ``allow_nan``."""
    text = _text(values, key, where)
    try:
        value = float(text)
    except ValueError:
        raise ConversionError(f'{where}: value {key!r} = {text!r} is not a number') \
            from None
    if (math.isnan(value) and not allow_nan) or (math.isinf(value) and not allow_inf):
        raise ConversionError(f'{where}: value {key!r} is {value}')
    return value


def _int(values: dict, key: str, where: str) -> int:
    """The whole number ≥ 0 of ``values[key]``."""
    text = _text(values, key, where)
    try:
        value = int(text)
    except ValueError:
        raise ConversionError(f'{where}: value {key!r} = {text!r} is not an integer') \
            from None
    if value < 0:
        raise ConversionError(f'{where}: value {key!r} is {value}, must be >= 0')
    return value


def _whole_numbers(values: dict, key: str, where: str) -> list:
    """The comma-separated whole numbers ≥ 0 of ``values[key]``."""
    text = _text(values, key, where)
    return [_int({key: part}, key, where) for part in text.split(',') if part]


def _indices(values: dict, key: str, where: str, prefix: str) -> list:
    return [entity_index(name, prefix) for name in _text(values, key, where).split(',')
            if name]


def _head(msg, name: str, kind: str) -> dict:
    """The values of status 0 of ``msg``, which must be named ``name``."""
    if not msg.status:
        raise ConversionError(f'DiagnosticArray has no status; a {kind} message has '
                              f'status[0] named {name!r}')
    if msg.status[0].name != name:
        raise ConversionError(f'DiagnosticArray.status[0].name is {msg.status[0].name!r}, '
                              f'must be {name!r} for a {kind} message')
    return _values(msg.status[0])


def entity_index(name: str, prefix: str) -> int:
    """Index i of an entity named ``<prefix>_<i>`` (i written as ``str(i)``).

    ConversionError for any other name (``'robot_3'``, ``'agent_x'``, ``'agent_01'``).
    """
    head, _, tail = str(name).rpartition('_')
    if head != prefix or not _INDEX.fullmatch(tail):
        raise ConversionError(f'entity name {name!r} is not of the form {prefix}_<index>')
    return int(tail)


def plan_to_msg(plan, target_models: list, only_agent: int | None = None) -> DiagnosticArray:
    """A core Plan as a DiagnosticArray (``/plan``; with ``only_agent``, one agent's target).

    Status 0 (name ``plan``) holds the plan's totals; each further status is
    one agent (name ``agent_<i>``, message = its target's name, '' if none, and for an
    assigned agent the values ``target_model`` = ``target_models[j]`` and
    ``predicted_cost``). ``Plan.extra`` is not sent. The header carries the
    ``solver`` and, for a sparse solve, its certificate (``dual_objective``,
    ``worst_reduced_cost``, ``gap_bound``, ``pricing_rounds``).
    """
    msg = DiagnosticArray()
    msg.header.stamp = to_stamp(plan.time)
    header = DiagnosticStatus(level=DiagnosticStatus.OK, name=PLAN_STATUS,
                              message=f'{plan.policy} plan {plan.plan_id}')
    header.values = _key_values({
        'policy': plan.policy, 'plan_id': plan.plan_id, 'time': float(plan.time),
        'valid_until': float(plan.valid_until), 'predicted_cost': float(plan.predicted_cost),
        'cost_matrix_time': float(plan.cost_matrix_time),
        'solve_time': float(plan.solve_time), 'solver': plan.solver,
        **{key: (int(value) if key == 'pricing_rounds' else float(value))
           for key, value in plan.certificate.items()},
        'agents': [agent_name(i) for i in plan.agents],
        'targets': [target_name(j) for j in plan.targets],
        'unassigned_targets': [target_name(j) for j in plan.unassigned_targets]})
    msg.status.append(header)
    agents = plan.agents if only_agent is None else [only_agent]
    for i in agents:
        j = plan.assignment.get(i)
        status = DiagnosticStatus(level=DiagnosticStatus.OK, name=agent_name(i),
                                  message='' if j is None else target_name(j))
        if j is not None:
            status.values = _key_values({'target_model': target_models[j],
                                         'predicted_cost': float(plan.pair_costs[i])})
        msg.status.append(status)
    return msg


def msg_to_plan(msg: DiagnosticArray):
    """Inverse of :func:`plan_to_msg`: a core Plan (per-agent messages give one agent).

    Returns ``(plan, target_models)`` with ``target_models`` mapping target
    index → model name for the assigned targets. Every float is bit-exact;
    ``valid_until`` may be inf, the other floats must be finite.
    """
    from .core.planning import Plan
    where = 'plan'
    values = _head(msg, PLAN_STATUS, where)
    policy = _text(values, 'policy', where)
    if policy not in kinds.values(Policy):
        raise ConversionError(f"plan: value 'policy' = {policy!r} is not one of "
                              f'{", ".join(kinds.values(Policy))}')
    assignment, pair_costs, target_models = {}, {}, {}
    for status in msg.status[1:]:
        agent = entity_index(status.name, 'agent')
        if status.message:
            target = entity_index(status.message, 'target')
            assignment[agent] = target
            agent_values = _values(status)
            pair_costs[agent] = _float(agent_values, 'predicted_cost', status.name)
            target_models[target] = _text(agent_values, 'target_model', status.name)
    plan = Plan(policy=policy, time=_float(values, 'time', where),
                agents=_indices(values, 'agents', where, 'agent'),
                targets=_indices(values, 'targets', where, 'target'),
                assignment=assignment,
                unassigned_targets=_indices(values, 'unassigned_targets', where, 'target'),
                predicted_cost=_float(values, 'predicted_cost', where), pair_costs=pair_costs,
                cost_matrix_time=_float(values, 'cost_matrix_time', where),
                solve_time=_float(values, 'solve_time', where),
                plan_id=_int(values, 'plan_id', where),
                valid_until=_float(values, 'valid_until', where, allow_inf=True),
                solver=_text(values, 'solver', where), certificate=_certificate(values, where))
    return plan, target_models


#: A sparse plan's certificate in the plan header (all or none of them).
CERTIFICATE_KEYS = ('dual_objective', 'worst_reduced_cost', 'gap_bound', 'pricing_rounds')


def _certificate(values: dict, where: str) -> dict:
    if not any(key in values for key in CERTIFICATE_KEYS):
        return {}
    out = {key: _float(values, key, where) for key in CERTIFICATE_KEYS[:3]}
    out['pricing_rounds'] = _int(values, 'pricing_rounds', where)
    return out


def sim_status_to_msg(status: WorldStatus) -> DiagnosticArray:
    """The world's per-step status (``sim/status``): time, next event, inactive entities.

    Only entities that are not active are listed (status name = entity,
    message = 'captured' / 'lost' / 'removed' / 'pending'), keeping the
    message small for large swarms.
    """
    msg = DiagnosticArray()
    msg.header.stamp = to_stamp(status.time)
    head = DiagnosticStatus(level=DiagnosticStatus.OK, name=SIM_STATUS,
                            message=f'step {status.step}')
    head.values = _key_values({'step': status.step, 'time': float(status.time),
                               'next_event_time': float(status.next_event_time),
                               'agents': len(status.agent_status),
                               'targets': len(status.target_status)})
    msg.status.append(head)
    for prefix, statuses in (('agent', status.agent_status),
                             ('target', status.target_status)):
        for index, state in enumerate(statuses):
            if state != EntityStatus.ACTIVE:
                msg.status.append(DiagnosticStatus(level=DiagnosticStatus.STALE,
                                                   name=f'{prefix}_{index}',
                                                   message=str(state)))
    return msg


def msg_to_sim_status(msg: DiagnosticArray) -> WorldStatus:
    """Inverse of :func:`sim_status_to_msg`: a :class:`WorldStatus`, floats bit-exact."""
    where = 'sim status'
    values = _head(msg, SIM_STATUS, where)
    tables = {'agent': [EntityStatus.ACTIVE] * _int(values, 'agents', where),
              'target': [EntityStatus.ACTIVE] * _int(values, 'targets', where)}
    for status in msg.status[1:]:
        prefix = status.name.rpartition('_')[0]
        if prefix not in ENTITY_PREFIXES:
            raise ConversionError(f'sim status: entity name {status.name!r} is not of the '
                                  'form agent_<index> or target_<index>')
        table = tables[prefix]
        index = entity_index(status.name, prefix)
        if index >= len(table):
            raise ConversionError(f'sim status names {status.name!r} beyond the '
                                  f'{len(table)} {prefix}s')
        if status.message not in INACTIVE_STATUSES:
            raise ConversionError(f'sim status: {status.name} is {status.message!r}, not one '
                                  f'of {", ".join(INACTIVE_STATUSES)}')
        table[index] = EntityStatus(status.message)
    return WorldStatus(step=_int(values, 'step', where), time=_float(values, 'time', where),
                       next_event_time=_float(values, 'next_event_time', where,
                                              allow_inf=True),
                       agent_status=tuple(tables['agent']),
                       target_status=tuple(tables['target']))


def event_to_msg(event: RunEvent) -> DiagnosticArray:
    """One capture / loss / removal / appearance (``sim/events``).

    One status, named after the agent (else the target), message = the kind, level
    WARN for 'lost'; values ``event``, ``time`` and ``agent`` / ``target`` names.
    """
    msg = DiagnosticArray()
    msg.header.stamp = to_stamp(event.time)
    name = agent_name(event.agent) if event.agent is not None else target_name(event.target)
    status = DiagnosticStatus(level=DiagnosticStatus.WARN if event.kind == EventKind.LOST
                              else DiagnosticStatus.OK, name=name, message=str(event.kind))
    status.values = _key_values(_event_values(event))
    msg.status.append(status)
    return msg


def _event_values(event: RunEvent) -> dict:
    values = {'event': str(event.kind), 'time': float(event.time)}
    if event.agent is not None:
        values['agent'] = agent_name(event.agent)
    if event.target is not None:
        values['target'] = target_name(event.target)
    return values


def msg_to_event(msg: DiagnosticArray) -> RunEvent:
    """Inverse of :func:`event_to_msg`."""
    if not msg.status:
        raise ConversionError('DiagnosticArray has no status; an event message has one')
    return _event_from(_values(msg.status[0]), 'event')


def _event_from(values: dict, where: str) -> RunEvent:
    kind = _text(values, 'event', where)
    if kind not in kinds.values(EventKind):
        raise ConversionError(f"{where}: value 'event' = {kind!r} is not one of "
                              f'{", ".join(kinds.values(EventKind))}')
    time_s = _float(values, 'time', where)
    agent = entity_index(values['agent'], 'agent') if 'agent' in values else None
    target = entity_index(values['target'], 'target') if 'target' in values else None
    if agent is None and target is None:
        raise ConversionError(f'{where} {kind!r} names neither an agent nor a target')
    return RunEvent(EventKind(kind), time_s, agent, target)


_SUMMARY_TEXT = ('scenario', 'policy', 'mode', 'timing')
_SUMMARY_INTS = ('agents', 'targets', 'steps', 'switches', 'plans', 'dropped_messages')
_SUMMARY_FLOATS = ('duration', 'total_cost', 'predicted_optimum', 'remaining_cost',
                   'assignment_time', 'wall_time', 'real_time_factor', 'stepping_wall_time',
                   'steps_per_second', 'sim_lag_median', 'sim_lag_max',
                   'command_age_median', 'command_age_max')

#: Optional in a summary (older ones lack them): key → the value a missing one reads as.
_SUMMARY_SEPARATION = {'safety_radius': 0.0, 'min_separation': math.nan,
                       'separation_violations': 0, 'filtered_commands': 0,
                       'infeasible_commands': 0}


def summary_to_msg(summary: RunSummary) -> DiagnosticArray:
    """The run's :class:`RunSummary` (``sim/summary``).

    Status 0 (name ``summary``) holds the scalars (floats with repr), the lost and
    removed agents' names and the final assignment (``agent_i:target_j`` pairs);
    status ``agent_<i>`` holds ``cumulative_cost`` = ``agent_costs[i]``; each capture
    is a further status named ``capture`` with the event's values.
    """
    msg = DiagnosticArray()
    msg.header.stamp = to_stamp(summary.duration)
    head = DiagnosticStatus(level=DiagnosticStatus.OK, name=SUMMARY_STATUS, message='done')
    values = {key: getattr(summary, key) for key in
              _SUMMARY_TEXT + _SUMMARY_INTS + _SUMMARY_FLOATS}
    values['late_commands'] = summary.late_commands
    values.update({key: getattr(summary, key) for key in _SUMMARY_SEPARATION})
    values['captures'] = len(summary.captures)
    values['lost_agents'] = [agent_name(i) for i in summary.lost_agents]
    values['removed_agents'] = [agent_name(i) for i in summary.removed_agents]
    values['final_assignment'] = [f'{agent_name(a)}:{target_name(j)}'
                                  for a, j in sorted(summary.final_assignment.items())]
    values['plan_ids'] = [int(k) for k in summary.plan_ids]
    head.values = _key_values(values)
    msg.status.append(head)
    for i, cost in enumerate(summary.agent_costs):
        status = DiagnosticStatus(level=DiagnosticStatus.OK, name=agent_name(i), message='')
        status.values = _key_values({'cumulative_cost': float(cost)})
        msg.status.append(status)
    for capture in summary.captures:
        status = DiagnosticStatus(level=DiagnosticStatus.OK, name=CAPTURE_STATUS,
                                  message=str(capture.kind))
        status.values = _key_values(_event_values(capture))
        msg.status.append(status)
    return msg


def msg_to_summary(msg: DiagnosticArray) -> RunSummary:
    """Inverse of :func:`summary_to_msg`.

    Every number bit-exact (inf and nan kept, so a diverged run still reports).
    """
    where = 'summary'
    values = _head(msg, SUMMARY_STATUS, where)
    fields = {key: _text(values, key, where) for key in _SUMMARY_TEXT}
    fields.update({key: _int(values, key, where) for key in _SUMMARY_INTS})
    fields.update({key: _float(values, key, where, allow_inf=True, allow_nan=True)
                   for key in _SUMMARY_FLOATS})
    # Absent from the summaries of runs recorded before it was counted.
    fields['late_commands'] = (_int(values, 'late_commands', where)
                               if 'late_commands' in values else 0)
    for key, default in _SUMMARY_SEPARATION.items():   # absent before separation was measured
        if key in values:
            fields[key] = (_int(values, key, where) if isinstance(default, int)
                           else _float(values, key, where, allow_inf=True, allow_nan=True))
    fields['lost_agents'] = _indices(values, 'lost_agents', where, 'agent')
    fields['removed_agents'] = _indices(values, 'removed_agents', where, 'agent')
    assignment = {}
    for pair in _text(values, 'final_assignment', where).split(','):
        if pair:
            agent, _, target = pair.partition(':')
            assignment[entity_index(agent, 'agent')] = entity_index(target, 'target')
    fields['final_assignment'] = assignment
    fields['plan_ids'] = _whole_numbers(values, 'plan_ids', where)
    costs, captures = [], []
    for k, status in enumerate(msg.status[1:], start=1):
        if status.name == CAPTURE_STATUS:
            captures.append(_event_from(_values(status), f'summary: status[{k}]'))
            continue
        if status.name != agent_name(len(costs)) or captures:
            raise ConversionError(f'summary: status[{k}].name is {status.name!r}, '
                                  f'expected {agent_name(len(costs))!r}')
        costs.append(_float(_values(status), 'cumulative_cost', status.name,
                            allow_inf=True, allow_nan=True))
    if len(captures) != _int(values, 'captures', where):
        raise ConversionError(f"summary: value 'captures' is {values['captures']}, but "
                              f'{len(captures)} capture statuses follow')
    return RunSummary(**fields, agent_costs=costs, captures=captures)
