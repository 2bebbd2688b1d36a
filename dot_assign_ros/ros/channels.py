# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""How an entity's state and command messages travel, and their decoding at intake.

The messages a step moves many of travel serialized (issue 24): the states and commands go
out as the bytes of fixed-layout encoders (:mod:`msg_codec`; :class:`StateEncoder`,
:class:`CommandEncoder`), and the states come in as bytes (``raw=True``) that
:meth:`StateChannel.to_state` reads with the codec's readers. Either way the floats are
converted by the same functions of :mod:`msg_conversions` as a message object's, so the
states are bit for bit what they were, and a bad one is a
:class:`msg_conversions.ConversionError` naming the field, to drop and count. The sim takes
commands the same way (:class:`CommandChannel`): the bytes with their publisher
(``publisher_identity.subscribe_attributed``), read by the codec, the input converted by
:func:`msg_conversions.command_fields_to_command` as :func:`msg_conversions.msg_to_command`
converts a message's.
"""

from __future__ import annotations

import numpy as np

from . import topics
from .gated_intake import GatedIntake, PublisherGate
from .publisher_identity import subscribe_attributed
from .. import msg_codec
from .. import msg_conversions as conv
from ..core import command_types, frames
from ..core.estimation import EstimationError

__all__ = ['subscribe_decoded', 'StateChannel', 'state_in_model_frame', 'StateEncoder',
           'StatePublisher',
           'CommandEncoder', 'CommandPublisher', 'StepBuffer', 'command_frame', 'CommandChannel',
           'decode_command',
           'PoseChannel', 'live_state_channel', 'goal_channel', 'LiveStateIntake',
           'offer_live_state']

ODOMETRY = 'nav_msgs/msg/Odometry'
JOINT_STATE = 'sensor_msgs/msg/JointState'
POSE_STAMPED = 'geometry_msgs/msg/PoseStamped'
#: The codec's leaf fields of :func:`msg_conversions.odometry_fields`, in its order.
ODOMETRY_FIELDS = ('position', 'orientation', 'linear', 'angular')
#: The codec's leaf fields of :func:`msg_conversions.command_fields`, by command type.
COMMAND_FIELDS = {'geometry_msgs/msg/AccelStamped': ('linear',),
                  'geometry_msgs/msg/WrenchStamped': ('force', 'torque')}
#: Readers a channel keeps (one per frame pair heard; more are rebuilt as needed).
_MAX_READERS = 8


def _undecodable(err: msg_codec.CodecError) -> conv.ConversionError:
    return conv.ConversionError(f'undecodable CDR: {err}')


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

    def __init__(self, model, msg_type: str | None = None, frame: str = frames.ENU):
        self.model = model
        #: The world's frame convention (a fleet's ``frame``): states come in converted
        #: to the model's ENU (:func:`state_in_model_frame`).
        self.frame = frame
        # A fleet may name the type (live timing); else it is the sim's, by the model.
        self.exact_odometry = (conv.odometry_is_exact(model) if msg_type is None
                               else msg_type == 'nav_msgs/msg/Odometry')
        if self.exact_odometry:
            from nav_msgs.msg import Odometry
            self.topic, self.msg_type = topics.ODOM, Odometry
        else:
            from sensor_msgs.msg import JointState
            self.topic, self.msg_type = topics.STATE, JointState
        self.layout = msg_codec.layout(conv.ros_type_name(self.msg_type))
        self._readers: dict = {}             # (frame_id, child_frame_id) → Reader
        self._child = ''                     # the child frame last heard, if none is expected

    def subscribe(self, node, topic: str, callback, qos_profile):
        """Subscribe ``callback(data)`` to ``topic``: each message's bytes, for :meth:`to_state`.

        A ``raw=True`` subscription: any publisher's messages (an ordinary rclpy one or a
        :class:`StatePublisher`'s bytes) arrive as their CDR bytes.
        """
        return node.create_subscription(self.msg_type, topic, callback, qos_profile, raw=True)

    def to_msg(self, state, stamp_seconds: float, frame_id: str, child_frame_id: str):
        """A message of this channel's type holding ``state`` (d,)."""
        if self.exact_odometry:
            return conv.state_to_odometry(state, self.model, stamp_seconds, frame_id,
                                          child_frame_id)
        return conv.state_to_joint_state(state, self.model, stamp_seconds, frame_id)

    def to_state(self, msg, frame_id: str = 'map', child_frame_id: str | None = None):
        """(state (d,), stamp) of a message on this channel; ConversionError if bad.

        ``msg``: its serialized bytes (:meth:`subscribe`), read by the codec; or a message
        (rclpy's or rosbags'). The header's ``frame_id`` must be the world frame and, for
        Odometry with a ``child_frame_id`` given, the body frame must be the expected
        entity's. The stamp has ``sec`` and ``nanosec`` (:func:`conv.stamp_to_seconds`).
        The state is in the model's ENU whatever the channel's ``frame``.
        """
        state, stamp = self._to_world_state(msg, frame_id, child_frame_id)
        return state_in_model_frame(self.model, state, self.frame), stamp

    def _to_world_state(self, msg, frame_id: str, child_frame_id: str | None):
        """(state (d,) as the world wrote it, stamp) of a message on this channel."""
        if isinstance(msg, conv.ConversionError):
            raise msg
        if isinstance(msg, (bytes, bytearray, memoryview)):
            return self._bytes_to_state(msg, frame_id, child_frame_id)
        child = msg.child_frame_id if self.exact_odometry else None
        self._check_frames(msg.header.frame_id, child, frame_id, child_frame_id)
        if self.exact_odometry:
            return conv.odometry_to_state(msg, self.model), msg.header.stamp
        return conv.joint_state_to_state(msg, self.model), msg.header.stamp

    def _bytes_to_state(self, data, frame_id: str, child_frame_id: str | None):
        fields = self._read(data, frame_id, child_frame_id)
        self._check_frames(fields['frame_id'], fields.get('child_frame_id'), frame_id,
                           child_frame_id)
        if self.exact_odometry:
            state = conv.odometry_fields_to_state(*(fields[k] for k in ODOMETRY_FIELDS),
                                                  self.model)
        else:
            state = conv.joint_state_fields_to_state(fields['name'], fields['position'],
                                                     fields['velocity'], fields['effort'],
                                                     self.model)
        return state, fields['stamp']

    def _read(self, data, frame_id: str, child_frame_id: str | None) -> dict:
        """The fields of ``data``: at a reader's fixed offsets when its frames are the expected."""
        child = self._child if child_frame_id is None else child_frame_id
        read = self._readers.get((frame_id, child))
        if read is None:
            if len(self._readers) >= _MAX_READERS:
                self._readers.clear()
            read = self._readers[(frame_id, child)] = self._reader(frame_id, child)
        try:
            fields = read(data)
        except msg_codec.CodecError as err:
            raise _undecodable(err) from None
        if child_frame_id is None and self.exact_odometry:
            self._child = fields['child_frame_id']     # the next message likely has it too
        return fields

    def _reader(self, frame_id: str, child: str):
        """``read(data)`` of a reader whose template has these frames (and this model's names)."""
        try:
            if self.exact_odometry:
                return self.layout.reader(ODOMETRY_FIELDS, frame_id=frame_id,
                                          child_frame_id=child).read
            return self.layout.reader(None, frame_id=frame_id, name=self.model.state_names,
                                      position=np.zeros(self.model.state_dim)).read
        except msg_codec.CodecError:
            # Frames no message can hold (a NUL): every message goes through decode.
            return self.layout.decode

    def _check_frames(self, frame: str, child, frame_id: str, child_frame_id: str | None):
        if frame != frame_id:
            raise conv.ConversionError(f'{self.msg_type.__name__}.header.frame_id is '
                                       f'{frame!r}, expected {frame_id!r}')
        if self.exact_odometry and child_frame_id is not None and child != child_frame_id:
            raise conv.ConversionError(f'Odometry.child_frame_id is {child!r}, expected '
                                       f'{child_frame_id!r}')


