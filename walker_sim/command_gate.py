"""Who may command the walker, and how often a refusal is reported. Pure: no rclpy.

:class:`PublisherGate` decides, per message, whether the publisher (by its endpoint GID) belongs to
the controller node whose ``effort_command`` topic it is. The ROS graph says which node owns which
publisher; the gate asks it (``lookup``) only for a GID it has not classified yet, at most once per
``lookup_interval``, so a flood from a stranger costs a set lookup per message, not a graph query.

:class:`HeldUntilKnown` keeps a stream's messages whose publisher the graph cannot place yet, and
hands them on in order once it can (walker bringup's view of the simulator and the analysis node,
the analysis node's view of the simulator: walker_analysis/nodes/batched_takes.py).

:class:`ReportLimiter` counts events per reason and says when one is due for a report: at most one
per ``period`` per reason, the report carrying the count so far (rejected commands, refused swaps).

:class:`Refusals` counts the messages a node refused because they were not from the node it takes
a topic from (by topic and sender, bounded), warns at most once a second per topic and says how
many are new since its last /diagnostics report (the analysis node's and the controllers' inputs,
from the simulator only).

What this protects against and what it does not is in docs/topics.md ("Who may command"): anyone
can name a node after the controller, and nothing here authenticates a participant (SROS 2 does).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from typing import Generic, TypeVar

M = TypeVar("M")

MAX_SENDERS = 64  # (topic, node) pairs counted apart in Refusals (a fuzzer's random names: bounded)
OTHER_SENDERS = "(other nodes)"
UNPLACED = "(a publisher the graph did not place)"
NAME_SHOWN = 60  # characters of a sender's name in a warning (ros_contract.MAX_NAME_SHOWN)

# What rmw's graph cache reports for an endpoint whose node it has not learnt yet.
UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"
UNKNOWN_NAMESPACE = "_NODE_NAMESPACE_UNKNOWN_"


class PublisherGate:
    """``accept(gid, now)``: True iff the graph says publisher ``gid`` is a publisher of ``owner``.

    ``lookup()`` returns (fully qualified node name, endpoint GID) of every publisher on the topic.
    A GID seen on another node is foreign for good (GIDs are never reused); a GID the graph does not
    know yet (or knows without its node) is refused but asked about again at the next message, once
    ``lookup_interval`` has passed. At most ``max_foreign`` foreign GIDs are remembered.
    """

    def __init__(
        self,
        owner: str,
        lookup: Callable[[], Iterable[tuple[str, bytes]]],
        lookup_interval: float = 0.02,
        max_foreign: int = 4096,
    ) -> None:
        self.owner = owner
        self._lookup = lookup
        self.lookup_interval = lookup_interval
        self.max_foreign = max_foreign
        self.owned: set[bytes] = set()
        self.foreign: dict[bytes, str] = {}  # GID -> the node that owns it
        self._looked_up_at = -math.inf
        self.lookups = 0

    def accept(self, gid: bytes, now: float) -> bool:
        if gid in self.owned:
            return True
        if gid in self.foreign:
            return False
        return self.refresh_if_due(now) and gid in self.owned

    def refresh_if_due(self, now: float) -> bool:
        """:meth:`refresh` unless the graph was asked less than ``lookup_interval`` ago; whether it was."""
        if now - self._looked_up_at < self.lookup_interval:
            return False
        self.refresh(now)
        return True

    def refresh(self, now: float) -> None:
        """Ask the graph again: the owner's publishers now (a restarted controller has new GIDs)."""
        self._looked_up_at = now
        self.lookups += 1
        owned: set[bytes] = set()
        for node, gid in self._lookup():
            if node == self.owner:
                owned.add(gid)
            elif UNKNOWN_NODE not in node and UNKNOWN_NAMESPACE not in node:
                if len(self.foreign) >= self.max_foreign:
                    self.foreign.clear()
                self.foreign[gid] = node
        self.owned = owned

    def owner_of(self, gid: bytes) -> str:
        """The node a refused GID belongs to, for a warning ('' if the graph does not know it)."""
        return self.foreign.get(gid, "")


class ReportLimiter:
    """``count(reason, now, n=1)`` -> the running count if a report is due now, else None."""

    def __init__(self, period: float = 1.0) -> None:
        self.period = period
        self.counts: dict[str, int] = {}
        self._reported_at: dict[str, float] = {}

    def count(self, reason: str, now: float, events: int = 1) -> int | None:
        n = self.counts.get(reason, 0) + events
        self.counts[reason] = n
        if now - self._reported_at.get(reason, -math.inf) >= self.period:
            self._reported_at[reason] = now
            return n
        return None


