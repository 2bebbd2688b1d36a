# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The fixed-layout CDR codec against rclpy's serializer, on randomized messages of every type.

rclpy's ``serialize_message`` (rmw_fastrtps) leaves alignment bytes uninitialized and may
return a few bytes more than it wrote (its size estimate aligns empty float64 sequences), so
its bytes are compared with the codec's at every byte that is not alignment padding, and the
codec's padding must be zero (what a DDS subscriber receives). Bit-exactness of every float
(±0, subnormals, inf, NaN) is checked on the bytes.
"""

import os
from pathlib import Path
import subprocess
import sys

from builtin_interfaces.msg import Time
from dot_assign_ros import msg_codec
from dot_assign_ros.msg_codec import CodecError, Stamp
from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped, WrenchStamped
import hypothesis
from hypothesis import strategies as st
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

SPECIAL = np.array([0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308, 1e-310, -3e-320,
                    1.7976931348623157e308, -1.7976931348623157e308, 1e300, -1e-300, 1.0,
                    np.pi, np.inf, -np.inf, np.nan])
STAMP_SECS = [-2 ** 31, -1, 0, 1, 2 ** 31 - 1]
STAMP_NANOS = [0, 1, 999_999_999]
ALPHABET = list('abcxyz_/019AZ') + ['é', 'π', '漢', ' ']


def _floats(rng, count: int) -> np.ndarray:
    """Random doubles: specials, subnormals, huge and ordinary values, signs mixed."""
    kind = rng.integers(0, 4, count)
    out = np.where(kind == 0, rng.choice(SPECIAL, count),
                   np.where(kind == 1, rng.normal(0, 1e3, count),
                            np.ldexp(rng.uniform(-1, 1, count), rng.integers(-1074, 1024,
                                                                             count))))
    out[kind == 3] = rng.standard_normal(int((kind == 3).sum()))
    return out


def _text(rng, length=None) -> str:
    if length is None:
        length = int(rng.choice([*range(10), 31, 64, 255]))
    return ''.join(rng.choice(ALPHABET, length))


def _stamp(rng) -> tuple:
    sec = int(rng.choice(STAMP_SECS)) if rng.random() < 0.5 else int(
        rng.integers(-2 ** 31, 2 ** 31))
    nanosec = int(rng.choice(STAMP_NANOS)) if rng.random() < 0.5 else int(
        rng.integers(0, 10 ** 9))
    return sec, nanosec


def _xyz(vector, values):
    vector.x, vector.y, vector.z = map(float, values)


def _xyzw(q, values):
    q.x, q.y, q.z, q.w = map(float, values)


def _header(msg, stamp, strings):
    msg.header.stamp = Time(sec=stamp[0], nanosec=stamp[1])
    msg.header.frame_id = strings['frame_id']


def _odometry(stamp, strings, v):
    msg = Odometry()
    _header(msg, stamp, strings)
    msg.child_frame_id = strings['child_frame_id']
    _xyz(msg.pose.pose.position, v['position'])
    _xyzw(msg.pose.pose.orientation, v['orientation'])
    msg.pose.covariance = v['pose_covariance']
    _xyz(msg.twist.twist.linear, v['linear'])
    _xyz(msg.twist.twist.angular, v['angular'])
    msg.twist.covariance = v['twist_covariance']
    return msg


def _joint_state(stamp, strings, v):
    msg = JointState()
    _header(msg, stamp, strings)
    msg.name = list(strings['name'])
    msg.position, msg.velocity, msg.effort = (v[k].tolist()
                                              for k in ('position', 'velocity', 'effort'))
    return msg


def _stamped(kind, outer, first, second, four=False):
    def build(stamp, strings, v):
        msg = kind()
        _header(msg, stamp, strings)
        inner = getattr(msg, outer)
        _xyz(getattr(inner, first), v[first])
        (_xyzw if four else _xyz)(getattr(inner, second), v[second])
        return msg
    return build


def _clock(stamp, strings, v):
    return Clock(clock=Time(sec=stamp[0], nanosec=stamp[1]))


# type name → (message class, builder from (stamp, strings, float values), string fields,
# float fields with their fixed sizes (None: a sequence))
TYPES = {
    'nav_msgs/msg/Odometry': (Odometry, _odometry, ('frame_id', 'child_frame_id'),
                              {'position': 3, 'orientation': 4, 'pose_covariance': 36,
                               'linear': 3, 'angular': 3, 'twist_covariance': 36}),
    'sensor_msgs/msg/JointState': (JointState, _joint_state, ('frame_id', 'name'),
                                   {'position': None, 'velocity': None, 'effort': None}),
    'geometry_msgs/msg/PoseStamped': (PoseStamped, _stamped(PoseStamped, 'pose', 'position',
                                                            'orientation', four=True),
                                      ('frame_id',), {'position': 3, 'orientation': 4}),
    'geometry_msgs/msg/TwistStamped': (TwistStamped, _stamped(TwistStamped, 'twist', 'linear',
                                                              'angular'),
                                       ('frame_id',), {'linear': 3, 'angular': 3}),
    'geometry_msgs/msg/AccelStamped': (AccelStamped, _stamped(AccelStamped, 'accel', 'linear',
                                                              'angular'),
                                       ('frame_id',), {'linear': 3, 'angular': 3}),
    'geometry_msgs/msg/WrenchStamped': (WrenchStamped, _stamped(WrenchStamped, 'wrench',
                                                                'force', 'torque'),
                                        ('frame_id',), {'force': 3, 'torque': 3}),
    'rosgraph_msgs/msg/Clock': (Clock, _clock, (), {}),
}


def _random_case(type_name, rng):
    """(stamp, strings, float values, the rclpy message) of one random message."""
    _, build, string_fields, float_fields = TYPES[type_name]
    strings = {name: (tuple(_text(rng) for _ in range(rng.integers(0, 12))) if name == 'name'
                      else _text(rng)) for name in string_fields}
    values = {name: _floats(rng, size if size is not None else int(rng.integers(0, 13)))
              for name, size in float_fields.items()}
    stamp = _stamp(rng)
    return stamp, strings, values, build(stamp, strings, values)


def _encoder(type_name, strings, values, stamp=(0, 0)):
    """An encoder of ``values``' fields whose template holds the whole message."""
    time_field = 'clock' if type_name == 'rosgraph_msgs/msg/Clock' else 'stamp'
    return msg_codec.layout(type_name).encoder(tuple(values), **strings, **values,
                                               **{time_field: stamp})


