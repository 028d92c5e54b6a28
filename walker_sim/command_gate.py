"""Who may command the walker, and how often a refusal is reported. Pure: no rclpy.

:class:`PublisherGate` decides, per message, whether the publisher (by its endpoint GID) belongs to
the controller node whose ``effort_command`` topic it is. The ROS graph says which node owns which
publisher; the gate asks it (``lookup``) only for a GID it has not classified yet, at most once per
``lookup_interval``, so a flood from a stranger costs a set lookup per message, not a graph query.

:class:`ReportLimiter` counts events per reason and says when one is due for a report: at most one
per ``period`` per reason, the report carrying the count so far (rejected commands, refused swaps).

What this protects against and what it does not is in docs/topics.md ("Who may command"): anyone
can name a node after the controller, and nothing here authenticates a participant (SROS 2 does).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable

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
        if gid in self.foreign or now - self._looked_up_at < self.lookup_interval:
            return False
        self.refresh(now)
        return gid in self.owned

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
    """``count(reason, now)`` -> the running count if a report is due now, else None."""

    def __init__(self, period: float = 1.0) -> None:
        self.period = period
        self.counts: dict[str, int] = {}
        self._reported_at: dict[str, float] = {}

    def count(self, reason: str, now: float) -> int | None:
        n = self.counts.get(reason, 0) + 1
        self.counts[reason] = n
        if now - self._reported_at.get(reason, -math.inf) >= self.period:
            self._reported_at[reason] = now
            return n
        return None
