"""walker_analysis.bag.chunks: chunk_records + chunk_messages give the Message records of a chunk as
mcap's own breakup_chunk reads them, for every compression, and a clear error for damaged bytes."""

from __future__ import annotations

import io
import random

import pytest
from mcap.data_stream import RecordBuilder
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from walker_analysis.bag.chunks import ChunkDamage, ChunkMessage, chunk_messages, chunk_records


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


def _records(chunk: Chunk) -> bytes:
    """The chunk as the bytes of its record (as a file holds it), through chunk_records."""
    builder = RecordBuilder()
    chunk.write(builder)
    raw = bytes(builder.end())
    return chunk_records(raw, len(raw))


@pytest.mark.parametrize("compression", [CompressionType.ZSTD, CompressionType.LZ4, CompressionType.NONE])
def test_the_same_messages_as_breakup_chunk(compression: CompressionType) -> None:
    chunks = _chunks(compression)
    assert len(chunks) > 10
    for chunk in chunks:
        theirs = [r for r in breakup_chunk(chunk, validate_crc=True) if isinstance(r, Message)]
        ours = chunk_messages(_records(chunk))
        assert ours == [
            ChunkMessage(m.channel_id, m.sequence, m.log_time, m.publish_time, bytes(m.data)) for m in theirs
        ]
        assert all(type(m.data) is bytes for m in ours)


def test_damaged_chunks_raise() -> None:
    chunk = _chunks(CompressionType.NONE)[0]
    records = _records(chunk)
    bad = bytearray(records)
    bad[len(bad) // 2] ^= 0xFF
    with pytest.raises(ChunkDamage, match="CRC mismatch"):
        _records(_rebuilt(chunk, bytes(bad), chunk.uncompressed_crc))
    # no CRC to catch it: a record whose length runs past the end, stray bytes, a short message
    with pytest.raises(ValueError, match="runs past the chunk's end"):
        chunk_messages(records[:-3])
    with pytest.raises(ValueError, match="stray bytes"):
        chunk_messages(records + b"\x05\x00")
    short = b"\x05" + (4).to_bytes(8, "little") + b"\x00" * 4
    with pytest.raises(ValueError, match="at least 22 expected"):
        chunk_messages(short)
    # an unknown record type is skipped, as breakup_chunk skips it
    unknown = b"\x7f" + (3).to_bytes(8, "little") + b"abc"
    assert chunk_messages(unknown + records) == chunk_messages(records)


def _rebuilt(chunk: Chunk, records: bytes, crc: int) -> Chunk:
    return Chunk(
        compression="",
        data=records,
        message_start_time=chunk.message_start_time,
        message_end_time=chunk.message_end_time,
        uncompressed_crc=crc,
        uncompressed_size=len(records),
    )
