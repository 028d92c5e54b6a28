"""McapFile: one storage file of a bag (header, summary, chunks), every decoding failure a BagError.

Opening reads only the header, footer and summary section. :meth:`McapFile.load_chunk` reads
one chunk record, decompresses it, checks its CRC and splits it into records; any failure of
that (mcap's own errors, struct/zlib/zstd/lz4 errors, OverflowError on absurd lengths, ...)
becomes a :class:`BagChunkError` naming the file, the chunk's byte offset and the topics and
log-time range the chunk index says it holds.
"""

from __future__ import annotations

import heapq
import struct
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import IO, NamedTuple

from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Channel, ChunkIndex, Footer, Header, Message, Metadata, Schema, Statistics
from mcap.stream_reader import StreamReader
from mcap.summary import Summary

from walker_analysis.bag.chunks import RECORD_PREFIX, ChunkDamage, ChunkMessage, chunk_messages, chunk_records
from walker_analysis.bag.errors import BagChunkError, BagFormatError, BagNotFoundError, BagTruncatedError
from walker_analysis.bag.layout import permission_error, require_regular_file

MCAP_MAGIC = b"\x89MCAP0\r\n"
FOOTER_RECORD_SIZE = 1 + 8 + 8 + 8 + 4
ROS2_PROFILE = "ros2"
MESSAGE_ENCODING = "cdr"
SCHEMA_ENCODINGS = frozenset({"ros2msg", "ros2idl", ""})


def _decompression_errors() -> tuple[type[BaseException], ...]:
    errors: list[type[BaseException]] = []
    try:
        from zstandard import ZstdError

        errors.append(ZstdError)
    except ImportError:  # pragma: no cover - zstandard comes with the mcap requirements here
        pass
    return tuple(errors)


# What decoding damaged bytes can raise: the MCAP library's errors (EndOfFile, CRC mismatch, ...),
# struct/zlib/zstd errors, lz4's RuntimeError, OverflowError/MemoryError for absurd lengths
# (BytesIO.read(2**64 - 1)), KeyError/IndexError for ids and offsets that point nowhere.
DECODE_ERRORS: tuple[type[BaseException], ...] = (
    McapError,
    struct.error,
    zlib.error,
    ValueError,
    KeyError,
    IndexError,
    EOFError,
    RuntimeError,
    OverflowError,
    MemoryError,
    TypeError,
    UnicodeDecodeError,
    *_decompression_errors(),
)
READ_ERRORS: tuple[type[BaseException], ...] = (*DECODE_ERRORS, OSError)
CHUNK_ERRORS: tuple[type[BaseException], ...] = (ChunkDamage, *DECODE_ERRORS)  # what a chunk's bytes raise


class RawMessage(NamedTuple):
    """A message as stored: log time, position (chunk offset, index), channel id, CDR bytes.

    Tuples order by log time, then file position (the heap merge relies on it).
    """

    log_time_ns: int
    chunk_offset: int
    position: int
    channel_id: int
    data: bytes


def recover_hint(target: Path) -> str:
    """The advice for a bag whose MCAP file lacks its summary."""
    return f"run `walker bag recover {target}`"


def check_magic(stream: IO[bytes], path: Path, size: int, hint: str) -> None:
    """BagFormatError unless the file starts with MCAP magic; BagTruncatedError unless it has a footer."""
    stream.seek(0)
    head = stream.read(len(MCAP_MAGIC))
    if head != MCAP_MAGIC:
        shown = head[:8].hex() if head else "an empty file"
        raise BagFormatError(
            f"{path}: not an MCAP file (expected magic 89 4d 43 41 50 30 0d 0a at byte 0, found {shown})",
            path,
            0,
        )
    minimum = 2 * len(MCAP_MAGIC) + FOOTER_RECORD_SIZE
    stream.seek(max(0, size - len(MCAP_MAGIC)))
    tail = stream.read(len(MCAP_MAGIC))
    if size < minimum or tail != MCAP_MAGIC:
        raise BagTruncatedError(
            f"{path}: MCAP file is truncated (no footer/summary at the end, {size} bytes): its writer was "
            f"probably killed or the copy is incomplete; {hint}",
            path,
            size,
        )
    footer_at = size - len(MCAP_MAGIC) - FOOTER_RECORD_SIZE
    stream.seek(footer_at)
    if stream.read(1) != b"\x02":
        raise BagTruncatedError(
            f"{path}: MCAP file does not end with a footer record (byte {footer_at}); {hint}", path, size
        )


