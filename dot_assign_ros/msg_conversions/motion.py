# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Stamps, entity states and commands: the per-step messages (see the package docstring)."""

from __future__ import annotations

from fractions import Fraction
import functools
import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import AccelStamped, WrenchStamped
from nav_msgs.msg import Odometry
import numpy as np
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState

from ..core.estimation import ATTITUDE_STATES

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
    ``force.x``, ``force.y``): :func:`command_fields_to_command` on its float fields.
    """
    kind = command_message_type(model)
    if not is_message_of(msg, kind):
        raise ConversionError(f'command is {type(msg).__name__}, model {model.name!r} '
                              f'takes {kind.__name__}')
    first, second = ((msg.accel.linear, msg.accel.angular) if kind is AccelStamped
                     else (msg.wrench.force, msg.wrench.torque))
    return command_fields_to_command((first.x, first.y, first.z),
                                     (second.x, second.y, second.z), model)


#: (the two Vector3 fields, the floats that must be 0 (of the six)) by type.
_COMMAND_LEAVES = {
    AccelStamped: (('AccelStamped.accel.linear', 'AccelStamped.accel.angular'), slice(3, 6)),
    WrenchStamped: (('WrenchStamped.wrench.force', 'WrenchStamped.wrench.torque'), slice(0, 2)),
}


def command_fields_to_command(first, second, model) -> np.ndarray:
    """The input (du,) of ``model`` from its command message's two float fields.

    ``first``, ``second`` (3,) each: AccelStamped's ``accel.linear`` and ``accel.angular``,
    or WrenchStamped's ``wrench.force`` and ``wrench.torque``, however they were read (an
    rclpy or rosbags message, :func:`msg_to_command`, or the arrays a fixed-layout reader
    gives, ``msg_codec``). Checked as :func:`msg_to_command` says, in the same order and
    with the same errors (``AccelStamped.accel.linear.y is nan``, ``AccelStamped.accel.
    angular.x is 0.5: model 'double_integrator' has no input for it, must be 0``); the
    input is a new array, never a view of the fields.
    """
    kind = command_message_type(model)
    if (type(first) is np.ndarray and type(second) is np.ndarray
            and first.shape == second.shape == (3,)):
        values = first.tolist() + second.tolist()       # six checks in Python: no ufuncs
    elif type(first) is tuple and type(second) is tuple and len(first) == len(second) == 3:
        values = list(map(float, (*first, *second)))     # a message's x, y, z
    else:
        array = np.concatenate((first, second), dtype=float)
        if array.shape != (6,):
            raise ConversionError(f'{kind.__name__} fields have {array.size} floats, must '
                                  'have 3 + 3')
        values = array.tolist()
    names, zero = _COMMAND_LEAVES[kind]
    if not all(map(math.isfinite, values)) or any(values[zero]):
        _command_problem(values, names, zero, kind is AccelStamped, model)
    return np.array(values[0:3] if kind is AccelStamped else values[2:6])


def _command_problem(values: list, names: tuple, zero: slice, accel: bool, model):
    """Raise the ConversionError :func:`msg_to_command` raises first for these six floats.

    AccelStamped: ``linear`` checked finite, then each ``angular`` axis finite and 0;
    WrenchStamped: all six finite, then ``force.x``, ``force.y`` 0.
    """
    def name(k: int) -> str:
        return f'{names[k // 3]}.{"xyz"[k % 3]}'
    for k in (range(3) if accel else range(6)):
        if not math.isfinite(values[k]):
            raise ConversionError(f'{name(k)} is {values[k]}')
    for k in range(zero.start, zero.stop):
        if not math.isfinite(values[k]):
            raise ConversionError(f'{name(k)} is {values[k]}')
        if values[k] != 0.0:
            raise ConversionError(f'{name(k)} is {values[k]}: model {model.name!r} has no '
                                  'input for it, must be 0')
