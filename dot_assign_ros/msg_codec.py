# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Fixed-layout CDR for the per-step messages: templates patched in place, fields read in place.

The serialized hot path (issue 24; DESIGN-NOTES, *The serialized path*). An rclpy publisher's
``publish`` takes ``bytes`` as a serialized message and a subscription created with
``raw=True`` hands its callback the bytes, so the messages a step moves many of need never be
Python message objects: :meth:`Encoder.encode` patches the stamp and the float fields of one
entity's template with ``struct.pack_into`` and returns the bytes, and :meth:`Layout.decode`
reads the stamp, the strings and the float fields with ``struct.unpack_from`` and
``np.frombuffer``. Only numpy and struct are used: no rclpy, no message classes.

The wire format is CDR (XCDR1) little endian, as rmw_fastrtps writes it: a 4-byte
encapsulation header ``00 01 00 00``, then the fields in order, each primitive aligned to its
size counted from after the header; a string is a uint32 length that counts its NUL, the UTF-8
bytes and the NUL; a sequence is a uint32 count and its elements (an empty float64 sequence
adds no alignment). Every padding byte is zero, so the bytes are those a DDS subscriber
receives from an ordinary publisher of the same message. A template fixes every string and
every sequence length, hence every offset: one per entity (its frame ids) and per direction.

Decoding takes any string lengths (messages from other publishers) and raises
:class:`CodecError` naming the type, the field, the byte offset and the buffer's length on
bytes it cannot read: too short, a big-endian or other encapsulation, a string or sequence
length past the end or a string without its NUL, non-UTF-8 text, more than
:attr:`Layout.max_trailing` bytes after the last field. Values are not judged: a NaN or an
infinity comes back as it is, and :meth:`Layout.check_finite` is the caller's check (it
names the field and the index), as ``msg_conversions`` checks a decoded message.

