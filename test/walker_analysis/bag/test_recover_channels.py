"""Recover after the records naming the channels were lost with the summary: metadata.yaml as a source.

The bag: a split bag whose recorder was killed while writing its second file (``run_1.mcap``: no
summary) after garbage hit that file's header and first chunk, which held the String schema and the
channel records of /a and /b. /c (String: its schema record was in the lost chunk) and /j
(JointState: schema and channel later in the file) were added after the first chunk. metadata.yaml
is the one BagWriter (so the recorder) wrote at the split: it lists /a and /b only, and nothing of
run_1.mcap's channel ids but their order.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
from mcap.reader import make_reader
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from walker_analysis.bag.cli import main as bag_main
from walker_analysis.bag.errors import BagFormatError
from walker_analysis.bag.info import bag_info
from walker_analysis.bag.metadata import dump_metadata, parse_metadata
from walker_analysis.bag.msgdefs import MessageDefinitions
from walker_analysis.bag.qos import QosProfile
from walker_analysis.bag.reader import BagReader
from walker_analysis.bag.recover import recover
from walker_analysis.bag.writer import BagWriter

T0 = 1_700_000_000_000_000_000
MS = 1_000_000
Message = tuple[str, int, bytes]
LATCHED = QosProfile(history="keep_last", depth=7, reliability="reliable", durability="transient_local")


def string(k: int) -> bytes:
    return serialize_message(String(data=f"m{k:05d} " + "y" * (k % 23)))


def joint(k: int) -> bytes:
    msg = JointState()
    msg.name = ["theta1"]
    msg.position = [0.01 * k]
    return serialize_message(msg)


def mcap_file(path: Path) -> tuple[list[Message], dict[str, tuple[str, str, bytes, dict[str, str]]]]:
    """The messages of one MCAP file read by the ``mcap`` package, and per topic its schema name,
    schema encoding, schema text and channel metadata."""
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        messages = [(c.topic, m.log_time, bytes(m.data)) for _s, c, m in reader.iter_messages()]
        summary = reader.get_summary()
    assert summary is not None
    topics = {
        c.topic: (s.name, s.encoding, bytes(s.data), dict(c.metadata))
        for c in summary.channels.values()
        if (s := summary.schemas[c.schema_id]) is not None
    }
    return messages, topics


@pytest.fixture(scope="module")
def killed(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    """The finished split bag's parts, the metadata.yaml texts (at the split, final) and what
    run_1.mcap held, by chunk."""
    bag = tmp_path_factory.mktemp("killed") / "run"
    k = 0
    with BagWriter(bag, chunk_size=1500, max_bag_duration=1.0) as writer:
        writer.add_topic("/a", "std_msgs/msg/String", [LATCHED])
        writer.add_topic("/b", "std_msgs/msg/String")
        for k in range(100):
            writer.write("/a" if k % 3 else "/b", string(k), T0 + k * MS)
        at = T0 + 2000 * MS
        for k in range(100, 200):  # the first of these starts run_1.mcap
            writer.write("/a" if k % 3 else "/b", string(k), at + k * MS)
        assert len(writer.file_paths) == 2
        at_split = (bag / "metadata.yaml").read_text()
        writer.add_topic("/c", "std_msgs/msg/String")
        writer.add_topic("/j", "sensor_msgs/msg/JointState")
        for k in range(200, 500):
            topic = ("/a", "/b", "/c", "/j")[k % 4]
            writer.write(topic, joint(k) if topic == "/j" else string(k), at + k * MS)
    final = (bag / "metadata.yaml").read_text()
    second = bag / "run_1.mcap"
    with BagReader(second) as reader:
        indexes = sorted(reader.summary.chunk_indexes, key=lambda i: i.chunk_start_offset)
        held = [(m.topic, m.log_time_ns, m.data) for m in reader.messages()]
    first = indexes[0]
    return {
        "run_0": (bag / "run_0.mcap").read_bytes(),
        "run_1": second.read_bytes(),
        "at_split": at_split,
        "final": final,
        "first_chunk_end": first.chunk_start_offset + first.chunk_length,
        "data_end": max(i.chunk_start_offset + i.chunk_length for i in indexes),
        "chunk_ends": [i.chunk_start_offset + i.chunk_length for i in indexes],
        "after_first_chunk": [m for m in held if m[1] > first.message_end_time],
    }


def reordered(text: str) -> str:
    """metadata.yaml with /b's and /c's entries swapped: its 3rd topic is no longer channel 3."""
    metadata = parse_metadata(text)
    a, b, c, j = metadata.topics_with_message_count
    return dump_metadata(dataclasses.replace(metadata, topics_with_message_count=(a, c, b, j)))


def crashed_bag(root: Path, killed: dict[str, object], metadata: str | None, foreign: bool = False) -> Path:
    bag = root / "run"
    bag.mkdir()
    (bag / "run_0.mcap").write_bytes(killed["run_0"])  # type: ignore[arg-type]
    data = bytearray(killed["run_1"])  # type: ignore[arg-type]
    end = int(killed["first_chunk_end"])  # type: ignore[call-overload]
    start = 8  # the header and the first chunk are lost
    if foreign:  # the header survives, naming another library (same length); the first chunk is lost
        at = data.index(b"compass_walker")
        data[at : at + 14] = b"somebody_else_"
        start = 8 + 9 + int.from_bytes(data[9:17], "little")
    data[start:end] = bytes((k * 131 + 7) % 251 for k in range(end - start))
    (bag / "run_1.mcap").write_bytes(bytes(data[: int(killed["data_end"])]))  # type: ignore[call-overload]
    if metadata is not None:
        (bag / "metadata.yaml").write_text(metadata)
    return bag


# metadata.yaml -> the topics of run_1.mcap recovered, and the channel ids whose messages are skipped
CASES = {
    "at_split": ({"/a", "/b", "/j"}, {3}),  # /c: not listed, its schema lost
    "final": ({"/a", "/b", "/c", "/j"}, set()),  # /c's type from metadata.yaml by its name
    "reordered": ({"/c", "/j"}, {1, 2}),  # order contradicted by /c's channel record: not used
    "none": ({"/j"}, {1, 2, 3}),
    "foreign": ({"/c", "/j"}, {1, 2}),  # another writer's ids need not follow metadata.yaml's order
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_channels_lost_with_the_summary_come_from_metadata_yaml(
    tmp_path: Path, killed: dict[str, object], case: str, capsys: pytest.CaptureFixture[str]
) -> None:
    texts = {
        "at_split": killed["at_split"],
        "final": killed["final"],
        "foreign": killed["final"],
        "none": None,
    }
    texts["reordered"] = reordered(str(killed["final"]))
    bag = crashed_bag(tmp_path, killed, texts[case], foreign=case == "foreign")  # type: ignore[arg-type]
    recovered_topics, skipped_ids = CASES[case]
    held: list[Message] = killed["after_first_chunk"]  # type: ignore[assignment]
    expected = [m for m in held if m[0] in recovered_topics]
    ids = {"/a": 1, "/b": 2, "/c": 3, "/j": 4}
    skipped = {f"#{ids[t]}": sum(1 for m in held if m[0] == t) for t in ids if ids[t] in skipped_ids}

    # info counts as recover keeps (without metadata.yaml it has nothing to describe the bag from)
    counted = bag_info(bag).recoverable if case != "none" else None
    assert bag_main(["recover", str(bag), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["messages_recovered"] == len(expected)
    if case != "none":
        assert counted == 100 + len(expected)  # run_0.mcap's 100 and what recover kept
    assert {k: v for k, v in report["messages_skipped"].items() if k.startswith("#")} == skipped
    assert sorted(u["channel_id"] for u in report["unnamed_channels"]) == sorted(skipped_ids)
    assert (bag / "run_0.mcap").read_bytes() == killed["run_0"]  # the intact file is not rewritten

    messages, topics = mcap_file(bag / "run_1.mcap")
    assert messages == expected
    _, original = mcap_file(bag / "run_0.mcap")
    for topic in recovered_topics & {"/a", "/b"}:  # as the recorder wrote them into run_0.mcap
        assert topics[topic] == original[topic]
    string_text = MessageDefinitions().full_text("std_msgs/msg/String").encode()
    for topic in recovered_topics - {"/j"}:
        assert topics[topic][:3] == ("std_msgs/msg/String", "ros2msg", string_text)
    assert topics["/j"][0] == "sensor_msgs/msg/JointState"
    with BagReader(bag) as reader:
        assert not reader.warnings
        after = [
            (m.topic, m.log_time_ns, m.data) for m in reader.messages() if m.log_time_ns >= T0 + 2000 * MS
        ]
    assert after == expected


def test_skipped_channels_are_reported_in_the_text_summary(
    tmp_path: Path, killed: dict[str, object], capsys: pytest.CaptureFixture[str]
) -> None:
    bag = crashed_bag(tmp_path, killed, str(killed["at_split"]))
    held: list[Message] = killed["after_first_chunk"]  # type: ignore[assignment]
    lost = sum(1 for m in held if m[0] == "/c")
    assert bag_main(["recover", str(bag)]) == 0
    out = capsys.readouterr().out
    assert f"skipped {lost} messages of channel 3: /c: its schema record (id 1) was lost" in out
    assert "metadata.yaml does not list /c" in out


def test_nothing_named_is_nothing_recovered_with_the_count(tmp_path: Path, killed: dict[str, object]) -> None:
    """Only messages of channels no source names survive: an error saying how many, the file kept."""
    bag = crashed_bag(tmp_path, killed, None)
    ends: list[int] = killed["chunk_ends"]  # type: ignore[assignment]
    cut = (bag / "run_1.mcap").read_bytes()[: ends[2]]  # chunks 2 and 3 hold /a and /b only
    (bag / "run_1.mcap").write_bytes(cut)
    with pytest.raises(
        BagFormatError, match=r"nothing recovered.*; \d+ messages of channels no record names"
    ):
        recover(bag)
    assert (bag / "run_1.mcap").read_bytes() == cut
    assert not (bag / "run_1.mcap.damaged").exists()
