"""A fixed-size ring of floats for latency statistics, without per-sample allocation."""

from __future__ import annotations

import array
from collections.abc import Sequence


class Ring:
    """Fixed-size ring of floats (latencies, lateness) without per-sample allocation."""

    def __init__(self, size: int = 8192) -> None:
        self.data = array.array("d", bytes(8 * size))
        self.size = size
        self.n = 0

    def add(self, v: float) -> None:
        self.data[self.n % self.size] = v
        self.n += 1

    def percentiles(self, qs: Sequence[float]) -> list[float] | None:
        count = min(self.n, self.size)
        if count == 0:
            return None
        vals = sorted(self.data[:count])
        return [vals[min(count - 1, int(q * count))] for q in qs]

    def clear(self) -> None:
        self.n = 0