def state_in_model_frame(model, state, frame: str):
    """``state`` (d,) of a ``frame`` world (fleet ``frame``) in the model's ENU.

    The one step every state intake takes after decoding (:func:`core.frames.states_to_enu`;
    the identity for ``enu``).
    """
    return state if frame == frames.ENU else frames.states_to_enu(model, state, frame)


class StateEncoder:
    """An entity's state messages as the bytes of fixed-layout encoders (no node).

    The Odometry view (:func:`conv.odometry_fields`) and, for a model Odometry does not hold
    exactly, the JointState (:func:`conv.joint_state_position`), in world frame ``frame``
    with child frame ``<name>/base_link``: the bytes rclpy would send for the messages of
    :meth:`StateChannel.to_msg`, at a tenth of the cost (docs/BENCHMARKS.md).
    """

    def __init__(self, name: str, channel: StateChannel, frame: str):
        self.model = model = channel.model
        self._odometry = msg_codec.layout(ODOMETRY).encoder(
            ODOMETRY_FIELDS, frame_id=frame, child_frame_id=f'{name}/base_link')
        self._joint_state = None if channel.exact_odometry else \
            msg_codec.layout(JOINT_STATE).encoder(('position',), frame_id=frame,
                                                  name=model.state_names,
                                                  position=np.zeros(model.state_dim))

    def encode(self, state, t: float) -> tuple:
        """(Odometry bytes, JointState bytes or None) of ``state`` stamped ``t`` s.

        ``state``: the model's d values first (a mixed swarm's rows are padded).
        :class:`conv.ConversionError` naming the state's index (``state[1] is nan``) or the
        time if no message can hold it.
        """
        state = state[:self.model.state_dim]
        stamp = conv.stamp_parts(t)
        odometry = self._odometry.encode(stamp, *conv.odometry_fields(state, self.model))
        if self._joint_state is None:
            return odometry, None
        return odometry, self._joint_state.encode(
            stamp, conv.joint_state_position(state, self.model))


