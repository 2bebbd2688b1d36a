# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Tests of dot_assign_ros.msg_conversions: round trips, documented losses, every error.

Plain pytest: no rclpy.init, no node.
"""

import dataclasses
import json
import math
import os
from pathlib import Path
import re
import struct
import subprocess
import sys
import warnings

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from dot_assign_ros.core import world as world_module
from dot_assign_ros.core.kinds import EntityStatus, EventKind
from dot_assign_ros.core.models import get_model, LinearModel, model_from_dict
from dot_assign_ros.core.planning import make_plan, PlanOptions, PlanSide, Pricing
from dot_assign_ros.core.run import RunEvent, RunSummary
from dot_assign_ros.core.scenario import builtin_scenario
from dot_assign_ros.core.world import World, WorldStatus
from dot_assign_ros.msg_conversions import (command_message_type, command_to_msg, ConversionError,
                                            entity_index, event_to_msg, INACTIVE_STATUSES,
                                            is_message_of, joint_state_to_state, msg_to_command,
                                            msg_to_event, msg_to_plan, msg_to_sim_status,
                                            msg_to_summary, odometry_is_exact, odometry_to_state,
                                            plan_to_msg, point_to_array, ros_type_name,
                                            sim_status_to_msg, stamp_to_seconds, stamp_to_step,
                                            state_to_joint_state, state_to_odometry,
                                            summary_to_msg, to_stamp)
from geometry_msgs.msg import AccelStamped, WrenchStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState

REPO = Path(__file__).resolve().parents[2]
N_SAMPLES = 500
GIMBAL_MARGIN = 1e-3  # |θ| ≤ π/2 − margin keeps ZYX Euler angles well conditioned


@pytest.fixture
def di():
    return get_model('double_integrator')


@pytest.fixture
def quad():
    return get_model('quadcopter')


def velocity_first_model():
    """A point mass with states vx vy vz x y z: not odometry_is_exact (order differs)."""
    A = np.zeros((6, 6))
    A[3:, :3] = np.eye(3)
    B = np.zeros((6, 3))
    B[:3, :] = np.eye(3)
    return LinearModel(name='velocity_first', A=A, B=B, Q=np.eye(6), R=np.eye(3),
                       position_indices=(3, 4, 5),
                       state_names=('vx', 'vy', 'vz', 'x', 'y', 'z'),
                       input_names=('ax', 'ay', 'az'))


def single_integrator():
    """A model with unnamed inputs u0 u1 u2: no command message type."""
    return LinearModel(name='single_integrator', A=np.zeros((3, 3)), B=np.eye(3),
                       Q=np.eye(3), R=np.eye(3))


def di_states(rng, n):
    return np.hstack([rng.uniform(-1000, 1000, (n, 3)), rng.uniform(-5000, 5000, (n, 3))])


def quad_states(rng, n, attitudes='principal'):
    positions = rng.uniform(-100, 100, (n, 3))
    if attitudes == 'principal':
        half = np.pi / 2 - GIMBAL_MARGIN
        angles = np.column_stack([rng.uniform(-np.pi, np.pi, n), rng.uniform(-half, half, n),
                                  rng.uniform(-np.pi, np.pi, n)])
    else:  # the paper's scenario draw
        angles = rng.uniform(-2 * np.pi, 2 * np.pi, (n, 3))
    return np.hstack([positions, angles, rng.uniform(-500, 500, (n, 3)),
                      rng.uniform(-25, 25, (n, 3))])


def zyx_matrix(psi, theta, phi):
    """Analytic oracle R = Rz(ψ) Ry(θ) Rx(φ)."""
    c, s = math.cos, math.sin
    Rz = np.array([[c(psi), -s(psi), 0], [s(psi), c(psi), 0], [0, 0, 1]])
    Ry = np.array([[c(theta), 0, s(theta)], [0, 1, 0], [-s(theta), 0, c(theta)]])
    Rx = np.array([[1, 0, 0], [0, c(phi), -s(phi)], [0, s(phi), c(phi)]])
    return Rz @ Ry @ Rx


def quaternion_of(msg):
    o = msg.pose.pose.orientation
    return np.array([o.x, o.y, o.z, o.w])


def field(msg, path):
    *parents, leaf = path.split('.')
    for name in parents:
        msg = getattr(msg, name)
    return msg, leaf


def set_field(msg, path, value):
    parent, leaf = field(msg, path)
    setattr(parent, leaf, value)


# --- stamps ----------------------------------------------------------------------------

def test_stamp_rounds_to_nearest_nanosecond():
    assert (to_stamp(1.0000000004).sec, to_stamp(1.0000000004).nanosec) == (1, 0)
    assert (to_stamp(1.0000000006).sec, to_stamp(1.0000000006).nanosec) == (1, 1)
    assert (to_stamp(0.9999999996).sec, to_stamp(0.9999999996).nanosec) == (1, 0)
    assert (to_stamp(0).sec, to_stamp(0).nanosec) == (0, 0)
    assert stamp_to_seconds(Time(sec=3, nanosec=250_000_000)) == 3.25


def test_stamp_seconds_round_trip_within_half_a_nanosecond():
    rng = np.random.default_rng(1)
    for t in rng.uniform(0, 20_000, 2000):
        back = stamp_to_seconds(to_stamp(t))
        assert abs(back - t) <= 0.5e-9 + math.ulp(t)


def test_stamp_to_step_inverts_k_times_period():
    period = 0.02
    rng = np.random.default_rng(2)
    ks = np.concatenate([np.arange(2001), rng.integers(0, 10**6, 2000), [10**6]])
    for k in ks:
        assert stamp_to_step(to_stamp(int(k) * period), period) == k


def test_stamp_to_step_tolerates_under_a_microsecond():
    assert stamp_to_step(to_stamp(5 * 0.02 + 0.9e-6), 0.02) == 5
    assert stamp_to_step(to_stamp(5 * 0.02 - 0.9e-6), 0.02) == 5
    with pytest.raises(ConversionError, match='off step 5 of period 0.02'):
        stamp_to_step(to_stamp(5 * 0.02 + 2e-6), 0.02)


@pytest.mark.parametrize('seconds', [-1e-9, -1.0, math.nan, math.inf, -math.inf])
def test_to_stamp_rejects_negative_and_non_finite(seconds):
    with pytest.raises(ConversionError, match=re.escape(f'stamp seconds is {seconds}')):
        to_stamp(seconds)


def test_to_stamp_rejects_int32_overflow():
    to_stamp(2**31 - 1)
    with pytest.raises(ConversionError, match='Time.sec holds at most'):
        to_stamp(2**31)


def test_stamp_errors():
    with pytest.raises(ConversionError, match='Time.nanosec is 1000000000'):
        stamp_to_seconds(Time(sec=0, nanosec=10**9))
    with pytest.raises(ConversionError, match='stamp is -1.0 s'):
        stamp_to_step(Time(sec=-1, nanosec=0), 0.02)
    for period in (0.0, -0.02, math.nan, math.inf):
        with pytest.raises(ConversionError, match=re.escape(f'period is {period}')):
            stamp_to_step(to_stamp(1.0), period)


# --- odometry: which models it holds -----------------------------------------------------

def test_odometry_is_exact(di, quad):
    assert odometry_is_exact(di)
    assert odometry_is_exact(model_from_dict('di_b', {'base': 'double_integrator'}))
    assert not odometry_is_exact(quad)
    assert not odometry_is_exact(velocity_first_model())
    assert not odometry_is_exact(single_integrator())


def test_double_integrator_odometry_round_trip_is_bit_exact(di):
    rng = np.random.default_rng(3)
    for x in di_states(rng, N_SAMPLES):
        msg = state_to_odometry(x, di, 1.5, child_frame_id='agent_0/base_link')
        assert msg.header.frame_id == 'map'
        assert msg.child_frame_id == 'agent_0/base_link'
        assert stamp_to_seconds(msg.header.stamp) == 1.5
        assert np.array_equal(quaternion_of(msg), [0, 0, 0, 1])
        assert np.array_equal(point_to_array(msg.twist.twist.angular), np.zeros(3))
        assert not any(msg.pose.covariance) and not any(msg.twist.covariance)
        back = odometry_to_state(msg, di)
        assert back.shape == (6,)
        assert np.array_equal(back, x)


def _fields(msg) -> dict:
    """Every field of a message, recursively, as plain values (arrays as lists)."""
    out = {}
    for name in msg.get_fields_and_field_types():
        value = getattr(msg, name)
        if hasattr(value, 'get_fields_and_field_types'):
            out[name] = _fields(value)
        elif isinstance(value, (list, tuple)) or hasattr(value, 'tolist'):
            out[name] = list(value.tolist() if hasattr(value, 'tolist') else value)
        else:
            out[name] = value
    return out


@pytest.mark.parametrize('model_name', ['double_integrator', 'quadcopter'])
def test_refilled_messages_equal_fresh_ones(model_name):
    """``out=`` (a publisher reusing one message per topic) gives what a new message would."""
    model = get_model(model_name)
    rng = np.random.default_rng(11)
    states = di_states(rng, 5) if model_name == 'double_integrator' else quad_states(rng, 5)
    odometry, joint_state, command = Odometry(), None, None
    for k, x in enumerate(states):
        t = 0.02 * k
        refilled = state_to_odometry(x, model, t, 'map', 'agent_1/base_link', out=odometry)
        assert refilled is odometry
        assert _fields(refilled) == _fields(state_to_odometry(x, model, t, 'map',
                                                              'agent_1/base_link'))
        joint_state = state_to_joint_state(x, model, t, 'map', out=joint_state)
        assert _fields(joint_state) == _fields(state_to_joint_state(x, model, t, 'map'))
        u = rng.uniform(-5, 5, model.input_dim)
        command = command_to_msg(u, model, t, 'agent_1/base_link', out=command)
        assert _fields(command) == _fields(command_to_msg(u, model, t, 'agent_1/base_link'))
        assert np.array_equal(msg_to_command(command, model), u)


def test_quadcopter_odometry_layout(quad):
    x = np.arange(1.0, 13.0) / 10
    msg = state_to_odometry(x, quad, 0.0, frame_id='world', child_frame_id='b')
    assert msg.header.frame_id == 'world' and msg.child_frame_id == 'b'
    assert np.array_equal(point_to_array(msg.pose.pose.position), x[0:3])
    assert np.array_equal(point_to_array(msg.twist.twist.linear), x[6:9])
    assert np.array_equal(point_to_array(msg.twist.twist.angular), x[9:12])
    q = quaternion_of(msg)
    assert abs(np.linalg.norm(q) - 1) < 1e-15
    R = Rotation.from_quat(q).as_matrix()
    assert np.allclose(R, zyx_matrix(*x[3:6]), atol=1e-14, rtol=0)


@pytest.mark.parametrize('index, expected', [
    (3, lambda a: [0, 0, math.sin(a / 2), math.cos(a / 2)]),   # yaw ψ about z
    (4, lambda a: [0, math.sin(a / 2), 0, math.cos(a / 2)]),   # pitch θ about y
    (5, lambda a: [math.sin(a / 2), 0, 0, math.cos(a / 2)]),   # roll φ about x
])
def test_quadcopter_single_axis_quaternions(quad, index, expected):
    x = np.zeros(12)
    x[index] = 0.7
    q = quaternion_of(state_to_odometry(x, quad, 0.0))
    assert np.allclose(q, expected(0.7), atol=1e-15, rtol=0)


def test_quadcopter_odometry_round_trip_in_principal_ranges(quad):
    rng = np.random.default_rng(4)
    lossless = [0, 1, 2, 6, 7, 8, 9, 10, 11]
    for x in quad_states(rng, N_SAMPLES):
        back = odometry_to_state(state_to_odometry(x, quad, 2.0), quad)
        assert back.shape == (12,)
        assert np.array_equal(back[lossless], x[lossless])
        assert np.max(np.abs(back[3:6] - x[3:6])) <= 1e-12


def test_quadcopter_attitude_outside_principal_range_is_same_rotation(quad):
    x = np.zeros(12)
    x[3:6] = 4.0, 2.0, 0.5     # ψ > π, θ > π/2
    back = odometry_to_state(state_to_odometry(x, quad, 0.0), quad)
    assert not np.allclose(back[3:6], x[3:6])
    psi, theta, phi = back[3:6]
    assert -np.pi < psi <= np.pi and -np.pi < phi <= np.pi
    assert -np.pi / 2 <= theta <= np.pi / 2
    assert np.allclose(Rotation.from_euler('ZYX', back[3:6]).as_matrix(),
                       zyx_matrix(4.0, 2.0, 0.5), atol=1e-14, rtol=0)
    # ... while the exact state topic keeps the model's angles.
    assert np.array_equal(joint_state_to_state(state_to_joint_state(x, quad, 0.0), quad), x)


def test_quadcopter_paper_attitudes_keep_physical_rotation(quad):
    rng = np.random.default_rng(5)
    for x in quad_states(rng, N_SAMPLES, attitudes='paper'):
        back = odometry_to_state(state_to_odometry(x, quad, 0.0), quad)
        psi, theta, phi = back[3:6]
        assert -np.pi < psi <= np.pi and -np.pi < phi <= np.pi
        assert -np.pi / 2 <= theta <= np.pi / 2
        assert np.allclose(zyx_matrix(*back[3:6]), zyx_matrix(*x[3:6]), atol=1e-12, rtol=0)
        assert np.array_equal(joint_state_to_state(state_to_joint_state(x, quad, 0.0), quad), x)


@pytest.mark.parametrize('sign', [1, -1])
@pytest.mark.parametrize('delta', [0.0, 1e-12, 1e-9, 1e-7, 3e-8, 1e-6])
def test_quadcopter_near_gimbal_lock_keeps_rotation_to_rounding(quad, sign, delta):
    # scipy's as_euler calls all of these gimbal lock (|θ| within ~1e-7 of π/2), sets φ = 0
    # and moves the rotation by up to ~2e-7; the conversion must not, nor warn.
    rng = np.random.default_rng(9)
    for x in quad_states(rng, 50):
        x[4] = sign * (np.pi / 2 - delta)
        with warnings.catch_warnings():
            warnings.simplefilter('error')
            back = odometry_to_state(state_to_odometry(x, quad, 0.0), quad)
        assert np.allclose(zyx_matrix(*back[3:6]), zyx_matrix(*x[3:6]), atol=1e-14, rtol=0)
        assert abs(back[4] - x[4]) <= 1e-12


def test_principal_branch_maps_minus_pi_to_pi(quad):
    x = np.zeros(12)
    x[3] = x[5] = -np.pi
    back = odometry_to_state(state_to_odometry(x, quad, 0.0), quad)
    assert np.allclose(np.abs(back[3:6]), [np.pi, 0, np.pi], atol=1e-15)
    assert back[3] > 0 and back[5] > 0


def test_other_model_odometry_is_a_view_only():
    model = velocity_first_model()
    x = np.array([1.0, 2.0, 3.0, 10.0, 20.0, 30.0])
    msg = state_to_odometry(x, model, 0.0)
    assert np.array_equal(point_to_array(msg.pose.pose.position), [10, 20, 30])
    assert np.array_equal(quaternion_of(msg), [0, 0, 0, 1])
    assert np.array_equal(point_to_array(msg.twist.twist.linear), np.zeros(3))
    assert np.array_equal(point_to_array(msg.twist.twist.angular), np.zeros(3))
    with pytest.raises(ConversionError, match="Odometry cannot hold .*'velocity_first'"):
        odometry_to_state(msg, model)


# --- odometry errors ---------------------------------------------------------------------

ODOMETRY_FIELDS = [f'pose.pose.position.{a}' for a in 'xyz'] + \
    [f'pose.pose.orientation.{a}' for a in 'xyzw'] + \
    [f'twist.twist.linear.{a}' for a in 'xyz'] + [f'twist.twist.angular.{a}' for a in 'xyz']


@pytest.mark.parametrize('model_name', ['double_integrator', 'quadcopter'])
@pytest.mark.parametrize('path', ODOMETRY_FIELDS)
@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_odometry_to_state_rejects_non_finite(model_name, path, bad):
    model = get_model(model_name)
    msg = state_to_odometry(np.ones(model.state_dim), model, 0.0)
    set_field(msg, path, bad)
    with pytest.raises(ConversionError, match=re.escape(f'Odometry.{path} is {bad}')):
        odometry_to_state(msg, model)


@pytest.mark.parametrize('model_name', ['double_integrator', 'quadcopter'])
@pytest.mark.parametrize('q', [(0.01, 0, 0, 1), (0, 0, 0, 0), (0, 0, 0, 1 + 2e-6)])
def test_odometry_to_state_rejects_non_unit_quaternion(model_name, q):
    model = get_model(model_name)
    msg = state_to_odometry(np.zeros(model.state_dim), model, 0.0)
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = map(float, q)
    with pytest.raises(ConversionError, match=r'Odometry\.pose\.pose\.orientation has norm'):
        odometry_to_state(msg, model)


def test_odometry_to_state_accepts_quaternion_within_tolerance(quad):
    msg = state_to_odometry(np.zeros(12), quad, 0.0)
    msg.pose.pose.orientation.w = 1 + 5e-7
    assert np.allclose(odometry_to_state(msg, quad), 0, atol=1e-15)


@pytest.mark.parametrize('model_name', ['double_integrator', 'quadcopter'])
def test_state_to_odometry_rejects_bad_state(model_name):
    model = get_model(model_name)
    d = model.state_dim
    x = np.zeros(d)
    x[4] = math.nan
    with pytest.raises(ConversionError, match=re.escape('state[4] is nan')):
        state_to_odometry(x, model, 0.0)
    with pytest.raises(ConversionError,
                       match=re.escape(f"state has {d - 1} values, model '{model_name}' "
                                       f'has {d} states')):
        state_to_odometry(np.zeros(d - 1), model, 0.0)
    with pytest.raises(ConversionError, match='stamp seconds is -1.0'):
        state_to_odometry(np.zeros(d), model, -1.0)


# --- exact state (JointState) ------------------------------------------------------------

@pytest.mark.parametrize('model_name', ['double_integrator', 'quadcopter'])
def test_joint_state_round_trip_is_bit_exact(model_name):
    model = get_model(model_name)
    rng = np.random.default_rng(6)
    # Quadcopter attitudes from the paper's U(−2π, 2π): mostly outside the principal range.
    states = di_states(rng, N_SAMPLES) if model_name == 'double_integrator' else \
        quad_states(rng, N_SAMPLES, attitudes='paper')
    if model_name == 'quadcopter':
        outside = (np.abs(states[:, 3]) > np.pi) | (np.abs(states[:, 4]) > np.pi / 2)
        assert outside.mean() > 0.5
    for k, x in enumerate(states):
        t = k * 0.02
        msg = state_to_joint_state(x, model, t)
        assert isinstance(msg, JointState)
        assert stamp_to_seconds(msg.header.stamp) == stamp_to_seconds(to_stamp(t))
        back = joint_state_to_state(msg, model)
        assert back.shape == (model.state_dim,)
        assert back.tobytes() == x.tobytes()


def test_joint_state_layout_and_extreme_floats(quad):
    x = np.array([5e-324, -0.0, 1.7976931348623157e308, 0.1 + 0.2, -1e-300, 1 / 3,
                  math.pi, -math.e, 2.0**-1074, 123456789.123456789, -4.0, 2.0])
    msg = state_to_joint_state(x, quad, 3.25)
    assert msg.header.frame_id == 'map'
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (3, 250_000_000)
    assert list(msg.name) == ['x', 'y', 'z', 'psi', 'theta', 'phi', 'u', 'v', 'w',
                              'p', 'q', 'r']
    assert len(msg.velocity) == 0 and len(msg.effort) == 0
    back = joint_state_to_state(msg, quad)
    assert back.tobytes() == x.tobytes()   # bit for bit, including -0.0


def test_joint_state_frame_id_and_double_integrator_names(di):
    msg = state_to_joint_state(np.arange(6.0), di, 0.0, frame_id='world')
    assert msg.header.frame_id == 'world'
    assert list(msg.name) == ['x', 'y', 'z', 'vx', 'vy', 'vz']
    assert list(msg.position) == [0, 1, 2, 3, 4, 5]


def test_renamed_builtins_convert_like_their_base():
    quad_b = model_from_dict('quad_b', {'base': 'quadcopter'})
    x = quad_states(np.random.default_rng(10), 1)[0]
    back = odometry_to_state(state_to_odometry(x, quad_b, 0.0), quad_b)
    assert np.allclose(back, x, atol=1e-12, rtol=0)
    assert command_message_type(quad_b) is WrenchStamped
    di_b = model_from_dict('di_b', {'base': 'double_integrator'})
    assert command_message_type(di_b) is AccelStamped


def test_joint_state_knows_a_model_by_its_state_names():
    # A renamed copy has the same states, so it reads its base's messages (documented).
    quad_b = model_from_dict('quad_b', {'base': 'quadcopter'})
    x = quad_states(np.random.default_rng(11), 1, attitudes='paper')[0]
    msg = state_to_joint_state(x, quad_b, 0.0)
    assert np.array_equal(joint_state_to_state(msg, get_model('quadcopter')), x)
    # A model with the same states in another order does not.
    msg = state_to_joint_state(np.zeros(6), get_model('double_integrator'), 0.0)
    with pytest.raises(ConversionError, match=re.escape(
            "JointState.name[0] is 'x', expected 'vx': model 'velocity_first' has states "
            'vx,vy,vz,x,y,z')):
        joint_state_to_state(msg, velocity_first_model())


def test_joint_state_size_errors(di, quad):
    with pytest.raises(ConversionError, match=re.escape(
            "JointState.position has 6 values, model 'quadcopter' has 12 states")):
        joint_state_to_state(state_to_joint_state(np.zeros(6), di, 0.0), quad)
    with pytest.raises(ConversionError, match=re.escape(
            "JointState.position has 12 values, model 'double_integrator' has 6 states")):
        joint_state_to_state(state_to_joint_state(np.zeros(12), quad, 0.0), di)
    with pytest.raises(ConversionError, match=re.escape(
            "JointState.position has 0 values, model 'double_integrator' has 6 states")):
        joint_state_to_state(JointState(), di)


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_joint_state_rejects_non_finite(quad, bad):
    msg = state_to_joint_state(np.zeros(12), quad, 0.0)
    msg.position[3] = bad
    with pytest.raises(ConversionError, match=re.escape(f'JointState.position[3] is {bad}')):
        joint_state_to_state(msg, quad)


def test_joint_state_name_errors(di, quad):
    msg = state_to_joint_state(np.zeros(12), quad, 0.0)
    msg.name = ['x', 'y', 'z', 'yaw', 'pitch', 'roll', 'u', 'v', 'w', 'p', 'q', 'r']
    with pytest.raises(ConversionError, match=re.escape(
            "JointState.name[3] is 'yaw', expected 'psi': model 'quadcopter' has states "
            'x,y,z,psi,theta,phi,u,v,w,p,q,r')):
        joint_state_to_state(msg, quad)

    msg = state_to_joint_state(np.zeros(6), di, 0.0)
    msg.name = []
    with pytest.raises(ConversionError, match=re.escape(
            "JointState.name has 0 names: model 'double_integrator' has states "
            'x,y,z,vx,vy,vz')):
        joint_state_to_state(msg, di)

    msg.name = ['x', 'y', 'z', 'vx', 'vy', 'vz', 'extra']
    with pytest.raises(ConversionError, match=re.escape('JointState.name has 7 names')):
        joint_state_to_state(msg, di)


@pytest.mark.parametrize('field_name', ['velocity', 'effort'])
def test_joint_state_rejects_velocity_and_effort(di, field_name):
    # The whole state is in position; a filled velocity/effort means a sender that splits
    # it differently, so it is rejected rather than silently ignored.
    msg = state_to_joint_state(np.zeros(6), di, 0.0)
    setattr(msg, field_name, [0.0] * 6)
    with pytest.raises(ConversionError, match=re.escape(
            f'JointState.{field_name} has 6 values, must be empty')):
        joint_state_to_state(msg, di)


def test_state_to_joint_state_errors(di):
    with pytest.raises(ConversionError, match=re.escape('state[0] is inf')):
        state_to_joint_state([math.inf] + [0.0] * 5, di, 0.0)
    with pytest.raises(ConversionError, match=re.escape(
            "state has 5 values, model 'double_integrator' has 6 states")):
        state_to_joint_state(np.zeros(5), di, 0.0)
    with pytest.raises(ConversionError, match='stamp seconds is -1.0'):
        state_to_joint_state(np.zeros(6), di, -1.0)


def test_odometry_error_points_to_the_joint_state_topic():
    model = velocity_first_model()
    with pytest.raises(ConversionError, match='read its JointState state topic'):
        odometry_to_state(state_to_odometry(np.zeros(6), model, 0.0), model)


# --- commands ----------------------------------------------------------------------------

def test_command_message_type(di, quad):
    assert command_message_type(di) is AccelStamped
    assert command_message_type(velocity_first_model()) is AccelStamped
    assert command_message_type(quad) is WrenchStamped
    with pytest.raises(ConversionError, match=(
            "no command message for model 'single_integrator' with inputs u0,u1,u2")):
        command_message_type(single_integrator())


def test_double_integrator_command_round_trip(di):
    rng = np.random.default_rng(7)
    for u in rng.uniform(-1e4, 1e4, (N_SAMPLES, 3)):
        msg = command_to_msg(u, di, 0.04, 'map')
        assert isinstance(msg, AccelStamped)
        assert msg.header.frame_id == 'map' and stamp_to_step(msg.header.stamp, 0.02) == 2
        assert np.array_equal(point_to_array(msg.accel.linear), u)
        assert np.array_equal(point_to_array(msg.accel.angular), np.zeros(3))
        assert np.array_equal(msg_to_command(msg, di), u)


def test_quadcopter_command_round_trip(quad):
    rng = np.random.default_rng(8)
    for u in np.column_stack([rng.uniform(-10, 10, N_SAMPLES),
                              rng.uniform(-1, 1, (N_SAMPLES, 3))]):
        msg = command_to_msg(u, quad, 0.04, 'agent_0/base_link')
        assert isinstance(msg, WrenchStamped)
        assert msg.header.frame_id == 'agent_0/base_link'
        assert np.array_equal(point_to_array(msg.wrench.force), [0, 0, u[0]])
        assert np.array_equal(point_to_array(msg.wrench.torque), u[1:])
        back = msg_to_command(msg, quad)
        assert back.shape == (4,)
        assert np.array_equal(back, u)


def test_command_to_msg_errors(di, quad):
    with pytest.raises(ConversionError, match=re.escape(
            "AccelStamped: command has 4 values, model 'double_integrator' takes 3")):
        command_to_msg(np.zeros(4), di, 0.0, 'map')
    with pytest.raises(ConversionError, match=re.escape(
            "WrenchStamped: command has 3 values, model 'quadcopter' takes 4")):
        command_to_msg(np.zeros(3), quad, 0.0, 'map')
    with pytest.raises(ConversionError, match=re.escape('AccelStamped: command[1] is nan')):
        command_to_msg([0.0, math.nan, 0.0], di, 0.0, 'map')
    with pytest.raises(ConversionError, match=re.escape('WrenchStamped: command[0] is -inf')):
        command_to_msg([-math.inf, 0.0, 0.0, 0.0], quad, 0.0, 'map')
    with pytest.raises(ConversionError, match='stamp seconds is nan'):
        command_to_msg(np.zeros(3), di, math.nan, 'map')
    with pytest.raises(ConversionError, match='no command message'):
        command_to_msg(np.zeros(3), single_integrator(), 0.0, 'map')


def test_rosbags_decoded_messages_convert_like_rclpy_ones(di, quad):
    """The nodes' raw subscriptions hand rosbags dataclasses to the same conversions."""
    from dot_assign_ros.bag_io import typestore
    from rclpy.serialization import serialize_message
    store = typestore()
    rng = np.random.default_rng(5)
    for model, x in ((di, di_states(rng, 1)[0]), (quad, quad_states(rng, 1)[0])):
        u = rng.uniform(-3, 3, model.input_dim)
        command = command_to_msg(u, model, 0.5, 'agent_0/base_link')
        kind = command_message_type(model)
        decoded = store.deserialize_cdr(serialize_message(command), ros_type_name(kind))
        assert is_message_of(decoded, kind) and not is_message_of(decoded, Odometry)
        assert np.array_equal(msg_to_command(decoded, model), u)
        # (rclpy's serialize_message pads a JointState past what rosbags accepts; what
        # DDS delivers decodes, as the quadcopter graph test shows. Build the dataclass.)
        joint_state = state_to_joint_state(x, model, 0.5)
        types = store.types
        decoded = types['sensor_msgs/msg/JointState'](
            header=types['std_msgs/msg/Header'](
                stamp=types['builtin_interfaces/msg/Time'](sec=0, nanosec=500_000_000),
                frame_id='map'),
            name=list(joint_state.name), position=np.array(joint_state.position),
            velocity=np.zeros(0), effort=np.zeros(0))
        assert np.array_equal(joint_state_to_state(decoded, model), x)
    x = di_states(rng, 1)[0]
    odometry = state_to_odometry(x, di, 0.5, child_frame_id='agent_0/base_link')
    decoded = store.deserialize_cdr(serialize_message(odometry), 'nav_msgs/msg/Odometry')
    assert np.array_equal(odometry_to_state(decoded, di), x)
    assert ros_type_name(Odometry) == 'nav_msgs/msg/Odometry'


