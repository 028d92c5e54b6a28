"""Holes in the tick grid of per-tick topics, from the messages' own stamps (no deserialization).

The simulator publishes joint_states, com_pose, /clock and the controllers their effort_command
once per tick, stamped with the simulated time ``k * dt`` (``dt = 1 / rate``); the analysis node
stamps its outputs the same way. A message lost on the way leaves a hole in that grid: two
consecutive stamps ``n * dt`` apart (``n > 1``) mean ``n - 1`` missing ticks.

Cheap stamps: a ROS 2 message whose first field is a ``std_msgs/Header`` (JointState,
PoseStamped, Vector3Stamped, ...) or a ``builtin_interfaces/Time`` (rosgraph_msgs/Clock) starts,
after the 4-byte CDR encapsulation header, with ``int32 sec`` and ``uint32 nanosec``: bytes 4..12.

Which topics are per-tick: the first :data:`PROBE` steps between positive stamp differences are
looked at; their median must be ``1 / rate`` (within :data:`STEP_TOLERANCE`) for a rate the bag
announces (the latched ``model_description`` JSON's ``rate``), or, when no rate is known, at
least 3/4 of them must equal the median (a regular grid, its step inferred). The recorder
(streaming, :class:`TickCounter`) and ``walker bag info`` (arrays, :func:`count_missing`) apply
the same rule, so they report the same counts of holes between stamps. Holes after the last received
message cannot be seen.

Ticks lost before the first received message (the recorder's side only, :class:`TickCounter`):
the simulator's run starts at tick 0 (stamp 0: tick ``k`` is stamped ``k / rate``), and it says
so on its ``status`` topic: ``stats`` events with ``"started": false`` while it waits for its
peers, then a ``started`` event at the first tick (:func:`run_start`). A recorder that took one of
those events was there before the run started; a per-tick topic it was already recording then
(subscribed: its publisher existed) whose first recorded stamp is tick ``k`` after the start has
lost the ticks in between, and they are counted as missing ("... before its first recorded tick
k"). Otherwise the recorder cannot tell a loss from a late start (a recorder started on a running
simulator, or a topic whose publisher appeared mid-run, e.g. a controller started later): a first
recorded tick ``k > 0`` is then reported as "started at tick k", not as missing. Only topics on
the grid of a known rate (a model_description's or the ``started`` event's) have tick numbers.
``walker bag info`` counts the holes between stamps only.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from walker_sim import payloads

NS_PER_S = 1_000_000_000
PROBE = 16  # stamp differences looked at to decide whether a topic is per-tick
STEP_TOLERANCE = 0.01  # relative
REGULAR_SHARE = 0.75
CDR_LITTLE_ENDIAN = (0x00, 0x01)  # encapsulation: CDR_LE
_STAMP = struct.Struct("<iI")
_STAMPED_FIRST_FIELDS = frozenset(
    {
        "Header",
        "std_msgs/Header",
        "std_msgs/msg/Header",
        "builtin_interfaces/Time",
        "builtin_interfaces/msg/Time",
        "time",
    }
)
# Types known to start with a header or a time, for bags whose schemas are empty.
KNOWN_STAMPED_TYPES = frozenset(
    {
        "sensor_msgs/msg/JointState",
        "geometry_msgs/msg/PoseStamped",
        "geometry_msgs/msg/Vector3Stamped",
        "geometry_msgs/msg/TwistStamped",
        "geometry_msgs/msg/WrenchStamped",
        "geometry_msgs/msg/PointStamped",
        "rosgraph_msgs/msg/Clock",
    }
)


def is_stamped(type_name: str, definition: str = "") -> bool:
    """Whether messages of ``type_name`` (with .msg ``definition``, if known) start with a stamp."""
    for line in definition.splitlines():
        text = line.split("#", 1)[0].strip()
        if not text:
            continue
        if text.startswith("="):
            break
        return text.split()[0] in _STAMPED_FIRST_FIELDS
    return type_name in KNOWN_STAMPED_TYPES


def stamp_ns(data: bytes | memoryview) -> int | None:
    """The stamp (ns) a stamped message starts with, or None (too short, not little-endian CDR)."""
    if len(data) < 12 or (data[0], data[1]) != CDR_LITTLE_ENDIAN:
        return None
    sec, nanosec = _STAMP.unpack_from(data, 4)
    return int(sec) * NS_PER_S + int(nanosec)


def json_object(data: bytes | memoryview) -> dict[str, Any] | None:
    """The JSON object a serialized std_msgs/String holds, or None (not CDR_LE, not a JSON object)."""
    if len(data) < 8 or (data[0], data[1]) != CDR_LITTLE_ENDIAN:
        return None
    (length,) = struct.unpack_from("<I", data, 4)
    try:
        text = bytes(data[8 : 8 + length]).rstrip(b"\x00").decode("utf-8")
    except UnicodeDecodeError:
        return None
    # walker_sim.payloads: also RecursionError, which json raises on deep nesting (anyone may
    # publish on status or model_description; the recorder must not die of it)
    return payloads.json_object(text)


def rate_from_description(data: bytes | memoryview) -> float | None:
    """``rate`` [Hz] of a serialized std_msgs/String holding the model_description JSON, or None."""
    description = json_object(data)
    return None if description is None else valid_rate(description.get("rate"))


def valid_rate(rate: Any) -> float | None:
    """A model_description's ``rate`` [Hz] as a float, or None unless it is a number in (0, 1e9)."""
    if isinstance(rate, bool) or not isinstance(rate, int | float) or not 0.0 < float(rate) < 1e9:
        return None
    return float(rate)