def _assert_same_bytes(ours: bytes, theirs: bytes, encoder):
    """rclpy's bytes hold ours at every non-padding byte; ours pad with zeros."""
    assert 0 <= len(theirs) - len(ours) <= encoder.layout.max_trailing, (len(ours), len(theirs))
    a = np.frombuffer(ours, np.uint8)
    b = np.frombuffer(theirs, np.uint8)[:len(ours)]
    data = np.ones(len(ours), bool)
    data[list(encoder.padding)] = False
    differ = np.flatnonzero((a != b) & data)
    assert differ.size == 0, f'bytes {differ[:8]} differ: ours {a[differ[:8]]}, ' \
                             f'rclpy {b[differ[:8]]}'
    assert not a[~data].any()


def _assert_fields(decoded, stamp, strings, values, type_name):
    time_field = 'clock' if type_name == 'rosgraph_msgs/msg/Clock' else 'stamp'
    assert decoded[time_field] == Stamp(*stamp) and type(decoded[time_field]) is Stamp
    for name, text in strings.items():
        assert decoded[name] == text, name
    for name, array in values.items():
        assert decoded[name].tobytes() == np.asarray(array, '<f8').tobytes(), name


@pytest.mark.parametrize('type_name', sorted(TYPES))
@pytest.mark.parametrize('seed', range(12))
def test_randomized_messages_match_rclpy(type_name, seed):
    rng = np.random.default_rng([seed, len(type_name)])
    msg_type = TYPES[type_name][0]
    layout = msg_codec.layout(type_name)
    for _ in range(20):
        stamp, strings, values, msg = _random_case(type_name, rng)
        encoder = _encoder(type_name, strings, values, stamp)
        theirs = serialize_message(msg)
        # The template itself, then a patch with new values from the same encoder.
        _assert_same_bytes(encoder.template, theirs, encoder)
        ours = encoder.encode(stamp, *values.values())
        _assert_same_bytes(ours, theirs, encoder)
        _assert_fields(layout.decode(theirs), stamp, strings, values, type_name)
        _assert_fields(layout.decode(ours), stamp, strings, values, type_name)
        # The entity's reader: at fixed offsets on ours, through decode on rclpy's padding.
        reader = layout.reader(**strings, **values)
        _assert_fields(reader.read(ours), stamp, strings, values, type_name)
        _assert_fields(reader.read(theirs), stamp, strings, values, type_name)
        # rclpy reads our bytes back to the same message (bit for bit: compared as bytes).
        _assert_same_bytes(ours, serialize_message(deserialize_message(ours, msg_type)),
                           encoder)
        stamp2, _, values2, _ = _random_case(type_name, rng)
        values2 = {name: _floats(rng, len(array)) for name, array in values.items()}
        again = encoder.encode(stamp2, *(v.tolist() for v in values2.values()))
        msg2 = TYPES[type_name][1](stamp2, strings, values2)
        _assert_same_bytes(again, serialize_message(msg2), encoder)
        _assert_fields(layout.decode(again), stamp2, strings, values2, type_name)


