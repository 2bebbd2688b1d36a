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

The conversions live in two modules by what they carry: :mod:`.motion` (stamps, the
entity states ``Odometry``, ``JointState`` and ``PoseStamped``, and the commands) and
:mod:`.reports` (plans, the sim's status, events and the run summary, as
``diagnostic_msgs/DiagnosticArray``). Import them from here.
"""

from .motion import (ACCEL_INPUTS, ATTITUDE_STATES, command_fields, command_fields_to_command,
                     command_message_type, command_to_msg, ConversionError, is_message_of,
                     joint_state_fields_to_state, joint_state_position, joint_state_to_state,
                     msg_to_command, odometry_fields, odometry_fields_to_state, odometry_is_exact,
                     odometry_to_state, POINT_MASS_STATES, point_to_array,
                     pose_fields_to_measurement, pose_to_measurement, QUADCOPTER_STATES,
                     QUATERNION_NORM_TOLERANCE, ros_type_name, set_vector, stamp_parts,
                     stamp_to_seconds, stamp_to_step, state_to_joint_state, state_to_odometry,
                     STEP_TOLERANCE, to_stamp, WRENCH_INPUTS)
from .reports import (CAPTURE_STATUS, CERTIFICATE_KEYS, entity_index, ENTITY_PREFIXES,
                      event_to_msg, INACTIVE_STATUSES, msg_to_event, msg_to_plan,
                      msg_to_sim_status, msg_to_summary, PLAN_STATUS, plan_to_msg, SIM_STATUS,
                      sim_status_to_msg, SUMMARY_STATUS, summary_to_msg)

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
    'command_fields_to_command',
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
    'ATTITUDE_STATES',
    'POINT_MASS_STATES',
    'QUADCOPTER_STATES',
    'ACCEL_INPUTS',
    'WRENCH_INPUTS',
    'STEP_TOLERANCE',
    'QUATERNION_NORM_TOLERANCE',
    'PLAN_STATUS',
    'SIM_STATUS',
    'SUMMARY_STATUS',
    'CAPTURE_STATUS',
    'ENTITY_PREFIXES',
    'INACTIVE_STATUSES',
    'CERTIFICATE_KEYS',
]
