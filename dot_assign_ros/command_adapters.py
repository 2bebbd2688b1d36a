# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Command messages of any type: what an agent's command becomes on its command topic.

An adapter maps a :class:`Command` (stamp, agent name, frame id, the state the agent's
model predicts at the time the command acts, the input) to one message. Pure message
construction, no node (like :mod:`.msg_conversions`, which the built-ins reuse):

===============================================  ==========================================
``geometry_msgs/msg/AccelStamped``                today's: ``accel.linear`` = (ax, ay, az)
``geometry_msgs/msg/WrenchStamped``               today's: ``force.z`` = f_t, ``torque``
``geometry_msgs/msg/TwistStamped``                ``twist.linear`` = inputs 0–2,
                                                  ``twist.angular`` = inputs 3–5, exactly
``trajectory_msgs/msg/MultiDOFJointTrajectory``   a full-state setpoint (see
                                                  :class:`SetpointAdapter`)
===============================================  ==========================================

Your own type: a package registers an entry point in the group
``dot_assign_ros.command_adapters`` named by the ``command_type`` a fleet gives, whose
object, called with no arguments, returns an adapter: an object with ``message_type``
(the message class), ``to_msg(command)`` and optionally ``check(model)`` (raise
``ValueError`` if it cannot carry the model's inputs). In the package's ``setup.py``::

    entry_points={'dot_assign_ros.command_adapters': [
        'px4_msgs/msg/TrajectorySetpoint = my_px4.adapters:TrajectorySetpointAdapter']}

Values in a :class:`Command` are in the model's frame (ENU); :meth:`Command.world_input`
and :meth:`Command.setpoint` give them in the fleet's ``frame`` (:mod:`.core.frames`).

Optional attributes a node reads (the built-ins have them; a user adapter may):
``needs_state`` (default True: :attr:`Command.state` is used, so nothing goes out before
the agent's first state), ``preview_steps`` (default 0: look-ahead points wanted in
:attr:`Command.preview`), ``world_frame`` (default True: the header's frame is the world
frame, else the agent's body ``<agent>/base_link``) and ``from_msg(msg, model, frame)``
(the input (du,) in ENU a message carries, or None if it does not determine it: what the
assignment node carries agents' states under; default: None).
"""

from __future__ import annotations

from dataclasses import dataclass
import importlib.metadata

from builtin_interfaces.msg import Duration
from geometry_msgs.msg import AccelStamped, Transform, Twist, TwistStamped, WrenchStamped
import numpy as np
from scipy.spatial.transform import Rotation
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from . import msg_conversions as conv
from .core import command_types, frames
from .core.estimation import ATTITUDE_STATES
from .core.models import LinearModel

__all__ = ['AdapterError', 'Command', 'AccelAdapter', 'WrenchAdapter', 'TwistAdapter',
           'SetpointAdapter', 'BUILTIN_ADAPTERS', 'adapter_for']

#: The quadcopter's body rates, sent as a setpoint's angular velocity.
_RATES = ('p', 'q', 'r')


class AdapterError(ValueError):
    """An unknown command type, or one that cannot carry a model's inputs."""


@dataclass(frozen=True)
class Command:
    """One command of one agent, in the model's (ENU) frame.

    Attributes
    ----------
    stamp : float
        When the command acts (s): its header stamp.
    agent : str
        The agent's fleet name.
    frame_id : str
        The world frame the message is expressed in.
    model : LinearModel
    state : array (d,)
        The agent's state its model predicts at ``stamp`` (the controller's).
    input : array (du,)
        The command.
    frame : str
        The fleet's frame convention, ``enu`` or ``ned``.
    preview : tuple of (float, array (d,), array (du,))
        Look-ahead points of the closed loop: (seconds after ``stamp``, state, input)
        (:func:`~.core.live.closed_loop_preview`); empty by default.
    """

    stamp: float
    agent: str
    frame_id: str
    model: LinearModel
    state: np.ndarray
    input: np.ndarray
    frame: str = frames.ENU
    preview: tuple = ()

    def world_input(self) -> np.ndarray:
        """The input (du,) in the fleet's frame."""
        return frames.inputs_from_enu(self.model, self.input, self.frame)

    def setpoint(self, state=None, u=None) -> tuple:
        """(position, velocity, acceleration) (3,) each, m, m/s, m/s², in the fleet's frame.

        Of ``state`` (d,) under ``u`` (du,) held (default: the command's own): with
        C_p the position rows, p = C_p x, v = C_p (A x + B u), a = C_p A (A x + B u), exact
        for the linear model (u constant).
        """
        x = self.state if state is None else np.asarray(state, dtype=float)
        u = self.input if u is None else np.asarray(u, dtype=float)
        rows = list(self.model.position_indices)
        rate = self.model.A @ x + self.model.B @ u
        vectors = np.stack([x[rows], rate[rows], (self.model.A @ rate)[rows]])
        if self.frame == frames.NED:
            vectors = vectors @ frames.AXES.T
        return vectors[0], vectors[1], vectors[2]


class AccelAdapter:
    """``AccelStamped``: today's message (:func:`~.msg_conversions.command_to_msg`)."""

    message_type = AccelStamped
    command_type = command_types.ACCEL_STAMPED
    needs_state = False
    preview_steps = 0
    world_frame = True

    def check(self, model: LinearModel) -> None:
        problem = command_types.carry_problem(self.command_type, model)
        if problem:
            raise AdapterError(problem)

    def to_msg(self, command: Command):
        return conv.command_to_msg(command.world_input(), command.model, command.stamp,
                                   command.frame_id)

    def from_msg(self, msg, model: LinearModel, frame: str = frames.ENU) -> np.ndarray:
        """The input (du,) in ENU of ``msg`` (:func:`~.msg_conversions.msg_to_command`)."""
        return frames.inputs_to_enu(model, conv.msg_to_command(msg, model), frame)


class WrenchAdapter(AccelAdapter):
    """``WrenchStamped``: today's message (thrust on ``force.z``, torques)."""

    message_type = WrenchStamped
    command_type = command_types.WRENCH_STAMPED
    world_frame = False                   # the wrench acts on the body


class TwistAdapter(AccelAdapter):
    """``TwistStamped``: ``twist.linear`` = inputs 0–2, ``twist.angular`` = inputs 3–5."""

    message_type = TwistStamped
    command_type = command_types.TWIST_STAMPED

    def to_msg(self, command: Command) -> TwistStamped:
        u = np.zeros(6)
        world = command.world_input()
        u[:len(world)] = world
        msg = TwistStamped()
        msg.header.stamp = conv.to_stamp(command.stamp)
        msg.header.frame_id = command.frame_id
        msg.twist = _twist(u[:3], u[3:])
        return msg

    def from_msg(self, msg, model: LinearModel, frame: str = frames.ENU) -> np.ndarray:
        """Inputs 0–5 from ``twist.linear`` and ``twist.angular`` (checked finite)."""
        u = np.concatenate([conv.point_to_array(msg.twist.linear, 'TwistStamped.twist.linear'),
                            conv.point_to_array(msg.twist.angular,
                                                'TwistStamped.twist.angular')])
        return frames.inputs_to_enu(model, u[:model.input_dim], frame)


class SetpointAdapter(AccelAdapter):
    """``MultiDOFJointTrajectory``: a full-state setpoint for a flight stack's own tracker.

    One joint (the agent's name). The first point (``time_from_start`` 0, at the header
    stamp, when the command acts) holds the position, velocity and acceleration that the
    agent's model predicts then under the command (:meth:`Command.setpoint`); then one
    point per look-ahead (``Command.preview``). Rotation: the attitude ψ θ φ where the
    model has it (ZYX), else identity; angular velocity: the body rates p q r where the
    model has them, else 0; angular acceleration 0.
    """

    message_type = MultiDOFJointTrajectory
    command_type = command_types.MULTI_DOF_TRAJECTORY
    needs_state = True
    #: Look-ahead points after the first: the next control periods of the closed loop.
    preview_steps = 5

    def to_msg(self, command: Command) -> MultiDOFJointTrajectory:
        msg = MultiDOFJointTrajectory()
        msg.header.stamp = conv.to_stamp(command.stamp)
        msg.header.frame_id = command.frame_id
        msg.joint_names = [command.agent]
        points = [(0.0, command.state, command.input), *command.preview]
        msg.points = [self._point(command, *point) for point in points]
        return msg

    @staticmethod
    def _point(command: Command, after: float, state, u) -> MultiDOFJointTrajectoryPoint:
        position, velocity, acceleration = command.setpoint(state, u)
        model = command.model
        world = frames.states_from_enu(model, np.asarray(state, dtype=float), command.frame)
        names = tuple(model.state_names)
        transform = Transform()
        conv.set_vector(transform.translation, position)
        if all(n in names for n in ATTITUDE_STATES):
            angles = [world[names.index(n)] for n in ATTITUDE_STATES]
            q = Rotation.from_euler('ZYX', angles).as_quat()
            transform.rotation.x, transform.rotation.y, transform.rotation.z, \
                transform.rotation.w = (q / np.linalg.norm(q)).tolist()
        rates = (np.array([world[names.index(n)] for n in _RATES])
                 if all(n in names for n in _RATES) else np.zeros(3))
        point = MultiDOFJointTrajectoryPoint()
        point.transforms = [transform]
        point.velocities = [_twist(velocity, rates)]
        point.accelerations = [_twist(acceleration, np.zeros(3))]
        sec, nanosec = divmod(round(after * 1e9), 10 ** 9)
        point.time_from_start = Duration(sec=int(sec), nanosec=int(nanosec))
        return point

    def from_msg(self, msg, model: LinearModel, frame: str = frames.ENU):
        """The input under which point 0's acceleration is the model's, or None.

        a = C_p A² x + C_p A B u: when C_p A² = 0 and C_p A B is invertible (the double
        integrator: a = u), u = (C_p A B)⁻¹ a exactly; else the setpoint does not
        determine the input (None).
        """
        rows = list(model.position_indices)
        CAB = (model.A @ model.B)[rows]
        if (np.any((model.A @ model.A)[rows]) or CAB.shape[0] != CAB.shape[1]
                or abs(np.linalg.det(CAB)) < 1e-12):
            return None
        if not msg.points or not msg.points[0].accelerations:
            raise conv.ConversionError('MultiDOFJointTrajectory has no point 0 acceleration')
        a = conv.point_to_array(msg.points[0].accelerations[0].linear,
                                'MultiDOFJointTrajectory.points[0].accelerations[0].linear')
        if frame == frames.NED:
            a = frames.AXES @ a
        return np.linalg.solve(CAB, a)


def _twist(linear, angular) -> Twist:
    twist = Twist()
    conv.set_vector(twist.linear, linear)
    conv.set_vector(twist.angular, angular)
    return twist


BUILTIN_ADAPTERS = {adapter.command_type: adapter for adapter in
                    (AccelAdapter, WrenchAdapter, TwistAdapter, SetpointAdapter)}


def adapter_for(command_type: str, model: LinearModel):
    """The adapter of ``command_type`` for ``model``'s commands, checked against the model.

    A built-in (:data:`BUILTIN_ADAPTERS`) or the entry point of that name in the group
    ``dot_assign_ros.command_adapters``. AdapterError for an unknown type or one that
    cannot carry the model's inputs (naming both).
    """
    name = command_types.normalize_type_name(command_type)
    if name in BUILTIN_ADAPTERS:
        adapter = BUILTIN_ADAPTERS[name]()
    else:
        found = [ep for ep in importlib.metadata.entry_points(
            group=command_types.ENTRY_POINT_GROUP) if ep.name == command_type]
        if not found:
            raise AdapterError(
                f'command_type {command_type!r} is neither a built-in '
                f'{sorted(BUILTIN_ADAPTERS)} nor an entry point in the group '
                f'{command_types.ENTRY_POINT_GROUP!r} (registered: '
                f'{list(command_types.user_command_types())})')
        adapter = found[0].load()()
        for attribute in ('message_type', 'to_msg'):
            if not hasattr(adapter, attribute):
                raise AdapterError(f'the adapter of command_type {command_type!r} '
                                   f'({found[0].value}) has no {attribute!r}')
    check = getattr(adapter, 'check', None)
    if check is not None:
        try:
            check(model)
        except ValueError as err:
            raise AdapterError(f'command_type {command_type!r} cannot carry the inputs of '
                               f'model {model.name!r}: {err}') from None
    return adapter
