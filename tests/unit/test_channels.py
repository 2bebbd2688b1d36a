# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The serialized state and command path of ``ros.channels``, without a ROS graph.

What the nodes publish (:class:`StateEncoder`, :class:`CommandEncoder` bytes) is the message
``msg_conversions`` builds, and what they take in (:meth:`StateChannel.to_state` on bytes) is
bit for bit the state the message path gives, for the codec's own bytes and for rclpy's;
bad bytes and bad values raise :class:`ConversionError` naming the field and the value.
"""

import math

from dot_assign_ros import msg_conversions as conv
from dot_assign_ros.bag_io import typestore
from dot_assign_ros.core import frames
from dot_assign_ros.core.models import get_model, model_from_dict
from dot_assign_ros.msg_conversions import ConversionError
from dot_assign_ros.ros.channels import CommandEncoder, StateChannel, StateEncoder
from geometry_msgs.msg import AccelStamped, WrenchStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from .test_msg_conversions import di_states, quad_states

DI, QUAD = get_model('double_integrator'), get_model('quadcopter')
# A model Odometry only views (positions): its exact state travels as a JointState.
OTHER = model_from_dict('single', {'A': np.zeros((3, 3)), 'B': np.eye(3), 'Q': np.eye(3),
                                   'R': np.eye(3), 'state_names': ['px', 'py', 'pz'],
                                   'input_names': ['ux', 'uy', 'uz'],
                                   'position_indices': [0, 1, 2]})


def _states(model, rng, n=40):
    if model is DI:
        return di_states(rng, n)
    if model is QUAD:
        return quad_states(rng, n, attitudes='paper')
    return rng.uniform(-1e3, 1e3, (n, model.state_dim))


def _same_state(ours, theirs):
    (x, stamp), (y, their_stamp) = ours, theirs
    assert x.tobytes() == y.tobytes() and x.dtype == y.dtype == np.float64
    assert (stamp.sec, stamp.nanosec) == (their_stamp.sec, their_stamp.nanosec)


@pytest.mark.parametrize('model', [DI, QUAD, OTHER], ids=['di', 'quad', 'other'])
def test_state_bytes_are_the_message_and_read_back_bit_for_bit(model):
    rng = np.random.default_rng(3)
    channel = StateChannel(model)
    encoder = StateEncoder('agent_4', channel, 'map')
    store = typestore()
    type_name = conv.ros_type_name(channel.msg_type)
    for k, x in enumerate(_states(model, rng)):
        t = float(k) * 0.02 + float(rng.uniform(0, 1e4))
        odometry, joint_state = encoder.encode(x, t)
        # The bytes are the messages msg_conversions builds.
        assert deserialize_message(odometry, Odometry) == conv.state_to_odometry(
            x, model, t, 'map', 'agent_4/base_link')
        assert (joint_state is None) == channel.exact_odometry
        if joint_state is not None:
            assert deserialize_message(joint_state, JointState) == \
                conv.state_to_joint_state(x, model, t, 'map')
        data = odometry if channel.exact_odometry else joint_state
        # Read back from our bytes, from rclpy's and through rclpy's and rosbags' messages:
        # one state, bit for bit.
        message = channel.to_msg(x, t, 'map', 'agent_4/base_link')
        child = 'agent_4/base_link' if channel.exact_odometry else None
        expected = channel.to_state(message, 'map', child)
        for source in (data, serialize_message(message),
                       store.deserialize_cdr(data, type_name)):
            _same_state(channel.to_state(source, 'map', child), expected)
        if channel.exact_odometry or model is QUAD:
            np.testing.assert_array_equal(expected[0], x)


def test_other_frame_lengths_read_the_same():
    """Messages whose strings differ from the reader's template (any publisher) read alike."""
    channel = StateChannel(DI)
    rng = np.random.default_rng(5)
    for k, (x, child) in enumerate(zip(di_states(rng, 6), ['a', 'agent_12/base_link', '',
                                                           'é/π', 'agent_0/base_link',
                                                           'x' * 200])):
        message = conv.state_to_odometry(x, DI, 0.5 * k, 'map', child)
        data = serialize_message(message)
        _same_state(channel.to_state(data, 'map'), channel.to_state(message, 'map'))
        _same_state(channel.to_state(data, 'map', child), channel.to_state(message, 'map'))


def _odometry_bytes(**fields):
    msg = conv.state_to_odometry(di_states(np.random.default_rng(1), 1)[0], DI, 1.5, 'map',
                                 'agent_0/base_link')
    for path, value in fields.items():
        *parents, leaf = path.split('__')
        target = msg
        for name in parents:
            target = getattr(target, name)
        setattr(target, leaf, value)
    return serialize_message(msg), msg


@pytest.mark.parametrize('fields, words', [
    (dict(pose__pose__position__y=math.nan), 'Odometry.pose.pose.position.y is nan'),
    (dict(twist__twist__linear__z=-math.inf), 'Odometry.twist.twist.linear.z is -inf'),
    (dict(pose__pose__orientation__w=0.5), 'Odometry.pose.pose.orientation has norm'),
    (dict(header__frame_id='odom'), "Odometry.header.frame_id is 'odom', expected 'map'"),
    (dict(child_frame_id='agent_9/base_link'),
     "Odometry.child_frame_id is 'agent_9/base_link', expected 'agent_0/base_link'"),
])
def test_bad_state_bytes_raise_the_message_paths_error(fields, words):
    data, msg = _odometry_bytes(**fields)
    channel = StateChannel(DI)
    for source in (data, msg):
        with pytest.raises(ConversionError) as caught:
            channel.to_state(source, 'map', 'agent_0/base_link')
        assert words in str(caught.value)