class StatePublisher:
    """An entity's state topics (``<entity>/odom``, and ``<entity>/state`` if needed).

    Published as :class:`StateEncoder` bytes; :meth:`publish` raises its ConversionError
    and publishes nothing for a state no message can hold.
    """

    def __init__(self, node, name: str, channel: StateChannel, frame: str):
        from nav_msgs.msg import Odometry
        from sensor_msgs.msg import JointState
        self.encoder = StateEncoder(name, channel, frame)
        self.odom = node.create_publisher(Odometry, topics.ODOM.relative(entity=name),
                                          topics.ODOM.profile)
        self.state = None if channel.exact_odometry else node.create_publisher(
            JointState, topics.STATE.relative(entity=name), topics.STATE.profile)

    def publish(self, state, t: float) -> None:
        """Publish ``state`` stamped ``t`` s (:meth:`StateEncoder.encode`)."""
        odometry, joint_state = self.encoder.encode(state, t)
        self.odom.publish(odometry)
        if joint_state is not None:
            self.state.publish(joint_state)


class CommandEncoder:
    """An agent's commands as the bytes of a fixed-layout encoder (no node).

    The message type is the model's (:func:`conv.command_message_type`), its fields those of
    :func:`conv.command_fields`: the bytes of :func:`conv.command_to_msg`'s message. A type
    the codec has no layout for is encoded as that message (``publish`` takes both).
    """

    def __init__(self, model):
        self.model = model
        self.msg_type = conv.command_message_type(model)
        type_name = conv.ros_type_name(self.msg_type)
        self._fields = COMMAND_FIELDS.get(type_name)
        self._layout = msg_codec.LAYOUTS.get(type_name)
        self._encoders: dict = {}                 # frame_id → Encoder

    def encode(self, u, t: float, frame_id: str):
        """Input ``u`` (du,) stamped ``t`` s in ``frame_id``: bytes (or the message).

        :class:`conv.ConversionError` naming the component (``AccelStamped: command[1] is
        nan``), the time or the frame if no message can hold it.
        """
        if self._fields is None or self._layout is None:
            return conv.command_to_msg(u, self.model, t, frame_id)
        values = conv.command_fields(u, self.model)
        stamp = conv.stamp_parts(t)
        encoder = self._encoders.get(frame_id)
        if encoder is None:
            try:
                encoder = self._layout.encoder(self._fields, frame_id=frame_id)
            except msg_codec.CodecError as err:
                raise conv.ConversionError(str(err)) from None
            self._encoders[frame_id] = encoder
        return encoder.encode(stamp, *values)


