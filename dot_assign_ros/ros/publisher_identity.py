# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Who published a message: a subscription that takes each message with its publisher's GID."""

from __future__ import annotations

import functools

from rclpy.waitable import NumberOfEntities, Waitable

from .. import msg_conversions as conv

__all__ = ['subscribe_attributed', 'destroy_attributed']


# rclpy 7.1 (Jazzy) gives a subscription callback its MessageInfo as a dict of
# timestamps and sequence numbers only: rmw's publisher_gid is dropped. The
# subscription below takes each message itself, through rcl's C API, with the
# whole rmw_message_info_t (layout of rmw 7.3, Jazzy: a 16-byte GID).

GID_SIZE = 16          # RMW_GID_STORAGE_SIZE
_RCL_RET_OK, _RCL_RET_SUBSCRIPTION_TAKE_FAILED = 0, 401


@functools.lru_cache(maxsize=1)
def _rcl():
    """ctypes bindings for taking a serialized message with its rmw message info."""
    import ctypes

    class Gid(ctypes.Structure):
        _fields_ = [('implementation_identifier', ctypes.c_char_p),
                    ('data', ctypes.c_uint8 * GID_SIZE)]

    class MessageInfo(ctypes.Structure):
        _fields_ = [('source_timestamp', ctypes.c_int64),
                    ('received_timestamp', ctypes.c_int64),
                    ('publication_sequence_number', ctypes.c_uint64),
                    ('reception_sequence_number', ctypes.c_uint64),
                    ('publisher_gid', Gid), ('from_intra_process', ctypes.c_bool)]

    class Allocator(ctypes.Structure):
        _fields_ = [('allocate', ctypes.c_void_p), ('deallocate', ctypes.c_void_p),
                    ('reallocate', ctypes.c_void_p), ('zero_allocate', ctypes.c_void_p),
                    ('state', ctypes.c_void_p)]

    class Bytes(ctypes.Structure):          # rcutils_uint8_array_t
        _fields_ = [('buffer', ctypes.POINTER(ctypes.c_uint8)),
                    ('buffer_length', ctypes.c_size_t), ('buffer_capacity', ctypes.c_size_t),
                    ('allocator', Allocator)]

    # rclpy has loaded both libraries already: dlopen returns those.
    rcl, rcutils = ctypes.CDLL('librcl.so'), ctypes.CDLL('librcutils.so')
    rcutils.rcutils_get_default_allocator.restype = Allocator
    rcutils.rcutils_uint8_array_init.argtypes = [ctypes.POINTER(Bytes), ctypes.c_size_t,
                                                 ctypes.POINTER(Allocator)]
    rcutils.rcutils_uint8_array_init.restype = ctypes.c_int32
    rcutils.rcutils_uint8_array_fini.argtypes = [ctypes.POINTER(Bytes)]
    rcutils.rcutils_uint8_array_fini.restype = ctypes.c_int32
    rcl.rcl_take_serialized_message.argtypes = [ctypes.c_void_p, ctypes.POINTER(Bytes),
                                                ctypes.POINTER(MessageInfo), ctypes.c_void_p]
    rcl.rcl_take_serialized_message.restype = ctypes.c_int32
    return ctypes, rcl, rcutils, Bytes, MessageInfo


def subscribe_attributed(node, msg_type, topic: str, callback, qos_profile,
                         decoder: str = 'rosbags'):
    """A subscription whose ``callback(msg, publisher_gid)`` learns who published each message.

    ``publisher_gid``: 16 bytes, as in the graph's endpoint info.

    ``decoder``: ``rosbags`` (as :func:`subscribe_decoded`: cheap, a dataclass) or
    ``rclpy`` (an rclpy message, which can be republished) or ``raw`` (the CDR bytes, as
    a ``raw=True`` subscription gives them: for :class:`channels.StateChannel`'s
    fixed-layout readers). Undecodable bytes reach
    ``callback`` as a :class:`conv.ConversionError`. Works under every executor
    (it is a Waitable holding one rcl subscription).
    """
    return _AttributedSubscription(node, msg_type, topic, callback, qos_profile, decoder)


