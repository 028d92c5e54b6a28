"""Recovery of killed writers' files, and clear errors for corrupt or foreign files."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from mcap.writer import Writer
from rclpy.serialization import serialize_message
from std_msgs.msg import String

from walker_analysis.bag.errors import BagError, BagFormatError, BagTruncatedError
from walker_analysis.bag.reader import BagReader
from walker_analysis.bag.recover import recover
from walker_analysis.bag.writer import BagWriter

REPO = Path(__file__).resolve().parents[3]
T0 = 1_700_000_000_000_000_000


def payload(k: int) -> bytes:
    return serialize_message(String(data=f"tick {k:06d} " + "x" * (k % 37)))


@pytest.fixture(scope="module")
def intact(tmp_path_factory: pytest.TempPathFactory) -> tuple[bytes, list[tuple[int, int, int]]]:
    """An intact bag's MCAP bytes and its chunks as (start, end, message count)."""
    bag = tmp_path_factory.mktemp("intact") / "src"
    with BagWriter(bag, chunk_size=1500) as writer:
        writer.add_topic("/a", "std_msgs/msg/String")
        writer.add_topic("/b", "std_msgs/msg/String")
        for k in range(400):
            writer.write("/a" if k % 3 else "/b", payload(k), T0 + k)
    data = (bag / "src_0.mcap").read_bytes()
    with BagReader(bag) as reader:
        times = [m.log_time_ns for m in reader.messages()]
        indexes = reader.summary.chunk_indexes
    # Log times are unique and increasing, so a chunk's time range tells its messages.
    chunks = [
        (
            i.chunk_start_offset,
            i.chunk_start_offset + i.chunk_length,
            sum(1 for t in times if i.message_start_time <= t <= i.message_end_time),
        )
        for i in indexes
    ]
    assert sum(c for _, _, c in chunks) == 400 and len(chunks) > 15
    return data, chunks


def _crashed_bag(root: Path, name: str, content: bytes) -> Path:
    bag = root / name
    bag.mkdir()
    (bag / f"{name}_0.mcap").write_bytes(content)
    return bag


def test_every_truncation_point_keeps_all_complete_chunks(
    tmp_path: Path, intact: tuple[bytes, list[tuple[int, int, int]]]
) -> None:
    data, chunks = intact
    data_end = chunks[-1][1]
    cuts = sorted(
        {*range(9, data_end, 211), *(end for _, end, _ in chunks), *(end - 1 for _, end, _ in chunks)}
    )
    for n, cut in enumerate(cuts):
        bag = _crashed_bag(tmp_path, f"cut{n}", data[:cut])
        with pytest.raises(BagTruncatedError, match="walker bag recover"):
            BagReader(bag)
        expected = sum(count for _, end, count in chunks if end <= cut)
        if expected == 0 and cut != chunks[0][0]:  # a cut header or first chunk: nothing to keep
            with pytest.raises(BagFormatError, match="nothing recovered"):
                recover(bag)
            assert (bag / f"cut{n}_0.mcap").read_bytes() == data[:cut]  # left as it was
            assert not (bag / f"cut{n}_0.mcap.damaged").exists()
            continue
        report = recover(bag)
        assert report.messages_recovered == expected, f"cut at byte {cut}"
        assert report.bytes_total == cut and report.bytes_dropped == cut - report.bytes_kept
        assert (bag / f"cut{n}_0.mcap.damaged").read_bytes() == data[:cut]  # original kept intact
        with BagReader(bag) as reader:
            got = [m.data for m in reader.messages()]
        assert got == [payload(k) for k in range(expected)]
        assert (bag / "metadata.yaml").exists()


