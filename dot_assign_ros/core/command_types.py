# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The command message types an agent may take, and which model inputs each can carry.

Names only (no message classes: the core imports no ROS): the message side is
:mod:`dot_assign_ros.command_adapters`. A type is a built-in (:data:`BUILTIN_COMMAND_TYPES`)
or the name of an entry point in the group :data:`ENTRY_POINT_GROUP` that a user's
package registers (its adapter checks its own models when the node builds it).
"""

from __future__ import annotations

import importlib.metadata

from .models import LinearModel

__all__ = ['ACCEL_STAMPED', 'WRENCH_STAMPED', 'TWIST_STAMPED', 'MULTI_DOF_TRAJECTORY',
           'BUILTIN_COMMAND_TYPES', 'ENTRY_POINT_GROUP', 'normalize_type_name',
           'default_command_type', 'user_command_types', 'carry_problem']

ACCEL_STAMPED = 'geometry_msgs/msg/AccelStamped'
WRENCH_STAMPED = 'geometry_msgs/msg/WrenchStamped'
TWIST_STAMPED = 'geometry_msgs/msg/TwistStamped'
MULTI_DOF_TRAJECTORY = 'trajectory_msgs/msg/MultiDOFJointTrajectory'
BUILTIN_COMMAND_TYPES = (ACCEL_STAMPED, WRENCH_STAMPED, TWIST_STAMPED, MULTI_DOF_TRAJECTORY)

#: Entry-point group of user command adapters: name = the command type a fleet names,
#: value = ``module:factory`` (see :mod:`dot_assign_ros.command_adapters`).
ENTRY_POINT_GROUP = 'dot_assign_ros.command_adapters'


def normalize_type_name(name: str) -> str:
    """``pkg/msg/Type`` of ``pkg/Type`` or ``pkg/msg/Type`` (other strings unchanged)."""
    parts = name.split('/')
    if len(parts) == 2 and all(parts):
        return f'{parts[0]}/msg/{parts[1]}'
    return name


def default_command_type(model: LinearModel) -> str:
    """Today's command type of ``model``: AccelStamped for ax ay az, else WrenchStamped."""
    return ACCEL_STAMPED if tuple(model.input_names) == _TODAYS[ACCEL_STAMPED] \
        else WRENCH_STAMPED


def user_command_types() -> tuple:
    """Names of the command types registered in :data:`ENTRY_POINT_GROUP` (sorted)."""
    return tuple(sorted({ep.name for ep in
                         importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)}))


def carry_problem(command_type: str, model: LinearModel) -> str | None:
    """Why a built-in ``command_type`` cannot carry ``model``'s inputs exactly, or None.

    * AccelStamped: today's accelerations ax ay az (``accel.linear``).
    * WrenchStamped: today's f_t tau_x tau_y tau_z (``force.z``, ``torque``).
    * TwistStamped: inputs of kind ``velocity``, at most 6 (``twist.linear`` 0–2,
      ``twist.angular`` 3–5).
    * MultiDOFJointTrajectory: any model (a setpoint from the predicted state: every
      model has positions, and their derivatives under the held input are exact).

    A user type is not checked here (None): its adapter checks when it is built.
    """
    names = tuple(model.input_names)
    about = f'model {model.name!r} has {model.input_kind} inputs {",".join(names)}'
    if command_type in _TODAYS:
        expected = _TODAYS[command_type]
        if names != expected:
            return f'{command_type} carries the inputs {",".join(expected)}; {about}'
    elif command_type == TWIST_STAMPED:
        if model.input_kind != 'velocity':
            return (f'{command_type} carries velocity inputs (input_kind: velocity); '
                    f'{about}')
        if model.input_dim > 6:
            return f'{command_type} carries at most 6 inputs; {about}'
    return None


#: Today's command types and the input names they carry (msg_conversions.command_to_msg).
_TODAYS = {ACCEL_STAMPED: ('ax', 'ay', 'az'),
           WRENCH_STAMPED: ('f_t', 'tau_x', 'tau_y', 'tau_z')}
