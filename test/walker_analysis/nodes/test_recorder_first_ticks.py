"""recorder: the ticks lost before a topic's first recorded one (no ROS graph: the counter, and the
recorder's message path on a node object built without rclpy.init).

The simulator's run starts at tick 0 and says so on ``status`` (``stats`` with ``"started":
false`` while it waits, then ``started``). A recorder that took one of those events and was
subscribed to a per-tick topic then, but whose first message on it is tick k, lost k ticks:
counted as missing, like a hole between stamps. A recorder that came later (or a topic it
subscribed to after the start) reports "started at tick k" instead, not a loss.
"""

from __future__ import annotations

import json
from collections.abc import Collection
from types import SimpleNamespace
from typing import Any

import pytest
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from walker_analysis.bag.ticks import RunStart, TickCounter, run_start
from walker_analysis.nodes.recorder_node import RecorderNode
from walker_sim.ros_contract import OK, WARN

RATE = 500.0
STEP = 2_000_000  # ns: 500 Hz
JS, CLOCK, POSE = "/walker/joint_states", "/clock", "/walker/com_pose"
CMD = "/walker/late_controller/effort_command"
STATUS, MODEL = "/walker/status", "/walker/model_description"


def _state(k: int) -> bytes:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * STEP, 1_000_000_000)
    msg.name, msg.position = ["theta1", "theta_h"], [float(k), 0.0]
    return bytes(serialize_message(msg))


def _clock(k: int) -> bytes:
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = divmod(k * STEP, 1_000_000_000)
    return bytes(serialize_message(msg))


def _text(value: dict[str, Any]) -> bytes:
    return bytes(serialize_message(String(data=json.dumps(value))))


def _stats(tick: int, started: bool) -> bytes:
    return _text(
        {"event": "stats", "mode": "lockstep", "tick": tick, "time": tick / RATE, "started": started}
    )


STARTED = _text({"event": "started", "tick": 0, "time": 0.0, "mode": "lockstep", "rate": RATE})


class _Writer:
    def __init__(self) -> None:
        self.written: list[tuple[str, int]] = []
        self.bytes_written = 0
        self.file_paths = ["bag_0.mcap"]
        self.directory = "bag"

    def write(self, topic: str, data: bytes, log_time: int) -> None:
        self.written.append((topic, log_time))
        self.bytes_written += len(data)


class _ClockHandle:
    def __enter__(self) -> _ClockHandle:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def get_now(self) -> Any:
        return SimpleNamespace(nanoseconds=1)


class _Log:
    def __init__(self) -> None:
        self.warnings: list[str] = []

    def warning(self, text: str) -> None:
        self.warnings.append(text)


def _recorder(stamped: tuple[str, ...] = (JS, CLOCK, POSE)) -> Any:
    """A RecorderNode's recording state without a node (its __init__ needs rclpy.init): the
    message path (_on_message), the loss warning and the report run as in the node."""
    node: Any = object.__new__(RecorderNode)
    node.failure = None
    node.writer = _Writer()
    node._clock_handle = _ClockHandle()
    node.received = 0
    node.ticks = TickCounter()
    node._stamped = set(stamped)  # what _subscribe adds for a stamped topic
    node._descriptions = {MODEL}
    node._statuses = {STATUS}
    node._unreported = {}
    node._recorded = {topic: None for topic in (*stamped, STATUS, MODEL)}
    node.log = _Log()
    return node


def _ticks(node: Any, topics: dict[str, Collection[int]]) -> None:
    """Deliver tick k of every topic in turn (interleaved, as the simulator publishes them)."""
    wanted = {topic: set(ticks) for topic, ticks in topics.items()}
    for k in range(max(max(ticks) for ticks in wanted.values()) + 1):
        for topic, ticks in wanted.items():
            if k in ticks:
                node._on_message(topic, _clock(k) if topic == CLOCK else _state(k))


