"""Take a message together with its publisher's GID, which rclpy's message info leaves out.

rclpy (Jazzy) turns rmw_message_info_t into a dict of timestamps and sequence numbers only, but
rcl fills in ``publisher_gid`` too, the same GID that the graph reports for each publisher of a
topic (``Node.get_publishers_info_by_topic(...)[i].endpoint_gid``). This module calls
``rcl_take_serialized_message`` through ctypes on an rclpy subscription handle and deserializes
the CDR bytes with ``rclpy.serialization``: one take and one deserialization, as rclpy does.

The struct layouts are rcutils/rmw's (rmw/types.h, rcutils/types/uint8_array.h, Jazzy:
RMW_GID_STORAGE_SIZE = 16); test/walker_sim/nodes/test_take_with_gid.py checks them against a live
publisher's GID.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
from pathlib import Path
from typing import Any

from rclpy.serialization import deserialize_message

RMW_GID_STORAGE_SIZE = 16
RCL_RET_OK = 0
RCL_RET_SUBSCRIPTION_TAKE_FAILED = 401
INITIAL_CAPACITY = 512  # bytes; grows as rcl needs (a JointState command is ~100 bytes)


class TakeError(RuntimeError):
    """rcl refused a take (not 'nothing to take'): the message names the return code."""


class _Allocator(ctypes.Structure):
    _fields_ = [
        ("allocate", ctypes.c_void_p),
        ("deallocate", ctypes.c_void_p),
        ("reallocate", ctypes.c_void_p),
        ("zero_allocate", ctypes.c_void_p),
        ("state", ctypes.c_void_p),
    ]


class _Uint8Array(ctypes.Structure):  # rcutils_uint8_array_t == rmw_serialized_message_t
    _fields_ = [
        ("buffer", ctypes.POINTER(ctypes.c_uint8)),
        ("buffer_length", ctypes.c_size_t),
        ("buffer_capacity", ctypes.c_size_t),
        ("allocator", _Allocator),
    ]


class _Gid(ctypes.Structure):
    _fields_ = [
        ("implementation_identifier", ctypes.c_char_p),
        ("data", ctypes.c_uint8 * RMW_GID_STORAGE_SIZE),
    ]


class _MessageInfo(ctypes.Structure):
    _fields_ = [
        ("source_timestamp", ctypes.c_int64),
        ("received_timestamp", ctypes.c_int64),
        ("publication_sequence_number", ctypes.c_uint64),
        ("reception_sequence_number", ctypes.c_uint64),
        ("publisher_gid", _Gid),
        ("from_intra_process", ctypes.c_bool),
    ]


def _library(name: str) -> ctypes.CDLL:
    """librcl / librcutils: already loaded by rclpy; found next to the venv's other ROS libraries."""
    import rclpy

    beside = Path(rclpy.__file__).resolve().parents[3] / f"lib{name}.so"
    if beside.exists():
        return ctypes.CDLL(os.fspath(beside), mode=ctypes.RTLD_GLOBAL)
    # only then search (find_library runs ld/gcc: 0.7 s per call here, at every node's start)
    found = ctypes.util.find_library(name)
    return ctypes.CDLL(found or f"lib{name}.so", mode=ctypes.RTLD_GLOBAL)


_rcl = _library("rcl")
_rcutils = _library("rcutils")
_rcutils.rcutils_get_default_allocator.restype = _Allocator
_rcutils.rcutils_uint8_array_init.argtypes = [
    ctypes.POINTER(_Uint8Array),
    ctypes.c_size_t,
    ctypes.POINTER(_Allocator),
]
_rcutils.rcutils_uint8_array_fini.argtypes = [ctypes.POINTER(_Uint8Array)]
_rcl.rcl_take_serialized_message.argtypes = [
    ctypes.c_void_p,
    ctypes.POINTER(_Uint8Array),
    ctypes.POINTER(_MessageInfo),
    ctypes.c_void_p,
]
_rcl.rcl_take_serialized_message.restype = ctypes.c_int


class GidTaker:
    """``take(handle, msg_type)`` -> (message, publisher GID bytes) or None when nothing is there.

    ``handle`` is an rclpy ``_rclpy.Subscription`` (its ``pointer`` is the rcl_subscription_t*).
    One serialized-message buffer is reused for every take (no allocation per message).
    """

    def __init__(self) -> None:
        self._buffer = _Uint8Array()
        allocator = _rcutils.rcutils_get_default_allocator()
        if _rcutils.rcutils_uint8_array_init(
            ctypes.byref(self._buffer), INITIAL_CAPACITY, ctypes.byref(allocator)
        ):
            raise TakeError("rcutils_uint8_array_init failed")
        self._info = _MessageInfo()
        # the GID bytes read through a view: 0.05 us a message against bytes(array)'s 0.3 us
        self._gid = memoryview(self._info.publisher_gid.data)

    def take(self, handle: Any, msg_type: Any) -> tuple[Any, bytes] | None:
        taken = self.take_serialized(handle)
        if taken is None:
            return None
        return deserialize_message(taken[0], msg_type), taken[1]

    def _take(self, handle: Any) -> bytes | None:
        """The next message's CDR bytes (its info in self._info), or None when nothing is there."""
        with handle:
            ret = _rcl.rcl_take_serialized_message(
                ctypes.c_void_p(handle.pointer), ctypes.byref(self._buffer), ctypes.byref(self._info), None
            )
        if ret == RCL_RET_SUBSCRIPTION_TAKE_FAILED:
            return None
        if ret != RCL_RET_OK:
            raise TakeError(f"rcl_take_serialized_message returned {ret}")
        return ctypes.string_at(self._buffer.buffer, self._buffer.buffer_length)

    def take_serialized(self, handle: Any) -> tuple[bytes, bytes] | None:
        """(CDR bytes, publisher GID bytes) or None: for a caller that judges the publisher first."""
        data = self._take(handle)
        return None if data is None else (data, bytes(self._info.publisher_gid.data))

    def take_stamped(self, handle: Any) -> tuple[int, bytes] | None:
        """(reception time in ns on the system clock, CDR bytes) or None when nothing is there."""
        data = self._take(handle)
        return None if data is None else (int(self._info.received_timestamp), data)

    def take_stamped_gid(self, handle: Any) -> tuple[int, bytes, bytes] | None:
        """(reception ns on the system clock, CDR bytes, publisher GID bytes) or None."""
        data = self._take(handle)
        return None if data is None else (int(self._info.received_timestamp), data, self._gid.tobytes())

    def close(self) -> None:
        if self._buffer.buffer_capacity:
            _rcutils.rcutils_uint8_array_fini(ctypes.byref(self._buffer))