def test_msg_to_command_rejects_wrong_type(di, quad):
    with pytest.raises(ConversionError, match=(
            "command is WrenchStamped, model 'double_integrator' takes AccelStamped")):
        msg_to_command(command_to_msg(np.zeros(4), quad, 0.0, 'map'), di)
    with pytest.raises(ConversionError, match=(
            "command is AccelStamped, model 'quadcopter' takes WrenchStamped")):
        msg_to_command(command_to_msg(np.zeros(3), di, 0.0, 'map'), quad)
    with pytest.raises(ConversionError, match='command is Odometry'):
        msg_to_command(Odometry(), quad)


ACCEL_FIELDS = [f'accel.{part}.{a}' for part in ('linear', 'angular') for a in 'xyz']
WRENCH_FIELDS = [f'wrench.{part}.{a}' for part in ('force', 'torque') for a in 'xyz']


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize('model_name, path', [('double_integrator', p) for p in ACCEL_FIELDS]
                         + [('quadcopter', p) for p in WRENCH_FIELDS])
def test_msg_to_command_rejects_non_finite(model_name, path, bad):
    model = get_model(model_name)
    msg = command_to_msg(np.ones(model.input_dim), model, 0.0, 'map')
    set_field(msg, path, bad)
    kind = type(msg).__name__
    with pytest.raises(ConversionError, match=re.escape(f'{kind}.{path} is {bad}')):
        msg_to_command(msg, model)