class CommandPublisher:
    """An agent's command topic, of its ``command_type`` (default: the model's, as today).

    Today's types (``AccelStamped``, ``WrenchStamped``) go out as :class:`CommandEncoder`
    bytes; any other through its adapter (:func:`command_adapters.adapter_for`: a
    built-in or a user's entry point), which gets a :class:`command_adapters.Command`
    with the state the agent's model predicts when the command acts. ``frame``: the
    fleet's (``ned``: the input is converted out, :mod:`core.frames`).
    ``adapter_for``'s AdapterError (a ValueError naming the type and the model) if the
    type cannot carry the model's inputs.
    """

    def __init__(self, node, model, topic: str, qos_profile, command_type: str = '',
                 agent: str = '', frame: str = frames.ENU):
        from ..command_adapters import adapter_for
        self.model, self.agent, self.frame = model, agent, frame
        self.command_type = command_types.normalize_type_name(
            command_type or command_types.default_command_type(model))
        self.adapter = adapter_for(self.command_type, model)
        self.encoder = (CommandEncoder(model) if self.command_type in COMMAND_FIELDS
                        else None)
        #: Whether :meth:`publish` needs the predicted ``state``; look-ahead points wanted.
        self.needs_state = getattr(self.adapter, 'needs_state', True)
        self.preview_steps = int(getattr(self.adapter, 'preview_steps', 0))
        self.publisher = node.create_publisher(self.adapter.message_type, topic, qos_profile)

    def frame_id(self, world_frame: str) -> str:
        """The header frame: the world's, or the agent's body (a wrench)."""
        return world_frame if getattr(self.adapter, 'world_frame', True) \
            else f'{self.agent}/base_link'

    def publish(self, u, t: float, frame_id: str, state=None, preview=()) -> None:
        """Publish input ``u`` (du,, ENU) stamped ``t`` s in ``frame_id``.

        ``state`` (d,): the agent's predicted state at ``t`` (for adapters that use it);
        ``preview``: look-ahead points (:attr:`command_adapters.Command.preview`).
        :class:`conv.ConversionError` (:meth:`CommandEncoder.encode`, or an adapter's
        ValueError) and nothing published if no message can hold it.
        """
        if self.encoder is not None:
            world = u if self.frame == frames.ENU else frames.inputs_from_enu(
                self.model, u, self.frame)
            self.publisher.publish(self.encoder.encode(world, t, frame_id))
            return
        from ..command_adapters import Command
        for what, values in (('command', u), ('state', state)):
            if values is not None and not np.all(np.isfinite(values)):
                raise conv.ConversionError(f'{self.command_type}: {what} {values} is not '
                                           'finite')
        command = Command(stamp=t, agent=self.agent, frame_id=frame_id, model=self.model,
                          state=state, input=np.asarray(u, dtype=float), frame=self.frame,
                          preview=tuple(preview))
        try:
            msg = self.adapter.to_msg(command)
        except (ValueError, TypeError, OverflowError) as err:
            raise conv.ConversionError(f'{self.command_type}: {err}') from None
        self.publisher.publish(msg)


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
    """The input u (du,) of agent's command ``msg`` (:meth:`CommandChannel.to_command`).

    ``msg``: a message (rclpy's or rosbags') or its CDR bytes. ConversionError if
    undecodable, bad, or not in :func:`command_frame`.
    """
    return CommandChannel(model, agent, world_frame).to_command(msg)[0]


#: The codec's two float fields of each command type the sim takes (what
#: :func:`conv.command_fields_to_command` reads), by ROS type name.
COMMAND_INTAKE_FIELDS = {'geometry_msgs/msg/AccelStamped': ('linear', 'angular'),
                         'geometry_msgs/msg/WrenchStamped': ('force', 'torque')}