class _AttributedSubscription(Waitable):

    def __init__(self, node, msg_type, topic, callback, qos_profile, decoder):
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
        from rclpy.type_support import check_is_valid_msg_type
        super().__init__(node.default_callback_group)
        check_is_valid_msg_type(msg_type)
        with node.handle:
            self.handle = _rclpy.Subscription(node.handle, msg_type, topic,
                                              qos_profile.get_c_qos_profile())
        self.topic = topic
        self.callback = callback
        self._decode = self._decoder(msg_type, decoder)
        ctypes, _, rcutils, Bytes, MessageInfo = _rcl()
        self._bytes, self._info = Bytes(), MessageInfo()
        allocator = rcutils.rcutils_get_default_allocator()
        if rcutils.rcutils_uint8_array_init(ctypes.byref(self._bytes), 512,
                                            ctypes.byref(allocator)) != 0:
            raise MemoryError('cannot allocate a message buffer')
        self._index = None
        self._destroyed = False
        self._node = node
        node.add_waitable(self)

    def _decoder(self, msg_type, decoder):
        typename = conv.ros_type_name(msg_type)
        if decoder == 'rosbags':
            from ..bag_io import typestore
            store = typestore()
            return lambda data: store.deserialize_cdr(data, typename)
        if decoder == 'raw':                 # the bytes, for a fixed-layout reader
            return bytes
        if decoder == 'rclpy':
            from rclpy.serialization import deserialize_message
            return lambda data: deserialize_message(data, msg_type)
        raise ValueError(f'decoder must be rosbags, rclpy or raw, got {decoder!r}')

    # The Waitable protocol (rclpy.waitable): one subscription in the wait set.
    def get_num_entities(self):
        return NumberOfEntities(num_subs=1)

    def add_to_wait_set(self, wait_set):
        if self._destroyed:
            return
        with self.handle:
            self._index = wait_set.add_subscription(self.handle)

    def is_ready(self, wait_set):
        return (self._index is not None and not self._destroyed
                and wait_set.is_ready('subscription', self._index))

    def take_data(self):
        if self._destroyed:
            return None
        ctypes, rcl, _, _, _ = _rcl()
        with self.handle:
            ret = rcl.rcl_take_serialized_message(self.handle.pointer,
                                                  ctypes.byref(self._bytes),
                                                  ctypes.byref(self._info), None)
        if ret == _RCL_RET_SUBSCRIPTION_TAKE_FAILED:
            return None
        if ret != _RCL_RET_OK:
            raise RuntimeError(f'rcl_take_serialized_message on {self.topic} returned {ret}')
        return (ctypes.string_at(self._bytes.buffer, self._bytes.buffer_length),
                bytes(self._info.publisher_gid.data))

    async def execute(self, taken):
        if taken is None:
            return
        data, gid = taken
        try:
            msg = self._decode(data)
        except Exception as err:          # either decoder raises several kinds on bad bytes
            msg = conv.ConversionError(f'{self.topic}: undecodable CDR '
                                       f'({type(err).__name__}: {err})')
        self.callback(msg, gid)

    def destroy(self):
        """Remove from the node and free the rcl subscription and the buffer (once).

        Node.destroy_node leaves waitables alone, and this one holds the node (and so
        the context and its DDS participant) alive until it goes: see
        :func:`destroy_attributed`. Call after the executor has let go of the node.
        """
        if self._destroyed:
            return
        self._destroyed = True
        ctypes, _, rcutils, _, _ = _rcl()
        if self in list(self._node.waitables):
            self._node.remove_waitable(self)
        self.handle.destroy_when_not_in_use()
        rcutils.rcutils_uint8_array_fini(ctypes.byref(self._bytes))


def destroy_attributed(node) -> None:
    """Destroy the :func:`subscribe_attributed` subscriptions of ``node``."""
    for waitable in list(node.waitables):
        if isinstance(waitable, _AttributedSubscription):
            waitable.destroy()
