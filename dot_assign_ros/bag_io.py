# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Crash-safe rosbag2 writing and recovery through rosbags (no rclpy).

:class:`BagWriter` is what the recorder node writes through: a
``rosbags.rosbag2.Writer`` (rosbag2 format version 9, Jazzy's) whose
:meth:`~BagWriter.checkpoint` makes the files on disk a complete, readable bag
at that moment, so a recorder that dies (SIGKILL, OOM) leaves a bag holding
everything up to its last checkpoint:

* ``mcap``: the pending chunk is closed and, after it, the summary section and
  footer are written exactly as ``Writer.close`` writes them; the next
  checkpoint cuts that tail off and writes the next chunk and a new tail. The
  new tail is built in memory and written with one ``write`` call, so the file
  lacks a valid footer only during that call (well under a millisecond per
  checkpoint); :func:`recover_bag` reads such a file.
* ``sqlite3``: the open transaction is committed (SQLite's rollback journal
  makes that atomic; ``cache_spill`` is off so uncommitted pages never reach
  the database file, which rosbags reads with ``immutable=1``, past any
  journal).

Both then replace ``metadata.yaml`` atomically (write + rename) with the counts
of what is on disk. Checkpoints survive the process dying (SIGKILL, OOM), not
power loss: nothing is fsync'ed (``PRAGMA synchronous = OFF`` for sqlite3),
which keeps a checkpoint to a few milliseconds.

Memory: one pending chunk or transaction (at most :data:`CHUNK_BYTES`, or one
checkpoint interval of messages) plus one ~100-byte index entry per chunk.

This relies on rosbags internals (``McapWriter.chunk``, ``close_chunk``,
``bio``; ``Sqlite3Writer.conn``), checked against rosbags 0.11.9 by
``tests/unit/test_bags.py``.

Message timestamps
------------------
:func:`message_stamp_ns` reads the sim time a message carries from its CDR
bytes, without deserializing it: types whose first field is (recursively) a
``builtin_interfaces/Time`` (every ``std_msgs/Header`` type, ``rosgraph_msgs/Clock``,
``rcl_interfaces/Log``) hold ``sec``/``nanosec`` right after the 4-byte CDR
encapsulation header.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import functools
from io import BytesIO
from pathlib import Path
import shutil
import sqlite3
import struct

from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                QosReliability, QosTime)
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos
from rosbags.rosbag2.storage_mcap import decompress, McapWriter
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer
from rosbags.typesys import get_types_from_msg, get_typestore, Stores
import yaml

from .core.kinds import Storage

__all__ = ['STORAGES', 'BAG_VERSION', 'CHUNK_BYTES', 'BagError', 'BagWriter', 'typestore',
           'message_definition', 'stamp_field', 'message_stamp_ns', 'qos_from_rmw',
           'storage_file', 'bag_is_complete', 'recover_bag']

STORAGES = {Storage.MCAP: StoragePlugin.MCAP, Storage.SQLITE3: StoragePlugin.SQLITE3}
BAG_VERSION = 9
# What rosbag2 itself writes as the bag's ros_distro on Jazzy (rosbags writes 'rosbags').
ROS_DISTRO = 'jazzy'
"""rosbag2 metadata version written (Jazzy's)."""

CHUNK_BYTES = 1 << 20
"""Checkpoint before the pending data reaches this size (rosbags closes an mcap chunk
by itself above 1 MiB; checkpointing first keeps every chunk write inside a checkpoint)."""

_MCAP_MAGIC = b'\x89MCAP0\r\n'
_NS = 1_000_000_000


class BagError(RuntimeError):
    """A bag cannot be written, opened or recovered (the message says why)."""


@functools.lru_cache(maxsize=1)
def typestore():
    """rosbags' type store for ROS 2 Jazzy.

    Message definitions and hashes of the standard interfaces.
    """
    return get_typestore(Stores.ROS2_JAZZY)


def message_definition(msgtype: str) -> tuple[str, str]:
    """(ros2msg definition text with dependencies, RIHS01 hash) of a Jazzy type.

    BagError for a type the Jazzy store does not know (a custom interface).
    """
    store = typestore()
    if msgtype not in store.fielddefs:
        raise BagError(f'message type {msgtype!r} is not in the ROS 2 Jazzy type store')
    text, _ = store.generate_msgdef(msgtype, ros_version=2)
    return text, store.hash_rihs01(msgtype)


