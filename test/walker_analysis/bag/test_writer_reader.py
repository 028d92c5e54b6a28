"""BagWriter -> BagReader round trips, third-party readability (rosbags), refusals, full disk."""

from __future__ import annotations

import errno
import os
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, Vector3Stamped
from mcap.reader import make_reader
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

import walker_analysis.bag._durable as durable_module
from walker_analysis.bag.errors import BagExistsError, BagFormatError, BagWriteError, MessageDefinitionError
from walker_analysis.bag.metadata import read_metadata
from walker_analysis.bag.qos import QosProfile, dump_qos_profiles
from walker_analysis.bag.reader import BagReader
from walker_analysis.bag.recover import recover
from walker_analysis.bag.writer import BagWriter

REPO = Path(__file__).resolve().parents[3]
LATCHED = dump_qos_profiles([QosProfile(depth=1, durability="transient_local")])
T0 = 1_700_000_000_000_000_000


def joint_state(k: int) -> JointState:
    msg = JointState()
    msg.header.stamp = Time(sec=k // 100, nanosec=(k % 100) * 10_000_000)
    msg.header.frame_id = "world"
    msg.name = ["theta1", "theta2"]
    msg.position = [0.1 * k, -0.2 * k]
    msg.velocity = [1.0 + k, 2.0 - k]
    msg.effort = [0.0, 0.5 * k]
    return msg


def pose(k: int) -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = "world"
    msg.pose.position.x = float(k)
    msg.pose.position.z = 0.8
    msg.pose.orientation.w = 1.0
    return msg


def expected_messages(n: int) -> list[tuple[str, str, int, bytes, Any]]:
    """(topic, type, log time, bytes, message) interleaved over four topics, log times increasing."""
    out: list[tuple[str, str, int, bytes, Any]] = []
    for k in range(n):
        t = T0 + k * 1_000_000
        js, ps = joint_state(k), pose(k)
        out.append(("/joint_states", "sensor_msgs/msg/JointState", t, serialize_message(js), js))
        out.append(("/com_pose", "geometry_msgs/msg/PoseStamped", t + 1, serialize_message(ps), ps))
        if k % 5 == 0:
            force = Vector3Stamped()
            force.header.frame_id = "world"
            force.vector.x, force.vector.z = 0.5 * k, -9.81
            out.append(("/f_g", "geometry_msgs/msg/Vector3Stamped", t + 1, serialize_message(force), force))
        if k % 10 == 0:
            clock = Clock()
            clock.clock = Time(sec=k, nanosec=5)
            out.append(("/clock", "rosgraph_msgs/msg/Clock", t + 2, serialize_message(clock), clock))
    model = String(data='{"radius": 0.1, "mass": 5.0}')
    out.insert(0, ("/walker/model", "std_msgs/msg/String", T0 - 5, serialize_message(model), model))
    return out


def write_bag(directory: Path, messages: list[tuple[str, str, int, bytes, Any]], **options: Any) -> BagWriter:
    with BagWriter(directory, **options) as writer:
        for topic, type_name, _t, _data, _msg in messages:
            if topic not in writer.topics:
                writer.add_topic(topic, type_name, LATCHED if topic == "/walker/model" else "")
        for topic, _type_name, t, data, _msg in messages:
            writer.write(topic, data, t)
    return writer


@pytest.mark.parametrize("compression", ["none", "zstd", "lz4"])
def test_round_trip_is_byte_identical_in_log_time_order(tmp_path: Path, compression: str) -> None:
    messages = expected_messages(300)
    bag = tmp_path / "run"
    write_bag(bag, messages, chunk_size=8 * 1024, compression=compression)
    assert sorted(os.listdir(bag)) == ["metadata.yaml", "run_0.mcap"]
    with BagReader(bag) as reader:
        got = list(reader.messages())
        ordered = sorted(messages, key=lambda m: m[2])
        assert [(m.topic, m.type, m.log_time_ns, m.data) for m in got] == [
            (a, b, c, d) for a, b, c, d, _ in ordered
        ]
        topics = {t.name: t for t in reader.topics()}
        assert topics["/joint_states"].count == 300 and topics["/clock"].count == 30
        assert topics["/walker/model"].qos[0].durability == "transient_local"
        assert topics["/joint_states"].type_description_hash.startswith("RIHS01_")
        assert reader.chunk_count > 5
    # Bare .mcap file opens the same way.
    with BagReader(bag / "run_0.mcap") as bare:
        assert bare.message_count == len(messages)


def test_mcap_file_follows_the_ros2_profile(tmp_path: Path) -> None:
    bag = tmp_path / "profile"
    write_bag(bag, expected_messages(20))
    with open(bag / "profile_0.mcap", "rb") as stream:
        reader = make_reader(stream)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == 20 * 2 + 4 + 2 + 1
        assert summary.chunk_indexes and all(i.message_index_offsets for i in summary.chunk_indexes)
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            assert channel.message_encoding == "cdr" and schema.encoding == "ros2msg"
            assert set(channel.metadata) == {"offered_qos_profiles", "topic_type_hash"}
        names = {m.name: m.metadata for m in reader.iter_metadata()}
        assert names["rosbag2"]["ROS_DISTRO"] == "jazzy"
        assert "message_count: 47" in names["rosbag2"]["serialized_metadata"]


def test_rosbags_reads_the_bag_and_messages_are_equal(tmp_path: Path) -> None:
    messages = expected_messages(50)
    bag = tmp_path / "thirdparty"
    write_bag(bag, messages, chunk_size=4096)
    jazzy = get_typestore(Stores.ROS2_JAZZY)
    # A typestore built only from the definitions stored in the bag must decode it too.
    from_bag = get_typestore(Stores.EMPTY)
    with RosbagsReader(bag) as reader:
        assert reader.message_count == len(messages)
        assert {c.topic: c.msgcount for c in reader.connections}["/joint_states"] == 50
        for connection in reader.connections:
            from_bag.register(get_types_from_msg(connection.msgdef.data, connection.msgtype))
        got = list(reader.messages())
    ordered = sorted(messages, key=lambda m: m[2])
    assert len(got) == len(ordered)
    for (connection, timestamp, raw), (topic, type_name, t, data, original) in zip(got, ordered, strict=True):
        assert (connection.topic, connection.msgtype, timestamp, raw) == (topic, type_name, t, data)
        for store in (jazzy, from_bag):
            decoded = store.deserialize_cdr(raw, type_name)
            if type_name == "sensor_msgs/msg/JointState":
                assert list(decoded.name) == list(original.name)
                assert list(decoded.position) == list(original.position)
                assert list(decoded.effort) == list(original.effort)
                assert decoded.header.stamp.nanosec == original.header.stamp.nanosec
            elif type_name == "geometry_msgs/msg/PoseStamped":
                assert decoded.pose.position.x == original.pose.position.x
                assert decoded.header.frame_id == "world"
            elif type_name == "geometry_msgs/msg/Vector3Stamped":
                assert (decoded.vector.x, decoded.vector.z) == (original.vector.x, -9.81)
            elif type_name == "rosgraph_msgs/msg/Clock":
                assert (decoded.clock.sec, decoded.clock.nanosec) == (original.clock.sec, 5)
            else:
                assert decoded.data == original.data


def test_metadata_yaml_counts_equal_the_mcap_file(tmp_path: Path) -> None:
    messages = expected_messages(120)
    bag = tmp_path / "counts"
    write_bag(bag, messages, chunk_size=2048)
    metadata = read_metadata(bag)
    with BagReader(bag) as reader:
        assert metadata.message_count == reader.message_count == len(messages)
        assert metadata.starting_time_ns == reader.start_ns == T0 - 5
        assert metadata.end_time_ns == reader.end_ns
        assert metadata.relative_file_paths == ("counts_0.mcap",)
        assert metadata.files[0].message_count == len(messages)
        for topic in reader.topics():
            info = metadata.topic(topic.name)
            assert info is not None and info.message_count == topic.count
            assert info.topic_metadata.type == topic.type
            assert info.topic_metadata.offered_qos_profiles == topic.qos


def test_messages_filters_by_topic_and_half_open_time_range(tmp_path: Path) -> None:
    messages = expected_messages(100)
    bag = tmp_path / "filter"
    write_bag(bag, messages, chunk_size=1024)
    start, stop = T0 + 10 * 1_000_000, T0 + 20 * 1_000_000
    with BagReader(bag) as reader:
        got = list(reader.messages(topics=["/joint_states"], start_ns=start, stop_ns=stop))
    assert [m.log_time_ns for m in got] == [T0 + k * 1_000_000 for k in range(10, 20)]


def test_refuses_to_overwrite_existing_directory(tmp_path: Path) -> None:
    bag = tmp_path / "exists"
    bag.mkdir()
    (bag / "precious.txt").write_text("keep me")
    with pytest.raises(BagExistsError, match="already exists"):
        BagWriter(bag)
    assert os.listdir(bag) == ["precious.txt"]
    write_bag(tmp_path / "done", expected_messages(3))
    with pytest.raises(BagExistsError):
        BagWriter(tmp_path / "done")


def test_misuse_raises_bag_write_error(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "misuse") as writer:
        writer.add_topic("/a", "std_msgs/msg/String")
        assert writer.add_topic("/a", "std_msgs/msg/String") == 1
        with pytest.raises(BagWriteError, match="already std_msgs/msg/String"):
            writer.add_topic("/a", "geometry_msgs/msg/PoseStamped")
        with pytest.raises(BagWriteError, match="was not added"):
            writer.write("/b", b"\x00\x01\x00\x00", 1)
        with pytest.raises(BagWriteError, match="outside"):
            writer.write("/a", b"\x00\x01\x00\x00", -1)
        with pytest.raises(MessageDefinitionError):
            writer.add_topic("/c", "no_such_pkg/msg/Thing")
        # An unknown type can still be recorded with an empty definition.
        writer.add_topic("/c", "no_such_pkg/msg/Thing", message_definition="")
        writer.write("/c", b"\x00\x01\x00\x00\x01\x02", 2)
    with pytest.raises(BagWriteError, match="closed"):
        writer.write("/a", b"", 3)
    with BagReader(tmp_path / "misuse") as reader:
        assert [t.type for t in reader.topics()] == ["std_msgs/msg/String", "no_such_pkg/msg/Thing"]


def test_flush_makes_every_message_so_far_survive_a_crash(tmp_path: Path) -> None:
    bag = tmp_path / "flushed"
    writer = BagWriter(bag)  # 1 MiB chunks: nothing reaches the file without flush
    writer.add_topic("/a", "std_msgs/msg/String")
    for k in range(10):
        writer.write("/a", serialize_message(String(data=f"m{k}")), T0 + k)
    writer.flush()
    snapshot = (bag / "flushed_0.mcap").read_bytes()  # what a SIGKILL right now would leave
    writer.close()
    crashed = tmp_path / "crashed"
    crashed.mkdir()
    (crashed / "crashed_0.mcap").write_bytes(snapshot)
    report = recover(crashed)
    assert report.messages_recovered == 10


def test_full_disk_raises_names_the_path_and_keeps_a_recoverable_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    budget = {"bytes": 20_000}

    def limited_write(fd: int, data: memoryview) -> int:
        if budget["bytes"] <= 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        n = min(len(data), budget["bytes"])
        budget["bytes"] -= n
        return os.write(fd, data[:n])

    monkeypatch.setattr(durable_module, "_write_fd", limited_write)
    bag = tmp_path / "full"
    writer = BagWriter(bag, chunk_size=2048)
    writer.add_topic("/a", "std_msgs/msg/String")
    written = 0
    with pytest.raises(BagWriteError, match="disk full") as info:
        for k in range(100_000):
            writer.write("/a", serialize_message(String(data="x" * 100 + str(k))), T0 + k)
            written += 1
    assert str(bag / "full_0.mcap") in str(info.value) and "walker bag recover" in str(info.value)
    assert writer.failed is not None
    with pytest.raises(BagWriteError):
        writer.write("/a", b"", T0)
    assert writer.close() is None
    monkeypatch.undo()
    with pytest.raises(BagFormatError, match="walker bag recover"):
        BagReader(bag)
    report = recover(bag)
    # Everything but the chunk that did not fit survives.
    assert 0 < report.messages_recovered <= written
    assert written - report.messages_recovered < 40
    with BagReader(bag) as reader:
        assert reader.message_count == report.messages_recovered
        data = [m.data for m in reader.messages()]
    assert data == [serialize_message(String(data="x" * 100 + str(k))) for k in range(len(data))]


def test_real_file_size_limit_is_reported_as_disk_full(tmp_path: Path) -> None:
    """A real failing os.write (RLIMIT_FSIZE -> EFBIG after a partial write), in a subprocess."""
    script = textwrap.dedent(
        f"""
        import resource, signal, sys
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (50_000, 50_000))
        from walker_analysis.bag.writer import BagWriter
        from walker_analysis.bag.errors import BagWriteError
        w = BagWriter({str(tmp_path / "limited")!r}, chunk_size=4096)
        w.add_topic("/a", "std_msgs/msg/String")
        try:
            for k in range(10**6):
                w.write("/a", bytes([0, 1, 0, 0]) + k.to_bytes(8, "little") * 20, k)
        except BagWriteError as e:
            print(e)
            sys.exit(3)
        """
    )
    done = subprocess.run(
        [sys.executable, "-c", script],
        env={**os.environ, "PYTHONPATH": str(REPO)},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 3, done.stderr
    assert "disk full" in done.stdout and "limited_0.mcap" in done.stdout
    size = (tmp_path / "limited" / "limited_0.mcap").stat().st_size
    assert size <= 50_000
    report = recover(tmp_path / "limited")
    assert report.messages_recovered > 100
