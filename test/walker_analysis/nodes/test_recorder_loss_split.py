"""recorder: missing ticks (warned, in the final line, on /diagnostics, equal to `walker bag info`),
split bags (max_bag_size), their parameters; player: /diagnostics while playing."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any, cast

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from walker_analysis.bag.info import bag_info
from walker_analysis.bag.metadata import read_metadata
from walker_analysis.bag.reader import BagReader
from walker_analysis.bag.writer import BagWriter

RECORDER = [sys.executable, "-m", "walker_analysis.nodes.recorder_node", "--ros-args"]
PLAYER = [sys.executable, "-m", "walker_analysis.nodes.player_node", "--ros-args"]
STEP = 2_000_000  # 500 Hz
qos: Any = cast(Any, QoSProfile)


def stamped_state(k: int) -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * STEP, 1_000_000_000)
    msg.name = ["theta1", "theta_h"]
    msg.position = [float(k), 0.0]
    return msg


def stamped_clock(k: int) -> Clock:
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = divmod(k * STEP, 1_000_000_000)
    return msg


class DiagnosticsSink:
    def __init__(self, ros: Any) -> None:
        self.statuses: list[DiagnosticStatus] = []
        keep_all = qos(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
        ros.node.create_subscription(DiagnosticArray, "/diagnostics", self._on, keep_all)

    def _on(self, msg: DiagnosticArray) -> None:
        self.statuses.extend(msg.status)

    def named(self, name: str) -> list[DiagnosticStatus]:
        return [s for s in self.statuses if s.name == name]


def values(status: DiagnosticStatus) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def test_recorder_counts_missing_ticks_like_bag_info_and_splits(ros: Any, tmp_path: Path) -> None:
    model_topic = f"{ros.prefix}/walker/model_description"
    js_topic, clock_topic = f"{ros.prefix}/walker/joint_states", f"{ros.prefix}/clock"
    latched = ros.node.create_publisher(
        String, model_topic, qos(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    )
    latched.publish(String(data=json.dumps({"rate": 500.0, "mode": "realtime"})))
    states = ros.node.create_publisher(
        JointState, js_topic, qos(depth=3000, reliability=ReliabilityPolicy.RELIABLE)
    )
    clocks = ros.node.create_publisher(
        Clock, clock_topic, qos(depth=3000, reliability=ReliabilityPolicy.RELIABLE)
    )
    sink = DiagnosticsSink(ros)
    bag = tmp_path / "lossy"
    recorder = ros.start(
        [
            *RECORDER,
            "-p",
            f"output:={bag}",
            "-p",
            f"topics:=['{js_topic}', '{clock_topic}', '{model_topic}']",
            "-p",
            "discovery_period:=0.1",
            "-p",
            "max_bag_size:=30000",
        ]
    )
    for publisher in (states, clocks, latched):
        assert ros.spin_until(lambda p=publisher: p.get_subscription_count() >= 1, 60.0)
    ros.spin_until(lambda: False, 0.3)  # the model description arrives before the ticks
    lost_states = {100, 101, 102, 500, 1200, 1201}  # as a realtime simulator's transport may lose them
    lost_clocks = set(range(800, 810))
    n = 1500
    for k in range(n):
        if k not in lost_states:
            states.publish(stamped_state(k))
        if k not in lost_clocks:
            clocks.publish(stamped_clock(k))
    assert states.wait_for_all_acked(Duration(seconds=15)) and clocks.wait_for_all_acked(Duration(seconds=15))
    assert ros.spin_until(
        lambda: any(values(s).get(f"missing_ticks {js_topic}") == "6" for s in sink.named("/recorder")), 10.0
    )
    recorder.send_signal(signal.SIGINT)
    _out, err = recorder.communicate(timeout=30)
    assert recorder.returncode == 0, err
    assert "Traceback" not in err
    warnings = [line for line in err.splitlines() if "missing ticks (messages lost" in line]
    assert warnings and f"{js_topic} 6" in warnings[-1] and f"{clock_topic} 10" in warnings[-1]
    final = [line for line in err.splitlines() if "recorded " in line][-1]
    assert f"missing ticks: {clock_topic} 10, {js_topic} 6" in final
    [status] = [s for s in sink.named("/recorder") if values(s).get(f"missing_ticks {js_topic}") == "6"][-1:]
    assert status.level == DiagnosticStatus.WARN and int(values(status)["messages"]) > 0
    assert int(values(status)["bytes"]) > 0
    info = bag_info(bag)
    assert info.missing_ticks == {js_topic: 6, clock_topic: 10} and not info.problems
    metadata = read_metadata(bag)
    assert len(metadata.relative_file_paths) > 2 and metadata.message_count == 2 * n - 16 + 1
    with BagReader(bag) as reader:
        assert reader.message_count == 2 * n - 16 + 1 and len(reader.files) == len(metadata.files)


def test_split_parameters_are_validated(ros: Any, tmp_path: Path) -> None:
    for bad, reason in (
        ("max_bag_size:=100", "max_bag_size must be 0 (no split) or an integer >= 4096"),
        ("max_bag_size:=-5", "max_bag_size must be 0"),
        ("max_bag_duration:=-1.0", "max_bag_duration must be a finite number of seconds >= 0"),
        ("max_bag_duration:=abc", "max_bag_duration"),
    ):
        done = subprocess.run(
            [*RECORDER, "-p", f"output:={tmp_path / 'x'}", "-p", bad],
            env=ros.env,
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert done.returncode == 2, (bad, done.stderr)
        assert reason in done.stderr and "Traceback" not in done.stderr, done.stderr
    assert not (tmp_path / "x").exists()


def test_player_plays_a_split_bag_and_publishes_diagnostics(ros: Any, tmp_path: Path) -> None:
    topic = f"{ros.prefix}/joint_states"
    bag = tmp_path / "short"
    with BagWriter(bag, chunk_size=1024, max_bag_size=4096) as writer:
        writer.add_topic(topic, "sensor_msgs/msg/JointState")
        for k in range(150):  # 1.5 s at rate 1
            writer.write(
                topic, serialize_message(stamped_state(k)), 1_700_000_000_000_000_000 + k * 10_000_000
            )
    assert len(read_metadata(bag).relative_file_paths) > 2
    sink = DiagnosticsSink(ros)
    received: list[JointState] = []
    keep_all = qos(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
    ros.node.create_subscription(JointState, topic, received.append, keep_all)
    # The player waits for this subscriber, so discovery has run its course when it plays.
    player = ros.start([*PLAYER, "-p", f"bag:={bag}", "-p", "wait_for_subscribers:=30.0"])
    assert ros.spin_until(lambda: player.poll() is not None, 30.0)

    # played and acknowledged: every message is in this node's queue, taken as it spins
    def done() -> bool:
        return len(received) >= 150 and any(values(s).get("state") == "done" for s in sink.named("/player"))

    ros.spin_until(done, 10.0)
    _out, err = player.communicate(timeout=10)
    assert player.returncode == 0, err
    statuses = sink.named("/player")
    assert statuses, "no /diagnostics from the player"
    assert len(received) == 150
    assert all(s.level == DiagnosticStatus.OK for s in statuses)
    assert values(statuses[-1])["state"] == "done" and values(statuses[-1])["published"] == "150"