class CommandChannel:
    """An agent's command topic as the sim takes it: the bytes, read by the codec.

    The model's command type (:func:`conv.command_message_type`: ``AccelStamped`` or
    ``WrenchStamped``) in :func:`command_frame`. :meth:`subscribe` hands the callback each
    message's CDR bytes with its publisher's GID; :meth:`to_command` reads them with a
    fixed-layout reader (the agent's frame: one ``unpack_from`` and one ``np.frombuffer``;
    any other message through ``Layout.decode``, same result) and converts the floats with
    :func:`conv.command_fields_to_command`, the rule :func:`conv.msg_to_command` applies to
    a message's fields: the same input bit for bit and the same errors. Bytes the codec
    cannot read are a ConversionError naming the field (``undecodable CDR:
    geometry_msgs/msg/AccelStamped: frame_id at byte 16: declares a string of ...``).
    """

    def __init__(self, model, agent: str, world_frame: str = 'map'):
        self.model, self.agent = model, agent
        self.msg_type = conv.command_message_type(model)
        type_name = conv.ros_type_name(self.msg_type)
        self.frame = command_frame(model, agent, world_frame)
        self.layout = msg_codec.layout(type_name)
        self._fields = COMMAND_INTAKE_FIELDS[type_name]
        try:
            self._read = self.layout.reader(self._fields, frame_id=self.frame).read
        except msg_codec.CodecError:         # a frame no message can hold: decode each
            self._read = self.layout.decode

    def subscribe(self, node, topic: str, callback, qos_profile):
        """``callback(data, publisher_gid)`` for every message on ``topic``: its bytes."""
        return subscribe_attributed(node, self.msg_type, topic, callback, qos_profile,
                                    decoder='raw')

    def to_command(self, msg) -> tuple:
        """(u (du,), stamp) of one command: its bytes (:meth:`subscribe`) or a message.

        The stamp has ``sec`` and ``nanosec`` (:func:`conv.stamp_to_step`). ConversionError
        if undecodable, bad (:func:`conv.msg_to_command`), or not in :attr:`frame`.
        """
        if isinstance(msg, conv.ConversionError):      # undecodable bytes
            raise msg
        if isinstance(msg, (bytes, bytearray, memoryview)):
            try:
                fields = self._read(msg)
            except msg_codec.CodecError as err:
                raise _undecodable(err) from None
            first, second = self._fields
            u = conv.command_fields_to_command(fields[first], fields[second], self.model)
            frame, stamp = fields['frame_id'], fields['stamp']
        else:
            u = conv.msg_to_command(msg, self.model)
            frame, stamp = msg.header.frame_id, msg.header.stamp
        if frame != self.frame:
            raise conv.ConversionError(f'{self.msg_type.__name__}.header.frame_id is '
                                       f'{frame!r}, expected {self.frame!r}')
        return u, stamp


class PoseChannel:
    """A pose-only state topic (``geometry_msgs/msg/PoseStamped``, e.g. motion capture).

    What a pose measures of ``model``'s state (:func:`conv.pose_fields_to_measurement`),
    read from the bytes by the codec's fixed-layout reader (or from a message); a
    :class:`core.estimation.PoseFilter` makes the state of it (:func:`offer_live_state`).
    """

    pose_only = True

    def __init__(self, model, frame: str = frames.ENU):
        from geometry_msgs.msg import PoseStamped
        if frame != frames.ENU and any(name in model.state_names
                                       for name in conv.ATTITUDE_STATES):
            raise ValueError(f'PoseStamped states of model {model.name!r} in a {frame!r} '
                             'fleet: its orientation has no conversion here (a '
                             'point-mass model converts)')
        self.model, self.frame = model, frame
        self.msg_type = PoseStamped
        self.layout = msg_codec.layout(POSE_STAMPED)
        self._readers: dict = {}             # frame_id → read

    def subscribe(self, node, topic: str, callback, qos_profile):
        """As :meth:`StateChannel.subscribe`: each message's bytes, for :meth:`to_pose`."""
        return node.create_subscription(self.msg_type, topic, callback, qos_profile, raw=True)

    def to_pose(self, msg, frame_id: str = 'map') -> tuple:
        """(measurement (len(pose_rows),), stamp) of a pose; ConversionError if bad.

        ``msg``: its bytes or a message. The header's ``frame_id`` must be the world frame.
        """
        if isinstance(msg, conv.ConversionError):
            raise msg
        if isinstance(msg, (bytes, bytearray, memoryview)):
            read = self._readers.get(frame_id)
            if read is None:
                if len(self._readers) >= _MAX_READERS:
                    self._readers.clear()
                try:
                    read = self.layout.reader(('position', 'orientation'),
                                              frame_id=frame_id).read
                except msg_codec.CodecError:
                    read = self.layout.decode
                self._readers[frame_id] = read
            try:
                fields = read(msg)
            except msg_codec.CodecError as err:
                raise _undecodable(err) from None
            frame, stamp = fields['frame_id'], fields['stamp']
            position, orientation = fields['position'], fields['orientation']
        else:
            frame, stamp = msg.header.frame_id, msg.header.stamp
            p, q = msg.pose.position, msg.pose.orientation
            position, orientation = (p.x, p.y, p.z), (q.x, q.y, q.z, q.w)
        if frame != frame_id:
            raise conv.ConversionError(f'PoseStamped.header.frame_id is {frame!r}, expected '
                                       f'{frame_id!r}')
        measurement = conv.pose_fields_to_measurement(position, orientation, self.model)
        if self.frame != frames.ENU:          # a point mass's position, into ENU
            measurement = frames.AXES @ measurement
        return measurement, stamp


