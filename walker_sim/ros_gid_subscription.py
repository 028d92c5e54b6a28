"""A subscription that knows who sent each message: the publisher's GID, taken with the message.

Part of the ROS layer (with ros_contract.py and ros_runtime.py). rclpy Jazzy (7.1) hands a
subscription callback a MessageInfo without the publisher's GID, although rcl's take fills it in
(``rmw_message_info_t.publisher_gid``). :class:`GidSubscription` is a :class:`rclpy.waitable.Waitable`
owning an rcl subscription: when the executor's wait set says it is ready, it takes **every**
queued message with ``rcl_take_serialized_message`` (through ctypes, from the librcl rclpy has
loaded), and hands ``(cdr_bytes, gid)`` to a filter before anything is deserialized:

* a message the filter refuses costs a take and a dictionary lookup (a few microseconds) instead
  of rclpy's ~150 us per callback, so a flood from a stranger costs the owner little CPU;
* the queue is drained in one wake-up (up to :data:`MAX_TAKE_PER_WAKE` messages), so a flood
  cannot sit in the shared KEEP_LAST history long enough to evict the owner's sample.

Works with any rclpy executor (it is a waitable, like rclpy's own QoS event handlers).
"""

from __future__ import annotations

import ctypes
import time
from collections.abc import Callable
from typing import Any

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from rclpy.type_support import check_is_valid_msg_type
from rclpy.waitable import NumberOfEntities, Waitable

from walker_sim.command_gate import PublisherGate

MAX_TAKE_PER_WAKE = 512  # messages taken per wake-up (then the executor serves the others)
RCL_RET_OK = 0
RCL_RET_SUBSCRIPTION_TAKE_FAILED = 401
_GID_BYTES = 16  # RMW_GID_STORAGE_SIZE in Jazzy's rmw/types.h


class _Allocator(ctypes.Structure):
    _fields_ = [
        ("allocate", ctypes.c_void_p),
        ("deallocate", ctypes.c_void_p),
        ("reallocate", ctypes.c_void_p),
        ("zero_allocate", ctypes.c_void_p),
        ("state", ctypes.c_void_p),
    ]


class _SerializedMessage(ctypes.Structure):  # rcutils_uint8_array_t
    _fields_ = [
        ("buffer", ctypes.POINTER(ctypes.c_uint8)),
        ("buffer_length", ctypes.c_size_t),
        ("buffer_capacity", ctypes.c_size_t),
        ("allocator", _Allocator),
    ]


class _Gid(ctypes.Structure):  # rmw_gid_t
    _fields_ = [
        ("implementation_identifier", ctypes.c_char_p),
        ("data", ctypes.c_uint8 * _GID_BYTES),
    ]


class _MessageInfo(ctypes.Structure):  # rmw_message_info_t
    _fields_ = [
        ("source_timestamp", ctypes.c_int64),
        ("received_timestamp", ctypes.c_int64),
        ("publication_sequence_number", ctypes.c_uint64),
        ("reception_sequence_number", ctypes.c_uint64),
        ("publisher_gid", _Gid),
        ("from_intra_process", ctypes.c_bool),
        ("_reserved", ctypes.c_uint8 * 64),  # slack: never written past the real struct's end
    ]


class _Rcl:
    """The three C functions used, bound once per process."""

    _instance: _Rcl | None = None

    def __init__(self) -> None:
        rcl = ctypes.CDLL("librcl.so")  # already loaded by rclpy: the same library instance
        rcutils = ctypes.CDLL("librcutils.so")
        self.take = rcl.rcl_take_serialized_message
        self.take.argtypes = [
            ctypes.c_void_p,
            ctypes.POINTER(_SerializedMessage),
            ctypes.POINTER(_MessageInfo),
            ctypes.c_void_p,
        ]
        self.take.restype = ctypes.c_int32
        self.reset_error = rcutils.rcutils_reset_error
        self.reset_error.argtypes = []
        self.reset_error.restype = None
        allocator = rcutils.rcutils_get_default_allocator
        allocator.argtypes = []
        allocator.restype = _Allocator
        self.array_init = rcutils.rcutils_uint8_array_init
        self.array_init.argtypes = [
            ctypes.POINTER(_SerializedMessage),
            ctypes.c_size_t,
            ctypes.POINTER(_Allocator),
        ]
        self.array_init.restype = ctypes.c_int32
        self.array_fini = rcutils.rcutils_uint8_array_fini
        self.array_fini.argtypes = [ctypes.POINTER(_SerializedMessage)]
        self.array_fini.restype = ctypes.c_int32
        self.default_allocator = allocator()

    @classmethod
    def get(cls) -> _Rcl:
        if cls._instance is None:
            cls._instance = _Rcl()
        return cls._instance