def test_every_frame_id_length_aligns_the_floats():
    """Frame ids of 0..9 and long lengths: each shifts the float block by its padding."""
    layout = msg_codec.layout('nav_msgs/msg/Odometry')
    rng = np.random.default_rng(3)
    for first in [*range(10), 17, 100]:
        for second in [*range(10), 33]:
            strings = {'frame_id': 'f' * first, 'child_frame_id': 'c' * second}
            values = {name: _floats(rng, size)
                      for name, size in TYPES['nav_msgs/msg/Odometry'][3].items()}
            stamp = _stamp(rng)
            encoder = _encoder('nav_msgs/msg/Odometry', strings, values)
            ours = encoder.encode(stamp, *values.values())
            _assert_same_bytes(ours, serialize_message(_odometry(stamp, strings, values)),
                               encoder)
            _assert_fields(layout.decode(ours), stamp, strings, values, layout.type_name)


def test_reader_falls_back_on_other_strings_and_reads_only_its_fields():
    layout = msg_codec.layout(ODOMETRY)
    reader = layout.reader(('position', 'linear'), frame_id='map', child_frame_id='agent_1')
    state = [1.0, 2.0, 3.0, -4.0, -5.0, -6.0]
    for child in ('agent_1', 'agent_2', 'agent_10', ''):
        encoder = layout.encoder(('position', 'linear'), frame_id='map', child_frame_id=child)
        fields = reader.read(encoder.encode((3, 4), state[:3], state[3:]))
        assert fields['child_frame_id'] == child and fields['stamp'] == (3, 4)
        assert np.concatenate([fields['position'], fields['linear']]).tolist() == state
        # At fixed offsets only the fields asked for; through decode all of them.
        assert ('orientation' in fields) == (child != 'agent_1')
    data = layout.encoder((), frame_id='map', child_frame_id='agent_1').encode((0, 0))
    for length in range(len(data)):
        with pytest.raises(CodecError, match=f'buffer of {length} bytes'):
            reader.read(data[:length])
    with pytest.raises(CodecError, match='big-endian'):
        reader.read(b'\x00\x00' + data[2:])


