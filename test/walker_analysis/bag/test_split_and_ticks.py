"""Split bags (``<dir>_0.mcap``, ``<dir>_1.mcap``, ... as ``ros2 bag record --max-bag-size``
writes them) in every bag tool, and missing ticks counted from the messages' stamps."""

from __future__ import annotations

import json
import random
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from walker_analysis.bag.cli import main as bag_main
from walker_analysis.bag.info import bag_info
from walker_analysis.bag.metadata import read_metadata
from walker_analysis.bag.reader import BagReader
from walker_analysis.bag.recover import recover
from walker_analysis.bag.ticks import TickCounter, count_missing, is_stamped, stamp_ns
from walker_analysis.bag.writer import BagWriter

T0 = 1_700_000_000_000_000_000
RATE = 500.0
STEP = 2_000_000


def joint_state(k: int) -> bytes:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * STEP, 1_000_000_000)
    msg.name = ["theta1", "theta_h"]
    msg.position = [float(k), 0.0]
    return serialize_message(msg)


def clock(k: int) -> bytes:
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = divmod(k * STEP, 1_000_000_000)
    return serialize_message(msg)


def write_split(path: Path, n: int, **options: object) -> list[tuple[str, int, bytes]]:
    written: list[tuple[str, int, bytes]] = []
    with BagWriter(path, chunk_size=4096, **options) as writer:  # type: ignore[arg-type]
        writer.add_topic("/walker/joint_states", "sensor_msgs/msg/JointState")
        writer.add_topic("/walker/heel_strike", "std_msgs/msg/String")
        for k in range(n):
            written.append(("/walker/joint_states", T0 + k * STEP, joint_state(k)))
            if k % 97 == 0:
                written.append(("/walker/heel_strike", T0 + k * STEP, serialize_message(String(data=f"{k}"))))
        for topic, time, data in written:
            writer.write(topic, data, time)
    return written


def test_max_bag_size_splits_like_rosbag2_and_every_tool_reads_the_files_in_order(tmp_path: Path) -> None:
    bag = tmp_path / "run1"
    written = write_split(bag, 3000, max_bag_size=40_000)
    files = sorted(p.name for p in bag.glob("*.mcap"))
    assert len(files) >= 3 and "run1_0.mcap" in files and "run1_1.mcap" in files
    metadata = read_metadata(bag)
    assert metadata.relative_file_paths == tuple(f"run1_{i}.mcap" for i in range(len(files)))
    assert [f.path for f in metadata.files] == list(metadata.relative_file_paths)
    assert sum(f.message_count for f in metadata.files) == metadata.message_count == len(written)
    for before, after in zip(metadata.files, metadata.files[1:], strict=False):
        assert before.starting_time_ns + before.duration_ns < after.starting_time_ns
    with BagReader(bag) as reader:  # the chunks stay under the limit (closing records on top)
        for file in reader.files[:-1]:
            ends = [
                i.chunk_start_offset + i.chunk_length + i.message_index_length
                for i in file.summary.chunk_indexes
            ]
            assert 30_000 < max(ends) < 40_000
    with BagReader(bag) as reader:
        assert [(m.topic, m.log_time_ns, m.data) for m in reader.messages()] == written
        assert len(reader.files) == len(files) and reader.message_count == len(written)
        assert {t.name: t.count for t in reader.topics()} == {
            "/walker/joint_states": 3000,
            "/walker/heel_strike": len(written) - 3000,
        }
        middle = list(reader.messages(topics=["/walker/heel_strike"], start_ns=T0 + 1000 * STEP))
        assert [m.data for m in middle] == [
            d for t, time, d in written if t.endswith("heel_strike") and time >= T0 + 1000 * STEP
        ]
    info = bag_info(bag)
    assert info.files == tuple(files_in_order(bag)) and info.message_count == len(written)
    assert info.missing_ticks == {"/walker/joint_states": 0} and not info.problems
    with AnyReader([bag]) as rosbags:
        assert rosbags.message_count == len(written)
        got = [(c.topic, t, bytes(raw)) for c, t, raw in rosbags.messages()]
    assert got == written


def files_in_order(bag: Path) -> list[str]:
    return list(read_metadata(bag).relative_file_paths)


