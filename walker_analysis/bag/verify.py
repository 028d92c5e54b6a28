"""Check every chunk of an MCAP file cheaply, and pick the stamps of per-tick topics on the way.

For each chunk (from the summary's chunk index): read the chunk record and its message indexes,
decompress, compare the CRC of the uncompressed records, and check that every message index
entry points at a message record of its channel inside the chunk. All of that is byte slicing,
zlib.crc32 and numpy on the message index arrays: no record is parsed in Python, so a 100 MiB
bag is checked in a fraction of a second (bench/bag_bench.py). Stamps of the channels asked for
are read at the same offsets (bytes 4..12 of the CDR payload, see :mod:`ticks`).

A chunk written without message indexes (by a foreign writer) is checked by decoding it fully.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from mcap.opcode import Opcode
from mcap.records import ChunkIndex

from walker_analysis.bag.chunks import MESSAGE_FIELDS, RECORD_PREFIX, ChunkDamage, chunk_records
from walker_analysis.bag.errors import BagChunkError
from walker_analysis.bag.mcapfile import CHUNK_ERRORS, DECODE_ERRORS, McapFile
from walker_analysis.bag.ticks import NS_PER_S, stamp_ns

_INDEX_HEAD = struct.Struct("<BQHI")  # opcode, length, channel id, records length
_INDEX_ENTRY = np.dtype([("time", "<u8"), ("offset", "<u8")])
_Pair = tuple[npt.NDArray[np.uint64], npt.NDArray[np.int64]]
MESSAGE_HEAD = RECORD_PREFIX.size + MESSAGE_FIELDS.size  # a message record up to its data


@dataclass(frozen=True)
class BadChunk:
    """A chunk that cannot be read: where, why, what it held (counts from its message index)."""

    path: str
    offset: int
    reason: str
    topics: tuple[str, ...]
    start_ns: int
    end_ns: int
    messages: dict[str, int]


@dataclass
class FileCheck:
    """The result of :func:`check_file`: bad chunks, and per channel the (log times, stamps) read."""

    bad_chunks: list[BadChunk] = field(default_factory=list)
    stamps: dict[int, list[tuple[npt.NDArray[np.uint64], npt.NDArray[np.int64]]]] = field(
        default_factory=dict
    )


def _gather(data: npt.NDArray[np.uint8], offsets: npt.NDArray[np.int64], width: int) -> npt.NDArray[np.uint8]:
    """``data[o : o + width]`` for every offset, as rows."""
    rows: npt.NDArray[np.uint8] = data[offsets[:, None] + np.arange(width, dtype=np.int64)]
    return np.ascontiguousarray(rows)


def _message_index(raw: bytes, index: ChunkIndex, channel: int, offset: int) -> npt.NDArray[np.void]:
    at = offset - index.chunk_start_offset
    if at < index.chunk_length or at + _INDEX_HEAD.size > len(raw):
        raise ChunkDamage(f"message index of channel {channel} at byte {offset} is outside the chunk's index")
    opcode, length, channel_id, records = _INDEX_HEAD.unpack_from(raw, at)
    body = at + _INDEX_HEAD.size
    if opcode != Opcode.MESSAGE_INDEX or channel_id != channel or records % 16 or body + records > len(raw):
        raise ChunkDamage(f"message index of channel {channel} at byte {offset} is corrupt")
    del length
    return np.frombuffer(raw, dtype=_INDEX_ENTRY, count=records // 16, offset=body)


def _check_chunk(
    file: McapFile, raw: bytes, index: ChunkIndex, wanted: set[int]
) -> dict[int, tuple[npt.NDArray[np.uint64], npt.NDArray[np.int64]]]:
    data = chunk_records(raw, index.chunk_length)
    array = np.frombuffer(data, dtype=np.uint8)
    found: dict[int, tuple[npt.NDArray[np.uint64], npt.NDArray[np.int64]]] = {}
    for channel, offset in index.message_index_offsets.items():
        entries = _message_index(raw, index, channel, offset)
        if not len(entries):
            continue
        offsets = entries["offset"].astype(np.int64)
        if int(offsets.max()) + MESSAGE_HEAD > len(data):
            raise ChunkDamage(f"the message index of channel {channel} points past the chunk's records")
        head = _gather(array, offsets, 11)
        lengths = head[:, 1:9].view("<u8").ravel()
        channels = head[:, 9:11].view("<u2").ravel()
        if (head[:, 0] != Opcode.MESSAGE).any() or (channels != channel).any():
            raise ChunkDamage(
                f"the message index of channel {channel} points at a record that is not its message"
            )
        if ((offsets + 9 + lengths.astype(np.int64)) > len(data)).any() or (lengths < MESSAGE_HEAD - 9).any():
            raise ChunkDamage(f"a message of channel {channel} runs past the chunk's records")
        if channel in wanted:
            stamped = lengths >= MESSAGE_HEAD - 9 + 12
            if not stamped.all():
                offsets, entries = offsets[stamped], entries[stamped]
            payload = _gather(array, offsets + MESSAGE_HEAD, 12)
            little = (payload[:, 0] == 0) & (payload[:, 1] == 1)
            sec = payload[:, 4:8].view("<i4").ravel().astype(np.int64)
            nanosec = payload[:, 8:12].view("<u4").ravel().astype(np.int64)
            stamps = sec * NS_PER_S + nanosec
            found[channel] = (entries["time"][little], stamps[little])
    if not index.message_index_offsets:
        for message in file.load_chunk(index):
            if message.channel_id in wanted and (stamp := stamp_ns(message.data)) is not None:
                times, stamps = found.get(message.channel_id, (np.empty(0, np.uint64), np.empty(0, np.int64)))
                found[message.channel_id] = (np.append(times, message.log_time), np.append(stamps, stamp))
    return found


def _index_counts(file: McapFile, raw: bytes, index: ChunkIndex) -> dict[str, int]:
    """Messages per topic of a bad chunk, from its message indexes where they are readable."""
    counts: dict[str, int] = {}
    for channel, offset in index.message_index_offsets.items():
        topic = file.summary.channels[channel].topic if channel in file.summary.channels else f"#{channel}"
        try:
            counts[topic] = counts.get(topic, 0) + len(_message_index(raw, index, channel, offset))
        except CHUNK_ERRORS:
            counts.setdefault(topic, 0)
    return counts


def bad_chunk(file: McapFile, index: ChunkIndex, reason: str, raw: bytes | None = None) -> BadChunk:
    """What is known of a bad chunk (``raw``: its record and indexes, read here when None)."""
    if raw is None:
        try:
            raw = file.read_chunk_record(index)
        except BagChunkError:
            raw = b""
    return BadChunk(
        path=str(file.path),
        offset=index.chunk_start_offset,
        reason=reason,
        topics=file.chunk_topics(index),
        start_ns=index.message_start_time,
        end_ns=index.message_end_time,
        messages=_index_counts(file, raw, index) if raw else {},
    )


def check_file(file: McapFile, stamp_channels: set[int] | None = None) -> FileCheck:
    """Check every chunk of ``file``; collect (log time, stamp) of ``stamp_channels``."""
    wanted = stamp_channels or set()
    result = FileCheck()
    for index in sorted(file.summary.chunk_indexes, key=lambda i: i.chunk_start_offset):
        raw = b""
        try:
            raw = file.read_chunk_record(index)
            found = _check_chunk(file, raw, index, wanted)
        except BagChunkError as error:
            result.bad_chunks.append(bad_chunk(file, index, error.reason, raw))
            continue
        except ChunkDamage as error:
            result.bad_chunks.append(bad_chunk(file, index, str(error), raw))
            continue
        except DECODE_ERRORS as error:
            result.bad_chunks.append(bad_chunk(file, index, f"{type(error).__name__}: {error}", raw))
            continue
        for channel, pair in found.items():
            result.stamps.setdefault(channel, []).append(pair)
    return result