def is_model_description(topic: str, type_name: str) -> bool:
    return type_name == "std_msgs/msg/String" and topic.rstrip("/").endswith("model_description")


def is_simulator_status(topic: str, type_name: str) -> bool:
    """The simulator's JSON ``status`` events (walker_sim.ros_contract.TOPIC_STATUS)."""
    return type_name == "std_msgs/msg/String" and topic.rstrip("/").rsplit("/", 1)[-1] == "status"


@dataclass(frozen=True)
class RunStart:
    """Where a simulator's run starts, from one of its ``status`` events (:func:`run_start`)."""

    tick: int  # the run's first tick (0 unless reset before it started)
    started: bool  # the ``started`` event itself (else a ``stats`` event from before the start)
    rate: float | None  # [Hz], from the ``started`` event


def run_start(event: dict[str, Any] | None) -> RunStart | None:
    """The run's start if the status ``event`` was sent at or before it: the ``started`` event, or a
    ``stats`` event with ``"started": false`` (the simulator still waiting for its peers); else None
    (any later event: a recorder taking only those came after the start)."""
    if event is None:
        return None
    tick = event.get("tick")
    if isinstance(tick, bool) or not isinstance(tick, int) or tick < 0:
        return None
    if event.get("event") == "started":
        return RunStart(tick, True, valid_rate(event.get("rate")))
    if event.get("event") == "stats" and event.get("started") is False:
        return RunStart(tick, False, None)
    return None