def live_state_channel(model, state_type: str, frame: str = frames.ENU):
    """The channel of a fleet member's state topic: a :class:`PoseChannel` for poses."""
    if state_type == POSE_STAMPED:
        return PoseChannel(model, frame)
    return StateChannel(model, state_type, frame)


def goal_channel(model, state_type: str, frame: str = frames.ENU) -> StateChannel:
    """The channel of a member's goal topic: a full state (a pose-only member's, by model)."""
    return StateChannel(model, None if state_type == POSE_STAMPED else state_type, frame)


class LiveStateIntake:
    """A live node's state topics, each taken from one publisher (live timing).

    Every state subscription takes messages with their publisher
    (:func:`subscribe_attributed`, the bytes for the channel's fixed-layout reader) through
    a :class:`GatedIntake`: the member's ``state_publisher`` if the fleet names one, else the
    first publisher heard; another node's messages are dropped and counted
    (``foreign_publisher``), and :meth:`diagnostics_entries` gives each topic with one its
    own status naming it.
    """

    def __init__(self, node, drops):
        self.node, self.drops = node, drops
        self.gates: list = []

    def subscribe(self, member, channel, topic: str, take, qos_profile):
        """``take(data)`` every message on ``topic`` from the member's one publisher."""
        gate = PublisherGate(self.node, topic, member.state_publisher)
        intake = GatedIntake(gate, self.drops)
        self.gates.append(gate)
        what = f'{member.name} state'

        def on_message(data, gid):
            intake.release(take)            # one held while the graph did not name it
            intake.offer(gid, what, data, take)
        return subscribe_attributed(self.node, channel.msg_type, topic, on_message,
                                    qos_profile, decoder='raw')

    def diagnostics_entries(self, owner: str) -> list:
        """(name, text, counts) of each state topic a second publisher is on."""
        return [e for e in (g.diagnostics_entry(owner) for g in self.gates) if e is not None]


def offer_live_state(store, key, name: str, channel, msg, frame: str, now: float,
                     horizon: float, drops, estimates=None) -> float | None:
    """Decode a live state and offer it to ``store`` (a :class:`core.live.NewestStates`).

    A pose (a :class:`PoseChannel`) goes through ``key``'s filter in ``estimates`` (a
    :class:`core.estimation.EstimatedStates` on ``store``), whose posterior at the pose's
    stamp is what ``store`` keeps. Returns the stamp (s), or None after dropping and
    counting it (``drops``, a :class:`DropCounter`): undecodable or not finite
    (``bad_state``), stamped more than ``horizon`` s after ``now`` (``future_stamp``; not
    checked while the clock reads 0), not newer than ``key``'s newest (``stale_stamp``), or
    a pose of a target whose goal (and so whose filter) is not known yet (``no_goal``).
    """
    pose_only = getattr(channel, 'pose_only', False)
    try:
        value, stamp = (channel.to_pose(msg, frame) if pose_only
                        else channel.to_state(msg, frame))
        t = conv.stamp_to_seconds(stamp)
    except conv.ConversionError as err:
        drops.drop('bad_state', f'{name}: {err}')
        return None
    if now > 0 and t > now + horizon:
        drops.drop('future_stamp', f'{name} state stamped {t:.6f} s, now is {now:.6f} s')
        return None
    if pose_only and key not in estimates:
        drops.drop('no_goal', f'{name}: pose at {t:.6f} s before the goal its filter needs')
        return None
    try:
        taken = estimates.offer(key, t, value) if pose_only else store.offer(key, t, value)
    except EstimationError as err:
        drops.drop('bad_state', f'{name}: {err}')
        return None
    if not taken:
        newest = estimates.filters[key].stamp if pose_only else store.stamp(key)
        drops.drop('stale_stamp', f'{name} state stamped {t:.6f} s, not after the newest '
                                  f'({newest:.6f} s)')
        return None
    return t
