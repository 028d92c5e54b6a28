"""``walker bag info``'s Recoverable: count is what ``walker bag recover`` then writes (one scan).

Each damage is applied to a finished bag (metadata.yaml present, as after a copy that was cut short
or a medium that went bad); the recovered bag is read back with the ``mcap`` package's reader and
with BagReader, and must hold exactly the messages of the chunks the damage left intact.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

import pytest
from mcap.reader import make_reader
from rclpy.serialization import serialize_message
from std_msgs.msg import String

from walker_analysis.bag.cli import main as bag_main
from walker_analysis.bag.info import bag_info
from walker_analysis.bag.reader import BagReader
from walker_analysis.bag.recover import recover
from walker_analysis.bag.writer import BagWriter

T0 = 1_700_000_000_000_000_000
N = 400
Message = tuple[str, int, bytes]  # topic, log time, data
Chunk = tuple[int, int]  # start, end offset


def payload(k: int) -> bytes:
    return serialize_message(String(data=f"tick {k:06d} " + "x" * (k % 37)))


def garbage(n: int, seed: int = 7) -> bytes:
    return bytes((k * 131 + seed) % 251 for k in range(n))


@pytest.fixture(scope="module")
def intact(
    tmp_path_factory: pytest.TempPathFactory,
) -> tuple[Path, list[Message], list[tuple[Chunk, list[int]]]]:
    """A finished bag, its messages in order, and its chunks with the indexes of their messages."""
    bag = tmp_path_factory.mktemp("intact") / "src"
    with BagWriter(bag, chunk_size=1500) as writer:
        writer.add_topic("/a", "std_msgs/msg/String")
        writer.add_topic("/b", "std_msgs/msg/String")
        for k in range(N):
            writer.write("/a" if k % 3 else "/b", payload(k), T0 + k)
    messages = [("/a" if k % 3 else "/b", T0 + k, payload(k)) for k in range(N)]
    with BagReader(bag) as reader:
        indexes = sorted(reader.summary.chunk_indexes, key=lambda i: i.chunk_start_offset)
    chunks = [
        (
            (i.chunk_start_offset, i.chunk_start_offset + i.chunk_length),
            [k for k in range(N) if i.message_start_time <= T0 + k <= i.message_end_time],
        )
        for i in indexes
    ]
    assert sum(len(ks) for _, ks in chunks) == N and len(chunks) > 15
    return bag, messages, chunks


Damage = Callable[[bytearray, list[Chunk]], tuple[bytes, set[int]]]  # -> new bytes, chunks lost


def _data_end(chunks: list[Chunk]) -> int:
    return chunks[-1][1]


def garbage_in_the_middle(data: bytearray, chunks: list[Chunk]) -> tuple[bytes, set[int]]:
    start, end = chunks[5][0] + 40, chunks[8][0] - 20  # from inside chunk 5 to inside chunk 7's indexes
    data[start:end] = garbage(end - start)
    return bytes(data), {5, 6, 7}


def corrupt_chunk_header(data: bytearray, chunks: list[Chunk]) -> tuple[bytes, set[int]]:
    start = chunks[9][0]
    data[start : start + 9] = b"\x06" + b"\xff" * 8  # the chunk's record length: 2**64 - 1
    return bytes(data), {9}


def bad_crc(data: bytearray, chunks: list[Chunk]) -> tuple[bytes, set[int]]:
    start, end = chunks[11]
    data[(start + end) // 2] ^= 0x5A
    return bytes(data), {11}


def truncated(data: bytearray, chunks: list[Chunk]) -> tuple[bytes, set[int]]:
    start, end = chunks[12]
    return bytes(data[: (start + end) // 2]), set(range(12, len(chunks)))


def without_summary(damage: Damage) -> Damage:
    """``damage``, then the file cut at the end of its data section (summary and footer lost)."""

    def cut(data: bytearray, chunks: list[Chunk]) -> tuple[bytes, set[int]]:
        damaged, lost = damage(data, chunks)
        return damaged[: _data_end(chunks)], lost

    cut.__name__ = f"{damage.__name__}_without_summary"
    return cut


DAMAGES = [
    garbage_in_the_middle,
    without_summary(garbage_in_the_middle),
    corrupt_chunk_header,
    without_summary(corrupt_chunk_header),
    bad_crc,
    without_summary(bad_crc),
    truncated,
]


def mcap_messages(path: Path) -> list[Message]:
    """The messages of one MCAP file as the ``mcap`` package reads them (log-time order)."""
    with open(path, "rb") as stream:
        return [
            (channel.topic, message.log_time, bytes(message.data))
            for _schema, channel, message in make_reader(stream).iter_messages()
        ]


def bag_messages(bag: Path) -> list[Message]:
    with BagReader(bag) as reader:
        return [(m.topic, m.log_time_ns, m.data) for m in reader.messages()]


@pytest.mark.parametrize("damage", DAMAGES, ids=[d.__name__ for d in DAMAGES])
def test_info_counts_exactly_what_recover_writes(
    tmp_path: Path,
    intact: tuple[Path, list[Message], list[tuple[Chunk, list[int]]]],
    damage: Damage,
) -> None:
    source, messages, chunks = intact
    bag = tmp_path / "src"
    shutil.copytree(source, bag)
    mcap = bag / "src_0.mcap"
    content, lost = damage(bytearray(mcap.read_bytes()), [c for c, _ in chunks])
    mcap.write_bytes(content)
    expected = [messages[k] for n, (_, ks) in enumerate(chunks) if n not in lost for k in ks]
    assert 0 < len(expected) < N

    info = bag_info(bag)
    assert info.problems, "the damage must show"
    report = recover(bag)
    assert info.recoverable == report.messages_recovered == len(expected)
    assert mcap_messages(mcap) == expected
    assert bag_messages(bag) == expected
    assert bag_info(bag).problems == ()


def test_info_prints_the_count_recover_keeps(
    tmp_path: Path,
    intact: tuple[Path, list[Message], list[tuple[Chunk, list[int]]]],
    capsys: pytest.CaptureFixture[str],
) -> None:
    source, _, chunks = intact
    bag = tmp_path / "src"
    shutil.copytree(source, bag)
    mcap = bag / "src_0.mcap"
    content, lost = garbage_in_the_middle(bytearray(mcap.read_bytes()), [c for c, _ in chunks])
    mcap.write_bytes(content)
    kept = N - sum(len(chunks[n][1]) for n in lost)
    assert bag_main(["info", str(bag)]) == 1
    assert f"Recoverable:       {kept} of {N} messages" in capsys.readouterr().out
