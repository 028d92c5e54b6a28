"""The recorder node, SIGKILLed while writing a split bag's last file, whose header and first chunk
(the schemas and channels) are then hit by garbage: recover names the channels from the
metadata.yaml the recorder wrote at its last split, with the schemas the recorder writes, and info
counts what recover keeps. ROS_DOMAIN_ID 174, localhost discovery only."""

from __future__ import annotations

import os
import shutil
import signal
import struct
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable
from pathlib import Path

from mcap.reader import make_reader

from walker_analysis.bag.info import bag_info
from walker_analysis.bag.reader import BagReader
from walker_analysis.bag.recover import recover

REPO = Path(__file__).resolve().parents[3]
DOMAIN = "174"
RECORDER = [sys.executable, "-m", "walker_analysis.nodes.recorder_node", "--ros-args"]
PUBLISHER = textwrap.dedent(
    """
    import time, rclpy
    from std_msgs.msg import String
    from sensor_msgs.msg import JointState
    rclpy.init()
    node = rclpy.create_node("killed_recorder_publisher")
    text = node.create_publisher(String, "/killed/text", 100)
    joints = node.create_publisher(JointState, "/killed/joints", 100)
    k = 0
    while True:
        text.publish(String(data=f"text {k}"))
        joints.publish(JointState(name=["theta1"], position=[float(k)]))
        k += 1
        time.sleep(0.004)
    """
)
Message = tuple[str, int, bytes]


def wait_for(condition: Callable[[], bool], what: str, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


def last_file(bag: Path) -> Path:
    return max(bag.glob("*.mcap"), key=lambda p: int(p.stem.rsplit("_", 1)[1]))


def first_chunk(path: Path) -> tuple[int, int]:
    """The end offset and last log time of the first chunk record of an MCAP file, walked by hand."""
    data = path.read_bytes()
    at = 8
    while True:
        opcode, length = struct.unpack_from("<BQ", data, at)
        if opcode == 0x06:
            return at + 9 + length, struct.unpack_from("<Q", data, at + 9 + 8)[0]
        at += 9 + length


def messages(path: Path) -> tuple[list[Message], dict[str, bytes]]:
    """What the ``mcap`` package reads from one file: messages, and the schema text per topic."""
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        found = [(c.topic, m.log_time, bytes(m.data)) for _s, c, m in reader.iter_messages()]
        summary = reader.get_summary()
    assert summary is not None
    schemas = {c.topic: bytes(summary.schemas[c.schema_id].data) for c in summary.channels.values()}
    return found, schemas


def test_killed_recorder_bag_with_its_channels_lost_is_recovered_from_metadata_yaml(tmp_path: Path) -> None:
    env = {
        **os.environ,
        "PYTHONPATH": str(REPO),
        "ROS_DOMAIN_ID": DOMAIN,
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
    }
    bag = tmp_path / "killed"
    log = tmp_path / "recorder.log"
    parameters = [
        f"output:={bag}",
        "topics:=[/killed/text,/killed/joints]",
        "max_bag_duration:=1.0",
        "flush_period:=0.1",
        "chunk_size:=2048",
    ]
    with open(log, "w") as out:
        recorder = subprocess.Popen(
            [*RECORDER, *(a for p in parameters for a in ("-p", p))], env=env, stdout=out, stderr=out
        )
    publisher = subprocess.Popen([sys.executable, "-c", PUBLISHER], env=env, stderr=subprocess.DEVNULL)
    try:
        wait_for(lambda: log.read_text().count("subscribed to") == 2, "the recorder's subscriptions")
        # Two splits done (metadata.yaml written at each) and a third file with chunks flushed.
        wait_for(
            lambda: len(list(bag.glob("*.mcap"))) >= 3 and last_file(bag).stat().st_size > 12_000,
            "a third file with a few chunks",
        )
        recorder.send_signal(signal.SIGKILL)
        recorder.wait(timeout=30)
    finally:
        for process in (recorder, publisher):
            if process.poll() is None:
                process.kill()
                process.wait(timeout=30)
    assert (bag / "metadata.yaml").exists()

    plain = tmp_path / "plain"  # the bag as killed: what recover keeps of it undamaged
    shutil.copytree(bag, plain)
    recover(plain)
    victim = last_file(bag)
    kept, recorded_schemas = messages(plain / victim.name)
    end, last_time = first_chunk(victim)
    data = bytearray(victim.read_bytes())
    data[8:end] = bytes((k * 131 + 7) % 251 for k in range(end - 8))  # header, schemas, channels
    victim.write_bytes(bytes(data))
    expected = [m for m in kept if m[1] > last_time]
    assert expected and len(expected) < len(kept)

    counted = bag_info(bag).recoverable
    report = recover(bag)
    assert report.messages_recovered == len(expected) and not report.messages_skipped
    recovered, schemas = messages(victim)
    assert recovered == expected
    assert schemas == recorded_schemas  # the text the recorder wrote, as the killed file had it
    with BagReader(bag) as reader:
        total = sum(1 for _ in reader.messages())
    assert counted == total
