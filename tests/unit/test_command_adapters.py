# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Command adapters (command_adapters.py): each built-in's message, and a user's.

The user's adapter is found through its entry point in a real distribution on sys.path.
"""

import textwrap

from dot_assign_ros import msg_conversions as conv
from dot_assign_ros.command_adapters import adapter_for, AdapterError, Command
from dot_assign_ros.core import command_types
from dot_assign_ros.core.fleet import fleet_from_dict, FleetError
from dot_assign_ros.core.live import closed_loop_preview
from dot_assign_ros.core.lqt import DigitalLQT, TargetRegulator
from dot_assign_ros.core.models import get_model, model_from_dict
from geometry_msgs.msg import AccelStamped, TwistStamped, Vector3Stamped, WrenchStamped
import numpy as np
import pytest
from scipy.linalg import expm
from trajectory_msgs.msg import MultiDOFJointTrajectory


def _velocity_model(inputs=3):
    """p' = v_cmd (and, with 6 inputs, yaw/pitch/roll rates of three angle states)."""
    d = inputs
    names = ['x', 'y', 'z', 'phi', 'theta', 'psi'][:d]
    inputs_named = ['vx', 'vy', 'vz', 'wx', 'wy', 'wz'][:d]
    return model_from_dict('vel', {'A': np.zeros((d, d)).tolist(), 'B': np.eye(d).tolist(),
                                   'Q': np.eye(d).tolist(), 'R': np.eye(d).tolist(),
                                   'state_names': names, 'input_names': inputs_named,
                                   'input_kind': 'velocity'})


def _xyz(vector):
    return [vector.x, vector.y, vector.z]


def _command(model, frame='enu', seed=0, **fields):
    rng = np.random.default_rng(seed)
    return Command(stamp=12.25, agent='cf1', frame_id='world', model=model,
                   state=rng.normal(size=model.state_dim), input=rng.normal(size=model.input_dim),
                   frame=frame, **fields)


@pytest.mark.parametrize('name, kind', [('double_integrator', AccelStamped),
                                        ('quadcopter', WrenchStamped)])
def test_todays_types_are_todays_messages(name, kind):
    model = get_model(name)
    command = _command(model)
    adapter = adapter_for(command_types.default_command_type(model), model)
    msg = adapter.to_msg(command)
    assert adapter.message_type is kind and isinstance(msg, kind)
    assert msg == conv.command_to_msg(command.input, model, 12.25, 'world')
    np.testing.assert_array_equal(conv.msg_to_command(msg, model), command.input)


def test_accelerations_go_out_in_ned_axes():
    model = get_model('double_integrator')
    command = _command(model, frame='ned')
    msg = adapter_for(command_types.ACCEL_STAMPED, model).to_msg(command)
    ax, ay, az = command.input
    assert _xyz(msg.accel.linear) == [ay, ax, -az]


@pytest.mark.parametrize('inputs', [3, 6])
def test_twist_carries_the_inputs_exactly(inputs):
    model = _velocity_model(inputs)
    command = _command(model)
    msg = adapter_for('geometry_msgs/TwistStamped', model).to_msg(command)
    assert isinstance(msg, TwistStamped) and msg.header.frame_id == 'world'
    assert conv.stamp_to_seconds(msg.header.stamp) == 12.25
    u = command.input.tolist() + [0.0] * (6 - inputs)
    assert _xyz(msg.twist.linear) == u[:3] and _xyz(msg.twist.angular) == u[3:]
    ned = adapter_for(command_types.TWIST_STAMPED, model).to_msg(_command(model, 'ned'))
    assert _xyz(ned.twist.linear) == [u[1], u[0], -u[2]]
    if inputs == 6:        # rates are axial vectors: the same axes map
        assert _xyz(ned.twist.angular) == [u[4], u[3], -u[5]]


def test_a_twist_for_accelerations_is_refused_naming_both():
    with pytest.raises(AdapterError, match=r"TwistStamped'.*model 'double_integrator'.*"
                                           'acceleration inputs ax,ay,az'):
        adapter_for(command_types.TWIST_STAMPED, get_model('double_integrator'))


@pytest.mark.parametrize('name', ['double_integrator', 'quadcopter'])
def test_the_setpoint_is_what_the_model_predicts(name):
    """Position, and velocity and acceleration as derivatives of the exact trajectory."""
    model = get_model(name)
    command = _command(model, seed=2)
    msg = adapter_for(command_types.MULTI_DOF_TRAJECTORY, model).to_msg(command)
    assert isinstance(msg, MultiDOFJointTrajectory) and msg.joint_names == ['cf1']
    assert msg.header.frame_id == 'world' and conv.stamp_to_seconds(msg.header.stamp) == 12.25
    (point,) = msg.points
    assert point.time_from_start.sec == 0 and point.time_from_start.nanosec == 0
    rows = list(model.position_indices)

    def position(t):        # the exact trajectory under the held input (augmented expm)
        d, du = model.state_dim, model.input_dim
        M = np.zeros((d + du, d + du))
        M[:d, :d], M[:d, d:] = model.A, model.B
        return (expm(M * t) @ np.concatenate([command.state, command.input]))[:d][rows]

    eps = 1e-4
    velocity = (position(eps) - position(-eps)) / (2 * eps)
    acceleration = (position(eps) - 2 * position(0) + position(-eps)) / eps ** 2
    np.testing.assert_array_equal(_xyz(point.transforms[0].translation), command.state[rows])
    np.testing.assert_allclose(_xyz(point.velocities[0].linear), velocity, rtol=1e-7)
    np.testing.assert_allclose(_xyz(point.accelerations[0].linear), acceleration, rtol=1e-5,
                               atol=1e-6)
    if name == 'double_integrator':          # exactly the state's velocity and the input
        assert _xyz(point.velocities[0].linear) == command.state[3:].tolist()
        assert _xyz(point.accelerations[0].linear) == command.input.tolist()
        assert point.transforms[0].rotation.w == 1.0
        ned = adapter_for(command_types.MULTI_DOF_TRAJECTORY, model).to_msg(
            _command(model, 'ned', seed=2)).points[0]
        x, u = command.state, command.input
        assert _xyz(ned.transforms[0].translation) == [x[1], x[0], -x[2]]
        assert _xyz(ned.velocities[0].linear) == [x[4], x[3], -x[5]]
        assert _xyz(ned.accelerations[0].linear) == [u[1], u[0], -u[2]]
    else:                                    # attitude and body rates as Odometry has them
        odom = conv.state_to_odometry(command.state, model, 12.25)
        assert point.transforms[0].rotation == odom.pose.pose.orientation
        assert _xyz(point.velocities[0].angular) == command.state[9:].tolist()