def test_fields_not_patched_keep_the_template():
    """A double integrator's Odometry: position and velocity patched, the rest fixed."""
    covariance = np.arange(36.0)
    encoder = msg_codec.layout('nav_msgs/msg/Odometry').encoder(
        ('position', 'linear'), frame_id='map', child_frame_id='agent_7/base_link',
        pose_covariance=covariance)
    state = np.array([12.5, -3.0, 400.0, 1500.0, -20.0, 3.5])
    data = encoder.encode((62, 5), state[:3], state[3:])
    msg = deserialize_message(data, Odometry)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (62, 5)
    assert msg.header.frame_id == 'map' and msg.child_frame_id == 'agent_7/base_link'
    p, q, v = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist.linear
    assert [p.x, p.y, p.z, v.x, v.y, v.z] == state.tolist()
    assert [q.x, q.y, q.z, q.w] == [0.0, 0.0, 0.0, 1.0]
    assert list(msg.pose.covariance) == covariance.tolist() and not any(msg.twist.covariance)
    assert encoder.size == len(data) == len(serialize_message(msg))


def _odometry_bytes():
    encoder = msg_codec.layout('nav_msgs/msg/Odometry').encoder(
        ('position',), frame_id='map', child_frame_id='agent_0')
    return encoder.encode((1, 2), [1.0, 2.0, 3.0])


def _joint_state_bytes():
    encoder = msg_codec.layout('sensor_msgs/msg/JointState').encoder(
        ('position',), frame_id='map', name=('x', 'y', 'z'), position=np.zeros(3))
    return encoder.encode((1, 2), [1.0, 2.0, 3.0])


def _patched(data: bytes, offset: int, raw: bytes) -> bytes:
    return data[:offset] + raw + data[offset + len(raw):]


ODOMETRY = 'nav_msgs/msg/Odometry'
JOINT_STATE = 'sensor_msgs/msg/JointState'
U32 = msg_codec._UINT32.pack
# (case, type, bad bytes, words the CodecError names)
MALFORMED = [
    ('empty', ODOMETRY, b'', ['encapsulation', 'shorter than the 4-byte', '0 bytes']),
    ('3 bytes', ODOMETRY, b'\x00\x01\x00', ['encapsulation', '3 bytes']),
    ('big-endian', ODOMETRY, b'\x00\x00' + _odometry_bytes()[2:],
     ['encapsulation', '0x0000', 'big-endian', '716 bytes']),
    ('CDR2', JOINT_STATE, b'\x00\x07' + _joint_state_bytes()[2:],
     ['encapsulation', '0x0007', 'CDR2']),
    ('unknown encapsulation', ODOMETRY, b'\x12\x34' + _odometry_bytes()[2:],
     ['0x1234', 'unknown']),
    ('header only', ODOMETRY, b'\x00\x01\x00\x00', ['stamp', 'time needs 8 bytes', '4 bytes']),
    ('frame_id past the end', ODOMETRY, _patched(_odometry_bytes(), 12, U32(1000)),
     ['frame_id at byte 16', 'string of 1000 bytes', '700 remain', '716 bytes']),
    ('frame_id without NUL', ODOMETRY, _patched(_odometry_bytes(), 19, b'X'),
     ['frame_id', 'does not end in NUL']),
    ('frame_id not UTF-8', ODOMETRY, _patched(_odometry_bytes(), 16, b'\xff'),
     ['frame_id', 'not UTF-8']),
    ('child_frame_id past the end', ODOMETRY, _patched(_odometry_bytes(), 20, U32(2 ** 32 - 1)),
     ['child_frame_id', f'string of {2 ** 32 - 1} bytes']),
    ('a billion names', JOINT_STATE, _patched(_joint_state_bytes(), 20, U32(10 ** 9)),
     ['name at byte 24', 'declares 1000000000 strings']),
    ('name[1] past the end', JOINT_STATE, _patched(_joint_state_bytes(), 32, U32(99)),
     ['name[1]', 'string of 99 bytes']),
    ('positions past the end', JOINT_STATE, _patched(_joint_state_bytes(), 48, U32(10 ** 6)),
     ['position', '1000000 float64 need 8000000 bytes']),
    ('twist covariance cut', ODOMETRY, _odometry_bytes()[:-8],
     ['twist_covariance at byte 428', '36 float64 need 288 bytes, 280 remain']),
    ('position cut', ODOMETRY, _odometry_bytes()[:40], ['position at byte 36', '4 remain']),
    ('trailing bytes', ODOMETRY, _odometry_bytes() + bytes(16),
     ['end at byte 716', '16 bytes follow the last field', '732 bytes']),
]