@functools.lru_cache(maxsize=None)
def stamp_field(msgtype: str) -> bool:
    """True when the CDR of ``msgtype`` starts with a builtin_interfaces/Time."""
    fields = typestore().fielddefs.get(msgtype, ((), ()))[1]
    if not fields:
        return False
    _, (nodetype, sub) = fields[0]
    if getattr(nodetype, 'name', '') != 'NAME':
        return False
    return sub == 'builtin_interfaces/msg/Time' or stamp_field(sub)


def message_stamp_ns(msgtype: str, data) -> int | None:
    """The stamp (ns) at the start of a CDR message of ``msgtype``, or None if it has none."""
    if not stamp_field(msgtype) or len(data) < 12:
        return None
    order = '<' if data[1] == 1 else '>'
    sec, nanosec = struct.unpack_from(order + 'iI', data, 4)
    return sec * _NS + nanosec


def _qos_time(ns: int) -> QosTime:
    sec, nsec = divmod(int(ns), _NS)
    return QosTime(sec, nsec)


def qos_from_rmw(history: int, depth: int, reliability: int, durability: int,
                 deadline_ns: int, lifespan_ns: int, liveliness: int,
                 lease_ns: int, avoid_ros_namespace_conventions: bool = False) -> Qos:
    """A rosbags Qos from rmw enum values (rclpy's QoS policy enums have the same values)."""
    return Qos(QosHistory(int(history)), int(depth), QosReliability(int(reliability)),
               QosDurability(int(durability)), _qos_time(deadline_ns), _qos_time(lifespan_ns),
               QosLiveliness(int(liveliness)), _qos_time(lease_ns),
               bool(avoid_ros_namespace_conventions))


# ------------------------------------------------------------------ checkpointing
class _Tail:
    """Stands in for McapWriter.bio during a checkpoint.

    Collects the bytes in memory, reports file offsets, ignores close().
    """

    def __init__(self, offset: int):
        self.offset = offset
        self.buffer = BytesIO()

    def write(self, data) -> int:
        return self.buffer.write(data)

    def tell(self) -> int:
        return self.offset + self.buffer.tell()

    def close(self):
        pass


def _checkpoint_mcap(storage: McapWriter, version: int, metadata: str) -> None:
    """Close the pending chunk and write summary + footer after it; keep writing there.

    The previous checkpoint's tail is cut off first, so if the process dies before the
    new tail is complete the file simply has no footer (and everything after the last
    complete chunk is new data, which :func:`recover_bag` reads or drops).
    """
    real = storage.bio
    start = real.tell()                 # the end of the data of the last checkpoint
    tail = _Tail(start)
    storage.bio = tail
    try:
        if storage.chunk.bio.tell():
            storage.close_chunk()
        data_end = tail.tell()
        McapWriter.close(storage, version, metadata)   # summary + footer into the tail
    finally:
        storage.bio = real
    real.truncate(start)
    real.write(tail.buffer.getbuffer())
    real.flush()
    real.seek(data_end)


def _checkpoint_sqlite3(storage: Sqlite3Writer, version: int, metadata: str) -> None:
    storage.cursor.execute('UPDATE schema SET ros_distro = ?', (ROS_DISTRO,))
    storage.cursor.execute('DELETE FROM metadata')
    storage.cursor.execute('INSERT INTO metadata(metadata_version, metadata) VALUES(?, ?)',
                           (version, metadata))
    storage.conn.commit()


_YAML_DUMPER = getattr(yaml, 'CSafeDumper', yaml.SafeDumper)


def _yaml(data) -> str:
    return yaml.dump(data, Dumper=_YAML_DUMPER, default_flow_style=False, sort_keys=False)


def _indent(text: str, spaces: int) -> str:
    pad = ' ' * spaces
    return ''.join(pad + line if line.strip() else line for line in text.splitlines(True))


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + '.tmp')
    tmp.write_text(text, 'utf8')
    tmp.replace(path)


@dataclass
class WriterStats:
    messages: int = 0
    bytes: int = 0
    checkpoints: int = 0
    checkpointed_messages: int = 0
    per_topic: dict = field(default_factory=dict)