def test_first_ticks_lost_after_the_start_was_seen_are_missing() -> None:
    """The audit's mutation: a recorder that lost the first 50 ticks of joint_states (and only
    those) while it was there before the start: 50 missing, named with the first recorded tick,
    in the summary, the warning and /diagnostics (WARN)."""
    node = _recorder()
    node._on_message(MODEL, _text({"rate": RATE, "mode": "lockstep"}))
    node._on_message(STATUS, _stats(0, started=False))
    node._on_message(STATUS, STARTED)
    _ticks(node, {JS: range(50, 400), CLOCK: range(400), POSE: range(400)})
    assert node.ticks.missing() == {JS: 50, CLOCK: 0, POSE: 0}
    assert node.ticks.first_ticks() == {JS: 50, CLOCK: 0, POSE: 0}
    summary = node.missing_summary()
    assert summary == f"missing ticks: {JS} 50 (50 before its first recorded tick 50)"
    node._warn_loss()
    assert len(node.log.warnings) == 1
    assert f"{JS} 50 before its first recorded tick 50" in node.log.warnings[0]
    node._warn_loss()  # warned once
    assert len(node.log.warnings) == 1
    level, message, values = node.diagnostic_report()
    assert level == WARN and message.startswith("50 ticks missing"), message
    assert values[f"missing_ticks {JS}"] == 50 and values[f"first_tick {JS}"] == 50
    assert values[f"missing_ticks {CLOCK}"] == 0 and values[f"first_tick {CLOCK}"] == 0


def test_the_started_event_taken_after_the_first_ticks_counts_the_same() -> None:
    """The event and the first ticks arrive on different topics, in either order; the rate from
    the started event alone (no model_description recorded) numbers the ticks."""
    node = _recorder()
    _ticks(node, {JS: range(7, 40), CLOCK: range(3, 40)})
    node._on_message(STATUS, STARTED)
    _ticks(node, {JS: range(40, 200), CLOCK: range(40, 200)})
    assert node.ticks.missing() == {JS: 7, CLOCK: 3}


def test_only_a_pre_start_stats_event_seen_counts_the_first_ticks() -> None:
    """The started event itself lost (volatile): a stats event from before the start is enough."""
    node = _recorder()
    node._on_message(MODEL, _text({"rate": RATE}))
    node._on_message(STATUS, _stats(0, started=False))
    _ticks(node, {JS: range(20, 300), CLOCK: range(300)})
    assert node.ticks.missing() == {JS: 20, CLOCK: 0}


def test_holes_and_first_ticks_lost_add_up() -> None:
    node = _recorder()
    node._on_message(STATUS, STARTED)
    _ticks(node, {JS: [*range(5, 100), *range(103, 300)]})
    assert node.ticks.missing() == {JS: 8}
    assert node.missing_summary() == f"missing ticks: {JS} 8 (5 before its first recorded tick 5)"


def test_a_recorder_started_on_a_running_simulator_says_where_it_started() -> None:
    """Only events from after the start (stats with started true): the first ticks were not the
    recorder's to catch. Not a loss (OK), but said: started at tick 1000."""
    node = _recorder()
    node._on_message(MODEL, _text({"rate": RATE}))
    node._on_message(STATUS, _stats(990, started=True))
    _ticks(node, {JS: range(1000, 1300), CLOCK: range(1000, 1300)})
    assert node.ticks.missing() == {JS: 0, CLOCK: 0}
    assert node.ticks.first_ticks() == {JS: 1000, CLOCK: 1000}
    assert node.missing_summary() == (
        f"no tick missing on 2 per-tick topics; started at tick 1000 on {CLOCK}, {JS} "
        "(run start not seen: not counted as missing)"
    )
    node._warn_loss()
    assert node.log.warnings == []
    level, message, values = node.diagnostic_report()
    assert level == OK and "started at tick 1000" in message
    assert values[f"first_tick {JS}"] == 1000


