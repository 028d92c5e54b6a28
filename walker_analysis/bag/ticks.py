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
the same rule, so they report the same counts. Holes before the first or after the last
received message cannot be seen.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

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


def rate_from_description(data: bytes | memoryview) -> float | None:
    """``rate`` [Hz] of a serialized std_msgs/String holding the model_description JSON, or None."""
    if len(data) < 8 or (data[0], data[1]) != CDR_LITTLE_ENDIAN:
        return None
    (length,) = struct.unpack_from("<I", data, 4)
    text = bytes(data[8 : 8 + length]).rstrip(b"\x00")
    try:
        rate = json.loads(text.decode("utf-8")).get("rate")
    except (ValueError, AttributeError):
        return None
    return valid_rate(rate)


def valid_rate(rate: Any) -> float | None:
    """A model_description's ``rate`` [Hz] as a float, or None unless it is a number in (0, 1e9)."""
    if isinstance(rate, bool) or not isinstance(rate, int | float) or not 0.0 < float(rate) < 1e9:
        return None
    return float(rate)


def is_model_description(topic: str, type_name: str) -> bool:
    return type_name == "std_msgs/msg/String" and topic.rstrip("/").endswith("model_description")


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
    last: int | None = None
    probe: list[int] = field(default_factory=list)
    step: float | None = None
    decided: bool = False
    missing: int = 0


class TickCounter:
    """Counts missing ticks per topic from stamps as they arrive (the recorder's side).

    ``add_rate`` with each model_description's rate; ``observe(topic, stamp_ns)`` per message.
    Until a topic has :data:`PROBE` positive steps it is undecided (and its first holes are
    counted once it is found to be per-tick).
    """

    def __init__(self) -> None:
        self.rates: list[float] = []
        self._topics: dict[str, _TopicTicks] = {}

    def add_rate(self, rate: float) -> None:
        if rate not in self.rates:
            self.rates.append(rate)

    def observe(self, topic: str, stamp: int) -> int:
        """Record one stamp; returns the ticks found missing by it (0 while undecided)."""
        state = self._topics.setdefault(topic, _TopicTicks())
        last, state.last = state.last, stamp
        if last is None:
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

    def per_tick_topics(self) -> list[str]:
        return [name for name, state in self._topics.items() if state.step is not None]

    def missing(self) -> dict[str, int]:
        """Missing ticks per per-tick topic (0 for a complete one)."""
        return {name: state.missing for name, state in self._topics.items() if state.step is not None}
