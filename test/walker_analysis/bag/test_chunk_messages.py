"""walker_analysis.bag.mcapfile.chunk_messages: the Message records of a chunk, as mcap's own
breakup_chunk reads them, for every compression, and a clear error for damaged bytes."""

from __future__ import annotations

import io
import random

import pytest
from mcap.records import Chunk, Message
from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from walker_analysis.bag.mcapfile import ChunkMessage, chunk_data, chunk_messages


def _chunks(compression: CompressionType) -> list[Chunk]:
    rng = random.Random(3)
    buf = io.BytesIO()
    w = Writer(buf, chunk_size=4096, compression=compression)
    w.start("ros2", "test")
    schema = w.register_schema("std_msgs/msg/String", "ros2msg", b"string data")
    channels = [w.register_channel(f"/t{i}", "cdr", schema) for i in range(3)]
    for k in range(2000):
        data = bytes(rng.randrange(256) for _ in range(rng.choice([0, 1, 7, 40, 300])))
        w.add_message(channels[k % 3], 10 * k + 7, data, 10 * k + 3, sequence=k)
    w.finish()  # type: ignore[no-untyped-call]
    buf.seek(0)
    return [r for r in StreamReader(buf, emit_chunks=True).records if isinstance(r, Chunk)]


@pytest.mark.parametrize("compression", [CompressionType.ZSTD, CompressionType.LZ4, CompressionType.NONE])
def test_the_same_messages_as_breakup_chunk(compression: CompressionType) -> None:
    chunks = _chunks(compression)
    assert len(chunks) > 10
    for chunk in chunks:
        theirs = [r for r in breakup_chunk(chunk, validate_crc=True) if isinstance(r, Message)]
        ours = chunk_messages(chunk)
        assert ours == [
            ChunkMessage(m.channel_id, m.sequence, m.log_time, m.publish_time, bytes(m.data)) for m in theirs
        ]
        assert all(type(m.data) is bytes for m in ours)


def _rebuilt(chunk: Chunk, records: bytes, crc: int | None = None) -> Chunk:
    return Chunk(
        compression="",
        data=records,
        message_start_time=chunk.message_start_time,
        message_end_time=chunk.message_end_time,
        uncompressed_crc=chunk.uncompressed_crc if crc is None else crc,
        uncompressed_size=len(records),
    )


def test_damaged_chunks_raise() -> None:
    chunk = _chunks(CompressionType.NONE)[0]
    records = chunk_data(chunk)
    bad = bytearray(records)
    bad[len(bad) // 2] ^= 0xFF
    with pytest.raises(CRCValidationError):
        chunk_messages(_rebuilt(chunk, bytes(bad)))
    # no CRC to catch it: a record whose length runs past the end, stray bytes, a short message
    with pytest.raises(ValueError, match="runs past the chunk's end"):
        chunk_messages(_rebuilt(chunk, records[:-3], crc=0))
    with pytest.raises(ValueError, match="stray bytes"):
        chunk_messages(_rebuilt(chunk, records + b"\x05\x00", crc=0))
    short = b"\x05" + (4).to_bytes(8, "little") + b"\x00" * 4
    with pytest.raises(ValueError, match="at least 22 expected"):
        chunk_messages(_rebuilt(chunk, short, crc=0))
    # an unknown record type is skipped, as breakup_chunk skips it
    unknown = b"\x7f" + (3).to_bytes(8, "little") + b"abc"
    assert chunk_messages(_rebuilt(chunk, unknown + records, crc=0)) == chunk_messages(chunk)
