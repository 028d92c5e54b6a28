"""player node, started as a subprocess with --ros-args, replaying bags into a test subscriber.

Every test runs rclpy on its own ROS_DOMAIN_ID (from its name and the pid) with localhost-only
discovery, uses topics under a unique prefix, and kills its subprocesses whatever happens.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any, cast

import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from ros_harness import joint_state
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from walker_analysis.bag.qos import QosProfile
from walker_analysis.bag.reader import BagMessage
from walker_analysis.bag.writer import BagWriter
from walker_analysis.nodes import player_node
from walker_analysis.nodes.player_node import REPLAY_DEPTH, PlayerNode, offered_qos
from walker_sim.ros_runtime import StopRequest

REPO = Path(__file__).resolve().parents[3]
PLAYER = [sys.executable, "-m", "walker_analysis.nodes.player_node", "--ros-args"]
T0 = 1_700_000_000_000_000_000
STEP_NS = 10_000_000
qos: Any = cast(Any, QoSProfile)


def make_bag(path: Path, prefix: str, n: int) -> list[bytes]:
    """A bag with n JointStates 10 ms apart and one latched model message; returns the JointState bytes."""
    data = [serialize_message(joint_state(k)) for k in range(n)]
    with BagWriter(path) as writer:
        writer.add_topic(f"{prefix}/joint_states", "sensor_msgs/msg/JointState", [QosProfile(depth=100)])
        writer.add_topic(
            f"{prefix}/walker/model",
            "std_msgs/msg/String",
            [QosProfile(depth=1, durability="transient_local")],
        )
        writer.write(f"{prefix}/walker/model", serialize_message(String(data="model")), T0)
        for k, raw in enumerate(data):
            writer.write(f"{prefix}/joint_states", raw, T0 + 1 + k * STEP_NS)
    return data


class Sink:
    """Subscriptions counting what the player sends (clock values outside the bag are ignored)."""

    def __init__(self, ros: Any, clock: bool = True) -> None:
        self.states: list[tuple[float, bytes]] = []
        self.models: list[str] = []
        self.clocks: list[int] = []
        keep_all = qos(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
        node = ros.node
        node.create_subscription(JointState, f"{ros.prefix}/joint_states", self._on_state, keep_all, raw=True)
        latched = qos(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node.create_subscription(
            String, f"{ros.prefix}/walker/model", lambda m: self.models.append(m.data), latched
        )
        if clock:
            node.create_subscription(Clock, "/clock", self._on_clock, keep_all)

    def _on_state(self, raw: bytes) -> None:
        self.states.append((time.monotonic(), raw))

    def _on_clock(self, msg: Clock) -> None:
        ns = msg.clock.sec * 1_000_000_000 + msg.clock.nanosec
        if T0 <= ns <= T0 + 10**12:
            self.clocks.append(ns)


def test_replays_every_message_as_fast_as_the_subscriber_takes_them_with_clock(
    ros: Any, tmp_path: Path
) -> None:
    n = 3000
    expected = make_bag(tmp_path / "bag", ros.prefix, n)
    sink = Sink(ros)
    player = ros.start(
        [*PLAYER, "-p", f"bag:={tmp_path / 'bag'}", "-p", "rate:=0.0", "-p", "wait_for_subscribers:=20.0"]
    )
    assert ros.spin_until(lambda: player.poll() is not None and len(sink.states) >= n, 60.0)
    # /clock is another topic: its last messages may come after the last state
    ros.spin_until(lambda: len(sink.clocks) >= n + 1, 10.0)
    _out, err = player.communicate(timeout=10)
    assert player.returncode == 0, err
    assert [raw for _t, raw in sink.states] == expected  # byte for byte, in order, none lost
    assert sink.models == ["model"]
    # One /clock per distinct log time, published before the message of that time.
    assert sink.clocks == [T0] + [T0 + 1 + k * STEP_NS for k in range(n)]


def test_rate_start_offset_topic_filter_and_no_clock(ros: Any, tmp_path: Path) -> None:
    # the pacing itself (rate) is test_rate_divides_the_bag_times_of_the_schedule's, on a fake clock
    n = 100  # 0.99 s of bag
    make_bag(tmp_path / "bag", ros.prefix, n)
    sink = Sink(ros)
    player = ros.start(
        [
            *PLAYER,
            "-p",
            f"bag:={tmp_path / 'bag'}",
            "-p",
            "rate:=2",
            "-p",
            "start_offset:=0.5",
            "-p",
            f"topics:=['{ros.prefix}/joint_states']",
            "-p",
            "clock:=false",
            "-p",
            "wait_for_subscribers:=20.0",
        ]
    )
    assert ros.spin_until(lambda: player.poll() is not None, 60.0)
    ros.spin_until(lambda: len(sink.states) >= n - 50, 5.0)
    _out, err = player.communicate(timeout=10)
    assert player.returncode == 0, err
    positions = [deserialize_message(raw, JointState).position[0] for _t, raw in sink.states]
    assert positions == [float(k) for k in range(50, n)]  # from 0.5 s on
    assert sink.models == [] and sink.clocks == []


class _PlayLoop:
    """What PlayerNode.play_once uses of its node, without ROS: a bag of messages on /s logged
    at ``log_times``; records the deadline of each sleep (the schedule) and each publication."""

    def __init__(self, rate: float, log_times: list[int]) -> None:
        self.settings = SimpleNamespace(rate=rate, start_offset=0.0)
        self.as_fast_as_possible = rate == 0.0
        self.topics = ["/s"]
        self._players = {"/s": None}
        messages = [BagMessage("/s", "std_msgs/msg/String", t, b"") for t in log_times]
        self.reader = SimpleNamespace(
            start_ns=log_times[0],
            messages=lambda topics, start_ns: [m for m in messages if m.log_time_ns >= start_ns],
        )
        self.sleeps: list[int] = []
        self.published: list[int] = []

    def _sleep_until(self, deadline_ns: int, _stop: object) -> None:
        self.sleeps.append(deadline_ns)

    def _publish_clock(self, _log_time_ns: int, _stop: object) -> None:
        pass

    def _publish(self, _topic: str, _publisher: object, _data: bytes, _stop: object) -> None:
        self.published.append(len(self.sleeps))

    def _note_lateness(self, _due_ns: int) -> None:
        pass

    def _tick_diagnostics(self) -> None:
        pass


def test_rate_divides_the_bag_times_of_the_schedule(monkeypatch: pytest.MonkeyPatch) -> None:
    """Each paced message is due at the first one's (monotonic) time plus its distance in the bag
    divided by rate: exact due times on a clock that reads 5 s when the first message comes."""
    log_times = [T0 + 1 + k * STEP_NS for k in range(5)]
    wall_start = 5_000_000_000
    monkeypatch.setattr("walker_analysis.nodes.player_node.time.monotonic_ns", lambda: wall_start)
    due: dict[float, list[int]] = {}
    for rate in (1.0, 2.0, 0.0):
        loop = _PlayLoop(rate, log_times)
        PlayerNode.play_once(cast(Any, loop), StopRequest())
        assert loop.published == ([1, 2, 3, 4, 5] if rate else [0] * 5)  # each after its sleep
        due[rate] = loop.sleeps
    assert due[1.0] == [wall_start + k * STEP_NS for k in range(5)]
    assert due[2.0] == [wall_start + k * STEP_NS // 2 for k in range(5)]  # twice the speed
    assert due[0.0] == []  # as fast as possible: never waits
    assert player_node.due_ns(T0 + 490_000_001, T0 + 1, wall_start, 2.0) == wall_start + 245_000_000
    assert player_node.due_ns(T0 + 490_000_001, T0 + 1, wall_start, 0.5) == wall_start + 980_000_000


def test_bad_bag_or_parameters_exit_with_one_line(ros: Any, tmp_path: Path) -> None:
    not_a_bag = tmp_path / "notes.mcap"
    not_a_bag.write_text("hello")
    for args, code, reason in (
        (["-p", f"bag:={not_a_bag}"], 1, "not an MCAP file"),
        (["-p", f"bag:={tmp_path / 'missing'}"], 1, "no such bag"),
        (["-p", f"bag:={not_a_bag}", "-p", "rate:=-1.0"], 2, "rate must be >= 0"),
        ([], 2, "bag must be the path"),
    ):
        done = subprocess.run([*PLAYER, *args], env=ros.env, capture_output=True, text=True, timeout=60)
        lines = [line for line in done.stderr.splitlines() if line.strip()]
        assert done.returncode == code and len(lines) == 1 and reason in lines[0], done.stderr


def test_loop_replays_until_sigint(ros: Any, tmp_path: Path) -> None:
    n = 20
    expected = make_bag(tmp_path / "bag", ros.prefix, n)
    sink = Sink(ros, clock=False)
    player = ros.start(
        [
            *PLAYER,
            "-p",
            f"bag:={tmp_path / 'bag'}",
            "-p",
            "rate:=0.0",
            "-p",
            "loop:=true",
            "-p",
            "clock:=false",
        ]
    )
    assert ros.spin_until(lambda: len(sink.states) >= 3 * n, 60.0)
    assert player.poll() is None  # still looping
    player.send_signal(signal.SIGINT)
    _out, err = player.communicate(timeout=20)
    assert player.returncode == 0, err
    received = [raw for _t, raw in sink.states]
    assert received[: 3 * n] == expected * 3


def test_parameter_services_answer_while_playing(ros: Any, tmp_path: Path) -> None:
    """`ros2 param get /player rate` while it plays: the player spins its services beside the loop
    (it used to sleep between messages, so no service answered until it was done)."""
    from rcl_interfaces.srv import GetParameters

    # 60 s of bag at rate 1: still playing however long the service takes to be discovered here;
    # the test stops the player once answered (playing every message is tested above)
    n = 6000
    make_bag(tmp_path / "bag", ros.prefix, n)
    sink = Sink(ros, clock=False)
    player = ros.start([*PLAYER, "-p", f"bag:={tmp_path / 'bag'}", "-p", "rate:=1.0", "-p", "clock:=false"])
    assert ros.spin_until(lambda: len(sink.states) >= 50, 60.0)
    client = ros.node.create_client(GetParameters, "/player/get_parameters")
    assert client.wait_for_service(timeout_sec=30.0)
    answers = []
    for _ in range(3):
        future = client.call_async(GetParameters.Request(names=["rate", "bag"]))
        assert ros.spin_until(future.done, 5.0), "the player's parameter service did not answer"
        answers.append((len(sink.states), future.result()))
    received_when_answered = answers[-1][0]
    assert received_when_answered < n, "answered only after playing: the test proves nothing"
    values = answers[-1][1].values
    assert values[0].double_value == 1.0 and values[1].string_value == str(tmp_path / "bag")
    assert player.poll() is None, "the player stopped before it was stopped"
    player.send_signal(signal.SIGINT)
    _out, err = player.communicate(timeout=20)
    assert player.returncode == 0, err


def test_offered_qos_keeps_a_history_that_rides_out_a_lagging_subscriber() -> None:
    """rosbag2 records a publisher's history as 'unknown' (depth 0): a latched stream such as the
    simulator's joint_states used to be replayed through a one-sample history, and a subscriber
    two samples behind lost one. Paced or not, a reliable KEEP_LAST publisher gets REPLAY_DEPTH."""
    unknown_latched = [QosProfile(history="unknown", depth=0, durability="transient_local")]
    paced = offered_qos(unknown_latched, False)
    assert (paced.history, paced.depth, paced.durability) == (
        HistoryPolicy.KEEP_LAST,
        REPLAY_DEPTH,
        DurabilityPolicy.TRANSIENT_LOCAL,
    )
    assert offered_qos(unknown_latched, True).depth == REPLAY_DEPTH  # rate 0: latched stays keep-last
    # a known latched depth is kept (late joiners get as many as from the recorded publisher)
    assert offered_qos([QosProfile(depth=7, durability="transient_local")], False).depth == 7
    volatile = [QosProfile(history="unknown", depth=0)]
    assert offered_qos(volatile, False).depth == REPLAY_DEPTH
    assert offered_qos([QosProfile(depth=5000)], False).depth == 5000
    assert offered_qos(volatile, True).history == HistoryPolicy.KEEP_ALL