def test_a_topic_subscribed_after_the_start_is_not_counted_as_lost() -> None:
    """A controller started mid-run: its commands begin at tick 150, and the recorder subscribed
    to them after it took the started event (it cannot know whether they existed before)."""
    node = _recorder()
    node._on_message(MODEL, _text({"rate": RATE}))
    node._on_message(STATUS, STARTED)
    _ticks(node, {JS: range(150)})
    node._stamped.add(CMD)  # _subscribe, on a later graph poll
    _ticks(node, {JS: range(150, 400), CMD: range(150, 400)})
    assert node.ticks.missing() == {JS: 0, CMD: 0}
    assert node.missing_summary() == (
        f"no tick missing on 2 per-tick topics; started at tick 150 on {CMD} "
        "(subscribed after the run started: not counted as missing)"
    )


def test_a_second_run_does_not_move_the_start() -> None:
    node = _recorder()
    node._on_message(STATUS, STARTED)
    _ticks(node, {JS: range(10, 200)})
    node._on_message(STATUS, _stats(0, started=False))  # a new simulator, waiting
    node._on_message(STATUS, STARTED)
    assert node.ticks.missing() == {JS: 10}


def test_topics_off_the_tick_grid_have_no_first_tick() -> None:
    """The analysis node's scalars (every 10th sample, the first at tick 9): not per-tick at a
    known rate, so no tick is counted lost before them; with no rate known at all neither (their
    inferred grid of 10 ticks has no tick numbers)."""
    for known in (True, False):
        counter = TickCounter()
        if known:
            counter.add_rate(RATE)
        counter.saw_start(RunStart(0, False, None), ["/walker/analysis/scalars"])
        for k in range(9, 2000, 10):
            counter.observe("/walker/analysis/scalars", k * STEP)
        assert counter.first_ticks() == {} and sum(counter.missing().values()) == 0, known
        assert "started at tick" not in counter.summary()


@pytest.mark.parametrize(
    ("event", "expected"),
    [
        ({"event": "started", "tick": 0, "rate": 500.0}, RunStart(0, True, 500.0)),
        ({"event": "started", "tick": 1, "rate": "fast"}, RunStart(1, True, None)),
        ({"event": "stats", "tick": 0, "started": False}, RunStart(0, False, None)),
        ({"event": "stats", "tick": 12, "started": True}, None),
        ({"event": "stats", "tick": 0}, None),  # "started" absent: not known to be before the start
        ({"event": "finished", "tick": 1500}, None),
        ({"event": "started", "tick": True, "rate": 500.0}, None),
        ({"event": "started", "tick": -1, "rate": 500.0}, None),
        ({"event": "started", "tick": 0.0, "rate": 500.0}, None),
        (None, None),
    ],
)
def test_run_start_reads_only_events_from_before_or_at_the_start(
    event: dict[str, Any] | None, expected: RunStart | None
) -> None:
    assert run_start(event) == expected


def test_garbage_on_a_status_topic_changes_nothing() -> None:
    node = _recorder()
    node._on_message(STATUS, b"\x00\x01\x00\x00\xff\xff")
    node._on_message(STATUS, bytes(serialize_message(String(data="[1, 2]"))))
    node._on_message(STATUS, bytes(serialize_message(String(data="not json"))))
    # nesting deeper than json's recursion limit (RecursionError, not a ValueError), bad UTF-8
    node._on_message(STATUS, bytes(serialize_message(String(data="[" * 100_000 + "]" * 100_000))))
    node._on_message(STATUS, b"\x00\x01\x00\x00\x04\x00\x00\x00\xff\xfe{}\x00")
    _ticks(node, {JS: range(30, 100)})
    assert node.ticks.start_tick is None and node.ticks.missing() == {JS: 0}


def test_a_model_description_nested_too_deep_gives_no_rate() -> None:
    from walker_analysis.bag.ticks import rate_from_description

    deep = bytes(serialize_message(String(data="[" * 100_000 + "]" * 100_000)))
    assert rate_from_description(deep) is None
    assert rate_from_description(bytes(serialize_message(String(data='{"rate": 500}')))) == 500.0