class GidSubscription(Waitable):
    """``accept(gid) -> bool`` is asked first; then ``callback(msg, gid)`` for accepted messages.

    ``gid`` is the publisher's endpoint GID as bytes (what ``Node.get_publishers_info_by_topic``
    reports as ``endpoint_gid``). Create it with :meth:`create`; ``destroy()`` before the node.
    """

    def __init__(
        self,
        node: Node,
        msg_type: Any,
        topic: str,
        qos: QoSProfile,
        accept: Callable[[bytes], bool],
        callback: Callable[[Any, bytes], None],
    ) -> None:
        super().__init__(node.default_callback_group)  # type: ignore[no-untyped-call]
        check_is_valid_msg_type(msg_type)  # type: ignore[no-untyped-call]
        self._rcl = _Rcl.get()
        with node.handle:
            self.handle = _rclpy.Subscription(node.handle, msg_type, topic, qos.get_c_qos_profile())  # type: ignore[no-untyped-call]
        self.msg_type = msg_type
        self.topic = topic
        self._accept = accept
        self._callback = callback
        self._index: int | None = None
        self._info = _MessageInfo()
        self._buffer = _SerializedMessage()
        rc = self._rcl.array_init(ctypes.byref(self._buffer), 1024, ctypes.byref(self._rcl.default_allocator))
        if rc != RCL_RET_OK:
            raise MemoryError(f"{topic}: cannot allocate a serialization buffer (rcutils error {rc})")
        self._node = node
        self._destroyed = False
        self.taken = 0  # messages taken
        self.refused = 0  # of them refused by accept() (never deserialized)
        node.add_waitable(self)

    # --- the Waitable protocol -------------------------------------------------------------
    def get_num_entities(self) -> NumberOfEntities:
        return NumberOfEntities(num_subs=1)  # type: ignore[no-untyped-call]

    def add_to_wait_set(self, wait_set: Any) -> None:
        self._index = wait_set.add_subscription(self.handle)

    def is_ready(self, wait_set: Any) -> bool:
        return self._index is not None and bool(wait_set.is_ready("subscription", self._index))

    def take_data(self) -> list[tuple[bytes, bytes]]:
        """Every queued message (up to MAX_TAKE_PER_WAKE) that accept() lets through, as CDR."""
        out: list[tuple[bytes, bytes]] = []
        if self._destroyed:
            return out
        rcl, info, buf = self._rcl, self._info, self._buffer
        with self.handle:
            pointer = self.handle.pointer
            for _ in range(MAX_TAKE_PER_WAKE):
                rc = rcl.take(pointer, ctypes.byref(buf), ctypes.byref(info), None)
                if rc != RCL_RET_OK:
                    rcl.reset_error()  # TAKE_FAILED (nothing left) or an error: stop for this wake
                    break
                self.taken += 1
                gid = bytes(info.publisher_gid.data)
                if not self._accept(gid):
                    self.refused += 1
                    continue
                out.append((ctypes.string_at(buf.buffer, buf.buffer_length), gid))
        return out

    async def execute(self, taken_data: list[tuple[bytes, bytes]]) -> None:
        for data, gid in taken_data:
            try:
                msg = deserialize_message(data, self.msg_type)
            except Exception:  # a CDR payload rclpy cannot read: nothing to hand on
                self.refused += 1
                continue
            self._callback(msg, gid)

    # --- what the simulator asks of a subscription -------------------------------------------
    def get_publisher_count(self) -> int:
        with self.handle:
            return int(self.handle.get_publisher_count())

    def destroy(self) -> None:
        if self._destroyed:
            return
        self._destroyed = True
        self._node.remove_waitable(self)
        self.handle.destroy_when_not_in_use()
        self._rcl.array_fini(ctypes.byref(self._buffer))


def gid_bytes(endpoint_gid: Any) -> bytes:
    """A graph endpoint GID (a list of ints from get_publishers_info_by_topic) as bytes."""
    return bytes(endpoint_gid)[:_GID_BYTES].ljust(_GID_BYTES, b"\0")


def publisher_endpoints(node: Node, topic: str) -> list[tuple[str, bytes]]:
    """(fully qualified node name, endpoint GID) of every publisher the graph knows on ``topic``."""
    return [
        (f"{i.node_namespace.rstrip('/')}/{i.node_name}", gid_bytes(i.endpoint_gid))
        for i in node.get_publishers_info_by_topic(topic)
    ]


def subscribe_from(
    node: Node,
    msg_type: Any,
    topic: str,
    qos: QoSProfile,
    owner: str,
    callback: Callable[[Any], None],
    on_refused: Callable[[str], None] | None = None,
) -> GidSubscription:
    """A subscription that hands on only what node ``owner`` (fully qualified) publishes.

    The graph says which node owns each publisher (command_gate.PublisherGate); ``on_refused`` is
    told the publishing node of each refused message ('' if the graph does not know it yet).
    """
    resolved = node.resolve_topic_name(topic)
    gate = PublisherGate(owner, lambda: publisher_endpoints(node, resolved))

    def accept(gid: bytes) -> bool:
        if gate.accept(gid, time.perf_counter()):
            return True
        if on_refused is not None:
            on_refused(gate.owner_of(gid))
        return False

    return GidSubscription(node, msg_type, topic, qos, accept, lambda msg, gid: callback(msg))