Types (:data:`LAYOUTS`, by ROS type name): ``nav_msgs/msg/Odometry``,
``sensor_msgs/msg/JointState``, ``geometry_msgs/msg/PoseStamped``, ``TwistStamped``,
``AccelStamped``, ``WrenchStamped`` and ``rosgraph_msgs/msg/Clock``. Float fields are named by
their leaf (``position`` (3,), ``orientation`` (4,) x y z w, ``pose_covariance`` (36,),
``linear``, ``angular``, ``force``, ``torque`` (3,); JointState ``position``, ``velocity``,
``effort`` (k,)), strings by their field (``frame_id``, ``child_frame_id``, ``name``).
Stamps are :class:`Stamp` (``sec``, ``nanosec``): what ``msg_conversions.stamp_to_seconds``
and ``stamp_to_step`` read.
"""

from __future__ import annotations

from collections import namedtuple
import struct

import numpy as np

__all__ = ['CodecError', 'Stamp', 'Layout', 'Encoder', 'Reader', 'LAYOUTS', 'layout',
           'ENCAPSULATION']

#: CDR little endian (0x0001), options 0.
ENCAPSULATION = b'\x00\x01\x00\x00'
_ENCAPSULATIONS = {0x0000: 'CDR big-endian', 0x0002: 'PL_CDR big-endian',
                   0x0003: 'PL_CDR little-endian', 0x0006: 'CDR2 big-endian',
                   0x0007: 'CDR2 little-endian'}

Stamp = namedtuple('Stamp', 'sec nanosec')
Stamp.__doc__ = 'A builtin_interfaces Time: sec (int32), nanosec (uint32, < 10⁹).'

_TIME = struct.Struct('<iI')
_UINT32 = struct.Struct('<I')
_NS_PER_S = 10 ** 9


class CodecError(ValueError):
    """Bytes that are not a message of the layout, or values an encoder cannot write."""


# A layout is a tuple of items, walked in order by the template writer and the reader:
#   ('time', name)               builtin_interfaces Time / Duration: int32 sec, uint32 nanosec
#   ('string', name)             one string
#   ('strings', name)            a sequence of strings
#   ('float64', name, count)     a fixed array (or a nest of float64 structs) of count doubles
#   ('float64s', name)           a sequence of doubles
_HEADER = (('time', 'stamp'), ('string', 'frame_id'))
_SPECS = {
    'nav_msgs/msg/Odometry': _HEADER + (
        ('string', 'child_frame_id'), ('float64', 'position', 3), ('float64', 'orientation', 4),
        ('float64', 'pose_covariance', 36), ('float64', 'linear', 3), ('float64', 'angular', 3),
        ('float64', 'twist_covariance', 36)),
    'sensor_msgs/msg/JointState': _HEADER + (
        ('strings', 'name'), ('float64s', 'position'), ('float64s', 'velocity'),
        ('float64s', 'effort')),
    'geometry_msgs/msg/PoseStamped': _HEADER + (
        ('float64', 'position', 3), ('float64', 'orientation', 4)),
    'geometry_msgs/msg/TwistStamped': _HEADER + (
        ('float64', 'linear', 3), ('float64', 'angular', 3)),
    'geometry_msgs/msg/AccelStamped': _HEADER + (
        ('float64', 'linear', 3), ('float64', 'angular', 3)),
    'geometry_msgs/msg/WrenchStamped': _HEADER + (
        ('float64', 'force', 3), ('float64', 'torque', 3)),
    'rosgraph_msgs/msg/Clock': (('time', 'clock'),),
}

#: Template values of float fields an encoder is not told (every other float is 0).
_DEFAULTS = {'orientation': (0.0, 0.0, 0.0, 1.0)}


def _pad(offset: int, size: int) -> int:
    """Bytes of padding before a primitive of ``size`` at ``offset`` (from the buffer start)."""
    return -(offset - len(ENCAPSULATION)) % size


def _named(name: str, index) -> str:
    return name if index is None else f'{name}[{index}]'


def _merged_floats(items) -> tuple:
    """``items`` with each run of fixed float64 fields as one ('block', name, count, parts).

    :meth:`Layout.decode` takes a run with one ``np.frombuffer`` (a fixed array of doubles is
    8-aligned and whole, so the next one follows with no padding); a cut run is named by the
    field that is cut.
    """
    steps = []
    for item in items:
        if item[0] != 'float64':
            steps.append(item)
            continue
        if steps and steps[-1][0] == 'block':
            _, first, total, parts = steps[-1]
            steps[-1] = ('block', first, total + item[2],
                         parts + ((item[1], total, total + item[2]),))
        else:
            steps.append(('block', item[1], item[2], ((item[1], 0, item[2]),)))
    return tuple(steps)


def _check_stamp(stamp) -> tuple:
    try:
        sec, nanosec = stamp
    except (TypeError, ValueError):
        raise CodecError(f'stamp is {stamp!r}: must be (sec, nanosec)') from None
    if not -2 ** 31 <= sec < 2 ** 31 or not 0 <= nanosec < _NS_PER_S:
        raise CodecError(f'stamp is {tuple(stamp)}: sec must fit int32 and nanosec be in '
                         '[0, 10**9)')
    return sec, nanosec


class Layout:
    """The CDR layout of one message type: reads any instance, builds an entity's coders.

    Parameters
    ----------
    type_name : str
        ROS type name, a key of :data:`LAYOUTS` (``'nav_msgs/msg/Odometry'``).
    """

    def __init__(self, type_name: str):
        self.type_name = type_name
        self.items = _SPECS[type_name]
        self._steps = _merged_floats(self.items)
        sequences = sum(1 for item in self.items if item[0] == 'float64s')
        #: Bytes after the last field still read as the message: rmw_fastrtps'
        #: ``serialize_message`` sizes its buffer by an estimate that aligns every empty float64
        #: sequence to 8 (up to 4 bytes each); a DDS sample may end in up to 3 bytes of padding.
        self.max_trailing = 3 + 4 * sequences

    def __repr__(self):
        return f'Layout({self.type_name!r})'

    # ------------------------------------------------------------------ reading
    def _fail(self, data, name: str, offset: int, what: str):
        raise CodecError(f'{self.type_name}: {name} at byte {offset}: {what} '
                         f'(buffer of {len(data)} bytes)')

    def _uint32(self, data, offset: int, name: str) -> tuple:
        offset += -offset % 4             # 4-aligned after the header is 4-aligned
        if offset + 4 > len(data):
            self._fail(data, name, offset, 'truncated: its 4-byte length is missing')
        return _UINT32.unpack_from(data, offset)[0], offset + 4

    def _string(self, data, offset: int, name: str, index=None) -> tuple:
        offset += -offset % 4
        if offset + 4 > len(data):
            self._fail(data, _named(name, index), offset,
                       'truncated: its 4-byte length is missing')
        size = _UINT32.unpack_from(data, offset)[0]
        offset += 4
        end = offset + size
        if end > len(data):
            self._fail(data, _named(name, index), offset, f'declares a string of {size} '
                                                          f'bytes, {len(data) - offset} remain')
        if size == 0:
            return '', offset
        if data[end - 1] != 0:
            self._fail(data, _named(name, index), offset,
                       f'string of {size} bytes does not end in NUL')
        try:
            return str(data[offset:end - 1], 'utf-8'), end
        except UnicodeDecodeError as err:
            self._fail(data, _named(name, index), offset,
                       f'is not UTF-8 ({err.reason} at {err.start})')

    def _floats(self, data, offset: int, name: str, count: int) -> tuple:
        if count:
            offset += _pad(offset, 8)
        end = offset + 8 * count
        if end > len(data):
            self._fail(data, name, offset, f'{count} float64 need {8 * count} bytes, '
                                           f'{max(len(data) - offset, 0)} remain')
        return np.frombuffer(data, '<f8', count, offset), end

    def decode(self, data) -> dict:
        """The fields of one serialized message.

        Parameters
        ----------
        data : bytes
            One message as a ``raw=True`` subscription receives it (or ``serialize_message``
            writes it).

        Returns
        -------
        dict
            Field name → value: :class:`Stamp` for times, str for strings, a tuple of str for
            string sequences, a read-only float64 array (k,) over ``data`` for float fields
            (copy it to keep it past ``data``).

        Raises
        ------
        CodecError
            Naming the type, the field, its byte offset and the buffer's length.
        """
        if len(data) < 4:
            self._fail(data, 'encapsulation', 0, 'truncated: shorter than the 4-byte header')
        kind = (data[0] << 8) | data[1]
        if kind != 0x0001:
            name = _ENCAPSULATIONS.get(kind, 'unknown')
            self._fail(data, 'encapsulation', 0, f'is 0x{kind:04x} ({name}); only CDR '
                                                 'little-endian (0x0001) is read')
        out, offset = {}, 4
        for item in self._steps:
            kind, name = item[0], item[1]
            if kind == 'time':
                offset += _pad(offset, 4)
                if offset + 8 > len(data):
                    self._fail(data, name, offset, 'truncated: a time needs 8 bytes, '
                                                   f'{max(len(data) - offset, 0)} remain')
                out[name] = Stamp(*_TIME.unpack_from(data, offset))
                offset += 8
            elif kind == 'string':
                out[name], offset = self._string(data, offset, name)
            elif kind == 'strings':
                count, offset = self._uint32(data, offset, name)
                if 4 * count > len(data) - offset:       # each string takes ≥ 4 bytes
                    self._fail(data, name, offset, f'declares {count} strings, '
                                                   f'{len(data) - offset} bytes remain')
                names = []
                for k in range(count):
                    text, offset = self._string(data, offset, name, k)
                    names.append(text)
                out[name] = tuple(names)
            elif kind == 'block':
                start = offset + -(offset - 4) % 8
                if start + 8 * item[2] > len(data):      # name the field that is cut
                    room = max(len(data) - start, 0) // 8
                    part, begin, end = next(p for p in item[3] if p[2] > room)
                    self._floats(data, start + 8 * begin, part, end - begin)
                block, offset = self._floats(data, offset, name, item[2])
                for part, begin, end in item[3]:
                    out[part] = block[begin:end]
            else:
                count, offset = self._uint32(data, offset, name)
                out[name], offset = self._floats(data, offset, name, count)
        if len(data) - offset > self.max_trailing:
            self._fail(data, 'end', offset, f'{len(data) - offset} bytes follow the last field '
                                            f'(at most {self.max_trailing})')
        return out

    def check_finite(self, fields: dict) -> None:
        """Raise CodecError naming the first float field (and index) that is NaN or infinite."""
        for item in self.items:
            if item[0] in ('float64', 'float64s'):
                values = fields[item[1]]
                bad = ~np.isfinite(values)
                if bad.any():
                    k = int(np.flatnonzero(bad)[0])
                    raise CodecError(f'{self.type_name}: {item[1]}[{k}] is {values[k]}')

    # ------------------------------------------------------------------ writing
    def encoder(self, fields=(), **fixed) -> 'Encoder':
        """An entity's encoder: the strings and sequence lengths fixed, ``fields`` patched.

        Parameters
        ----------
        fields : sequence of str
            Float fields :meth:`Encoder.encode` writes each call, in its argument order.
        **fixed
            Strings (``frame_id='map'``), string sequences (``name=('x', 'y')``) and the
            template's values of float fields (``orientation=(0, 0, 0, 1)``; a float64
            sequence's length is the length given, ``position=np.zeros(6)``). Not given:
            '' and empty sequences, identity orientation, zero floats.

        Returns
        -------
        Encoder
        """
        template, offsets, padding = self._template(fixed)
        self._check_float_fields(fields)
        time_field = 'clock' if 'clock' in offsets else 'stamp'
        return Encoder(self, template, [(name, *offsets[name]) for name in fields],
                       offsets[time_field][0], padding)

    def reader(self, fields=None, **fixed) -> 'Reader':
        """An entity's reader: messages with its template's strings read at fixed offsets.

        ``fixed`` as for :meth:`encoder` (the strings and sequence lengths expected);
        ``fields``: the float fields :meth:`Reader.read` returns (default: all).
        """
        template, offsets, _ = self._template(fixed)
        floats = [item[1] for item in self.items if item[0] in ('float64', 'float64s')]
        fields = floats if fields is None else list(fields)
        self._check_float_fields(fields)
        return Reader(self, template, offsets, floats, fields,
                      {name: value for name, value in self.decode(template).items()
                       if not isinstance(value, (np.ndarray, Stamp))})

    def _check_float_fields(self, fields) -> None:
        floats = {item[1] for item in self.items if item[0] in ('float64', 'float64s')}
        missing = [name for name in fields if name not in floats]
        if missing:
            raise CodecError(f'{self.type_name}: fields {missing} are not float fields of it')

    def _template(self, fixed: dict) -> tuple:
        """(bytes, field → (offset, count), padding offsets) of the message ``fixed`` gives."""
        buffer, offsets, padding = bytearray(ENCAPSULATION), {}, []
        names = {item[1] for item in self.items}
        unknown = set(fixed) - names
        if unknown:
            raise CodecError(f'{self.type_name} has no fields {sorted(unknown)}; it has '
                             f'{[item[1] for item in self.items]}')

        def align(size: int) -> None:
            gap = _pad(len(buffer), size)
            padding.extend(range(len(buffer), len(buffer) + gap))
            buffer.extend(bytes(gap))

        def string(name: str, text) -> None:
            align(4)
            buffer.extend(self._pack_string(name, text))

        for item in self.items:
            kind, name = item[0], item[1]
            value = fixed.get(name)
            if kind == 'time':
                align(4)
                offsets[name] = (len(buffer), 2)
                buffer.extend(_TIME.pack(*_check_stamp(value or (0, 0))))
            elif kind == 'string':
                string(name, value or '')
            elif kind == 'strings':
                if isinstance(value, str):
                    raise CodecError(f'{self.type_name}.{name} must be a sequence of strings, '
                                     f'got the string {value!r}')
                texts = () if value is None else tuple(value)
                align(4)
                buffer.extend(_UINT32.pack(len(texts)))
                for k, text in enumerate(texts):
                    string(f'{name}[{k}]', text)
            else:
                default = _DEFAULTS.get(name, ()) if kind == 'float64' else ()
                values = np.asarray(default if value is None else value, dtype=float)
                if kind == 'float64':
                    count = item[2]
                    values = values if value is not None or len(default) else np.zeros(count)
                else:
                    count = values.size
                    align(4)
                    buffer.extend(_UINT32.pack(count))
                if values.shape != (count,):
                    raise CodecError(f'{self.type_name}.{name} needs {count} floats, got '
                                     f'shape {values.shape}')
                if count:
                    align(8)
                offsets[name] = (len(buffer), count)
                buffer.extend(values.astype('<f8').tobytes())
        return bytes(buffer), offsets, tuple(padding)

    def _pack_string(self, name: str, text) -> bytes:
        if not isinstance(text, str):
            raise CodecError(f'{self.type_name}.{name} must be a string, got {text!r}')
        if '\x00' in text:
            raise CodecError(f'{self.type_name}.{name} is {text!r}: a CDR string has no NUL')
        raw = text.encode('utf-8') + b'\x00'
        return _UINT32.pack(len(raw)) + raw


class Encoder:
    """One entity's template of one message type; :meth:`encode` patches it.

    Built by :meth:`Layout.encoder`. ``size`` is the length of every message it writes,
    ``padding`` the offsets of its alignment bytes (zero).
    """

    def __init__(self, layout: Layout, template: bytes, fields: list, stamp_offset: int,
                 padding: tuple = ()):
        self.layout = layout
        self.template = template
        self.size = len(template)
        self.fields = tuple(name for name, _, _ in fields)
        self._buffer = bytearray(template)
        self._packers = [(struct.Struct(f'<{count}d').pack_into, offset, count, name)
                         for name, offset, count in fields]
        # numpy values go through a float64 view (faster than unpacking them for struct);
        # float fields start 8-aligned after the encapsulation header.
        start = len(ENCAPSULATION)
        self._view = np.frombuffer(self._buffer, '<f8', (self.size - start) // 8, start)
        self._slices = [slice((offset - start) // 8, (offset - start) // 8 + count)
                        for _, offset, count in fields]
        self._stamp_offset = stamp_offset
        self.padding = padding

    def __repr__(self):
        return f'Encoder({self.layout.type_name!r}, fields={self.fields}, size={self.size})'

    def encode(self, stamp, *values) -> bytes:
        """The message with ``stamp`` and the float ``values`` of :attr:`fields`, as bytes.

        Parameters
        ----------
        stamp : (int, int)
            ``(sec, nanosec)`` (a :class:`Stamp` or a builtin_interfaces Time's parts).
        *values : sequence of float (k,)
            One per name in :attr:`fields`, in that order, of the template's length (a numpy
            array, a list; ``.tolist()`` first is fastest).

        Returns
        -------
        bytes
            For ``Publisher.publish``; every field not in :attr:`fields` as in the template.
        """
        buffer = self._buffer
        try:
            _TIME.pack_into(buffer, self._stamp_offset, *stamp)
        except (struct.error, TypeError):
            _check_stamp(stamp)
            raise CodecError(f'stamp is {stamp!r}: must be two integers (sec, nanosec)') \
                from None
        if not 0 <= stamp[1] < _NS_PER_S:
            _check_stamp(stamp)
        if len(values) != len(self._packers):
            raise CodecError(f'{self.layout.type_name}: encode takes {len(self._packers)} '
                             f'value arrays {self.fields}, got {len(values)}')
        for (pack, offset, count, name), part, value in zip(self._packers, self._slices,
                                                            values):
            try:
                if type(value) is np.ndarray:
                    if value.shape != (count,):
                        raise TypeError
                    self._view[part] = value
                else:
                    pack(buffer, offset, *value)
            except (struct.error, TypeError, ValueError):
                raise CodecError(f'{self.layout.type_name}.{name} needs {count} floats, got '
                                 f'{np.shape(value)}') from None
        return bytes(buffer)


class Reader:
    """One entity's fixed offsets of one message type; :meth:`read` uses them when it can.

    Built by :meth:`Layout.reader`. A message whose length, encapsulation, strings and
    sequence lengths are the template's (every byte but the stamp and the floats) is read at
    the template's offsets; any other goes through :meth:`Layout.decode`, so the result (and
    every error) is the same, only slower.
    """

    def __init__(self, layout: Layout, template: bytes, offsets: dict, floats: list,
                 fields: list, strings: dict):
        self.layout = layout
        self.size = len(template)
        self.fields = tuple(fields)
        time_field = 'clock' if 'clock' in offsets else 'stamp'
        self._time_field, self._stamp_offset = time_field, offsets[time_field][0]
        self._strings = strings
        # The bytes that must match: all but the options, the stamp and the floats.
        variable = [(2, 4), (self._stamp_offset, self._stamp_offset + 8)]
        variable += [(offsets[name][0], offsets[name][0] + 8 * offsets[name][1])
                     for name in floats]
        fixed, position = [], 0
        for begin, end in sorted(variable):
            if begin > position:
                fixed.append((position, begin, template[position:begin]))
            position = max(position, end)
        if position < len(template):
            fixed.append((position, len(template), template[position:]))
        self._fixed = fixed
        # One float64 view over every field asked for (each starts 8-aligned after the
        # encapsulation header, so all are whole doubles apart), sliced per field.
        spans = [(offsets[name][0], offsets[name][1], name) for name in fields]
        filled = [(offset, count) for offset, count, _ in spans if count]
        self._block = ((min(o for o, _ in filled),
                        (max(o + 8 * c for o, c in filled) - min(o for o, _ in filled)) // 8)
                       if filled else (len(ENCAPSULATION), 0))
        first = self._block[0]
        self._slices = [(name, (offset - first) // 8, (offset - first) // 8 + count)
                        if count else (name, 0, 0) for offset, count, name in spans]

    def __repr__(self):
        return f'Reader({self.layout.type_name!r}, fields={self.fields}, size={self.size})'

    def read(self, data) -> dict:
        """The fields of one message, as :meth:`Layout.decode` gives them.

        At the template's offsets: the strings, the stamp and the float ``fields`` (every
        other float and every sequence length is then the template's). Through
        :meth:`Layout.decode`: every field. Raises CodecError as :meth:`Layout.decode` does.
        """
        if len(data) != self.size:
            return self.layout.decode(data)
        for begin, end, raw in self._fixed:
            if data[begin:end] != raw:
                return self.layout.decode(data)
        out = dict(self._strings)
        out[self._time_field] = Stamp._make(_TIME.unpack_from(data, self._stamp_offset))
        block = np.frombuffer(data, '<f8', self._block[1], self._block[0])
        for name, begin, end in self._slices:
            out[name] = block[begin:end]
        return out


#: Every layout by ROS type name.
LAYOUTS = {name: Layout(name) for name in _SPECS}


def layout(type_name: str) -> Layout:
    """The :class:`Layout` of ``type_name`` (``'nav_msgs/msg/Odometry'``)."""
    try:
        return LAYOUTS[type_name]
    except KeyError:
        raise CodecError(f'no fixed layout for {type_name!r}; known: {sorted(LAYOUTS)}') \
            from None
