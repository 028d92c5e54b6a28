"""recorder node, started as a user starts it (a subprocess with --ros-args), against a test node.

Every test runs rclpy on its own ROS_DOMAIN_ID (from its name and the pid) with localhost-only
discovery, uses topics under a unique prefix, and kills its subprocesses whatever happens.
"""

from __future__ import annotations

import os
import resource
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, cast

from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from ros_harness import joint_state
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from walker_analysis.bag.errors import BagError
from walker_analysis.bag.metadata import read_metadata
from walker_analysis.bag.reader import BagReader
from walker_analysis.bag.recover import recover

REPO = Path(__file__).resolve().parents[3]
RECORDER = [sys.executable, "-m", "walker_analysis.nodes.recorder_node", "--ros-args"]
qos: Any = cast(Any, QoSProfile)


def reliable(depth: int) -> QoSProfile:
    return cast(QoSProfile, qos(depth=depth, reliability=ReliabilityPolicy.RELIABLE))


def wait_matched(ros: Any, publisher: Any, timeout: float = 60.0) -> None:  # the recorder's start
    assert ros.spin_until(lambda: publisher.get_subscription_count() >= 1, timeout), (
        "recorder never subscribed"
    )


def stop(process: subprocess.Popen[str], sig: int = signal.SIGINT) -> tuple[int, str]:
    process.send_signal(sig)
    _out, err = process.communicate(timeout=20)
    return process.returncode, err