class BagWriter:
    """A rosbag2 directory being recorded, crash-safe at every :meth:`checkpoint`.

    Parameters
    ----------
    path : str or Path
        Bag directory to create (must not exist).
    storage : {'mcap', 'sqlite3'}
    """

    def __init__(self, path, storage: str = 'mcap'):
        if storage not in STORAGES:
            raise BagError(f'storage must be one of {sorted(STORAGES)}, got {storage!r}')
        self.path = Path(path)
        self.storage_name = str(storage)      # a plain str: it goes into metadata.yaml
        try:
            self._writer = Writer(self.path, version=BAG_VERSION,
                                  storage_plugin=STORAGES[storage])
            self._writer.open()
        except WriterError as err:
            raise BagError(str(err)) from None
        if storage == 'sqlite3':
            # Uncommitted pages stay in memory (rosbags reads the file with immutable=1,
            # past any journal); commits go to the OS without fsync, like the mcap path.
            self._writer.storage.conn.execute('PRAGMA cache_spill = OFF')
            self._writer.storage.conn.execute('PRAGMA synchronous = OFF')
        self.connections: dict = {}
        self._topic_yaml: dict = {}     # topic → its topic_metadata YAML (fixed once added)
        self.stats = WriterStats()
        self._pending_bytes = 0
        self._closed = False
        self.checkpoint()   # an empty but valid bag from the start

    @property
    def file(self) -> Path:
        """The storage file inside the bag directory."""
        return self._writer.storage.path

    def has_topic(self, topic: str) -> bool:
        return topic in self.connections

    def add_topic(self, topic: str, msgtype: str, offered_qos=(), msgdef: str | None = None,
                  digest: str | None = None) -> None:
        """Register a topic (its type's definition from the Jazzy store unless given)."""
        if topic in self.connections:
            raise BagError(f'topic {topic!r} is already in the bag')
        if msgdef is None or digest is None:
            msgdef, digest = message_definition(msgtype)
        offered_qos = list(offered_qos)
        self.connections[topic] = self._writer.add_connection(
            topic, msgtype, msgdef=msgdef, rihs01=digest, offered_qos_profiles=offered_qos)
        self._topic_yaml[topic] = _yaml({
            'name': topic, 'type': msgtype, 'serialization_format': 'cdr',
            'offered_qos_profiles': dump_qos_v9(offered_qos), 'type_description_hash': digest})
        self.stats.per_topic[topic] = 0

    def write(self, topic: str, data, timestamp_ns: int) -> None:
        """Append one CDR message of a registered topic with its bag timestamp (ns)."""
        storage = self._writer.storage
        mcap = isinstance(storage, McapWriter)
        pending = storage.chunk.bio.tell() if mcap else self._pending_bytes
        if pending and pending + len(data) + 64 > CHUNK_BYTES:
            self.checkpoint()
        chunks = len(storage.chunks) if mcap else 0
        self._writer.write(self.connections[topic], max(0, int(timestamp_ns)), data)
        self.stats.messages += 1
        self.stats.bytes += len(data)
        self.stats.per_topic[topic] += 1
        self._pending_bytes += len(data) + 40
        if mcap and len(storage.chunks) != chunks:
            self.checkpoint()   # rosbags closed a chunk over the old footer (a > 1 MiB message)

    @property
    def pending(self) -> int:
        """Messages written since the last checkpoint."""
        return self.stats.messages - self.stats.checkpointed_messages

    def _metadata(self) -> str:
        """The rosbag2 (v9) bag information of what is written, as YAML.

        The layout ``rosbags.rosbag2.Writer.close`` writes, emitted with PyYAML's C
        dumper and each topic's part cached: ruamel (which ``close`` uses) takes
        ~0.1 s for 25 topics, too slow to repeat every checkpoint.
        """
        w = self._writer
        count = sum(w.counts.values())
        start = w.min_timestamp
        duration = max(0, w.max_timestamp - w.min_timestamp)
        name = w.storage.path.name
        head = _yaml({
            'version': BAG_VERSION, 'storage_identifier': self.storage_name,
            'relative_file_paths': [name], 'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start}, 'message_count': count})
        topics = ''.join(
            f'- message_count: {w.counts[c.id]}\n  topic_metadata:\n'
            + _indent(self._topic_yaml[topic], 4) for topic, c in self.connections.items())
        tail = _yaml({
            'compression_format': '', 'compression_mode': '',
            'files': [{'path': name, 'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration}, 'message_count': count}],
            'custom_data': None, 'ros_distro': ROS_DISTRO})
        return head + 'topics_with_message_count:' + ('\n' + topics if topics else ' []\n') \
            + tail

    def checkpoint(self) -> None:
        """Make the bag on disk complete and readable with everything written so far."""
        if self._closed:
            return
        metadata = self._metadata()
        storage = self._writer.storage
        if isinstance(storage, McapWriter):
            _checkpoint_mcap(storage, BAG_VERSION, metadata.rstrip())
        else:
            _checkpoint_sqlite3(storage, BAG_VERSION, metadata.rstrip())
        _atomic_write(self.path / 'metadata.yaml',
                      'rosbag2_bagfile_information:\n' + _indent(metadata, 2))
        self._pending_bytes = 0
        self.stats.checkpoints += 1
        self.stats.checkpointed_messages = self.stats.messages

    def close(self) -> None:
        """Final checkpoint, then close the storage file."""
        if self._closed:
            return
        self.checkpoint()
        self._closed = True
        storage, self._writer.storage = self._writer.storage, None
        if isinstance(storage, McapWriter):
            storage.bio.close()
        else:
            storage.conn.execute('PRAGMA optimize')
            storage.conn.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


# ------------------------------------------------------------------ reading back
def storage_file(path) -> tuple[Path, str]:
    """(storage file, storage name) of a bag directory."""
    path = Path(path)
    for suffix, name in (('.mcap', 'mcap'), ('.db3', 'sqlite3')):
        files = sorted(path.glob(f'*{suffix}'))
        if files:
            return files[0], name
    raise BagError(f'{str(path)!r} holds no .mcap or .db3 file')


def bag_is_complete(path) -> bool:
    """True when the bag opens as is: metadata.yaml present and, for mcap, a footer."""
    path = Path(path)
    if not (path / 'metadata.yaml').exists():
        return False
    file, storage = storage_file(path)
    if storage == 'sqlite3':
        return not file.with_name(file.name + '-journal').exists()
    with file.open('rb') as bio:
        bio.seek(0, 2)
        if bio.tell() < 8 + 37:
            return False
        bio.seek(-8, 2)
        return bio.read(8) == _MCAP_MAGIC


def _read_exact(bio, size: int) -> bytes:
    data = bio.read(size)
    if len(data) != size:
        raise EOFError
    return data


def _record(bio):
    """(opcode, body) of the next MCAP record; EOFError at a truncated one."""
    head = bio.read(9)
    if len(head) != 9:
        raise EOFError
    op, size = head[0], struct.unpack('<Q', head[1:])[0]
    return op, _read_exact(bio, size)


def _string(body: bytes, offset: int) -> tuple[str, int]:
    (size,) = struct.unpack_from('<I', body, offset)
    offset += 4
    return body[offset:offset + size].decode(), offset + size


def _scan_mcap(file: Path):
    """Schemas, channels and messages of the complete chunks of a (possibly torn) MCAP.

    Yields ``('schema', id, name, encoding, data)``, ``('channel', id, schema_id, topic,
    encoding, metadata)`` and ``('message', channel_id, log_time, data)``; stops at the
    first truncated record or at the end of the data section.
    """
    with file.open('rb') as bio:
        if bio.read(8) != _MCAP_MAGIC:
            raise BagError(f'{str(file)!r} is not an MCAP file')
        while True:
            try:
                op, body = _record(bio)
            except EOFError:
                return
            if op in (0x0F, 0x02, 0x0C):       # data end, footer, metadata: summary follows
                return
            try:
                items = _chunk_items(body) if op == 0x06 else list(_parse_data_record(op, body))
            except (EOFError, struct.error, UnicodeDecodeError, ValueError, KeyError):
                return      # a complete record that does not parse: trust nothing after it
            yield from items


def _chunk_items(body: bytes) -> list:
    _, _, size, crc = struct.unpack_from('<QQQI', body, 0)
    compression, offset = _string(body, 28)
    (compressed_size,) = struct.unpack_from('<Q', body, offset)
    offset += 8
    try:
        inner = BytesIO(decompress(body[offset:offset + compressed_size], compression, size,
                                   crc))
    except Exception as err:  # noqa: BLE001 - rosbags' ReaderError on a bad chunk
        raise ValueError(str(err)) from None
    items = []
    while inner.tell() < size:
        items.extend(_parse_data_record(*_record(inner)))
    return items


def _parse_data_record(op: int, body: bytes):
    if op == 0x03:
        (schema_id,) = struct.unpack_from('<H', body, 0)
        name, offset = _string(body, 2)
        encoding, offset = _string(body, offset)
        (size,) = struct.unpack_from('<I', body, offset)
        yield ('schema', schema_id, name, encoding, body[offset + 4:offset + 4 + size].decode())
    elif op == 0x04:
        channel_id, schema_id = struct.unpack_from('<HH', body, 0)
        topic, offset = _string(body, 4)
        encoding, offset = _string(body, offset)
        (size,) = struct.unpack_from('<I', body, offset)
        offset += 4
        metadata, end = {}, offset + size
        while offset < end:
            key, offset = _string(body, offset)
            value, offset = _string(body, offset)
            metadata[key] = value
        yield ('channel', channel_id, schema_id, topic, encoding, metadata)
    elif op == 0x05:
        channel_id, _, log_time, _ = struct.unpack_from('<HIQQ', body, 0)
        yield ('message', channel_id, log_time, body[22:])


def _digest(msgtype: str, msgdef: str) -> str:
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(msgdef, msgtype))
    return store.hash_rihs01(msgtype)


def _recover_mcap(file: Path, writer: BagWriter) -> None:
    schemas, channels = {}, {}
    for item in _scan_mcap(file):
        if item[0] == 'schema':
            _, schema_id, name, _, data = item
            schemas[schema_id] = (name, data)
        elif item[0] == 'channel':
            _, channel_id, schema_id, topic, _, metadata = item
            msgtype, msgdef = schemas[schema_id]
            qos = parse_qos(yaml.safe_load(metadata.get('offered_qos_profiles', '')) or [])
            channels[channel_id] = topic
            if not writer.has_topic(topic):
                writer.add_topic(topic, msgtype, qos, msgdef, _digest(msgtype, msgdef))
        else:
            _, channel_id, log_time, data = item
            writer.write(channels[channel_id], data, log_time)


def _recover_sqlite3(file: Path, writer: BagWriter) -> None:
    from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader
    # A copy, opened read-write: SQLite rolls a hot journal back (an interrupted commit)
    # there, and the recorded files stay as they were.
    scratch = writer.path.parent / f'.{writer.path.name}.scratch'
    scratch.mkdir(exist_ok=True)
    try:
        for source in (file, file.with_name(file.name + '-journal')):
            if source.exists():
                shutil.copy2(source, scratch / source.name)
        copy = scratch / file.name
        conn = sqlite3.connect(copy)
        try:
            conn.execute('SELECT count(*) FROM messages').fetchone()
        finally:
            conn.close()
        _copy_sqlite3(Sqlite3Reader(copy), writer)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def _copy_sqlite3(reader, writer: BagWriter) -> None:
    reader.open()
    try:
        definitions = {name: text for name, _, text in reader.dbconn.execute(
            'SELECT topic_type, encoding, encoded_message_definition FROM message_definitions')}
        topics = {}
        for conn in reader.connections:
            msgdef = definitions.get(conn.msgtype) or message_definition(conn.msgtype)[0]
            writer.add_topic(conn.topic, conn.msgtype, conn.ext.offered_qos_profiles, msgdef,
                             conn.digest or _digest(conn.msgtype, msgdef))
            topics[conn.id] = conn.topic
        for conn, timestamp, data in reader.messages(reader.connections):
            writer.write(topics[conn.id], data, timestamp)
    finally:
        reader.close()


def recover_bag(path, out) -> Path:
    """Copy what a recorder that died left in bag ``path`` into a new, complete bag ``out``.

    mcap: every complete chunk (a torn tail is dropped); sqlite3: every committed
    message. Same storage, topics, types, definitions and offered QoS. Returns ``out``.
    """
    file, storage = storage_file(path)
    out = Path(out)
    if out.exists():
        shutil.rmtree(out)
    with BagWriter(out, storage) as writer:
        if storage == 'mcap':
            _recover_mcap(file, writer)
        else:
            _recover_sqlite3(file, writer)
    return out