@pytest.mark.parametrize('case, type_name, data, words', MALFORMED,
                         ids=[case[0] for case in MALFORMED])
def test_malformed_buffer_raises_naming_field_type_and_size(case, type_name, data, words):
    with pytest.raises(CodecError) as err:
        msg_codec.layout(type_name).decode(data)
    message = str(err.value)
    assert message.startswith(type_name) and all(w in message for w in words), message


@pytest.mark.parametrize('type_name', sorted(TYPES))
def test_every_truncation_raises_codec_error(type_name):
    """Every prefix of a valid message fails by name (no IndexError, no struct.error)."""
    rng = np.random.default_rng(11)
    stamp, strings, values, msg = _random_case(type_name, rng)
    data = _encoder(type_name, strings, values).encode(stamp, *values.values())
    layout = msg_codec.layout(type_name)
    for length in range(len(data)):
        with pytest.raises(CodecError, match=f'{type_name}: .* at byte .*buffer of {length} '
                                             'bytes'):
            layout.decode(data[:length])


@pytest.mark.parametrize('type_name', sorted(TYPES))
def test_random_garbage_decodes_or_raises_codec_error(type_name):
    layout = msg_codec.layout(type_name)
    rng = np.random.default_rng(5)
    for _ in range(2000):
        body = rng.integers(0, 256, int(rng.integers(0, 120)), dtype=np.uint8).tobytes()
        small = rng.integers(0, 12, len(body), dtype=np.uint8).tobytes()   # plausible lengths
        for data in (b'\x00\x01\x00\x00' + body, b'\x00\x01\x00\x00' + small):
            try:
                layout.decode(data)
            except CodecError:
                pass


def test_non_finite_values_are_returned_and_check_finite_names_them():
    layout = msg_codec.layout(ODOMETRY)
    encoder = layout.encoder(('position', 'angular'), frame_id='map')
    fields = layout.decode(encoder.encode((0, 0), [1.0, np.nan, 2.0], [0.0, 0.0, np.inf]))
    assert np.isnan(fields['position'][1]) and fields['angular'][2] == np.inf
    with pytest.raises(CodecError, match=r'Odometry: position\[1\] is nan'):
        layout.check_finite(fields)
    fields = layout.decode(encoder.encode((0, 0), [1.0, 0.0, 2.0], [0.0, -np.inf, 0.0]))
    with pytest.raises(CodecError, match=r'Odometry: angular\[1\] is -inf'):
        layout.check_finite(fields)
    layout.check_finite(layout.decode(encoder.encode((0, 0), [1.0] * 3, [0.0] * 3)))


