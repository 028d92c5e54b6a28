"""The simulator node's realtime pacer (SimulatorNode._pace) anchors its schedule on the pacer
timer's phase (walker_sim.pacing), driven here over a replayed timer and clock: no ROS graph."""

from __future__ import annotations

import threading
from types import SimpleNamespace
from typing import Any

import pytest

from walker_sim.nodes import simulator_node
from walker_sim.nodes.simulator_node import SimulatorNode
from walker_sim.pacing import TickSchedule

P = 0.002  # 500 Hz
T0 = 100.0


class _Clock:
    def __init__(self) -> None:
        self.now = T0

    def __call__(self) -> float:
        return self.now


class _Timer:
    """rcl's periodic timer as the pacer sees it: calls due at T0 + n P."""

    def __init__(self, clock: _Clock) -> None:
        self.clock = clock

    def time_until_next_call(self) -> int:
        n = int((self.clock.now - T0) / P) + 1
        return round((T0 + n * P - self.clock.now) * 1e9)


class _Node:
    """What _pace uses of a SimulatorNode."""

    _pace = SimulatorNode._pace
    _pacer_phase = SimulatorNode._pacer_phase

    def __init__(self, clock: _Clock) -> None:
        self.lock = threading.RLock()
        self.started, self.halted, self._anchor_pending = True, False, True
        self.schedule = TickSchedule(P, 50)
        self.k = 0
        self.stats = {"overruns": 0, "late_ticks": 0}
        self.late: list[float] = []
        self.lateness = SimpleNamespace(add=self.late.append)
        self.period_s = P
        self._pacer = _Timer(clock)

    def _realtime_command(self) -> tuple[float, float]:
        return (0.0, 0.0)

    def _tick(self, u: Any) -> None:
        self.k += 1


def test_a_first_pacer_call_that_ran_late_does_not_make_every_tick_late(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    clock = _Clock()
    monkeypatch.setattr(simulator_node, "time", SimpleNamespace(perf_counter=clock))
    node = _Node(clock)
    for n in range(1000):  # the first call 0.5 ms late, the others 50 us
        clock.now = T0 + n * P + (0.0005 if n == 0 else 0.00005)
        node._pace()
    assert node.k == 999
    # Anchored on the first call's own time, each tick ran a call late: 998 late ticks of 1.55 ms.
    assert node.stats["late_ticks"] == 0 and node.stats["overruns"] == 0
    assert max(node.late) == pytest.approx(0.00005, abs=1e-6)
