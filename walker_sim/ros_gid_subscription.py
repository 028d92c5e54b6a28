"""A subscription that knows who sent each message, for any rclpy executor: a Waitable.

Part of the ROS layer (with ros_contract.py and ros_runtime.py). rclpy Jazzy (7.1) hands a
subscription callback a MessageInfo without the publisher's GID, although rcl's take fills it in.
:class:`GidSubscription` is a :class:`rclpy.waitable.Waitable` owning an rcl subscription: when
the executor's wait set says it is ready, it takes **every** queued message (up to
:data:`MAX_TAKE_PER_WAKE`) with ``rcl_take_serialized_message``
(:class:`walker_sim.nodes.take_with_gid.GidTaker`) and asks ``accept(gid)`` before anything is
deserialized, so a stranger's message costs a take and a set lookup (a few microseconds) instead
of rclpy's ~150 us per callback. :func:`subscribe_from` is the usual use: hand on only what one
node publishes (walker bringup listens to the simulator's status this way). The simulator's own
command inputs use the same taker on their own wait set (walker_sim/nodes/command_port.py).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from rclpy.type_support import check_is_valid_msg_type
from rclpy.waitable import NumberOfEntities, Waitable

from walker_sim.command_gate import HeldUntilKnown, PublisherGate
from walker_sim.nodes.take_with_gid import RMW_GID_STORAGE_SIZE, GidTaker, TakeError

MAX_TAKE_PER_WAKE = 512  # messages taken per wake-up (then the executor serves the others)
RECHECK_S = 0.05  # subscribe_from: how often the graph is asked about publishers it could not place


class GidSubscription(Waitable):
    """``accept(gid) -> bool`` is asked first; then ``callback(msg, gid)`` for accepted messages.

    ``gid`` is the publisher's endpoint GID as bytes (what ``Node.get_publishers_info_by_topic``
    reports as ``endpoint_gid``). It adds itself to ``node``'s waitables; ``destroy()`` removes it.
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
        with node.handle:
            self.handle = _rclpy.Subscription(node.handle, msg_type, topic, qos.get_c_qos_profile())  # type: ignore[no-untyped-call]
        self.msg_type = msg_type
        self.topic = topic
        self._accept = accept
        self._callback = callback
        self._index: int | None = None
        self._taker = GidTaker()
        self._node = node
        self._destroyed = False
        self.taken = 0  # messages taken
        self.refused = 0  # of them refused by accept() (never deserialized)
        self.held: HeldUntilKnown[Any] | None = None  # subscribe_from's: what waits for the graph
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
        for _ in range(MAX_TAKE_PER_WAKE):
            try:
                taken = self._taker.take_serialized(self.handle)
            except TakeError:  # rcl refused this take: try again at the next wake-up
                break
            if taken is None:
                break
            self.taken += 1
            if not self._accept(taken[1]):
                self.refused += 1
                continue
            out.append(taken)
        return out

    async def execute(self, taken_data: list[tuple[bytes, bytes]]) -> None:
        for data, gid in taken_data:
            try:
                msg = deserialize_message(data, self.msg_type)
            except Exception:  # a CDR payload rclpy cannot read: nothing to hand on
                self.refused += 1
                continue
            self._callback(msg, gid)

    # --- what an rclpy subscription offers too ----------------------------------------------
    def get_publisher_count(self) -> int:
        with self.handle:
            return int(self.handle.get_publisher_count())

    def destroy(self) -> None:
        if self._destroyed:
            return
        self._destroyed = True
        self._node.remove_waitable(self)
        self.handle.destroy_when_not_in_use()
        self._taker.close()


def gid_bytes(endpoint_gid: Any) -> bytes:
    """A graph endpoint GID (a list of ints from get_publishers_info_by_topic) as bytes."""
    return bytes(endpoint_gid)[:RMW_GID_STORAGE_SIZE].ljust(RMW_GID_STORAGE_SIZE, b"\0")


def publisher_endpoints(node: Node, topic: str) -> list[tuple[str, bytes]]:
    """(fully qualified node name, endpoint GID) of every publisher the graph knows on ``topic``."""
    return [
        (f"{i.node_namespace.rstrip('/')}/{i.node_name}", gid_bytes(i.endpoint_gid))
        for i in node.get_publishers_info_by_topic(topic)
    ]


def held_from(node: Node, topic: str, owner: str, lookup_interval: float = 0.02) -> HeldUntilKnown[Any]:
    """What node ``owner`` (fully qualified) publishes on ``topic`` (as ``node`` resolves it), judged
    by publisher GID against ``node``'s graph: a PublisherGate asking the graph at most every
    ``lookup_interval`` s, inside a HeldUntilKnown (walker_sim.command_gate). The one construction
    for every subscriber that takes a topic from one node (subscribe_from, the analysis node's
    batched takes, the controllers' simulator inputs)."""
    resolved = node.resolve_topic_name(topic)
    return HeldUntilKnown(PublisherGate(owner, lambda: publisher_endpoints(node, resolved), lookup_interval))


def subscribe_from(
    node: Node,
    msg_type: Any,
    topic: str,
    qos: QoSProfile,
    owner: str,
    callback: Callable[[Any], None],
    on_refused: Callable[[str], None] | None = None,
) -> GidSubscription:
    """A subscription that hands on only what node ``owner`` (fully qualified) publishes, in order.

    The graph says which node owns each publisher (command_gate.PublisherGate). A message whose
    publisher the graph cannot place yet is held until it can (command_gate.HeldUntilKnown,
    re-asked every RECHECK_S), so a stream that starts before discovery loses nothing;
    ``on_refused`` is told the publishing node of each message not handed on ('' if the graph
    never placed it).
    """
    held = held_from(node, topic, owner)

    def report() -> None:
        for who, count in held.pop_dropped():
            if on_refused is not None:
                for _ in range(count):
                    on_refused(who)

    def accept(gid: bytes) -> bool:
        ok = held.wanted(gid, time.perf_counter())
        report()
        return ok

    def on_message(msg: Any, gid: bytes) -> None:
        for m in held.offer(gid, msg, time.perf_counter()):
            callback(m)
        report()

    def recheck() -> None:
        if len(held):
            for m in held.recheck(time.perf_counter()):
                callback(m)
            report()

    node.create_timer(RECHECK_S, recheck, clock=Clock(clock_type=ClockType.STEADY_TIME))
    sub = GidSubscription(node, msg_type, topic, qos, accept, on_message)
    sub.held = held
    return sub
