"""Raw subscriptions that a node takes from in batches, not one executor wake-up per message.

The recorder takes ~3,000 messages a second from the lockstep stack; rclpy's EventsExecutor
wakes its thread and crosses into Python once per message (about 35 us of that thread's CPU per
message here, of which the callback is 9 us). DDS stores and acknowledges a reliable sample on
arrival, so a subscriber that only has to keep everything need not wake for each one: these
subscriptions are real rcl subscriptions of the node (in the graph, remappable) that the executor
does not know; :meth:`BatchedTakes.take_all` takes every message waiting on all of them through
``rcl_take_serialized_message`` (walker_sim.nodes.take_with_gid) and returns them in the order
DDS received them (its reception timestamps), as a per-message executor would have delivered them.
"""

from __future__ import annotations

from typing import Any

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.type_support import check_is_valid_msg_type

from walker_sim.nodes.take_with_gid import GidTaker

# Messages taken from one subscription per take_all (a flood cannot starve the rest): Fast DDS's
# default max_samples of a KEEP_ALL reader, so one call empties a full history. A history left
# full refuses samples; taking one message per message handed out (to keep a backlog out of
# Python memory) lost ticks by the tens of thousands once the recorder fell behind (README, Memory).
MAX_PER_TOPIC = 5000


class BatchedTakes:
    """``add(topic, type, qos)``, ``take_all() -> [(topic, data)]``, ``remove(topic)``, ``close()``."""

    def __init__(self, node: Node) -> None:
        self._node = node
        self._subs: dict[str, Any] = {}
        self._taker = GidTaker()

    def __len__(self) -> int:
        return len(self._subs)

    def __contains__(self, topic: object) -> bool:
        return topic in self._subs

    def add(self, topic: str, msg_type: Any, qos: QoSProfile) -> None:
        check_is_valid_msg_type(msg_type)  # type: ignore[no-untyped-call]
        with self._node.handle:
            self._subs[topic] = _rclpy.Subscription(
                self._node.handle,
                msg_type,
                topic,
                qos.get_c_qos_profile(),  # type: ignore[no-untyped-call]
            )

    def remove(self, topic: str) -> None:
        handle = self._subs.pop(topic, None)
        if handle is not None:
            handle.destroy_when_not_in_use()

    def take_all(self) -> list[tuple[str, bytes]]:
        """Every message waiting, oldest reception first."""
        taken: list[tuple[int, int, str, bytes]] = []
        take = self._taker.take_stamped
        for topic, handle in self._subs.items():
            for _ in range(MAX_PER_TOPIC):
                got = take(handle)
                if got is None:
                    break
                taken.append((got[0], len(taken), topic, got[1]))
        if len(taken) > 1:
            taken.sort()
        return [(topic, data) for _, _, topic, data in taken]

    def close(self) -> None:
        for topic in list(self._subs):
            self.remove(topic)
        self._taker.close()