class McapFile:
    """One ros2-profile MCAP file. ``hint`` ends the errors (what to run to repair the bag)."""

    def __init__(self, path: Path, hint: str, *, allow_scan: bool = True) -> None:
        self.path = path
        self._hint = hint
        require_regular_file(path)
        try:
            # Closed by close(): the stream lives as long as the file object.
            self._stream: IO[bytes] = open(path, "rb")  # noqa: SIM115
        except PermissionError:
            raise permission_error(path, "read the MCAP file") from None
        except OSError as error:
            raise BagNotFoundError(f"{path}: cannot open: {error.strerror}", path) from None
        try:
            self.size_bytes = path.stat().st_size
            check_magic(self._stream, path, self.size_bytes, hint)
            self._stream.seek(0)
            self._reader = SeekingReader(self._stream)
            self.header = self._read_header()
            self.summary = self._read_summary(allow_scan)
            self._check_ros2()
        except OSError as error:
            self._stream.close()
            raise BagFormatError(f"{path}: cannot read: {error.strerror or error}", path) from None
        except BaseException:
            self._stream.close()
            raise
        self.types = {
            channel_id: (schema.name if (schema := self.summary.schemas.get(channel.schema_id)) else "")
            for channel_id, channel in self.summary.channels.items()
        }

    # -- opening --------------------------------------------------------------------------------
    def _read_header(self) -> Header:
        try:
            header = self._reader.get_header()
        except DECODE_ERRORS as error:
            raise BagFormatError(f"{self.path}: cannot read the MCAP header: {error}", self.path, 8) from None
        if not isinstance(header, Header):
            raise BagFormatError(f"{self.path}: the first record is not an MCAP header", self.path, 8)
        if header.profile != ROS2_PROFILE:
            raise BagFormatError(
                f"{self.path}: MCAP profile is {header.profile!r}, expected 'ros2' (not a ROS 2 bag)",
                self.path,
                8,
            )
        return header

    def _read_summary(self, allow_scan: bool) -> Summary:
        try:
            summary: Summary | None = self._reader.get_summary()
        except DECODE_ERRORS as error:
            raise BagFormatError(
                f"{self.path}: the MCAP summary section is corrupt ({error}); {self._hint}", self.path
            ) from None
        if summary is not None and summary.statistics is not None:
            return summary
        if not allow_scan:
            raise BagFormatError(
                f"{self.path}: MCAP file has no summary section (written without index); {self._hint}",
                self.path,
            )
        return self._scan_summary()

    def _scan_summary(self) -> Summary:
        """A summary built by reading the whole file (an MCAP written without summary section)."""
        summary = Summary()
        stats = Statistics(
            message_count=0,
            schema_count=0,
            channel_count=0,
            attachment_count=0,
            metadata_count=0,
            chunk_count=0,
            message_start_time=0,
            message_end_time=0,
            channel_message_counts={},
        )
        self._stream.seek(0)
        try:
            for record in StreamReader(self._stream).records:
                if isinstance(record, Schema):
                    summary.schemas[record.id] = record
                elif isinstance(record, Channel):
                    summary.channels[record.id] = record
                elif isinstance(record, Footer):
                    break
                elif isinstance(record, Message):
                    if stats.message_count == 0:
                        stats.message_start_time = stats.message_end_time = record.log_time
                    stats.message_start_time = min(stats.message_start_time, record.log_time)
                    stats.message_end_time = max(stats.message_end_time, record.log_time)
                    stats.message_count += 1
                    counts = stats.channel_message_counts
                    counts[record.channel_id] = counts.get(record.channel_id, 0) + 1
        except DECODE_ERRORS as error:
            raise BagFormatError(
                f"{self.path}: corrupt MCAP data ({error}); {self._hint}", self.path
            ) from None
        summary.statistics = stats
        return summary

    def _check_ros2(self) -> None:
        for channel in self.summary.channels.values():
            if channel.message_encoding != MESSAGE_ENCODING:
                raise BagFormatError(
                    f"{self.path}: channel {channel.topic} has message encoding "
                    f"{channel.message_encoding!r}, expected 'cdr' (not a ROS 2 bag)",
                    self.path,
                )
            schema = self.summary.schemas.get(channel.schema_id)
            if schema is None:
                raise BagFormatError(
                    f"{self.path}: channel {channel.topic} has no schema (id {channel.schema_id}); "
                    "a ROS 2 bag names the message type in the schema",
                    self.path,
                )
            if schema.encoding not in SCHEMA_ENCODINGS:
                raise BagFormatError(
                    f"{self.path}: schema {schema.name} has encoding {schema.encoding!r}, expected "
                    "'ros2msg' or 'ros2idl' (not a ROS 2 bag)",
                    self.path,
                )

    def close(self) -> None:
        self._stream.close()

    # -- queries --------------------------------------------------------------------------------
    @property
    def statistics(self) -> Statistics:
        stats = self.summary.statistics
        assert stats is not None  # _read_summary guarantees it
        return stats

    def topic_counts(self) -> dict[str, int]:
        """Messages per topic, from the statistics."""
        counts: dict[str, int] = {}
        for channel_id, count in self.statistics.channel_message_counts.items():
            channel = self.summary.channels.get(channel_id)
            if channel is not None:
                counts[channel.topic] = counts.get(channel.topic, 0) + int(count)
        return counts

    def chunk_topics(self, index: ChunkIndex) -> tuple[str, ...]:
        """The topics whose messages chunk ``index`` holds (from its message index offsets)."""
        names = {
            self.summary.channels[c].topic for c in index.message_index_offsets if c in self.summary.channels
        }
        return tuple(sorted(names))

    def mcap_metadata(self) -> dict[str, dict[str, str]]:
        """The MCAP metadata records by name (e.g. ``rosbag2``: serialized_metadata, ROS_DISTRO)."""
        result: dict[str, dict[str, str]] = {}
        try:
            for record in self._reader.iter_metadata():
                if isinstance(record, Metadata):
                    result[record.name] = dict(record.metadata)
        except READ_ERRORS:
            return result
        return result

    # -- chunks ---------------------------------------------------------------------------------
    def chunk_error(self, index: ChunkIndex, reason: str) -> BagChunkError:
        topics = self.chunk_topics(index)
        return BagChunkError(
            f"{self.path}: chunk at byte {index.chunk_start_offset} is corrupt ({reason}); it holds "
            f"messages of {', '.join(topics) or 'no topic'} logged {index.message_start_time}.."
            f"{index.message_end_time} ns; `walker bag recover --force` keeps every other chunk",
            self.path,
            index.chunk_start_offset,
            topics,
            index.message_start_time,
            index.message_end_time,
            reason,
        )

    def read_chunk_record(self, index: ChunkIndex) -> bytes:
        """The raw bytes of the chunk record (and its message indexes after it). BagChunkError."""
        try:
            self._stream.seek(index.chunk_start_offset)
            raw = self._stream.read(index.chunk_length + index.message_index_length)
        except (OSError, OverflowError, ValueError) as error:
            raise self.chunk_error(index, f"cannot read it: {error}") from None
        if len(raw) < index.chunk_length:
            raise self.chunk_error(
                index, f"the file ends {index.chunk_length - len(raw)} bytes before its end"
            )
        opcode, length = RECORD_PREFIX.unpack_from(raw)
        if opcode != Opcode.CHUNK or length != index.chunk_length - RECORD_PREFIX.size:
            raise self.chunk_error(
                index, f"record 0x{opcode:02x} of {length} bytes where the index says chunk"
            )
        return raw

    def load_chunk(self, index: ChunkIndex) -> list[ChunkMessage]:
        """The messages of one chunk, CRC checked. Raises BagChunkError."""
        raw = self.read_chunk_record(index)
        try:
            messages = chunk_messages(chunk_records(raw, index.chunk_length))
        except CHUNK_ERRORS as error:
            raise self.chunk_error(index, f"{type(error).__name__}: {error}") from None
        unknown = [m.channel_id for m in messages if m.channel_id not in self.summary.channels]
        if unknown:
            raise self.chunk_error(index, f"a message of unknown channel {unknown[0]}")
        return messages

    def raw_messages(
        self, channels: set[int] | None, start_ns: int | None, stop_ns: int | None
    ) -> Iterator[RawMessage]:
        """Messages of ``channels`` (all when None) with ``start_ns <= log_time < stop_ns``, in
        log-time order (ties in file order). A corrupt chunk raises BagChunkError when reached."""
        indexes = self.summary.chunk_indexes
        if not indexes:
            yield from self._unchunked(channels, start_ns, stop_ns)
            return
        wanted = [
            i
            for i in indexes
            if (channels is None or channels & set(i.message_index_offsets) or not i.message_index_offsets)
            and (start_ns is None or i.message_end_time >= start_ns)
            and (stop_ns is None or i.message_start_time < stop_ns)
        ]
        wanted.sort(key=lambda i: (i.message_start_time, i.chunk_start_offset))
        heap: list[RawMessage] = []
        k = 0
        while k < len(wanted) or heap:
            if k < len(wanted) and (not heap or wanted[k].message_start_time <= heap[0].log_time_ns):
                index = wanted[k]
                k += 1
                items = self._selected(index, channels, start_ns, stop_ns)
                alone = not heap and (
                    k == len(wanted) or wanted[k].message_start_time > index.message_end_time
                )
                if alone:  # no other chunk overlaps it in time (the usual case): no heap needed
                    items.sort()
                    yield from items
                    continue
                for item in items:
                    heapq.heappush(heap, item)
            else:
                yield heapq.heappop(heap)

    def _selected(
        self, index: ChunkIndex, channels: set[int] | None, start_ns: int | None, stop_ns: int | None
    ) -> list[RawMessage]:
        """The messages of one chunk that pass the filters (CRC checked: BagChunkError)."""
        items: list[RawMessage] = []
        for n, message in enumerate(self.load_chunk(index)):
            if channels is not None and message.channel_id not in channels:
                continue
            if start_ns is not None and message.log_time < start_ns:
                continue
            if stop_ns is not None and message.log_time >= stop_ns:
                continue
            items.append(
                RawMessage(message.log_time, index.chunk_start_offset, n, message.channel_id, message.data)
            )
        return items

    def _unchunked(
        self, channels: set[int] | None, start_ns: int | None, stop_ns: int | None
    ) -> Iterator[RawMessage]:
        """Messages of a file without chunk index (written unchunked), read linearly and sorted."""
        found: list[RawMessage] = []
        self._stream.seek(0)
        try:
            for n, record in enumerate(StreamReader(self._stream).records):
                if not isinstance(record, Message):
                    continue
                if channels is not None and record.channel_id not in channels:
                    continue
                if (start_ns is not None and record.log_time < start_ns) or (
                    stop_ns is not None and record.log_time >= stop_ns
                ):
                    continue
                found.append(RawMessage(record.log_time, 0, n, record.channel_id, bytes(record.data)))
        except DECODE_ERRORS as error:
            raise BagFormatError(
                f"{self.path}: corrupt MCAP data while reading messages ({error}); {self._hint}", self.path
            ) from None
        found.sort()
        yield from found