class HeldUntilKnown(Generic[M]):
    """Messages from one node (``gate.owner``), in order, even those that arrive before the graph
    has told this process who their publisher is.

    :class:`PublisherGate` refuses a GID it cannot place yet, which is right for commands (the
    simulator waits for discovery before its first tick) but loses the first records of a stream
    that starts at once: at 6x real time the analysis node's first steps reached ``walker bringup``
    before its graph cache had the analysis node's publisher, and the live table lost them. Here a
    message of an unplaced GID is held (per GID, in arrival order) and handed on once the GID turns
    out to be the owner's, before that GID's newer messages; dropped if it turns out foreign, or
    after ``hold_s`` if the graph never places it. At most ``max_held`` are held in all.

    ``offer(gid, msg, now)`` and ``recheck(now)`` return what to hand on now, in order; ``dropped``
    collects (owning node or '', count) of what was not handed on.
    """

    def __init__(self, gate: PublisherGate, hold_s: float = 5.0, max_held: int = 10_000) -> None:
        self.gate = gate
        self.hold_s = hold_s
        self.max_held = max_held
        self._held: dict[bytes, list[tuple[float, M]]] = {}
        self._n_held = 0
        self.dropped: list[tuple[str, int]] = []

    def __len__(self) -> int:
        return self._n_held

    def wanted(self, gid: bytes, now: float) -> bool:
        """Worth deserializing: the owner's, or not placed yet and there is room to hold it."""
        if self.gate.accept(gid, now):
            return True
        if gid in self.gate.foreign:
            self.dropped.append((self.gate.owner_of(gid), 1))
            return False
        if self._n_held >= self.max_held:
            self.dropped.append(("", 1))
            return False
        return True

    def take(self, gid: bytes, msg: M, now: float, deliver: Callable[[M], None]) -> None:
        """:meth:`wanted` then :meth:`offer` for a message already at hand (raw bytes), each
        message handed on to ``deliver`` in order. The usual case (the owner's, nothing held) is a
        set lookup and one call: no graph query and no list per message on the per-tick path."""
        if gid in self.gate.owned and not self._n_held:
            deliver(msg)
        elif self.wanted(gid, now):
            for m in self.offer(gid, msg, now):
                deliver(m)

    def pop_dropped(self) -> list[tuple[str, int]]:
        """(owning node or '', count) of what was not handed on since the last call."""
        dropped, self.dropped = self.dropped, []
        return dropped

    def offer(self, gid: bytes, msg: M, now: float) -> list[M]:
        if gid in self.gate.owned:
            earlier = self._held.pop(gid, None)
            if earlier is None:
                return [msg]
            self._n_held -= len(earlier)
            return [m for _, m in earlier] + [msg]
        if gid in self.gate.foreign:
            self.dropped.append((self.gate.owner_of(gid), 1))
            return []
        self._held.setdefault(gid, []).append((now, msg))
        self._n_held += 1
        return []

    def recheck(self, now: float) -> list[M]:
        """Ask the graph about the held GIDs again (at most once per the gate's lookup interval)."""
        if not self._held:
            return []
        self.gate.refresh_if_due(now)
        out: list[M] = []
        for gid in list(self._held):
            queue = self._held[gid]
            if gid in self.gate.owned or gid in self.gate.foreign:
                del self._held[gid]
                self._n_held -= len(queue)
                if gid in self.gate.owned:
                    out.extend(m for _, m in queue)
                else:
                    self.dropped.append((self.gate.owner_of(gid), len(queue)))
                continue
            stale = sum(1 for t, _ in queue if now - t > self.hold_s)
            if stale:
                del queue[:stale]
                self._n_held -= stale
                self.dropped.append(("", stale))
                if not queue:
                    del self._held[gid]
        return out


class Refusals:
    """Messages refused because they did not come from ``owner`` (a node's one source of a topic).

    ``add(topic, sender, n, now)`` counts them by (topic, sending node), at most ``max_senders``
    pairs apart and the rest as OTHER_SENDERS ('' is UNPLACED: a publisher the graph never
    placed), and returns the warning to log if one is due (at most once a ``period`` per topic,
    naming the sender, with the topic's count so far). ``fresh()``: how many since its last call
    (a /diagnostics report WARNs while there are); ``values()``: the report's key values.
    """

    def __init__(self, owner: str, period: float = 1.0, max_senders: int = MAX_SENDERS) -> None:
        self.owner = owner
        self.max_senders = max_senders
        self.counts: dict[tuple[str, str], int] = {}  # (topic, sending node) -> refused
        self.total = 0
        self._reported = 0  # total at the last fresh()
        self._warnings = ReportLimiter(period)

    def add(self, topic: str, sender: str, n: int, now: float) -> str | None:
        key = (topic, sender or UNPLACED)
        if key not in self.counts and len(self.counts) >= self.max_senders:
            key = (topic, OTHER_SENDERS)
        self.counts[key] = self.counts.get(key, 0) + n
        self.total += n
        count = self._warnings.count(topic, now, n)
        if count is None:
            return None
        who = key[1] if len(key[1]) <= NAME_SHOWN else f"{key[1][:NAME_SHOWN]}...({len(key[1])} characters)"
        return f"refused {topic} from {who}, not {self.owner} ({count} so far)"

    def fresh(self) -> int:
        fresh, self._reported = self.total - self._reported, self.total
        return fresh

    def values(self) -> dict[str, object]:
        return {
            "refused": self.total,
            "refused_by_sender": {f"{t} from {who}": n for (t, who), n in self.counts.items()},
        }
