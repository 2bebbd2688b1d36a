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
    """Today's command type of ``model``: AccelStamped for accelerations, else WrenchStamped."""
    return ACCEL_STAMPED if model.input_kind == 'acceleration' else WRENCH_STAMPED


def user_command_types() -> tuple:
    """Names of the command types registered in :data:`ENTRY_POINT_GROUP` (sorted)."""
    return tuple(sorted({ep.name for ep in
                         importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)}))


def carry_problem(command_type: str, model: LinearModel) -> str | None:
    """Why a built-in ``command_type`` cannot carry ``model``'s inputs exactly, or None.

    * AccelStamped: inputs of kind ``acceleration``, at most 6 (``accel.linear`` 0–2,
      ``accel.angular`` 3–5).
    * WrenchStamped: kind ``wrench``, 4 inputs f_t, τx, τy, τz (``force.z``, ``torque``).
    * TwistStamped: kind ``velocity``, at most 6 (``twist.linear`` 0–2, ``twist.angular`` 3–5).
    * MultiDOFJointTrajectory: any model (a setpoint from the predicted state: every
      model has positions, and their derivatives under the held input are exact).

    A user type is not checked here (None): its adapter checks when it is built.
    """
    du, kind = model.input_dim, model.input_kind
    if command_type == MULTI_DOF_TRAJECTORY or command_type not in BUILTIN_COMMAND_TYPES:
        return None
    need = {ACCEL_STAMPED: ('acceleration', 6), WRENCH_STAMPED: ('wrench', 4),
            TWIST_STAMPED: ('velocity', 6)}[command_type]
    if kind != need[0]:
        return (f'{command_type} carries {need[0]} inputs; model {model.name!r} has '
                f'{kind} inputs ({",".join(model.input_names)})')
    if command_type == WRENCH_STAMPED and du != 4:
        return (f'{command_type} carries 4 inputs (f_t, tau_x, tau_y, tau_z); model '
                f'{model.name!r} has {du}')
    if du > need[1]:
        return (f'{command_type} carries at most {need[1]} inputs; model {model.name!r} '
                f'has {du}')
    return None
