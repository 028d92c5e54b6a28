"""Steps that a disturbance acted on, and how many steps the walker took to recover.

The simulator's ``heel_strike`` events say what happened in the step they end: ``pushes`` (the
push events during it) and ``ground_step`` (h at this heel strike). A step so marked is
*disturbed*; ``recovered_after`` counts the steps from it until the step speed is back within 1 %
of its mean over the steps before, three steps in a row (0: the disturbed step itself starts such a
run; None: not within the record). "The steps before" start where the walker recovered from the
previous disturbance (or just after it, if it never did), so one recovery does not bias the next.
Pure: the analysis node, ``walker analyze`` and ``walker bringup`` share it.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from walker_sim.payloads import finite_number, json_object

RECOVERY_TOLERANCE = 0.01  # relative, on the step speed
RECOVERY_RUN = 3  # steps in a row
MATCH_TOLERANCE = 1e-6  # s: a step's end and its heel strike event


def disturbance_label(event: dict[str, Any]) -> str:
    """'push +2,+0 N s', 'step down 0.01 m', both ('; '), or '' for an undisturbed step."""
    parts = []
    pushes = event.get("pushes")
    if isinstance(pushes, list):
        for p in pushes:
            imp = p.get("impulse") if isinstance(p, dict) else None
            if isinstance(imp, list) and len(imp) == 2 and all(isinstance(v, int | float) for v in imp):
                parts.append(f"push {imp[0]:+g},{imp[1]:+g} N s")
    h = event.get("ground_step")
    if isinstance(h, int | float) and not isinstance(h, bool) and math.isfinite(h) and h != 0.0:
        parts.append(f"step {'down' if h > 0 else 'up'} {abs(h):g} m")
    return "; ".join(parts)


def parse_disturbance(text: str) -> tuple[float, str] | None:
    """(heel-strike time, label) of a disturbed step's heel_strike JSON, else None."""
    data = json_object(text)
    t = finite_number(data.get("time")) if data is not None else None
    if data is None or t is None:
        return None
    label = disturbance_label(data)
    return (t, label) if label else None


def recovered_after(
    speeds: Sequence[float | None], disturbed: int, baseline_from: int = 0, tol: float = RECOVERY_TOLERANCE
) -> int | None:
    """Steps from ``speeds[disturbed]`` to the first of RECOVERY_RUN in a row within ``tol`` of
    the mean of speeds[baseline_from:disturbed]; None without a baseline or a recovery."""
    before = [s for s in speeds[baseline_from:disturbed] if s is not None and math.isfinite(s)]
    if not before:
        return None
    mean = sum(before) / len(before)

    def ok(s: float | None) -> bool:
        return s is not None and math.isfinite(s) and abs(s - mean) <= tol * abs(mean)

    for j in range(len(speeds) - disturbed - RECOVERY_RUN + 1):
        if all(ok(speeds[disturbed + j + r]) for r in range(RECOVERY_RUN)):
            return j
    return None


def label_for(t_end: float, disturbances: Sequence[tuple[float, str]]) -> str:
    return next((lab for t, lab in disturbances if abs(t - t_end) <= MATCH_TOLERANCE), "")


def annotate(
    records: list[dict[str, Any]], disturbances: Sequence[tuple[float, str]]
) -> list[dict[str, Any]]:
    """Adds ``disturbance`` (label or '') and ``recovered_after`` (on disturbed steps) to step
    records with ``t_start``, ``period`` and ``speed``; returns them."""
    speeds: list[float | None] = []
    for rec in records:
        s = rec.get("speed")
        speeds.append(float(s) if isinstance(s, int | float) and not isinstance(s, bool) else None)
    marked = []
    for i, rec in enumerate(records):
        try:
            t_end = float(rec["t_start"]) + float(rec["period"])
        except (KeyError, TypeError, ValueError):
            rec["disturbance"] = ""
            continue
        rec["disturbance"] = label_for(t_end, disturbances)
        if rec["disturbance"]:
            marked.append(i)
    start = 0
    for i in marked:
        j = recovered_after(speeds, i, start)
        records[i]["recovered_after"] = j
        start = i + j if j is not None else i + 1
    return records


@dataclass
class RecoveryTracker:
    """Online: fed the steps as they complete, reports each disturbed step's recovery once known.

    Bounded: with no recovery pending only the last ``window`` speeds are kept (the baseline)."""

    window: int = 100
    speeds: list[float | None] = field(default_factory=list)
    offset: int = 0  # absolute step index of speeds[0]
    pending: list[tuple[int, int, str]] = field(default_factory=list)  # (step, baseline start, label)
    baseline_from: int = 0  # absolute index where the next disturbed step's baseline starts
    fed: int = 0  # steps fed so far

    def add_step(self, speed: float | None, label: str) -> list[dict[str, Any]]:
        """The next step's speed and disturbance label -> the recoveries it concludes."""
        i = self.fed
        self.fed += 1
        self.speeds.append(speed)
        if label:
            # a previous disturbance still unrecovered: the baseline starts after it (as annotate)
            if self.pending:
                self.baseline_from = self.pending[-1][0] + 1
            self.pending.append((i, max(self.baseline_from, self.offset), label))
        done = []
        for item in list(self.pending):
            step, start, lab = item
            j = recovered_after(self.speeds, step - self.offset, start - self.offset)
            if j is not None:
                done.append({"disturbed_step": step, "disturbance": lab, "recovered_after": j})
                self.pending.remove(item)
                self.baseline_from = max(self.baseline_from, step + j)
        if not self.pending and len(self.speeds) > self.window:
            drop = len(self.speeds) - self.window
            del self.speeds[:drop]
            self.offset += drop
        return done


@dataclass
class LiveLabels:
    """Online: the disturbance labels of the heel_strike events and the recoveries they conclude,
    added to the analysis node's step records (the labels and recovered_after of :func:`annotate`).
    Steps are fed to the recovery tracker one step late, when their heel_strike event has surely
    arrived. Bounded: the latest 64 labels."""

    marks: deque[tuple[float, str]] = field(default_factory=lambda: deque(maxlen=64))  # (t_end, label)
    unfed: list[tuple[float, float | None]] = field(default_factory=list)  # (t_end, speed) not yet fed
    recovery: RecoveryTracker = field(default_factory=RecoveryTracker)

    def label(self, record: dict[str, Any], t_end: float) -> dict[str, Any]:
        """``record`` (of the step ending at ``t_end``) with its disturbance label and the
        recoveries that the previous step concluded (``recovered``), when there are any;
        undisturbed steps keep the plain record (online == offline analysis)."""
        label = label_for(t_end, self.marks)
        if label:
            record["disturbance"] = label
        recovered = []
        for prev_end, speed in self.unfed:
            recovered += self.recovery.add_step(speed, label_for(prev_end, self.marks))
        if recovered:
            record["recovered"] = recovered
        self.unfed = [(t_end, record.get("speed"))]
        return record

    def forget_times(self) -> None:
        """A new run whose sim time starts again: the labels kept are of another run's times."""
        self.marks.clear()
        self.unfed = []
