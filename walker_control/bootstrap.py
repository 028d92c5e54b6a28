"""A (re)started controller's bootstrap: which state of the simulator's joint_states history it
answers, and when its bootstrap subscription goes.

A controller that (re)starts while a lockstep run waits on it must answer the state already
published: its transient_local subscription gets the simulator's whole history (up to QUEUE_DEPTH
states, oldest first) as one burst. 1,000 states took 40-75 ms here and 36-107 ms beside two CPU
hogs (2026-12-22); an end fixed at 0.15 s after the first message cut a slower burst short, an old
state was answered and the run waited for good. So the newest state is answered once QUIET passed
without a message, again if the burst resumes (the simulator refuses the older answer and keeps
waiting), and the subscription goes once the live one delivers (its states are the newest then)
or after LIFETIME. Pure: the node feeds it times and stamps (walker_control.nodes.controller_node).
"""

from __future__ import annotations

import math
from typing import Generic, TypeVar

QUIET = 0.1  # s without a bootstrap message before its newest state is answered
CHECK = 0.05  # s: how often the node calls Bootstrap.check
LIFETIME = 5.0  # s: how long the bootstrap subscription waits for the simulator's history

Msg = TypeVar("Msg")


class Bootstrap(Generic[Msg]):
    """The bootstrap's newest state and its clock; times are a monotonic clock's, in s."""

    def __init__(self, now: float, lifetime: float = LIFETIME, quiet: float = QUIET) -> None:
        self._until = now + lifetime
        self._quiet = quiet
        self._best: tuple[int, Msg] | None = None
        self._last = -math.inf  # when its last message was handled
        self.live = False  # the live subscription has delivered a state of the simulator's
        self.done = False

    def offer(self, stamp_ns: int, msg: Msg, now: float) -> None:
        """A bootstrap message handled at ``now`` (after its handling: a slow take is no quiet)."""
        if self._best is None or stamp_ns > self._best[0]:
            self._best = (stamp_ns, msg)
        self._last = now

    def check(self, now: float) -> tuple[tuple[int, Msg] | None, bool]:
        """(the newest state to answer now, or None; whether the subscription goes now). Once it
        has gone (``done``), always (None, False)."""
        if self.done:
            return None, False
        expired = now >= self._until
        answer = None
        if self._best is not None and not self.live and (expired or now - self._last >= self._quiet):
            answer, self._best = self._best, None
        if self.live or expired:
            self.done = True
            self._best = None
            return answer, True
        return answer, False
