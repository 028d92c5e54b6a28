"""The simulator's command inputs (and a controller's simulator inputs): raw subscriptions on their
own wait set and thread.

Why not ordinary subscriptions on the node's executor:

* rclpy's EventsExecutor (the node's executor: one node, no wait-set rebuild per wake-up) does not
  deliver a message's MessageInfo, so a callback could not tell which publisher sent a command;
  the simulator must apply only commands from the selected controller's own publisher (GID);
* the tick is driven by the command that answers it: a wait set of just these subscriptions and
  one guard condition is the shortest path from a command to the next tick (rclpy's default
  executor rebuilds its wait set from every entity of the node at each wake-up).

The subscriptions are real rcl subscriptions of the simulator node (they appear in the graph and
obey remapping); the executor does not know them. Callbacks run in this port's thread under the
node's lock (``walker_sim.ros_runtime.locked``). They get the CDR bytes, not a message: the
simulator judges the publisher (GID) first and reads the command at fixed offsets
(``walker_sim.ros_contract.parse_command``), deserializing only commands of another shape.

A controller node takes the simulator's joint_states and model_description the same way, to judge
their publisher too (rclpy's EventsExecutor hands a Waitable such as GidSubscription only part of
a burst): on its own port, or, composed with the simulator (walker_control.nodes.container), on
the simulator's.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.type_support import check_is_valid_msg_type

from walker_sim.nodes.take_with_gid import GidTaker

WAIT_TIMEOUT_NS = 100_000_000  # the thread notices a stop request within 0.1 s
POLL_PERIOD_NS = 2_000_000  # while a poll is requested (walker_sim.nodes.ack_gate): every 2 ms

# callback(CDR bytes of the message, publisher GID as bytes)
CommandCallback = Callable[[bytes, bytes], None]


@dataclass
class _Port:
    handle: Any
    msg_type: Any
    callback: CommandCallback


class CommandPort:
    """Raw subscriptions served by one thread: ``add(topic, type, qos, callback)``, ``start()``,
    ``close()``. ``callback(data, gid)`` gets the serialized message and its publisher's GID."""

    def __init__(self, node: Node, name: str = "simulator-commands") -> None:
        self._node = node
        self._name = name  # the thread's
        self._ports: list[_Port] = []
        self._retired: list[Any] = []  # removed handles, destroyed by the thread (or close())
        self._changed = True
        self._lock = threading.Lock()
        self._wake = _rclpy.GuardCondition(node.context.handle)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._poll: Callable[[], None] | None = None
        self.error: BaseException | None = None  # what ended the thread, if anything did

    def add(
        self, topic: str, msg_type: Any, qos: QoSProfile, callback: CommandCallback, owner: Node | None = None
    ) -> Any:
        """Subscribe ``topic`` as node ``owner`` (default the port's node; relative names resolve
        against the owner's namespace). In one process (walker_control.nodes.container) a
        controller's joint_states subscription is served here too: one thread runs the tick, the
        law and the next tick, with no thread wake-up in between."""
        check_is_valid_msg_type(msg_type)  # type: ignore[no-untyped-call]
        node = self._node if owner is None else owner
        with node.handle:
            handle = _rclpy.Subscription(node.handle, msg_type, topic, qos.get_c_qos_profile())  # type: ignore[no-untyped-call]
        with self._lock:
            self._ports.append(_Port(handle, msg_type, callback))
            self._changed = True
        self._wake.trigger_guard_condition()
        return handle

    def remove(self, handle: Any) -> None:
        """Stop serving the subscription ``add`` returned; it is destroyed once the thread no longer
        waits on it (a wait set holds raw pointers: destroyed under a running wait, it would crash)."""
        with self._lock:
            kept = [p for p in self._ports if p.handle is not handle]
            if len(kept) == len(self._ports):
                return
            self._ports = kept
            self._retired.append(handle)
            self._changed = True
            if self._thread is None or not self._thread.is_alive():
                self._destroy_retired()
        self._wake.trigger_guard_condition()

    def _destroy_retired(self) -> None:
        for handle in self._retired:
            handle.destroy_when_not_in_use()
        self._retired.clear()

    def poll(self, callback: Callable[[], None] | None) -> None:
        """Call ``callback`` in this port's thread every POLL_PERIOD_NS (and after each message)
        until ``poll(None)``; asking again with the same callback changes nothing. The lockstep
        acknowledgement wait polls here rather than on a timer that this thread would create and
        destroy while the EventsExecutor spins the node in another (rclpy's nodes are not
        thread-safe for that). That timer was not what hung lockstep runs at an acknowledgement
        point (Fast DDS's shared-memory transport after a frozen subscriber resumed: ack_gate.py)."""
        self._poll = callback
        if threading.current_thread() is not self._thread:
            self._wake.trigger_guard_condition()  # the wait picks up the short timeout now

    def publisher_count(self, handle: Any) -> int:
        return int(handle.get_publisher_count())

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name=self._name, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        context = self._node.context
        taker = GidTaker()
        wait_set: Any = None
        ports: list[_Port] = []
        try:
            while not self._stop.is_set() and context.ok():
                with self._lock:
                    if self._changed or wait_set is None:
                        self._destroy_retired()  # no wait of this thread holds them now
                        ports = list(self._ports)
                        wait_set = _rclpy.WaitSet(len(ports), 1, 0, 0, 0, 0, context.handle)
                        self._changed = False
                wait_set.clear_entities()
                for port in ports:
                    wait_set.add_subscription(port.handle)
                wait_set.add_guard_condition(self._wake)
                wait_set.wait(WAIT_TIMEOUT_NS if self._poll is None else POLL_PERIOD_NS)
                ready = wait_set.get_ready_entities("subscription")
                for port in ports:
                    if port.handle.pointer not in ready:
                        continue
                    # Drain: a ready subscription may hold several messages (a flood); each take
                    # is one message and its info.
                    while not self._stop.is_set():
                        taken = taker.take_serialized(port.handle)
                        if taken is None:
                            break
                        port.callback(*taken)
                poll = self._poll
                if poll is not None and not self._stop.is_set():
                    poll()
        except BaseException as exc:  # the node's main loop polls .error
            if context.ok() and not self._stop.is_set():
                self.error = exc
        finally:
            taker.close()

    def close(self) -> None:
        """Stop the thread (within WAIT_TIMEOUT_NS) and release the subscriptions."""
        self._stop.set()
        self._wake.trigger_guard_condition()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        with self._lock:
            for port in self._ports:
                port.handle.destroy_when_not_in_use()
            self._ports.clear()
            self._destroy_retired()