def test_max_bag_duration_splits_by_log_time(tmp_path: Path) -> None:
    bag = tmp_path / "timed"
    write_split(bag, 1000, max_bag_duration=0.5)  # 2 s of messages at 500 Hz
    metadata = read_metadata(bag)
    assert len(metadata.files) == 4
    assert all(f.duration_ns < 500_000_000 for f in metadata.files)
    assert [f.message_count for f in metadata.files][:3] == [250 + 3, 250 + 3, 250 + 2]


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"max_bag_size": -1}, "max_bag_size"),
        ({"max_bag_size": 100}, "4096"),
        ({"max_bag_size": 1.5}, "integer"),
        ({"max_bag_duration": -2.0}, "max_bag_duration"),
        ({"max_bag_duration": float("nan")}, "finite"),
        ({"max_bag_duration": "1"}, "seconds"),
    ],
)
def test_bad_split_limits_are_refused(tmp_path: Path, options: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        BagWriter(tmp_path / "x", **options)  # type: ignore[arg-type]
    assert not (tmp_path / "x").exists()


def test_split_bag_without_metadata_reads_files_by_index(tmp_path: Path) -> None:
    bag = tmp_path / "many"
    written = write_split(bag, 6000, max_bag_size=20_000)
    assert len(list(bag.glob("*.mcap"))) > 10  # many_10.mcap sorts after many_2.mcap by index
    (bag / "metadata.yaml").unlink()
    with BagReader(bag) as reader:
        assert [(m.topic, m.log_time_ns, m.data) for m in reader.messages()] == written
    assert bag_main(["recover", str(bag)]) == 0  # writes metadata.yaml back
    assert read_metadata(bag).message_count == len(written)


def test_recover_a_split_bag_rewrites_only_the_truncated_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / "cut"
    write_split(bag, 3000, max_bag_size=40_000)
    names = files_in_order(bag)
    last = bag / names[-1]
    intact = {name: (bag / name).read_bytes() for name in names[:-1]}
    last.write_bytes(last.read_bytes()[: last.stat().st_size // 2])
    assert bag_main(["info", str(bag)]) == 1
    assert "truncated" in capsys.readouterr().err
    report = recover(bag)
    assert [f.output.name for f in report.files] == [names[-1]] and report.metadata_rebuilt
    assert {name: (bag / name).read_bytes() for name in names[:-1]} == intact
    with BagReader(bag) as reader:
        assert len(reader.files) == len(names) and not reader.warnings
        assert reader.message_count == read_metadata(bag).message_count


def test_info_lists_every_file_and_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "run2"
    write_split(bag, 2000, max_bag_size=30_000)
    assert bag_main(["info", str(bag), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["files"] == files_in_order(bag) and len(report["files"]) > 1
    assert report["bag_size_bytes"] == sum(p.stat().st_size for p in bag.iterdir())


# --- missing ticks -------------------------------------------------------------------------------
def test_stamped_types_and_cheap_stamps() -> None:
    assert is_stamped("sensor_msgs/msg/JointState", "std_msgs/Header header\nstring[] name\n")
    assert is_stamped("rosgraph_msgs/msg/Clock", "# comment\nbuiltin_interfaces/Time clock\n")
    assert not is_stamped("std_msgs/msg/String", "string data\n")
    assert is_stamped("geometry_msgs/msg/PoseStamped")  # no definition: the known types
    assert stamp_ns(joint_state(1234)) == 1234 * STEP and stamp_ns(clock(77)) == 77 * STEP
    assert stamp_ns(b"\x00\x01\x00\x00") is None


def model_description(rate: float) -> bytes:
    return serialize_message(String(data=json.dumps({"rate": rate, "mode": "lockstep"})))


def test_info_counts_missing_ticks_per_topic(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "lossy"
    dropped_js = {50, 51, 52, 400, 999}
    dropped_clock = set(range(700, 720))
    with BagWriter(bag, chunk_size=4096) as writer:
        writer.add_topic("/walker/model_description", "std_msgs/msg/String")
        writer.add_topic("/walker/joint_states", "sensor_msgs/msg/JointState")
        writer.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        writer.add_topic("/walker/heel_strike", "std_msgs/msg/String")
        writer.write("/walker/model_description", model_description(RATE), T0)
        for k in range(1000):
            if k not in dropped_clock:
                writer.write("/clock", clock(k), T0 + k * STEP)
            if k not in dropped_js:
                writer.write("/walker/joint_states", joint_state(k), T0 + k * STEP + 1)
            if k % 200 == 0:
                writer.write("/walker/heel_strike", serialize_message(String(data="{}")), T0 + k * STEP + 2)
    info = bag_info(bag)
    # k = 999 is the last tick: a loss at the end leaves no hole between received stamps.
    assert info.missing_ticks == {"/walker/joint_states": 4, "/clock": 20}
    assert all(abs(step - STEP) < 1e-6 for step in info.tick_step_ns.values())
    assert bag_main(["info", str(bag)]) == 0
    out = capsys.readouterr().out
    assert "Topic: /clock | Missing: 20 | Grid: 500 Hz" in out
    assert "Topic: /walker/joint_states | Missing: 4 | Grid: 500 Hz" in out
    assert bag_main(["info", str(bag), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["missing_ticks"] == {"/clock": 20, "/walker/joint_states": 4}


def test_topics_off_the_announced_grid_are_not_per_tick() -> None:
    stamps = np.arange(0, 100 * 5 * STEP, 5 * STEP, dtype=np.int64)  # 100 Hz, bag says 500 Hz
    assert count_missing(stamps, [RATE]) == (None, 0)
    assert count_missing(stamps, []) == (5 * STEP, 0)  # no rate known: a regular grid is inferred
    jitter = np.cumsum(np.random.default_rng(1).integers(1, 10 * STEP, 200)).astype(np.int64)
    assert count_missing(jitter, [])[0] is None


def test_streaming_counter_equals_the_array_count() -> None:
    rng = random.Random(7)
    for trial in range(40):
        ticks = [k for k in range(rng.randint(5, 600)) if rng.random() > 0.05 * (trial % 4)]
        if trial % 5 == 0 and len(ticks) > 30:  # a reset of the simulation time in the middle
            ticks = ticks[:20] + [t - ticks[20] for t in ticks[20:]]
        stamps = [t * STEP for t in ticks]
        counter = TickCounter()
        if trial % 2:
            counter.add_rate(RATE)
        for stamp in stamps:
            counter.observe("/t", stamp)
        step, missing = count_missing(np.asarray(stamps, dtype=np.int64), counter.rates)
        assert counter.missing() == ({"/t": missing} if step is not None else {}), trial
