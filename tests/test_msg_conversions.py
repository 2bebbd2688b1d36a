"""Tests of dot_assign_ros.msg_conversions: round trips, documented losses, every error.

Plain pytest: no rclpy.init, no node.
"""

import math
import os
from pathlib import Path
import re
import subprocess
import sys
import warnings

from builtin_interfaces.msg import Time
from dot_assign_ros.core.models import get_model, LinearModel, model_from_dict
from dot_assign_ros.msg_conversions import (
    array_msg_to_state, command_message_type, command_to_msg, ConversionError,
    msg_to_command, odometry_is_exact, odometry_to_state, point_to_array, stamp_to_seconds,
    stamp_to_step, state_to_array_msg, state_to_odometry, to_stamp)
from geometry_msgs.msg import AccelStamped, WrenchStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

REPO = Path(__file__).resolve().parents[1]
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
    assert np.array_equal(array_msg_to_state(state_to_array_msg(x, quad), quad), x)


def test_quadcopter_paper_attitudes_keep_physical_rotation(quad):
    rng = np.random.default_rng(5)
    for x in quad_states(rng, N_SAMPLES, attitudes='paper'):
        back = odometry_to_state(state_to_odometry(x, quad, 0.0), quad)
        psi, theta, phi = back[3:6]
        assert -np.pi < psi <= np.pi and -np.pi < phi <= np.pi
        assert -np.pi / 2 <= theta <= np.pi / 2
        assert np.allclose(zyx_matrix(*back[3:6]), zyx_matrix(*x[3:6]), atol=1e-12, rtol=0)
        assert np.array_equal(array_msg_to_state(state_to_array_msg(x, quad), quad), x)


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


# --- exact state array -------------------------------------------------------------------

@pytest.mark.parametrize('model_name', ['double_integrator', 'quadcopter'])
def test_array_msg_round_trip_is_bit_exact(model_name):
    model = get_model(model_name)
    rng = np.random.default_rng(6)
    states = di_states(rng, N_SAMPLES) if model_name == 'double_integrator' else \
        quad_states(rng, N_SAMPLES, attitudes='paper')
    for x in states:
        msg = state_to_array_msg(x, model)
        back = array_msg_to_state(msg, model)
        assert back.shape == (model.state_dim,)
        assert np.array_equal(back, x)


def test_array_msg_layout_and_extreme_floats(quad):
    x = np.array([5e-324, -0.0, 1.7976931348623157e308, 0.1 + 0.2, -1e-300, 1 / 3,
                  math.pi, -math.e, 2.0**-1074, 123456789.123456789, -4.0, 2.0])
    msg = state_to_array_msg(x, quad)
    (dim,) = msg.layout.dim
    assert dim.label == 'quadcopter:x,y,z,psi,theta,phi,u,v,w,p,q,r'
    assert (dim.size, dim.stride, msg.layout.data_offset) == (12, 12, 0)
    back = array_msg_to_state(msg, quad)
    assert back.tobytes() == x.tobytes()   # bit for bit, including -0.0


def test_renamed_builtins_convert_like_their_base():
    quad_b = model_from_dict('quad_b', {'base': 'quadcopter'})
    x = quad_states(np.random.default_rng(10), 1)[0]
    back = odometry_to_state(state_to_odometry(x, quad_b, 0.0), quad_b)
    assert np.allclose(back, x, atol=1e-12, rtol=0)
    assert command_message_type(quad_b) is WrenchStamped
    di_b = model_from_dict('di_b', {'base': 'double_integrator'})
    assert command_message_type(di_b) is AccelStamped


def test_array_msg_label_uses_renamed_model():
    model = model_from_dict('quad_b', {'base': 'quadcopter'})
    msg = state_to_array_msg(np.zeros(12), model)
    assert msg.layout.dim[0].label.startswith('quad_b:x,y,z,psi')
    with pytest.raises(ConversionError,
                       match="label 'quad_b:.*' names model 'quad_b', expected 'quadcopter'"):
        array_msg_to_state(msg, get_model('quadcopter'))


def test_array_msg_errors(di, quad):
    msg = state_to_array_msg(np.zeros(6), di)
    with pytest.raises(ConversionError, match=re.escape(
            "Float64MultiArray.data has 6 values, model 'quadcopter' has 12 states")):
        array_msg_to_state(msg, quad)

    for bad in (math.nan, math.inf, -math.inf):
        msg = state_to_array_msg(np.zeros(6), di)
        msg.data[3] = bad
        with pytest.raises(ConversionError,
                           match=re.escape(f'Float64MultiArray.data[3] is {bad}')):
            array_msg_to_state(msg, di)

    msg = state_to_array_msg(np.zeros(6), di)
    msg.layout.dim[0].label = 'quadcopter:x,y,z,vx,vy,vz'
    with pytest.raises(ConversionError, match="label .* names model 'quadcopter', "
                                              "expected 'double_integrator'"):
        array_msg_to_state(msg, di)

    msg.layout.dim[0].label = 'double_integrator:vx,vy,vz,x,y,z'
    with pytest.raises(ConversionError, match="label .* names states 'vx,vy,vz,x,y,z', "
                                              "expected 'x,y,z,vx,vy,vz'"):
        array_msg_to_state(msg, di)

    msg = state_to_array_msg(np.zeros(6), di)
    msg.layout.dim = []
    with pytest.raises(ConversionError, match=r'Float64MultiArray\.layout\.dim has 0 dim'):
        array_msg_to_state(msg, di)

    msg = state_to_array_msg(np.zeros(6), di)
    msg.layout.dim[0].stride = 1
    with pytest.raises(ConversionError, match=r'layout\.dim\[0\] has size 6 and stride 1'):
        array_msg_to_state(msg, di)

    msg = state_to_array_msg(np.zeros(6), di)
    msg.layout.data_offset = 2
    with pytest.raises(ConversionError, match=r'layout\.data_offset is 2'):
        array_msg_to_state(msg, di)

    unlabelled = Float64MultiArray(data=[0.0] * 6)
    unlabelled.layout.dim = [MultiArrayDimension(label='', size=6, stride=6)]
    with pytest.raises(ConversionError, match=r"label '' names model ''"):
        array_msg_to_state(unlabelled, di)

    with pytest.raises(ConversionError, match=re.escape('state[0] is inf')):
        state_to_array_msg([math.inf] + [0.0] * 5, di)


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
        '    mc.array_msg_to_state(mc.state_to_array_msg(x, m), m)',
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
