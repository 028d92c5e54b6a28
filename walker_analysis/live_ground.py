"""The stepped ground under a live walker, for the analysis node's markers.

The simulator's ``heel_strike`` events carry ``ground_step`` (h at that heel strike, > 0 a step
down: the stance ground drops by h, walker_sim.disturbances) and ``x_offset`` (the new stance
origin). From them this keeps the world z of the stance ground over sim time and the risers,
so that the stick figure, the CoM orbit and the ground line stand on the ground of the run
instead of on z = 0. A riser is drawn halfway between the old and the new stance origin: the
swing foot passed it somewhere there (``walker animate`` places it exactly, from the whole
trajectory, which a live view does not have yet).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

from walker_sim.payloads import finite_number, json_object


@dataclass(frozen=True)
class Riser:
    """At sim time ``time`` [s] the stance ground went from ``z_before`` to ``z_after`` [m]; the
    riser is drawn at world x ``x`` [m]."""

    time: float
    x: float
    z_before: float
    z_after: float


@dataclass
class LiveGround:
    """Risers of the current episode (at most ``max_risers``, the oldest dropped)."""

    max_risers: int = 256
    risers: list[Riser] = field(default_factory=list)
    _times: list[float] = field(default_factory=list)  # risers' times, for z_at's bisection per sample
    _last_x: float = 0.0  # the stance origin before the next heel strike

    def reset(self) -> None:
        """A reset: the walker starts again at x = 0 on the level ground."""
        self.risers.clear()
        self._times.clear()
        self._last_x = 0.0

    def add_strike(self, time: float, x_offset: float, h: float) -> None:
        """Heel strike at ``time`` with the new stance origin ``x_offset`` and ground step ``h``."""
        if not (math.isfinite(time) and math.isfinite(x_offset)):
            return
        if math.isfinite(h) and h != 0.0 and (not self.risers or time > self.risers[-1].time):
            z = self.risers[-1].z_after if self.risers else 0.0
            self.risers.append(Riser(time, 0.5 * (self._last_x + x_offset), z, z - h))
            self._times.append(time)
            drop = max(0, len(self.risers) - self.max_risers)
            del self.risers[:drop], self._times[:drop]
        self._last_x = x_offset

    def z_at(self, time: float) -> float:
        """World z [m] of the stance ground at sim time ``time``."""
        if not self.risers:
            return 0.0
        k = bisect.bisect_right(self._times, time)
        return self.risers[k - 1].z_after if k > 0 else self.risers[0].z_before

    def polyline(self, x_lo: float, x_hi: float, time: float) -> list[tuple[float, float]]:
        """The ground from x_lo to x_hi as the segment pairs of a LINE_LIST: a level piece per
        stance level, a vertical piece per riser (those of heel strikes up to ``time``)."""
        risers = [r for r in self.risers if r.time <= time]
        z = risers[0].z_before if risers else 0.0
        pts: list[tuple[float, float]] = []
        x = x_lo
        for r in risers:
            if r.x <= x_lo:
                z = r.z_after
                continue
            if r.x >= x_hi:
                break
            pts += [(x, z), (r.x, z), (r.x, z), (r.x, r.z_after)]
            x, z = r.x, r.z_after
        pts += [(x, z), (x_hi, z)]
        return pts


def parse_strike_ground(text: str) -> tuple[float, float, float] | None:
    """(time, x_offset, ground_step) of a heel_strike JSON payload, or None when one is missing
    or not a finite number (ground_step may be absent: 0)."""
    data = json_object(text)
    if data is None:
        return None
    t, x, h = (
        finite_number(data.get(k, d)) for k, d in (("time", None), ("x_offset", None), ("ground_step", 0.0))
    )
    return None if t is None or x is None or h is None else (t, x, h)
