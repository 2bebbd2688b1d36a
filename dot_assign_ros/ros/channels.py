# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""How an entity's state and command messages travel, and their decoding at intake.

Messages that a lockstep step moves many of are decoded from their CDR bytes by rosbags
(:func:`subscribe_decoded`); a bad one reaches the node as a
:class:`msg_conversions.ConversionError`, to drop and count.
"""

from __future__ import annotations

from . import topics
from .. import msg_conversions as conv

__all__ = ['subscribe_decoded', 'StateChannel', 'StepBuffer', 'command_frame', 'decode_command',
           'offer_live_state']


def subscribe_decoded(node, msg_type, topic: str, callback, qos_profile):
    """``node.create_subscription`` whose messages rosbags decodes from the CDR bytes.

    The subscription takes the bytes (``raw=True``) and rosbags' decoder turns them
    into a dataclass with the message's fields: for the messages a lockstep step
    moves many of, that is 2-4.5x cheaper than rclpy's conversion, which builds every
    nested message twice (``benchmarks/bench_messages.py``). Bytes that do not decode
    reach ``callback`` as a :class:`conv.ConversionError`, for it to drop and count.
    """
    from ..bag_io import typestore
    store = typestore()
    typename = conv.ros_type_name(msg_type)

    def on_bytes(data):
        try:
            msg = store.deserialize_cdr(data, typename)
        except Exception as err:          # rosbags raises several kinds on bad bytes
            msg = conv.ConversionError(f'{typename} on {topic}: undecodable CDR '
                                       f'({type(err).__name__}: {err})')
        callback(msg)
    return node.create_subscription(msg_type, topic, on_bytes, qos_profile, raw=True)


class StateChannel:
    """How an entity's exact state travels for its model.

    Models that Odometry holds exactly (the double integrator) use
    ``<entity>/odom``; the others (the quadcopter, whose attitude angles a
    quaternion cannot hold beyond ±π) use ``<entity>/state``, a
    ``sensor_msgs/JointState`` naming each state component.
    """

    def __init__(self, model, msg_type: str | None = None):
        self.model = model
        # A fleet may name the type (live timing); else it is the sim's, by the model.
        self.exact_odometry = (conv.odometry_is_exact(model) if msg_type is None
                               else msg_type == 'nav_msgs/msg/Odometry')
        if self.exact_odometry:
            from nav_msgs.msg import Odometry
            self.topic, self.msg_type = topics.ODOM, Odometry
        else:
            from sensor_msgs.msg import JointState
            self.topic, self.msg_type = topics.STATE, JointState

    def subscribe(self, node, topic: str, callback, qos_profile):
        """Subscribe ``callback(msg)`` to ``topic`` (:func:`subscribe_decoded`)."""
        return subscribe_decoded(node, self.msg_type, topic, callback, qos_profile)

    def to_msg(self, state, stamp_seconds: float, frame_id: str, child_frame_id: str):
        """A message of this channel's type holding ``state`` (d,)."""
        if self.exact_odometry:
            return conv.state_to_odometry(state, self.model, stamp_seconds, frame_id,
                                          child_frame_id)
        return conv.state_to_joint_state(state, self.model, stamp_seconds, frame_id)

    def to_state(self, msg, frame_id: str = 'map', child_frame_id: str | None = None):
        """(state (d,), stamp) of a message on this channel; ConversionError if bad.

        The header's ``frame_id`` must be the world frame and, for Odometry with a
        ``child_frame_id`` given, the body frame must be the expected entity's.
        """
        if isinstance(msg, conv.ConversionError):
            raise msg
        if msg.header.frame_id != frame_id:
            raise conv.ConversionError(f'{self.msg_type.__name__}.header.frame_id is '
                                       f'{msg.header.frame_id!r}, expected {frame_id!r}')
        if self.exact_odometry:
            if child_frame_id is not None and msg.child_frame_id != child_frame_id:
                raise conv.ConversionError(f'Odometry.child_frame_id is '
                                           f'{msg.child_frame_id!r}, expected '
                                           f'{child_frame_id!r}')
            return conv.odometry_to_state(msg, self.model), msg.header.stamp
        return conv.joint_state_to_state(msg, self.model), msg.header.stamp


class StepBuffer:
    """The last few states of one entity, by step.

    A stray message (a stale or future stamp) cannot push out the state a step is waiting for.
    """

    def __init__(self, size: int = 4):
        self.size = size
        self.states: dict = {}

    def put(self, step: int, state):
        self.states[step] = state
        if len(self.states) > self.size:
            for old in sorted(self.states)[:-self.size]:
                del self.states[old]

    def get(self, step: int):
        return self.states.get(step)

    def clear(self):
        self.states.clear()


def command_frame(model, agent: str, world_frame: str = 'map') -> str:
    """Frame of an agent's command: accelerations of the double integrator are in the world frame.

    The quadcopter's wrench acts on its body.
    """
    if conv.command_message_type(model).__name__ == 'AccelStamped':
        return world_frame
    return f'{agent}/base_link'


def decode_command(msg, model, agent: str, world_frame: str = 'map'):
    """The input u (du,) of agent's command ``msg`` (:func:`msg_conversions.msg_to_command`).

    ConversionError if undecodable, bad, or not in :func:`command_frame`.
    """
    if isinstance(msg, conv.ConversionError):      # undecodable bytes
        raise msg
    u = conv.msg_to_command(msg, model)
    frame = command_frame(model, agent, world_frame)
    if msg.header.frame_id != frame:
        raise conv.ConversionError(f'{conv.command_message_type(model).__name__}'
                                   f'.header.frame_id is {msg.header.frame_id!r}, '
                                   f'expected {frame!r}')
    return u


def offer_live_state(store, key, name: str, channel, msg, frame: str, now: float,
                     horizon: float, drops) -> float | None:
    """Decode a live state and offer it to ``store`` (a :class:`core.live.NewestStates`).

    Returns its stamp (s), or None after dropping and counting it (``drops``, a
    :class:`DropCounter`): undecodable (``bad_state``), stamped more than ``horizon`` s
    after ``now`` (``future_stamp``; not checked while the clock reads 0), or not newer
    than ``key``'s newest (``stale_stamp``).
    """
    try:
        state, stamp = channel.to_state(msg, frame)
        t = conv.stamp_to_seconds(stamp)
    except conv.ConversionError as err:
        drops.drop('bad_state', f'{name}: {err}')
        return None
    if now > 0 and t > now + horizon:
        drops.drop('future_stamp', f'{name} state stamped {t:.6f} s, now is {now:.6f} s')
        return None
    if not store.offer(key, t, state):
        drops.drop('stale_stamp', f'{name} state stamped {t:.6f} s, not after the newest '
                                  f'({store.stamp(key):.6f} s)')
        return None
    return t