@pytest.mark.parametrize('make, words', [
    (lambda e: e.encode((0, 0), [1.0, 2.0]), ['position needs 3 floats', '(2,)']),
    (lambda e: e.encode((0, 0), np.zeros(2)), ['position needs 3 floats', '(2,)']),
    (lambda e: e.encode((0, 0), np.zeros((3, 1))), ['position needs 3 floats', '(3, 1)']),
    (lambda e: e.encode((0, 0), np.float64(1.0)), ['position needs 3 floats', '()']),
    (lambda e: e.encode((0, 0), [1.0, 2.0, 3.0], [0.0]), ['takes 1 value arrays', 'got 2']),
    (lambda e: e.encode((2 ** 31, 0), [1.0] * 3), ['stamp', '2147483648', 'int32']),
    (lambda e: e.encode((0, 10 ** 9), [1.0] * 3), ['stamp', '1000000000', 'nanosec']),
    (lambda e: e.encode((0, -1), [1.0] * 3), ['stamp', '-1']),
    (lambda e: e.encode((0.5, 0), [1.0] * 3), ['stamp', 'two integers']),
    (lambda e: e.encode(3, [1.0] * 3), ['stamp is 3']),
])
def test_encoder_refuses_bad_values_by_name(make, words):
    encoder = msg_codec.layout(ODOMETRY).encoder(('position',), frame_id='map')
    with pytest.raises(CodecError) as err:
        make(encoder)
    assert all(w in str(err.value) for w in words), err.value


@pytest.mark.parametrize('args, words', [
    ((ODOMETRY, ('speed',)), ["['speed'] are not float fields"]),
    ((ODOMETRY, ('frame_id',)), ["['frame_id'] are not float fields"]),
    ((ODOMETRY, (), {'frame_id': 'a\x00b'}), ['frame_id', 'no NUL']),
    ((ODOMETRY, (), {'frame_id': 7}), ['frame_id must be a string', '7']),
    ((ODOMETRY, (), {'colour': 'red'}), ["no fields ['colour']"]),
    ((ODOMETRY, (), {'orientation': [1.0, 0.0]}), ['orientation needs 4 floats', '(2,)']),
    ((JOINT_STATE, (), {'name': 'xyz'}), ['name must be a sequence of strings']),
    (('nav_msgs/msg/Path', ()), ['no fixed layout', 'nav_msgs/msg/Path']),
])
def test_encoder_construction_refuses_by_name(args, words):
    type_name, fields, fixed = (*args, {})[:3]
    with pytest.raises(CodecError) as err:
        msg_codec.layout(type_name).encoder(fields, **fixed)
    assert all(w in str(err.value) for w in words), err.value


def test_decoded_stamp_reads_as_a_time():
    from dot_assign_ros import msg_conversions as conv
    encoder = msg_codec.layout('geometry_msgs/msg/AccelStamped').encoder(('linear',))
    fields = msg_codec.layout('geometry_msgs/msg/AccelStamped').decode(
        encoder.encode((1, 240_000_000), [0.5, -1.0, 2.0]))
    assert conv.stamp_to_seconds(fields['stamp']) == 1.24
    assert conv.stamp_to_step(fields['stamp'], 0.02) == 62


def test_decoder_reads_nanosec_as_uint32():
    """Out-of-range nanosec come back as sent (uint32), for the caller's stamp check to refuse."""
    data = serialize_message(Clock(clock=Time(sec=-5, nanosec=2 ** 32 - 1)))
    assert msg_codec.layout('rosgraph_msgs/msg/Clock').decode(data)['clock'] == \
        Stamp(-5, 2 ** 32 - 1)