def test_records_every_message_and_the_latched_model_then_stops_cleanly_on_sigint(
    ros: Any, tmp_path: Path
) -> None:
    n = 2000
    model_topic, js_topic = f"{ros.prefix}/walker/model", f"{ros.prefix}/joint_states"
    latched = ros.node.create_publisher(
        String, model_topic, qos(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    )
    latched.publish(String(data='{"radius": 0.1}'))  # published before the recorder exists
    states = ros.node.create_publisher(
        JointState, js_topic, qos(depth=n, reliability=ReliabilityPolicy.RELIABLE)
    )
    bag = tmp_path / "run1"
    recorder = ros.start(
        [
            *RECORDER,
            "-p",
            f"output:={bag}",
            "-p",
            f"topics:=['{js_topic}', '{model_topic}']",
            "-p",
            "discovery_period:=0.1",
        ]
    )
    wait_matched(ros, states)
    wait_matched(ros, latched)
    for k in range(n):
        states.publish(joint_state(k))
    assert states.wait_for_all_acked(Duration(seconds=15))
    code, err = stop(recorder)
    assert code == 0, err

    with BagReader(bag) as reader:
        topics = {t.name: t for t in reader.topics()}
        assert set(topics) == {js_topic, model_topic}
        assert topics[js_topic].count == n and topics[model_topic].count == 1
        assert topics[model_topic].qos[0].durability == "transient_local"
        assert topics[js_topic].qos[0].reliability == "reliable"
        assert topics[js_topic].type_description_hash.startswith("RIHS01_")
        received = list(reader.messages(topics=[js_topic]))
        (model,) = reader.messages(topics=[model_topic])
    assert [deserialize_message(m.data, JointState).position[0] for m in received] == [
        float(k) for k in range(n)
    ]
    assert deserialize_message(model.data, String).data == '{"radius": 0.1}'
    times = [m.log_time_ns for m in received]
    assert times == sorted(times) and abs(times[0] - time.time_ns()) < 120e9
    metadata = read_metadata(bag)
    assert metadata.message_count == n + 1 and metadata.topic(js_topic) is not None


def test_discovers_topics_that_appear_later_stamps_sim_time_and_stops_on_sigterm(
    ros: Any, tmp_path: Path
) -> None:
    sim_ns = 42_000_000_123
    clock = ros.node.create_publisher(Clock, "/clock", 10)
    clock_msg = Clock()
    clock_msg.clock.sec, clock_msg.clock.nanosec = divmod(sim_ns, 1_000_000_000)
    ros.node.create_timer(0.02, lambda: clock.publish(clock_msg))
    bag = tmp_path / "all"
    recorder = ros.start(
        [*RECORDER, "-p", f"output:={bag}", "-p", "discovery_period:=0.1", "-p", "use_sim_time:=true"]
    )
    assert ros.spin_until(lambda: "recorder" in ros.node.get_node_names(), 60.0)
    ros.spin_until(lambda: False, 1.0)  # the recorder runs with no topic of ours for a while
    late_topic = f"{ros.prefix}/late"
    late = ros.node.create_publisher(
        String, late_topic, qos(depth=500, reliability=ReliabilityPolicy.RELIABLE)
    )
    wait_matched(ros, late)
    # the recorder's /clock subscription (use_sim_time) matched, then a few /clock (every 20 ms)
    assert ros.spin_until(lambda: clock.get_subscription_count() >= 1, 20.0), "no /clock subscriber"
    ros.spin_until(lambda: False, 0.5)  # let the recorder's clock pick up /clock
    for k in range(300):
        late.publish(String(data=f"late {k}"))
    assert late.wait_for_all_acked(Duration(seconds=15))
    code, err = stop(recorder, signal.SIGTERM)
    assert code == 0, err
    with BagReader(bag) as reader:
        topics = {t.name: t.count for t in reader.topics()}
        messages = list(reader.messages(topics=[late_topic]))
    assert topics[late_topic] == 300
    assert "/rosout" not in topics and "/parameter_events" not in topics
    assert [deserialize_message(m.data, String).data for m in messages] == [f"late {k}" for k in range(300)]
    assert {m.log_time_ns for m in messages} == {sim_ns}  # log times from the ROS (sim) clock


def test_refuses_an_existing_output_directory_and_bad_parameters(ros: Any, tmp_path: Path) -> None:
    existing = tmp_path / "exists"
    existing.mkdir()
    (existing / "keep.txt").write_text("precious")
    refused = subprocess.run(
        [*RECORDER, "-p", f"output:={existing}"], env=ros.env, capture_output=True, text=True, timeout=60
    )
    assert refused.returncode == 1
    lines = [line for line in refused.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "already exists" in lines[0] and "Traceback" not in refused.stderr
    assert sorted(os.listdir(existing)) == ["keep.txt"]
    for bad, reason in (
        (["-p", f"output:={tmp_path / 'x'}", "-p", "discovery_period:=-1.0"], "discovery_period must be > 0"),
        (
            ["-p", f"output:={tmp_path / 'y'}", "-p", "chunk_size:=12"],
            "chunk_size must be an integer >= 1024",
        ),
        ([], "output must be the path"),
    ):
        done = subprocess.run([*RECORDER, *bad], env=ros.env, capture_output=True, text=True, timeout=60)
        assert done.returncode == 2 and reason in done.stderr and "Traceback" not in done.stderr
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()


def test_sigkill_mid_run_then_recover_keeps_everything_flushed(ros: Any, tmp_path: Path) -> None:
    topic = f"{ros.prefix}/ticks"
    publisher = ros.node.create_publisher(
        JointState, topic, qos(depth=2000, reliability=ReliabilityPolicy.RELIABLE)
    )
    bag = tmp_path / "killed"
    recorder = ros.start(
        [*RECORDER, "-p", f"output:={bag}", "-p", f"topics:=['{topic}']", "-p", "flush_period:=0.2"]
    )
    wait_matched(ros, publisher)
    for k in range(800):
        publisher.publish(joint_state(k))
    assert publisher.wait_for_all_acked(Duration(seconds=15))

    def flushed(n: int) -> bool:  # a copy of the bag as it is on disk now recovers n messages
        probe = tmp_path / "probe"
        shutil.rmtree(probe, ignore_errors=True)
        shutil.copytree(bag, probe)
        try:
            return recover(probe).messages_recovered >= n
        except BagError:  # no message written yet
            return False

    # the first 800 in complete chunks (flush_period 0.2 s; a loaded machine may take longer)
    assert ros.spin_until(lambda: flushed(800), 30.0), "the recorder did not flush 800 messages"
    for k in range(800, 1200):
        publisher.publish(joint_state(k))  # still in flight or in the open chunk when killed
    recorder.send_signal(signal.SIGKILL)
    recorder.wait(timeout=10)
    assert recorder.returncode == -signal.SIGKILL
    assert not (bag / "metadata.yaml").exists()
    report = recover(bag)
    assert report.messages_recovered >= 800
    with BagReader(bag) as reader:
        positions = [deserialize_message(m.data, JointState).position[0] for m in reader.messages()]
    assert positions == [float(k) for k in range(len(positions))]


def _limit_file_size() -> None:
    """In the recorder process: files may not grow past 150 kB (writes then fail like a full disk)."""
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (150_000, 150_000))


def test_disk_full_stops_with_an_error_and_keeps_what_was_written(ros: Any, tmp_path: Path) -> None:
    topic = f"{ros.prefix}/flood"
    publisher = ros.node.create_publisher(JointState, topic, reliable(5000))
    bag = tmp_path / "full"
    recorder = subprocess.Popen(
        [*RECORDER, "-p", f"output:={bag}", "-p", f"topics:=['{topic}']", "-p", "chunk_size:=8192"],
        env=ros.env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_limit_file_size,
    )
    ros.processes.append(recorder)
    wait_matched(ros, publisher)
    k = 0
    while recorder.poll() is None and k < 20_000:
        publisher.publish(joint_state(k))
        k += 1
        if k % 200 == 0:
            ros.spin_until(lambda: False, 0.01)
    _out, err = recorder.communicate(timeout=20)
    assert recorder.returncode == 1, err
    assert "disk full" in err and "walker bag recover" in err and "Traceback" not in err
    assert (bag / "full_0.mcap").stat().st_size <= 150_000
    report = recover(bag)
    assert report.messages_recovered > 100
    with BagReader(bag) as reader:
        positions = [deserialize_message(m.data, JointState).position[0] for m in reader.messages()]
    assert positions == [float(i) for i in range(len(positions))]