def grid_step(differences: Sequence[int], rates: Iterable[float]) -> float | None:
    """The tick step (ns) if the first positive stamp ``differences`` follow a tick grid, else None."""
    positive = sorted(d for d in differences if d > 0)
    if len(positive) < PROBE:
        return None
    median = float(positive[len(positive) // 2])
    known = list(rates)
    for rate in known:
        step = NS_PER_S / rate
        if abs(median - step) <= STEP_TOLERANCE * step:
            return step
    if known:
        return None
    regular = sum(1 for d in positive if abs(d - median) <= STEP_TOLERANCE * median)
    return median if regular >= REGULAR_SHARE * len(positive) else None


def missing_between(difference: int, step: float) -> int:
    """Ticks missing between two stamps ``difference`` ns apart on a grid of ``step`` ns."""
    if difference <= 0:
        return 0
    return max(round(difference / step) - 1, 0)


def count_missing(stamps: npt.NDArray[np.int64], rates: Iterable[float]) -> tuple[float | None, int]:
    """``(step or None, missing ticks)`` of one topic's stamps in arrival order."""
    if len(stamps) < 2:
        return None, 0
    differences = np.diff(stamps)
    positive = differences[differences > 0]
    step = grid_step([int(d) for d in positive[:PROBE]], rates)
    if step is None:
        return None, 0
    ticks = np.rint(positive / step).astype(np.int64)
    return step, int(np.sum(np.maximum(ticks - 1, 0)))


@dataclass
class _TopicTicks:
    first: int | None = None
    last: int | None = None
    probe: list[int] = field(default_factory=list)
    step: float | None = None
    decided: bool = False
    missing: int = 0


class TickCounter:
    """Counts missing ticks per topic from stamps as they arrive (the recorder's side).

    ``add_rate`` with each model_description's rate; ``observe(topic, stamp_ns)`` per message.
    Until a topic has :data:`PROBE` positive steps it is undecided (and its first holes are
    counted once it is found to be per-tick). ``saw_start`` with each simulator status event
    that shows where its run starts (:func:`run_start`): the ticks lost before a topic's first
    recorded one are then counted too (the module's docstring says when).
    """

    def __init__(self) -> None:
        self.rates: list[float] = []
        self._topics: dict[str, _TopicTicks] = {}
        self.start_tick: int | None = None  # the run's first tick, once an event showed it
        self._start_final = False  # the ``started`` event itself was taken
        self._at_start: set[str] = set()  # topics recorded when the start was shown
        self._reported_leading: set[str] = set()

    def add_rate(self, rate: float) -> None:
        if rate not in self.rates:
            self.rates.append(rate)

    def observe(self, topic: str, stamp: int) -> int:
        """Record one stamp; returns the ticks found missing by it (0 while undecided)."""
        state = self._topics.setdefault(topic, _TopicTicks())
        last, state.last = state.last, stamp
        if last is None:
            state.first = stamp
            return 0
        difference = stamp - last
        if state.decided:
            if state.step is None:
                return 0
            found = missing_between(difference, state.step)
            state.missing += found
            return found
        if difference > 0:
            state.probe.append(difference)
        if len(state.probe) < PROBE:
            return 0
        state.decided = True
        state.step = grid_step(state.probe, self.rates)
        if state.step is None:
            return 0
        step = state.step
        found = sum(missing_between(d, step) for d in state.probe)
        state.missing += found
        state.probe = []
        return found

    def saw_start(self, start: RunStart, recording: Iterable[str]) -> None:
        """A simulator status event showed its run's start (``start``) while the stamped topics
        ``recording`` were subscribed: their ticks from ``start.tick`` on were the recorder's to
        catch. The ``started`` event is final (a second run's does not move the start); a
        ``stats`` event from before the start adds the topics subscribed by then."""
        if self._start_final:
            return
        self.start_tick = start.tick
        self._at_start.update(recording)
        if start.rate is not None:
            self.add_rate(start.rate)
        self._start_final = start.started

    def _tick_step(self, state: _TopicTicks) -> float | None:
        """The topic's step if it is the tick of a known rate (its stamps then number ticks)."""
        if state.step is None:
            return None
        for rate in self.rates:
            step = NS_PER_S / rate
            if abs(state.step - step) <= STEP_TOLERANCE * step:
                return step
        return None

    def first_ticks(self) -> dict[str, int]:
        """The tick of each per-tick topic's first recorded stamp (topics on a known rate's grid)."""
        out = {}
        for name, state in self._topics.items():
            step = self._tick_step(state)
            if step is not None and state.first is not None:
                out[name] = round(state.first / step)
        return out

    def leading_missing(self) -> dict[str, int]:
        """Ticks lost before each topic's first recorded one, on topics recorded at the run's start."""
        start = self.start_tick
        if start is None:
            return {}
        return {
            name: first - start
            for name, first in self.first_ticks().items()
            if name in self._at_start and first > start
        }

    def new_leading_missing(self) -> dict[str, int]:
        """:meth:`leading_missing` of the topics not returned by an earlier call (to warn once)."""
        new = {n: c for n, c in self.leading_missing().items() if n not in self._reported_leading}
        self._reported_leading.update(new)
        return new

    def late_starts(self) -> dict[str, tuple[int, str]]:
        """``(first tick, why not missing)`` of the topics first recorded after the run's first tick
        whose earlier ticks are not counted as missing (the recorder cannot tell them lost)."""
        leading = self.leading_missing()
        start = self.start_tick or 0
        why = "run start not seen" if self.start_tick is None else "subscribed after the run started"
        return {
            name: (first, why)
            for name, first in self.first_ticks().items()
            if first > start and name not in leading
        }

    def per_tick_topics(self) -> list[str]:
        return [name for name, state in self._topics.items() if state.step is not None]

    def missing(self) -> dict[str, int]:
        """Missing ticks per per-tick topic (0 for a complete one): the holes between its stamps
        and, once the run's start was seen, the ticks lost before its first recorded one."""
        leading = self.leading_missing()
        return {
            name: state.missing + leading.get(name, 0)
            for name, state in self._topics.items()
            if state.step is not None
        }

    def summary(self) -> str:
        """One line: the missing ticks per topic (those before the first recorded tick named), and
        the topics whose recording started after the run's first tick without a loss known."""
        missing = self.missing()
        if not missing:
            return "no per-tick topic seen"
        leading = self.leading_missing()
        first = self.first_ticks()
        lost = []
        for name, count in sorted(missing.items()):
            if not count:
                continue
            before = leading.get(name, 0)
            if before:
                lost.append(f"{name} {count} ({before} before its first recorded tick {first[name]})")
            else:
                lost.append(f"{name} {count}")
        text = (
            "missing ticks: " + ", ".join(lost)
            if lost
            else f"no tick missing on {len(missing)} per-tick topics"
        )
        late: dict[tuple[int, str], list[str]] = {}
        for name, (tick, why) in sorted(self.late_starts().items()):
            late.setdefault((tick, why), []).append(name)
        for (tick, why), names in sorted(late.items()):
            text += f"; started at tick {tick} on {', '.join(names)} ({why}: not counted as missing)"
        return text