def test_codec_imports_neither_rclpy_nor_message_classes():
    root = Path(__file__).resolve().parents[2]
    code = ('import sys; import dot_assign_ros.msg_codec; '
            'leaked = sorted(m for m in sys.modules if m.split(".")[0] in ("rclpy", '
            '"builtin_interfaces", "rosidl_runtime_py") or m.split(".")[0].endswith("_msgs")); '
            'assert not leaked, leaked')
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(root)] + [p for p in [os.environ.get('PYTHONPATH')] if p]))
    done = subprocess.run([sys.executable, '-c', code], cwd=root, env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr


_TEXT = st.text(st.characters(blacklist_categories=('Cs',), blacklist_characters='\x00'),
                max_size=40)
_FLOAT = st.floats(width=64, allow_nan=True, allow_infinity=True, allow_subnormal=True)


@st.composite
def _messages(draw, type_name):
    """(stamp, strings, float values) of any message of ``type_name`` the codec can write."""
    _, _, string_fields, float_fields = TYPES[type_name]
    stamp = (draw(st.integers(-2 ** 31, 2 ** 31 - 1)), draw(st.integers(0, 10 ** 9 - 1)))
    strings = {name: (tuple(draw(st.lists(_TEXT, max_size=8))) if name == 'name'
                      else draw(_TEXT)) for name in string_fields}
    values = {name: np.array(draw(st.lists(_FLOAT, min_size=size or 0,
                                           max_size=size if size is not None else 16)),
                             dtype=float)
              for name, size in float_fields.items()}
    return stamp, strings, values


@pytest.mark.parametrize('type_name', sorted(TYPES))
def test_property_any_message_matches_rclpy(type_name):
    """Hypothesis: any strings, stamps and doubles (NaN payloads too) match rclpy bit for bit."""
    msg_type, build = TYPES[type_name][:2]
    layout = msg_codec.layout(type_name)

    @hypothesis.settings(max_examples=150, deadline=None, derandomize=True, database=None)
    @hypothesis.given(_messages(type_name))
    def check(case):
        stamp, strings, values = case
        encoder = _encoder(type_name, strings, values)
        ours = encoder.encode(stamp, *values.values())
        theirs = serialize_message(build(stamp, strings, values))
        _assert_same_bytes(ours, theirs, encoder)
        for data in (ours, theirs):
            _assert_fields(layout.decode(data), stamp, strings, values, type_name)
            _assert_fields(layout.reader(**strings, **values).read(data), stamp, strings,
                           values, type_name)
        _assert_same_bytes(ours, serialize_message(deserialize_message(ours, msg_type)),
                           encoder)

    check()


# --- the sim's command intake: bytes read by the codec, against rclpy's messages -------

COMMAND_MODELS = [('double_integrator', 'geometry_msgs/msg/AccelStamped', 'map'),
                  ('quadcopter', 'geometry_msgs/msg/WrenchStamped', 'agent_3/base_link')]


def _command_values(rng, type_name, frame):
    """(stamp, strings, values) of a command, now and then bad where the sim checks it."""
    first, second = ('linear', 'angular') if 'Accel' in type_name else ('force', 'torque')
    values = {first: rng.normal(0, 30, 3), second: rng.normal(0, 30, 3)}
    if 'Accel' in type_name:
        values['angular'][:] = 0.0
    else:
        values['force'][:2] = 0.0
    for name in values:                # a special (NaN, inf, -0, subnormal, huge) here and there
        mask = rng.random(3) < 0.08
        values[name][mask] = rng.choice(SPECIAL, int(mask.sum()))
    if rng.random() < 0.15:            # a component the model has no input for
        values[second if 'Accel' in type_name else first][int(rng.integers(0, 2))] = \
            float(rng.choice([0.5, -1e-300, 7.0]))
    strings = {'frame_id': frame if rng.random() < 0.8 else _text(rng)}
    return _stamp(rng), strings, values


def _intake(channel, received):
    """(u bytes, stamp) or the ConversionError text of ``channel.to_command(received)``."""
    from dot_assign_ros.msg_conversions import ConversionError
    try:
        u, stamp = channel.to_command(received)
    except ConversionError as err:
        return str(err)
    assert u.dtype == np.float64 and u.flags.writeable      # a new array, not a view of data
    return u.tobytes(), (stamp.sec, stamp.nanosec)


def _check_command_intake(model_name, type_name, frame, stamp, strings, values):
    """The codec's intake of the bytes is the message intake of rclpy's message, value for value.

    The bytes: rclpy's ``serialize_message`` of the message (uninitialized padding: read
    through ``Layout.decode``), and the codec's (zero padding: at the reader's offsets).
    Either gives the message's (u, stamp) bit for bit, or the same ConversionError.
    """
    from dot_assign_ros.bag_io import typestore
    from dot_assign_ros.core.models import get_model
    from dot_assign_ros.ros.channels import CommandChannel
    model = get_model(model_name)
    channel = CommandChannel(model, 'agent_3')
    msg = TYPES[type_name][1](stamp, strings, values)
    expected = _intake(channel, msg)
    ours = _encoder(type_name, strings, values).encode(stamp, *values.values())
    theirs = serialize_message(msg)
    for data in (ours, theirs):
        assert _intake(channel, data) == expected, (data, expected)
    # rosbags' dataclass (the sim's intake before) reads the same.
    assert _intake(channel, typestore().deserialize_cdr(ours, type_name)) == expected
    return expected


@pytest.mark.parametrize('model_name, type_name, frame', COMMAND_MODELS)
@pytest.mark.parametrize('seed', range(6))
def test_randomized_commands_read_as_rclpys_messages(model_name, type_name, frame, seed):
    rng = np.random.default_rng([seed, 24])
    outcomes = set()
    for _ in range(60):
        result = _check_command_intake(model_name, type_name, frame,
                                       *_command_values(rng, type_name, frame))
        outcomes.add('ok' if isinstance(result, tuple) else result.split(' is ')[0])
    assert 'ok' in outcomes and len(outcomes) > 2, outcomes      # good and bad were drawn


@pytest.mark.parametrize('model_name, type_name, frame', COMMAND_MODELS)
def test_property_any_command_reads_as_rclpys_message(model_name, type_name, frame):
    """Hypothesis: any six doubles, stamp and frame read as the message does, or fail alike."""
    fields = ('linear', 'angular') if 'Accel' in type_name else ('force', 'torque')
    three = st.lists(_FLOAT, min_size=3, max_size=3)
    zeros = st.lists(st.sampled_from([0.0, -0.0]), min_size=3, max_size=3)

    @hypothesis.settings(max_examples=200, deadline=None, derandomize=True, database=None)
    @hypothesis.given(st.integers(-2 ** 31, 2 ** 31 - 1), st.integers(0, 10 ** 9 - 1),
                      st.one_of(st.just(frame), _TEXT), st.one_of(three, zeros), three)
    def check(sec, nanosec, frame_id, a, b):
        first, second = (b, a) if 'Accel' in type_name else (a, b)   # the checked-zero part
        values = {fields[0]: np.array(first), fields[1]: np.array(second)}
        _check_command_intake(model_name, type_name, frame, (sec, nanosec),
                              {'frame_id': frame_id}, values)

    check()


@pytest.mark.parametrize('model_name, type_name, frame', COMMAND_MODELS)
def test_undecodable_command_bytes_are_a_conversion_error_naming_the_field(
        model_name, type_name, frame):
    from dot_assign_ros.core.models import get_model
    from dot_assign_ros.msg_conversions import ConversionError
    from dot_assign_ros.ros.channels import CommandChannel
    channel = CommandChannel(get_model(model_name), 'agent_3')
    rng = np.random.default_rng(8)
    stamp, strings, values = _command_values(rng, type_name, frame)
    data = _encoder(type_name, {'frame_id': frame}, values).encode(stamp, *values.values())
    for length in range(len(data)):
        with pytest.raises(ConversionError, match=f'^undecodable CDR: {type_name}: .* at byte '
                                                  f'.*buffer of {length} bytes'):
            channel.to_command(data[:length])
    # The fault test's bytes: a frame_id declared far past the end.
    with pytest.raises(ConversionError, match=f'undecodable CDR: {type_name}: frame_id at byte '
                                              '16: declares a string of 2147483647 bytes'):
        channel.to_command(bytes([0, 1, 0, 0]) + bytes(8) + b'\xff\xff\xff\x7f')
    with pytest.raises(ConversionError, match='big-endian'):
        channel.to_command(b'\x00\x00' + data[2:])
