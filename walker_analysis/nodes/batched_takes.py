"""Raw subscriptions that a node takes from in batches, not one executor wake-up per message.

The recorder takes ~3,000 messages a second from the lockstep stack; rclpy's EventsExecutor
wakes its thread and crosses into Python once per message (about 35 us of that thread's CPU per
message here, of which the callback is 9 us). DDS stores and acknowledges a reliable sample on
arrival, so a subscriber that only has to keep everything need not wake for each one: these
subscriptions are real rcl subscriptions of the node (in the graph, remappable) that the executor
does not know; :meth:`BatchedTakes.take_all` takes every message waiting on all of them through
``rcl_take_serialized_message`` (walker_sim.nodes.take_with_gid) and returns them in the order
DDS received them (its reception timestamps), as a per-message executor would have delivered them.

A topic added with ``owner`` hands on only what that node publishes (walker_sim.command_gate: the
graph says which node owns each publisher GID; a message whose publisher the graph cannot place
yet is held until it can, then handed on in its reception order). What is not handed on is told
to ``on_refused(topic, publishing node or '', count)`` (the node counts it: command_gate.Refusals).
"""

from __future__ import annotations

import heapq
import time
from collections.abc import Callable
from typing import Any

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.type_support import check_is_valid_msg_type

from walker_sim.command_gate import HeldUntilKnown
from walker_sim.nodes.take_with_gid import GidTaker
from walker_sim.ros_gid_subscription import held_from

# Messages taken from one subscription per take_all (a flood cannot starve the rest): Fast DDS's
# default max_samples of a KEEP_ALL reader, so one call empties a full history. A history left
# full refuses samples; taking one message per message handed out (to keep a backlog out of
# Python memory) lost ticks by the tens of thousands once the recorder fell behind (README, Memory).
MAX_PER_TOPIC = 5000
GRAPH_REFRESH = 0.05  # s: shortest interval between two graph look-ups of a gated topic's publishers

Taken = tuple[int, int, str, bytes]  # (reception ns, arrival index, topic, CDR bytes)


def _reception(item: Taken) -> int:
    return item[0]


class BatchedTakes:
    """``add(topic, type, qos)``, ``take_all() -> [(topic, data)]``, ``remove(topic)``, ``close()``."""

    def __init__(self, node: Node, on_refused: Callable[[str, str, int], None] | None = None) -> None:
        self._node = node
        self._subs: dict[str, Any] = {}
        self._gates: dict[str, HeldUntilKnown[Taken]] = {}  # topic -> its owner's messages only
        self._taker = GidTaker()
        self.on_refused = on_refused  # (topic, publishing node or '', count) of each refusal

    def __len__(self) -> int:
        return len(self._subs)

    def __contains__(self, topic: object) -> bool:
        return topic in self._subs

    def add(self, topic: str, msg_type: Any, qos: QoSProfile, owner: str | None = None) -> None:
        """Subscribe ``topic``; with ``owner`` (a fully qualified node name) only its messages count."""
        check_is_valid_msg_type(msg_type)  # type: ignore[no-untyped-call]
        with self._node.handle:
            self._subs[topic] = _rclpy.Subscription(
                self._node.handle,
                msg_type,
                topic,
                qos.get_c_qos_profile(),  # type: ignore[no-untyped-call]
            )
        if owner is not None:
            self._gates[topic] = held_from(self._node, topic, owner, GRAPH_REFRESH)

    def owner(self, topic: str) -> str | None:
        held = self._gates.get(topic)
        return None if held is None else held.gate.owner

    def remove(self, topic: str) -> None:
        self._gates.pop(topic, None)
        handle = self._subs.pop(topic, None)
        if handle is not None:
            handle.destroy_when_not_in_use()

    def take_all(self) -> list[tuple[str, bytes]]:
        """Every message waiting (of a gated topic: its owner's): each topic's in the order DDS
        hands them out (the publisher's), the topics merged by reception time.

        Not one sort by reception time: a sample repaired after a loss (a full UDP socket buffer)
        is received after the later ones it is handed out before, and sorting put it behind them
        (a replay's analysis saw 15 joint states jump back in time and got that step wrong)."""
        lists: list[list[Taken]] = []
        take = self._taker.take_stamped
        for topic, handle in self._subs.items():
            mine: list[Taken] = []
            held = self._gates.get(topic)
            if held is not None:
                self._take_gated(topic, handle, held, mine)
            else:
                for _ in range(MAX_PER_TOPIC):
                    got = take(handle)
                    if got is None:
                        break
                    mine.append((got[0], len(mine), topic, got[1]))
            if mine:
                lists.append(mine)
        if len(lists) == 1:
            return [(topic, data) for _, _, topic, data in lists[0]]
        # heapq.merge keeps each list's order and, among equal times, the earlier topic's first
        return [(topic, data) for _, _, topic, data in heapq.merge(*lists, key=_reception)]

    def _take_gated(self, topic: str, handle: Any, held: HeldUntilKnown[Taken], taken: list[Taken]) -> None:
        take, now, keep = self._taker.take_stamped_gid, time.perf_counter(), taken.append
        for _ in range(MAX_PER_TOPIC):
            got = take(handle)
            if got is None:
                break
            held.take(got[2], (got[0], len(taken), topic, got[1]), now, keep)
        if len(held):
            taken.extend(held.recheck(now))
        if held.dropped:
            for who, n in held.pop_dropped():
                if self.on_refused is not None:
                    self.on_refused(topic, who, n)

    def close(self) -> None:
        for topic in list(self._subs):
            self.remove(topic)
        self._taker.close()