@pytest.mark.parametrize('data, words', [
    (bytes([0, 1, 0, 0]) + bytes(8) + b'\xff\xff\xff\x7f',
     'frame_id at byte 16: declares a string of 2147483647 bytes'),
    (b'\x00\x01', 'encapsulation at byte 0: truncated'),
    (bytes([0, 0, 0, 0]) + bytes(40), 'CDR big-endian'),
])
def test_undecodable_state_bytes_raise_conversion_error_naming_the_field(data, words):
    with pytest.raises(ConversionError, match='undecodable CDR: nav_msgs/msg/Odometry') as caught:
        StateChannel(DI).to_state(data, 'map', 'agent_0/base_link')
    assert words in str(caught.value)


def test_joint_state_bytes_of_another_model_are_refused_by_name():
    quad_b = StateChannel(QUAD)
    data = serialize_message(conv.state_to_joint_state(np.zeros(6), DI, 1.0, 'map'))
    with pytest.raises(ConversionError, match='JointState.position has 6 values'):
        quad_b.to_state(data, 'map')
    msg = conv.state_to_joint_state(np.zeros(12), QUAD, 1.0, 'map')
    msg.velocity = [1.0]
    with pytest.raises(ConversionError, match='JointState.velocity has 1 values'):
        quad_b.to_state(serialize_message(msg), 'map')


def test_random_bytes_decode_or_raise_conversion_error():
    rng = np.random.default_rng(9)
    good, _ = _odometry_bytes()
    channels = (StateChannel(DI), StateChannel(QUAD))
    outcomes = {'state': 0, 'refused': 0}
    for k in range(400):
        data = bytearray(good)
        for offset in rng.integers(0, len(data), int(rng.integers(1, 6))):
            data[offset] = int(rng.integers(0, 256))
        data = bytes(data[:int(rng.integers(0, len(data) + 1))] if k % 3 == 0 else data)
        for channel in channels:
            try:                         # any other exception fails the test
                state, _ = channel.to_state(data, 'map')
            except ConversionError as err:
                assert str(err)
                outcomes['refused'] += 1
            else:
                assert state.shape == (channel.model.state_dim,)
                assert np.isfinite(state).all()
                outcomes['state'] += 1
    assert outcomes['state'] > 0 and outcomes['refused'] > 0, outcomes


def test_unpublishable_states_raise_conversion_error_naming_the_value():
    encoder = StateEncoder('agent_0', StateChannel(QUAD), 'map')
    x = np.zeros(12)
    x[7] = math.nan
    with pytest.raises(ConversionError, match=r'state\[7\] is nan'):
        encoder.encode(x, 1.0)
    with pytest.raises(ConversionError, match='stamp seconds is -1.0'):
        encoder.encode(np.zeros(12), -1.0)
    with pytest.raises(ConversionError, match=r'state has 5 values'):
        StateEncoder('agent_0', StateChannel(DI), 'map').encode(np.zeros(5), 1.0)


@pytest.mark.parametrize('model, kind, frame', [(DI, AccelStamped, 'map'),
                                                (QUAD, WrenchStamped, 'agent_1/base_link')])
def test_command_bytes_are_the_message(model, kind, frame):
    rng = np.random.default_rng(4)
    encoder = CommandEncoder(model)
    for k in range(30):
        u = rng.uniform(-50, 50, model.input_dim)
        t = 0.02 * k
        data = encoder.encode(u, t, frame)
        assert isinstance(data, bytes)
        assert deserialize_message(data, kind) == conv.command_to_msg(u, model, t, frame)
        np.testing.assert_array_equal(conv.msg_to_command(deserialize_message(data, kind),
                                                          model), u)


def test_bad_commands_raise_conversion_error_naming_the_value():
    encoder = CommandEncoder(DI)
    with pytest.raises(ConversionError, match=r'AccelStamped: command\[1\] is inf'):
        encoder.encode([0.0, math.inf, 0.0], 1.0, 'map')
    with pytest.raises(ConversionError, match='AccelStamped: command has 2 values'):
        encoder.encode([0.0, 1.0], 1.0, 'map')
    with pytest.raises(ConversionError, match='stamp seconds is nan'):
        encoder.encode([0.0, 0.0, 0.0], math.nan, 'map')
    with pytest.raises(ConversionError, match='frame_id'):
        encoder.encode([0.0, 0.0, 0.0], 1.0, 'ma\x00p')


@pytest.mark.parametrize('model_name', ['double_integrator', 'quadcopter'])
def test_a_ned_channel_gives_the_models_enu_state(model_name):
    """``frame: ned``: a state written NED comes out of to_state in ENU, bytes or message."""
    model = get_model(model_name)
    rng = np.random.default_rng(3)
    x_enu = rng.normal(size=model.state_dim) * 0.3
    x_ned = frames.states_from_enu(model, x_enu, frames.NED)
    enu, ned = StateChannel(model), StateChannel(model, frame=frames.NED)
    msg = enu.to_msg(x_ned, 1.5, 'map', 'a/base_link')
    for received in (msg, serialize_message(msg)):
        state, stamp = ned.to_state(received, 'map')
        assert np.allclose(state, x_enu, rtol=0, atol=1e-12), (state, x_enu)
        assert conv.stamp_to_seconds(stamp) == 1.5
        # The same bytes on an ENU channel are the world's numbers, unconverted.
        assert np.allclose(enu.to_state(received, 'map')[0], x_ned, rtol=0, atol=1e-12)
