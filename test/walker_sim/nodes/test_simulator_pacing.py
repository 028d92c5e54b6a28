"""The simulator node's realtime pacer (SimulatorNode._pace) anchors its schedule on the pacer
timer's phase (walker_sim.pacing), and its watchdog does not blame the controller for a stall of
the simulator itself (SimulatorNode._note_alive); driven here over a replayed timer and clock: no
ROS graph."""

from __future__ import annotations

import threading
from types import SimpleNamespace
from typing import Any

import pytest

from walker_sim.nodes import simulator_node
from walker_sim.nodes.simulator_node import SimulatorNode
from walker_sim.pacing import StallWatch, TickSchedule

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
    _note_alive = SimulatorNode._note_alive

    def __init__(self, clock: _Clock, command_timeout: float = 0.5) -> None:
        self.lock = threading.RLock()
        self.started, self.halted, self._anchor_pending = True, False, True
        self.schedule = TickSchedule(P, 50)
        self.k = 0
        self.stats = {"overruns": 0, "late_ticks": 0, "stalls": 0}
        self.cfg = SimpleNamespace(command_timeout=command_timeout)
        self.warnings: list[str] = []
        self.log = SimpleNamespace(warning=self.warnings.append)
        self._start_wall = clock.now
        self.stall = StallWatch()
        self.stall.alive = clock.now
        self.late: list[float] = []
        self.lateness = SimpleNamespace(add=self.late.append)
        self.period_s = P
        self._pacer = _Timer(clock)

    def _realtime_command(self) -> tuple[float, float]:
        return (0.0, 0.0)

    def _tick(self, u: Any) -> None:
        self.k += 1


def _replayed_clock(monkeypatch: pytest.MonkeyPatch) -> _Clock:
    """A clock the test moves by hand, standing in for the node's time.perf_counter."""
    clock = _Clock()
    monkeypatch.setattr(simulator_node, "time", SimpleNamespace(perf_counter=clock))
    return clock