def test_look_ahead_points_follow_the_closed_loop():
    model = get_model('double_integrator')
    lqt, regulator = DigitalLQT(model, model, 0.02), TargetRegulator.design(model)
    x, y, goal = np.array([1.0, 0, 0, 0, 0, 0]), np.zeros(6), np.zeros(6)
    u = lqt.control(x[None], y[None], goal[None])[0]
    preview = closed_loop_preview(lqt, regulator, x, y, goal, 3)
    command = Command(stamp=1.0, agent='cf1', frame_id='map', model=model, state=x, input=u,
                      preview=tuple(preview))
    msg = adapter_for(command_types.MULTI_DOF_TRAJECTORY, model).to_msg(command)
    assert [p.time_from_start.nanosec for p in msg.points] == [0, 20_000_000, 40_000_000,
                                                               60_000_000]
    # The closed loop run step by step: x_{k+1} = Φ x_k + Γ u_k with u_k the policy's.
    Phi, Gamma = lqt.Phi[:6, :6], lqt.Gamma[:6]
    for point in msg.points[1:]:
        x = Phi @ x + Gamma @ u
        u = lqt.control(x[None], y[None], goal[None])[0]
        np.testing.assert_allclose(_xyz(point.transforms[0].translation), x[:3], rtol=1e-12)
        np.testing.assert_allclose(_xyz(point.accelerations[0].linear), u, rtol=1e-12)


def test_an_unknown_command_type_is_a_clear_error():
    with pytest.raises(AdapterError, match=r"command_type 'px4_msgs/msg/Nope' is neither a "
                                           r'built-in.*dot_assign_ros\.command_adapters'):
        adapter_for('px4_msgs/msg/Nope', get_model('double_integrator'))


ADAPTER_MODULE = """
from geometry_msgs.msg import Vector3Stamped


class PositionSetpoint:
    '''A user's message: the predicted position alone (as a Vector3Stamped).'''

    message_type = Vector3Stamped

    def check(self, model):
        if model.state_dim > 6:
            raise ValueError(f'takes point masses, not {model.state_dim} states')

    def to_msg(self, command):
        msg = Vector3Stamped()
        msg.header.frame_id = command.frame_id
        msg.vector.x, msg.vector.y, msg.vector.z = command.setpoint()[0].tolist()
        return msg
"""


@pytest.fixture
def user_adapter(tmp_path, monkeypatch):
    """A real distribution (a dist-info with entry_points.txt) on a sys.path entry."""
    site = tmp_path / 'site'
    (site / 'lab_adapters-0.1.dist-info').mkdir(parents=True)
    (site / 'lab_adapters.py').write_text(ADAPTER_MODULE)
    (site / 'lab_adapters-0.1.dist-info' / 'METADATA').write_text(
        'Metadata-Version: 2.1\nName: lab-adapters\nVersion: 0.1\n')
    (site / 'lab_adapters-0.1.dist-info' / 'entry_points.txt').write_text(textwrap.dedent(f"""
        [{command_types.ENTRY_POINT_GROUP}]
        lab_msgs/msg/PositionSetpoint = lab_adapters:PositionSetpoint
        """))
    monkeypatch.syspath_prepend(str(site))
    return 'lab_msgs/msg/PositionSetpoint'


def test_a_user_adapter_is_found_through_its_entry_point_and_used(user_adapter):
    assert user_adapter in command_types.user_command_types()
    model = get_model('double_integrator')
    adapter = adapter_for(user_adapter, model)
    assert adapter.message_type is Vector3Stamped
    command = _command(model)
    msg = adapter.to_msg(command)
    assert msg.header.frame_id == 'world' and _xyz(msg.vector) == command.state[:3].tolist()
    with pytest.raises(AdapterError, match=r"'lab_msgs/msg/PositionSetpoint' cannot carry the "
                                           r"inputs of model 'quadcopter': takes point masses"):
        adapter_for(user_adapter, get_model('quadcopter'))


def test_a_fleet_takes_a_registered_type_only(user_adapter):
    data = {'control_period': 0.02,
            'agents': [{'name': 'cf1', 'model': 'double_integrator',
                        'command_type': user_adapter}],
            'targets': [{'name': 't1', 'model': 'double_integrator',
                         'goal': [0, 0, 1, 0, 0, 0]}]}
    assert fleet_from_dict(data).agents[0].command_type == user_adapter
    data['agents'][0]['command_type'] = 'lab_msgs/msg/Other'
    with pytest.raises(FleetError, match=r"agents\[0\]\.command_type = 'lab_msgs/msg/Other'.*"
                                         r"registered.*\['lab_msgs/msg/PositionSetpoint'\]"):
        fleet_from_dict(data)