@pytest.mark.parametrize('model_name, path', [
    ('quadcopter', 'wrench.force.x'), ('quadcopter', 'wrench.force.y'),
    ('double_integrator', 'accel.angular.x'), ('double_integrator', 'accel.angular.z')])
def test_msg_to_command_rejects_components_the_model_has_no_input_for(model_name, path):
    model = get_model(model_name)
    msg = command_to_msg(np.ones(model.input_dim), model, 0.0, 'map')
    set_field(msg, path, 0.5)
    kind = type(msg).__name__
    with pytest.raises(ConversionError,
                       match=re.escape(f"{kind}.{path} is 0.5: model '{model_name}' has no "
                                       'input for it, must be 0')):
        msg_to_command(msg, model)


# --- helpers and imports -----------------------------------------------------------------

def test_point_to_array_names_field():
    msg = Odometry()
    msg.pose.pose.position.y = math.nan
    with pytest.raises(ConversionError, match=re.escape('here.y is nan')):
        point_to_array(msg.pose.pose.position, 'here')
    msg.pose.pose.position.y = 2.5
    assert np.array_equal(point_to_array(msg.pose.pose.position), [0, 2.5, 0])


def test_importing_and_using_conversions_does_not_import_rclpy():
    code = '\n'.join([
        'import sys',
        'import numpy as np',
        'from dot_assign_ros.core.models import get_model',
        'import dot_assign_ros.msg_conversions as mc',
        'for name in ("double_integrator", "quadcopter"):',
        '    m = get_model(name)',
        '    x = np.ones(m.state_dim)',
        '    mc.odometry_to_state(mc.state_to_odometry(x, m, 1.0), m)',
        '    mc.joint_state_to_state(mc.state_to_joint_state(x, m, 1.0), m)',
        '    mc.msg_to_command(mc.command_to_msg(np.ones(m.input_dim), m, 1.0, "map"), m)',
        'mc.stamp_to_step(mc.to_stamp(0.04), 0.02)',
        'print(sorted(n for n in sys.modules if n.split(".")[0] == "rclpy"))',
    ])
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(filter(None, [str(REPO), env.get('PYTHONPATH')]))
    result = subprocess.run([sys.executable, '-c', code], cwd=REPO, env=env,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().splitlines()[-1] == '[]'


# --- plans, sim status, events and summary (DiagnosticArray) ------------------------------

def bits(value):
    return struct.pack('<d', value)


def small_world(agents=4, targets=None):
    sc = builtin_scenario('double_integrator', agents, targets=targets, seed=1)
    pricing = Pricing(sc.models, 'digital', sc.control_period)
    return sc, pricing, World(sc, pricing)


def world_plan(policy='dyn', agents=4, targets=None, plan_id=3):
    sc, pricing, world = small_world(agents, targets)
    plan = make_plan(pricing, policy, world.time, **world.plan_inputs(),
                     options=PlanOptions(plan_id=plan_id))
    return sc, plan


def assert_plans_identical(back, plan):
    assert back == plan   # dataclass equality: every field (extra is {} on both)
    for name in ('time', 'valid_until', 'predicted_cost', 'cost_matrix_time', 'solve_time'):
        assert bits(getattr(back, name)) == bits(getattr(plan, name)), name
    assert list(back.pair_costs) == list(plan.pair_costs)
    for i, cost in plan.pair_costs.items():
        assert bits(back.pair_costs[i]) == bits(cost)
    assert type(back.plan_id) is int and all(type(i) is int for i in back.agents)


@pytest.mark.parametrize('policy', ['dyn', 'emd'])
@pytest.mark.parametrize('agents, targets', [(4, None), (4, 6), (5, 3)])
def test_plan_round_trip_preserves_every_field(policy, agents, targets):
    sc, plan = world_plan(policy, agents, targets)
    assert (plan.unassigned_targets != []) == (targets == 6)   # n < m leaves targets over
    assert plan.valid_until == math.inf
    msg = plan_to_msg(plan, sc.target_models)
    back, target_models = msg_to_plan(msg)
    assert_plans_identical(back, plan)
    assert target_models == {j: sc.target_models[j] for j in plan.assignment.values()}
    assert stamp_to_seconds(msg.header.stamp) == plan.time


def test_plan_round_trip_subset_time_and_finite_valid_until():
    sc, pricing, world = small_world(5, 6)
    agents, targets = [0, 2, 4], [1, 3, 5]
    plan = make_plan(pricing, 'dyn', 0.1 + 0.2, PlanSide.of(agents, sc.agent_models, world.x),
                     PlanSide.of(targets, sc.target_models, world.y, world.goals),
                     PlanOptions(plan_id=17))
    plan = dataclasses.replace(plan, valid_until=1.7000000000000002)
    models = ['double_integrator', 'm1', 'di_b', 'm3', 'quad, b', 'm5']
    back, target_models = msg_to_plan(plan_to_msg(plan, models))
    assert_plans_identical(back, plan)
    assert back.time == 0.30000000000000004 and back.valid_until == 1.7000000000000002
    assert target_models == {j: models[j] for j in plan.assignment.values()}


def test_empty_plan_round_trip():
    sc, pricing, world = small_world()
    plan = make_plan(pricing, 'emd', 2.5, PlanSide([], [], np.zeros((0, 6))),
                     PlanSide.of([1, 2], sc.target_models, world.y, world.goals),
                     PlanOptions(plan_id=9))
    msg = plan_to_msg(plan, sc.target_models)
    assert [s.name for s in msg.status] == ['plan']
    back, target_models = msg_to_plan(msg)
    assert_plans_identical(back, plan)
    assert back.agents == [] and back.unassigned_targets == [1, 2] and target_models == {}


def test_plan_message_layout():
    sc, plan = world_plan('dyn', 4, 6)
    msg = plan_to_msg(plan, sc.target_models)
    head = msg.status[0]
    assert head.name == 'plan' and head.message == 'dyn plan 3'
    values = {kv.key: kv.value for kv in head.values}
    assert values['agents'] == 'agent_0,agent_1,agent_2,agent_3'
    assert values['valid_until'] == 'inf' and values['plan_id'] == '3'
    assert values['unassigned_targets'] == ','.join(
        f'target_{j}' for j in plan.unassigned_targets)
    assert [s.name for s in msg.status[1:]] == [f'agent_{i}' for i in plan.agents]
    for status in msg.status[1:]:
        i = int(status.name.split('_')[1])
        assert status.message == f'target_{plan.assignment[i]}'
        values = {kv.key: kv.value for kv in status.values}
        assert values == {'target_model': 'double_integrator',
                          'predicted_cost': repr(plan.pair_costs[i])}


def test_plan_only_agent_gives_that_agents_status():
    sc, plan = world_plan('dyn', 4, 6)
    i = 2
    j = plan.assignment[i]
    msg = plan_to_msg(plan, sc.target_models, only_agent=i)
    assert [s.name for s in msg.status] == ['plan', 'agent_2']
    back, target_models = msg_to_plan(msg)
    assert back.assignment == {i: j}
    assert back.pair_costs == {i: plan.pair_costs[i]}
    assert target_models == {j: sc.target_models[j]}
    # The totals are the whole plan's.
    assert back.agents == plan.agents and back.targets == plan.targets
    assert back.unassigned_targets == plan.unassigned_targets
    assert bits(back.predicted_cost) == bits(plan.predicted_cost)
    assert back.plan_id == plan.plan_id and back.valid_until == plan.valid_until


def test_plan_only_agent_without_target():
    sc, plan = world_plan('dyn', 4, 6)
    plan = dataclasses.replace(plan, assignment={i: j for i, j in plan.assignment.items()
                                                 if i != 1},
                               pair_costs={i: c for i, c in plan.pair_costs.items() if i != 1})
    msg = plan_to_msg(plan, sc.target_models, only_agent=1)
    assert msg.status[1].name == 'agent_1' and msg.status[1].message == ''
    assert list(msg.status[1].values) == []
    back, target_models = msg_to_plan(msg)
    assert back.assignment == {} and back.pair_costs == {} and target_models == {}
    assert_plans_identical(msg_to_plan(plan_to_msg(plan, sc.target_models))[0], plan)


def plan_msg():
    sc, plan = world_plan('dyn', 3, 4)
    return plan_to_msg(plan, sc.target_models)


def set_value(status, key, value):
    (kv,) = [kv for kv in status.values if kv.key == key]
    kv.value = value


def drop_value(status, key):
    status.values = [kv for kv in status.values if kv.key != key]


def test_msg_to_plan_rejects_other_messages():
    with pytest.raises(ConversionError, match=re.escape(
            "DiagnosticArray.status[0].name is 'sim', must be 'plan' for a plan message")):
        msg_to_plan(sim_status(0.0, 0, math.inf, ['active'], ['active']))
    with pytest.raises(ConversionError, match='DiagnosticArray has no status'):
        msg_to_plan(DiagnosticArray())


PLAN_KEYS = ['policy', 'plan_id', 'time', 'valid_until', 'predicted_cost', 'cost_matrix_time',
             'solve_time', 'agents', 'targets', 'unassigned_targets']


@pytest.mark.parametrize('key', PLAN_KEYS)
def test_msg_to_plan_rejects_missing_key(key):
    msg = plan_msg()
    drop_value(msg.status[0], key)
    with pytest.raises(ConversionError, match=re.escape(f"plan: missing value '{key}'")):
        msg_to_plan(msg)


@pytest.mark.parametrize('key', ['predicted_cost', 'target_model'])
def test_msg_to_plan_rejects_missing_agent_key(key):
    msg = plan_msg()
    drop_value(msg.status[2], key)
    with pytest.raises(ConversionError, match=re.escape(f"agent_1: missing value '{key}'")):
        msg_to_plan(msg)


@pytest.mark.parametrize('key, value, expected', [
    ('time', 'soon', "plan: value 'time' = 'soon' is not a number"),
    ('predicted_cost', '', "plan: value 'predicted_cost' = '' is not a number"),
    ('solve_time', 'np.float64(0.1)', "value 'solve_time' = 'np.float64(0.1)' is not a "),
    ('plan_id', '1.5', "plan: value 'plan_id' = '1.5' is not an integer"),
    ('plan_id', '-1', "plan: value 'plan_id' is -1, must be >= 0"),
    ('time', 'nan', "plan: value 'time' is nan"),
    ('predicted_cost', 'inf', "plan: value 'predicted_cost' is inf"),
    ('valid_until', 'nan', "plan: value 'valid_until' is nan"),
    ('policy', 'greedy', "plan: value 'policy' = 'greedy' is not one of dyn, emd"),
    ('agents', 'agent_0,agent_x', "entity name 'agent_x' is not of the form agent_<index>"),
    ('targets', 'target_0,robot_3', "entity name 'robot_3' is not of the form target_"),
    ('unassigned_targets', 'agent_3', "entity name 'agent_3' is not of the form target_"),
])
def test_msg_to_plan_rejects_bad_values(key, value, expected):
    msg = plan_msg()
    set_value(msg.status[0], key, value)
    with pytest.raises(ConversionError, match=re.escape(expected)):
        msg_to_plan(msg)


def test_msg_to_plan_rejects_bad_agent_statuses():
    msg = plan_msg()
    msg.status[1].name = 'robot_3'
    with pytest.raises(ConversionError, match="entity name 'robot_3' is not of the form agent"):
        msg_to_plan(msg)
    msg = plan_msg()
    msg.status[1].name = 'agent_x'
    with pytest.raises(ConversionError, match="entity name 'agent_x' is not of the form agent"):
        msg_to_plan(msg)
    msg = plan_msg()
    msg.status[1].message = 'goal_2'
    with pytest.raises(ConversionError, match="entity name 'goal_2' is not of the form target"):
        msg_to_plan(msg)
    msg = plan_msg()
    set_value(msg.status[1], 'predicted_cost', 'cheap')
    with pytest.raises(ConversionError, match=re.escape(
            "agent_0: value 'predicted_cost' = 'cheap' is not a number")):
        msg_to_plan(msg)


def test_plan_to_msg_formats_numpy_scalars_exactly():
    sc, plan = world_plan('dyn', 3, 4)
    plan = dataclasses.replace(plan, time=np.float64(0.1), plan_id=np.int64(5),
                               pair_costs={i: np.float64(c) for i, c in plan.pair_costs.items()})
    back, _ = msg_to_plan(plan_to_msg(plan, sc.target_models))
    assert back.time == 0.1 and back.plan_id == 5 and back.pair_costs == plan.pair_costs


# --- sim status ------------------------------------------------------------------------------

def sim_status(time_s, step, next_event, agents, targets):
    return sim_status_to_msg(WorldStatus(step, time_s, next_event, tuple(agents),
                                         tuple(targets)))


def test_sim_status_round_trip_with_inactive_entities():
    agents = ['active', 'captured', 'lost', 'active', 'removed']
    targets = ['captured', 'active', 'pending', 'active', 'active', 'pending']
    msg = sim_status(0.1 + 0.2, 15, 1.2000000000000002, agents, targets)
    assert stamp_to_seconds(msg.header.stamp) == stamp_to_seconds(to_stamp(0.3))
    assert [(s.name, s.message) for s in msg.status[1:]] == [
        ('agent_1', 'captured'), ('agent_2', 'lost'), ('agent_4', 'removed'),
        ('target_0', 'captured'), ('target_2', 'pending'), ('target_5', 'pending')]
    assert all(s.level == DiagnosticStatus.STALE for s in msg.status[1:])
    back = msg_to_sim_status(msg)
    assert back == WorldStatus(15, 0.30000000000000004, 1.2000000000000002, tuple(agents),
                               tuple(targets))
    assert all(isinstance(s, EntityStatus) for s in back.agent_status + back.target_status)
    assert back.active_agents() == [0, 3] and back.active_targets() == [1, 3, 4]


def test_sim_status_all_active_and_no_next_event():
    msg = sim_status(0.0, 0, math.inf, ['active'] * 3, ['active'] * 2)
    assert len(msg.status) == 1
    status = msg_to_sim_status(msg)
    assert status.next_event_time == math.inf
    assert status.agent_status == ('active',) * 3
    assert status.target_status == ('active',) * 2


def test_sim_status_of_a_world():
    sc, pricing, world = small_world(3, 4)
    world.agent_status[1] = world_module.LOST
    world.target_status[2] = world_module.CAPTURED
    status = msg_to_sim_status(sim_status_to_msg(world.status()))
    assert status == world.status()
    assert list(status.agent_status) == world.agent_status


def test_inactive_statuses_are_the_worlds():
    assert set(INACTIVE_STATUSES) == {world_module.CAPTURED, world_module.LOST,
                                      world_module.REMOVED, world_module.PENDING}
    assert world_module.ACTIVE == 'active'


def sim_msg():
    return sim_status(1.0, 50, 2.0, ['active', 'lost'], ['captured', 'active'])


@pytest.mark.parametrize('key', ['step', 'time', 'next_event_time', 'agents', 'targets'])
def test_msg_to_sim_status_rejects_missing_key(key):
    msg = sim_msg()
    drop_value(msg.status[0], key)
    with pytest.raises(ConversionError, match=re.escape(f"sim status: missing value '{key}'")):
        msg_to_sim_status(msg)


@pytest.mark.parametrize('key, value, expected', [
    ('step', 'five', "sim status: value 'step' = 'five' is not an integer"),
    ('agents', '2.0', "sim status: value 'agents' = '2.0' is not an integer"),
    ('targets', '-1', "sim status: value 'targets' is -1, must be >= 0"),
    ('time', 'later', "sim status: value 'time' = 'later' is not a number"),
    ('time', 'inf', "sim status: value 'time' is inf"),
    ('next_event_time', 'nan', "sim status: value 'next_event_time' is nan"),
])
def test_msg_to_sim_status_rejects_bad_values(key, value, expected):
    msg = sim_msg()
    set_value(msg.status[0], key, value)
    with pytest.raises(ConversionError, match=re.escape(expected)):
        msg_to_sim_status(msg)


@pytest.mark.parametrize('name, message, expected', [
    ('robot_3', 'lost', "entity name 'robot_3' is not of the form agent_<index> or target_"),
    ('agent_x', 'lost', "entity name 'agent_x' is not of the form agent_<index>"),
    ('target_', 'captured', "entity name 'target_' is not of the form target_<index>"),
    ('agent_2', 'lost', "sim status names 'agent_2' beyond the 2 agents"),
    ('target_1', 'gone', "sim status: target_1 is 'gone', not one of captured, lost"),
    ('agent_0', 'active', "sim status: agent_0 is 'active', not one of"),
])
def test_msg_to_sim_status_rejects_bad_entities(name, message, expected):
    msg = sim_msg()
    msg.status[1].name, msg.status[1].message = name, message
    with pytest.raises(ConversionError, match=re.escape(expected)):
        msg_to_sim_status(msg)


def test_msg_to_sim_status_rejects_other_messages():
    sc, plan = world_plan('dyn', 2, 2)
    with pytest.raises(ConversionError, match=re.escape(
            "DiagnosticArray.status[0].name is 'plan', must be 'sim' for a sim status")):
        msg_to_sim_status(plan_to_msg(plan, sc.target_models))
    with pytest.raises(ConversionError, match='DiagnosticArray has no status'):
        msg_to_sim_status(DiagnosticArray())


# --- events ----------------------------------------------------------------------------------

@pytest.mark.parametrize('kind, agent, target', [
    ('captured', 3, 7), ('lost', 0, None), ('removed', 12, None), ('appeared', None, 4)])
def test_event_round_trip(kind, agent, target):
    t = 0.1 * 3
    event = RunEvent(kind, t, agent, target)
    msg = event_to_msg(event)
    (status,) = msg.status
    assert status.message == kind
    assert status.name == (f'agent_{agent}' if agent is not None else f'target_{target}')
    assert status.level == (DiagnosticStatus.WARN if kind == 'lost' else DiagnosticStatus.OK)
    assert stamp_to_seconds(msg.header.stamp) == stamp_to_seconds(to_stamp(t))
    back = msg_to_event(msg)
    assert back == event and bits(back.time) == bits(t)
    assert isinstance(back.kind, EventKind)


def test_event_errors():
    with pytest.raises(ValueError, match="event 'lost' names neither an agent nor a"):
        RunEvent('lost', 1.0)
    with pytest.raises(ConversionError, match='DiagnosticArray has no status'):
        msg_to_event(DiagnosticArray())
    for key in ('event', 'time'):
        msg = event_to_msg(RunEvent('lost', 1.0, agent=1))
        drop_value(msg.status[0], key)
        with pytest.raises(ConversionError, match=re.escape(f"event: missing value '{key}'")):
            msg_to_event(msg)
    msg = event_to_msg(RunEvent('lost', 1.0, agent=1))
    set_value(msg.status[0], 'event', 'vanished')
    with pytest.raises(ConversionError, match="event: value 'event' = 'vanished' is not one"):
        msg_to_event(msg)
    set_value(msg.status[0], 'event', 'lost')
    set_value(msg.status[0], 'time', 'now')
    with pytest.raises(ConversionError, match="event: value 'time' = 'now' is not a number"):
        msg_to_event(msg)
    set_value(msg.status[0], 'time', '1.0')
    set_value(msg.status[0], 'agent', 'robot_3')
    with pytest.raises(ConversionError, match="entity name 'robot_3' is not of the form agent"):
        msg_to_event(msg)
    drop_value(msg.status[0], 'agent')
    with pytest.raises(ConversionError, match="event 'lost' names neither"):
        msg_to_event(msg)
    msg = event_to_msg(RunEvent('captured', 1.0, agent=1, target=2))
    set_value(msg.status[0], 'target', 'target_x')
    with pytest.raises(ConversionError, match="entity name 'target_x' is not of the form"):
        msg_to_event(msg)


# --- summary ---------------------------------------------------------------------------------

def run_summary(costs=(0.1 + 0.2, 5e-324, math.inf)):
    """Shaped like sim_node's summary."""
    return RunSummary(
        scenario='paper_double_integrator', policy='dyn', mode='digital', agents=3,
        targets=3, steps=250, duration=5.000000000000001, total_cost=1234567.891011121,
        predicted_optimum=1234567.9, remaining_cost=0.0, switches=2, plans=3,
        captures=[RunEvent('captured', 1.2000000000000002, 0, 1),
                  RunEvent('captured', 3.4, 2, 0)],
        lost_agents=[1], removed_agents=[], final_assignment={0: 1, 2: 0},
        agent_costs=list(costs), assignment_time=0.0123, wall_time=2.5,
        real_time_factor=math.inf, stepping_wall_time=math.nan, steps_per_second=1e300,
        dropped_messages=7, late_commands=4)


def test_summary_round_trip_is_exact():
    summary = run_summary()
    msg = summary_to_msg(summary)
    assert [s.name for s in msg.status] == ['summary', 'agent_0', 'agent_1', 'agent_2',
                                            'capture', 'capture']
    back = msg_to_summary(msg)
    assert [bits(c) for c in back.agent_costs] == [bits(c) for c in summary.agent_costs]
    assert math.isnan(back.stepping_wall_time)
    # NaN (a field the run did not measure) is kept, but never equals itself.
    unmeasured = [f.name for f in dataclasses.fields(summary) if isinstance(
        getattr(summary, f.name), float) and math.isnan(getattr(summary, f.name))]
    assert all(math.isnan(getattr(back, name)) for name in unmeasured)
    for name in ['agent_costs'] + unmeasured:
        setattr(back, name, None)
        setattr(summary, name, None)
    assert back == summary
    assert type(back.steps) is int and type(back.total_cost) is float
    # A summary recorded before late commands were counted still reads (as 0).
    old = summary_to_msg(run_summary())
    old.status[0].values = [kv for kv in old.status[0].values if kv.key != 'late_commands']
    assert msg_to_summary(old).late_commands == 0


def test_summary_formats_numpy_scalars_as_plain_numbers():
    summary = dataclasses.replace(run_summary([np.float64(2.0)]), agents=1,
                                  total_cost=np.float64(0.1), steps=np.int64(7))
    back = msg_to_summary(summary_to_msg(summary))
    assert back.total_cost == 0.1 and back.steps == 7 and back.agent_costs == [2.0]


def test_summary_as_dict_is_json_with_numbers():
    data = json.loads(json.dumps(run_summary([1.0, 2.0, 3.0]).as_dict()))
    assert data['captures'][1] == {'time': 3.4, 'agent': 2, 'target': 0}
    assert data['final_assignment'] == {'0': 1, '2': 0}
    assert data['steps'] == 250 and data['total_cost'] == 1234567.891011121


def test_summary_errors():
    with pytest.raises(ConversionError, match=re.escape(
            "DiagnosticArray.status[0].name is 'sim', must be 'summary'")):
        msg_to_summary(sim_msg())
    with pytest.raises(ConversionError, match='DiagnosticArray has no status'):
        msg_to_summary(DiagnosticArray())
    msg = summary_to_msg(run_summary([1.0, 2.0, 3.0]))
    msg.status[2].name = 'agent_5'
    with pytest.raises(ConversionError, match=re.escape(
            "summary: status[2].name is 'agent_5', expected 'agent_1'")):
        msg_to_summary(msg)
    msg = summary_to_msg(run_summary([1.0, 2.0]))
    drop_value(msg.status[1], 'cumulative_cost')
    with pytest.raises(ConversionError, match="agent_0: missing value 'cumulative_cost'"):
        msg_to_summary(msg)
    msg = summary_to_msg(run_summary([1.0, 2.0]))
    set_value(msg.status[2], 'cumulative_cost', 'lots')
    with pytest.raises(ConversionError, match=re.escape(
            "agent_1: value 'cumulative_cost' = 'lots' is not a number")):
        msg_to_summary(msg)
    msg = summary_to_msg(run_summary([1.0]))
    set_value(msg.status[0], 'steps', '2.5')
    with pytest.raises(ConversionError, match="summary: value 'steps' = '2.5' is not an"):
        msg_to_summary(msg)
    msg = summary_to_msg(run_summary([1.0]))
    del msg.status[-1]
    with pytest.raises(ConversionError, match="value 'captures' is 2, but 1 capture"):
        msg_to_summary(msg)
    msg = summary_to_msg(run_summary([1.0]))
    set_value(msg.status[0], 'final_assignment', 'agent_0:robot_1')
    with pytest.raises(ConversionError, match="entity name 'robot_1' is not of the form"):
        msg_to_summary(msg)


# --- entity names ----------------------------------------------------------------------------

def test_entity_index():
    assert entity_index('agent_0', 'agent') == 0
    assert entity_index('target_120', 'target') == 120
    assert entity_index('my_robot_4', 'my_robot') == 4


@pytest.mark.parametrize('name', ['agent_x', 'robot_3', 'target_3', 'agent_', 'agent', '_3',
                                  'agent_01', 'agent_-1', 'agent_+1', 'agent_3 ', 'agent_1.0',
                                  'agent_\u00b2', 'agent_\u0663', 'agent__3', 'Agent_3'])
def test_entity_index_rejects(name):
    with pytest.raises(ConversionError, match=re.escape(
            f'entity name {name!r} is not of the form agent_<index>')):
        entity_index(name, 'agent')