def test_recover_leaves_an_intact_bag_alone_and_refuses_to_clobber(
    tmp_path: Path, intact: tuple[bytes, list[tuple[int, int, int]]]
) -> None:
    data, _ = intact
    bag = _crashed_bag(tmp_path, "ok", data)
    report = recover(bag)  # an intact MCAP without metadata.yaml: only metadata.yaml is written
    assert not report.already_intact and report.metadata_rebuilt and not report.files
    assert not (bag / "ok_0.mcap.damaged").exists() and (bag / "ok_0.mcap").read_bytes() == data
    assert recover(bag).already_intact
    broken = _crashed_bag(tmp_path, "twice", data[: len(data) // 2])
    recover(broken)
    (broken / "twice_0.mcap").write_bytes(data[: len(data) // 3])
    with pytest.raises(BagError, match="earlier recovery"):
        recover(broken)
    assert (broken / "twice_0.mcap").read_bytes() == data[: len(data) // 3]


def test_recover_a_bare_mcap_file(tmp_path: Path, intact: tuple[bytes, list[tuple[int, int, int]]]) -> None:
    data, chunks = intact
    path = tmp_path / "bare.mcap"
    path.write_bytes(data[: chunks[5][1] + 3])
    report = recover(path)
    assert report.messages_recovered == sum(c for _, _, c in chunks[:6])
    assert not (tmp_path / "metadata.yaml").exists()
    with BagReader(path) as reader:
        assert reader.message_count == report.messages_recovered


def test_corrupt_chunk_in_a_truncated_file_is_skipped_and_the_rest_kept(
    tmp_path: Path, intact: tuple[bytes, list[tuple[int, int, int]]]
) -> None:
    data, chunks = intact
    start, end, lost = chunks[10]
    damaged = bytearray(data[: chunks[-1][1]])
    damaged[(start + end) // 2] ^= 0xFF  # flips a byte of chunk 10's records: its CRC no longer matches
    bag = _crashed_bag(tmp_path, "flip", bytes(damaged))
    report = recover(bag)
    assert report.messages_recovered == 400 - lost
    [skipped] = report.skipped_chunks
    assert skipped.offset == start and "CRC" in skipped.reason
    assert sum(skipped.messages.values()) == lost and set(skipped.messages) <= {"/a", "/b"}


def test_sigkilled_writer_process_is_recovered(tmp_path: Path) -> None:
    bag = tmp_path / "killed"
    script = textwrap.dedent(
        f"""
        import sys, time
        from walker_analysis.bag.writer import BagWriter
        w = BagWriter({str(bag)!r}, chunk_size=4096)
        w.add_topic("/a", "std_msgs/msg/String")
        from rclpy.serialization import serialize_message
        from std_msgs.msg import String
        k = 0
        while True:
            w.write("/a", serialize_message(String(data=f"tick {{k:06d}} " + "x" * (k % 37))), {T0} + k)
            if k == 3000:
                print("ready", flush=True)
            k += 1
            if k % 200 == 0:
                time.sleep(0.001)
        """
    )
    process = subprocess.Popen(
        [sys.executable, "-c", script],
        env={**os.environ, "PYTHONPATH": str(REPO)},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        assert process.stdout is not None
        assert process.stdout.readline().strip() == b"ready", process.stderr.read() if process.stderr else ""
        time.sleep(0.05)
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=10)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert not (bag / "metadata.yaml").exists()
    report = recover(bag)
    assert report.messages_recovered > 3000 - 60  # all but (at most) the chunk being filled
    with BagReader(bag) as reader:
        got = [m.data for m in reader.messages()]
    assert got == [payload(k) for k in range(len(got))]


def _foreign_mcap(profile: str, encoding: str, schema_encoding: str) -> bytes:
    stream = io.BytesIO()
    writer = Writer(stream)
    writer.start(profile=profile, library="test")
    schema = writer.register_schema("Thing", schema_encoding, b'{"type": "object"}')
    channel = writer.register_channel("/thing", encoding, schema)
    writer.add_message(channel, 1, b"{}", 1)
    writer.finish()
    return stream.getvalue()


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (b"", "not an MCAP file"),
        (b"hello, I am a text file\n" * 20, "not an MCAP file"),
        (json.dumps({"a": 1}).encode(), "not an MCAP file"),
        (b"SQLite format 3\x00" + bytes(100), "not an MCAP file"),
        (_foreign_mcap("", "json", "jsonschema"), "profile is ''"),
        (_foreign_mcap("ros2", "json", "jsonschema"), "encoding 'json', expected 'cdr'"),
        (_foreign_mcap("ros2", "cdr", "jsonschema"), "expected 'ros2msg'"),
    ],
)
def test_foreign_or_corrupt_files_raise_bag_format_error(tmp_path: Path, content: bytes, match: str) -> None:
    path = tmp_path / "foreign.mcap"
    path.write_bytes(content)
    with pytest.raises(BagFormatError, match=match):
        BagReader(path)


def test_recover_refuses_non_mcap_and_foreign_profile(tmp_path: Path) -> None:
    text = tmp_path / "notes.mcap"
    text.write_bytes(b"not a bag")
    with pytest.raises(BagFormatError, match="nothing to recover"):
        recover(text)
    assert text.read_bytes() == b"not a bag"
    foreign = tmp_path / "foreign.mcap"
    content = _foreign_mcap("", "json", "jsonschema")
    foreign.write_bytes(content[: len(content) - 40])
    with pytest.raises(BagFormatError, match="profile"):
        recover(foreign)
    assert foreign.read_bytes() == content[: len(content) - 40]  # restored untouched
    assert not foreign.with_name("foreign.mcap.damaged").exists()


def test_corrupt_compressed_chunk_reads_as_bag_format_error(tmp_path: Path) -> None:
    bag = tmp_path / "zstd"
    with BagWriter(bag, chunk_size=2048, compression="zstd") as writer:
        writer.add_topic("/a", "std_msgs/msg/String")
        for k in range(300):
            writer.write("/a", payload(k), T0 + k)
    with BagReader(bag) as reader:
        index = reader.summary.chunk_indexes[3]
    mcap = bag / "zstd_0.mcap"
    data = bytearray(mcap.read_bytes())
    middle = index.chunk_start_offset + index.chunk_length - index.compressed_size // 2
    data[middle : middle + 8] = bytes(8)
    mcap.write_bytes(bytes(data))
    with (
        BagReader(bag) as reader,
        pytest.raises(BagFormatError, match=f"chunk at byte {index.chunk_start_offset} is corrupt"),
    ):
        list(reader.messages())
    report = recover(bag, force=True)
    assert [s.offset for s in report.skipped_chunks] == [index.chunk_start_offset]
    with BagReader(bag) as reader:
        assert (
            reader.message_count
            == report.messages_recovered
            == 300 - sum(report.skipped_chunks[0].messages.values())
        )
