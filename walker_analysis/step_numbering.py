"""THE step numbering (walker_analysis.steps, "Step numbering"): step k ends with heel strike k,
counting from the start or the last reset, as the simulator's heel_strike events count (their
``"step"``). A node or a bag that begins mid-run (an analysis node restarted, a recorder started
late) takes the simulator's numbers over from those events, so its steps carry the simulator's
numbers; without them it counts from its own first sample. The first step counted is partial:
it begins at the start, the reset or the first sample, not at a heel strike.
"""

from __future__ import annotations


class StepCounter:
    """THE step numbering (module docstring): step k ends with heel strike k since the start or
    the last reset; the first step counted is partial (it begins at the start or the reset, or at
    the first sample of a node or bag that began mid-run, not at a strike)."""

    __slots__ = ("counted", "strikes")

    def __init__(self) -> None:
        self.strikes = 0  # heel strikes since the start or the last reset
        self.counted = 0  # of them, seen here

    def reset(self) -> None:
        self.strikes = self.counted = 0

    def strike(self, number: int | None = None) -> tuple[int, bool]:
        """Count a heel strike: (the number of the step it ends, whether that step is partial).
        ``number``: the simulator's own number of this strike (its heel_strike event's "step"),
        taken over, so that a counter that began mid-run numbers steps as the simulator does."""
        self.strikes = number if number is not None else self.strikes + 1
        self.counted += 1
        return self.strikes, self.counted == 1