def test_a_first_pacer_call_that_ran_late_does_not_make_every_tick_late(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    clock = _replayed_clock(monkeypatch)
    node = _Node(clock)
    for n in range(1000):  # the first call 0.5 ms late, the others 50 us
        clock.now = T0 + n * P + (0.0005 if n == 0 else 0.00005)
        node._pace()
    assert node.k == 999
    # Anchored on the first call's own time, each tick ran a call late: 998 late ticks of 1.55 ms.
    assert node.stats["late_ticks"] == 0 and node.stats["overruns"] == 0
    assert max(node.late) == pytest.approx(0.00005, abs=1e-6)


class _Controlled(_Node):
    """The pacer with the real watchdog (_realtime_command) over one controller source."""

    _realtime_command = SimulatorNode._realtime_command

    def __init__(self, clock: _Clock) -> None:
        super().__init__(clock)
        self.active = SimpleNamespace(name="uvpdw_controller", rx_wall=clock.now, u=(0.0, 0.5), last_tick=0)
        self.watchdog_active = False
        self.clock = clock
        self.fired: list[float] = []  # the clock at each watchdog
        self.applied: list[tuple[float, float]] = []
        self.stats.update(held_ticks=0, held_ticks_2=0)

    def _watchdog_fire(self, src: Any) -> None:
        self.watchdog_active = True
        self.fired.append(self.clock.now)

    def _tick(self, u: Any) -> None:
        self.applied.append(u)
        self.k += 1


def test_a_stall_of_the_simulator_itself_is_counted_and_does_not_fire_the_watchdog(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    clock = _replayed_clock(monkeypatch)
    node = _Controlled(clock)
    n = 0

    def run(calls: int, answering: bool) -> None:
        nonlocal n
        for _ in range(calls):
            n += 1
            clock.now = T0 + n * P
            node._pace()
            if answering:  # the controller answers each state at once
                node.active.rx_wall, node.active.last_tick = clock.now, node.k

    run(100, answering=True)
    # The simulator stopped (SIGSTOP) for 1.5 s, three command_timeouts: its first call after it
    # sees no command since before the stop, as the controller's answers wait unread in its queue.
    n += 750
    run(1, answering=False)
    assert node.fired == [], "the watchdog blamed the controller for the simulator's own stall"
    assert node.stats["stalls"] == 1 and node.stats["overruns"] == 1
    assert node.warnings and "did not run for 1.502 s" in node.warnings[0], node.warnings
    assert node.applied[-1] == (0.0, 0.5)  # the held command, not zero torque
    run(50, answering=True)  # its queue read: the controller answers on
    assert node.fired == [] and node.stats["stalls"] == 1
    # A controller that really stops answering still trips it, command_timeout after its last answer.
    silent_from = clock.now
    run(400, answering=False)
    assert len(node.fired) == 1 and node.stats["stalls"] == 1
    assert node.applied[-1] == (0.0, 0.0)
    assert 0.5 < node.fired[0] - silent_from < 0.5 + 2 * P
    # A stall while the watchdog holds zero torque does not bring the dead controller's last
    # command back: zero torque until it answers again.
    n += 750
    run(100, answering=False)
    assert node.stats["stalls"] == 2 and len(node.fired) == 1
    assert node.applied[-100:] == [(0.0, 0.0)] * 100


def test_ticks_later_than_half_a_period_are_counted_late_with_their_lateness(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """_pace counts tick k -> k+1 late when it runs more than half a period after its deadline
    (schedule.deadline(k), T0 + (k + 1) P here) and adds every tick's lateness, max(0, now -
    deadline), to node.lateness: on the replayed clock both are exact."""
    clock = _replayed_clock(monkeypatch)
    node = _Node(clock)
    n = 0

    def call(late: float, skip: int = 0) -> None:
        """The pacer's call n (after `skip` calls that did not run), `late` s after its time."""
        nonlocal n
        n += 1 + skip
        clock.now = T0 + n * P + late
        node._pace()

    clock.now = T0 + 0.00005
    node._pace()  # anchors on the timer's phase T0; no tick due yet
    for _ in range(100):
        call(0.00005)  # on time: one tick a call, 50 us late
    for _ in range(10):
        call(0.45 * P)  # 0.9 ms late: under half a period, not a late tick
    for _ in range(10):
        call(0.55 * P)  # 1.1 ms late: over half a period, a late tick each
    for _ in range(5):
        # A call that did not run: the next one runs two ticks, the first a period + 50 us late.
        call(0.00005, skip=1)
    assert node.k == 100 + 10 + 10 + 5 * 2 and node.stats["overruns"] == 0
    assert node.stats["late_ticks"] == 10 + 5
    expected = [0.00005] * 100 + [0.45 * P] * 10 + [0.55 * P] * 10 + [P + 0.00005, 0.00005] * 5
    assert node.late == pytest.approx(expected, abs=1e-9)


def test_realtime_counts_the_ticks_run_on_an_older_command_exactly(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """held_ticks (SimulatorNode._realtime_command): a tick from state k run while the active
    controller's latest answer is to a state before k (src.last_tick < k); held_ticks_2: of those,
    the ones whose latest answer is two or more states old (src.last_tick < k - 1). Here the
    controller answers state k (last_tick = k) right after the call that published it, or not."""
    clock = _replayed_clock(monkeypatch)
    node = _Controlled(clock)
    n = 0

    def run(ticks: int, answers: Any, skip: int = 0) -> None:
        """`ticks` pacer calls, each `skip` calls after the last; the controller answers the state
        each call leaves when answers(k) (k counted from this run's first state, answered)."""
        nonlocal n
        first = node.k
        assert node.active.last_tick == first
        for _ in range(ticks):
            n += 1 + skip
            clock.now = T0 + n * P + 0.00005
            node._pace()
            if answers(node.k - first):
                node.active.rx_wall, node.active.last_tick = clock.now, node.k

    clock.now = T0 + 0.00005
    node._pace()  # anchors; no tick due yet
    run(100, lambda k: k % 2 == 0)
    # Only the even states answered: the 50 ticks from states 1, 3, ..., 99 run on the answer
    # to the state before (one tick old), none on an older one.
    assert node.k == 100
    assert node.stats["held_ticks"] == 50 and node.stats["held_ticks_2"] == 0
    run(99, lambda k: k % 3 == 0)
    # Two answers skipped in a row, 33 times: from 3m + 1 on the answer to 3m (held), from
    # 3m + 2 on it too (held, two states old: held_2); from 3m on its own answer.
    assert node.k == 199
    assert node.stats["held_ticks"] == 50 + 66 and node.stats["held_ticks_2"] == 33
    run(10, lambda k: True, skip=1)
    # Every state answered, but each call runs two ticks (the call before it did not run): the
    # second, from a state published in the same call, runs on the answer to the one before.
    assert node.k == 219
    assert node.stats["held_ticks"] == 50 + 66 + 10 and node.stats["held_ticks_2"] == 33
    assert node.fired == [] and node.stats["overruns"] == 0 and node.stats["late_ticks"] == 10
