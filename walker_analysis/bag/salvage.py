"""Sequential salvage of a damaged MCAP file: every complete record, every chunk that decodes.

Used by :mod:`rebuild` (``walker bag recover`` and info's count) when the file has no usable
summary (its writer was killed, or it was cut short). The file is read record by record from the
start: schemas, channels, messages and metadata outside chunks, and the content of every complete
chunk whose CRC matches, are kept. A complete chunk that does not decode (CRC mismatch, bad
compression) is skipped, and the message indexes after it tell how many messages of which channel
it held; the scan goes on with the next record. Where the records stop parsing (a corrupt header,
garbage after the magic, a record header whose opcode or length makes no sense) the scan
resynchronises: it looks forward for the next plausible record -- a chunk whose length fields
agree and whose CRC/decompression check passes, or a well-formed ros2 schema or channel record --
skips the bytes in between (``ScanState.gaps``) and goes on from there. When no such record
follows, the scan ends there (the truncated tail).
"""

from __future__ import annotations

import io
import re
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Header, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk

from walker_analysis.bag.chunks import RECORD_PREFIX, chunk_messages, chunk_records
from walker_analysis.bag.errors import BagFormatError
from walker_analysis.bag.mcapfile import (
    CHUNK_ERRORS,
    DECODE_ERRORS,
    MCAP_MAGIC,
    MESSAGE_ENCODING,
    ROS2_PROFILE,
    SCHEMA_ENCODINGS,
)

_VALID_OPCODES = frozenset(int(op) for op in Opcode)
_INDEX_HEAD = struct.Struct("<HI")


@dataclass
class Salvaged:
    """A record found complete and decodable (the header: who wrote the file)."""

    record: Header | Schema | Channel | Message | Metadata


@dataclass
class SkippedRecord:
    """A complete chunk that does not decode: byte offset, reason, log-time range from its header."""

    offset: int
    reason: str
    start_ns: int
    end_ns: int


@dataclass
class IndexCount:
    """A message index record after a chunk: ``count`` messages of ``channel_id``."""

    channel_id: int
    count: int


@dataclass
class Gap:
    """Bytes skipped to resynchronise: ``start``..``end`` (exclusive), and why they did not parse."""

    start: int
    end: int
    reason: str


@dataclass
class ScanState:
    offset: int = 0
    chunks: int = 0
    stop_reason: str = "end of file"
    header_seen: bool = False
    gaps: list[Gap] = field(default_factory=list)

    @property
    def skipped_bytes(self) -> int:
        return sum(g.end - g.start for g in self.gaps)


class HeaderError(Exception):
    pass


def opcode_name(opcode: int) -> str:
    try:
        return Opcode(opcode).name.lower()
    except ValueError:
        return f"0x{opcode:02x}"


def scan(
    stream: IO[bytes], size: int, path: Path, state: ScanState
) -> Iterator[Salvaged | SkippedRecord | IndexCount]:
    """Yield the complete records of a (possibly truncated or damaged) MCAP stream, in file order.

    ``state.offset`` is left at the end of the last complete record, ``state.stop_reason``
    says why the scan ended; ``state.chunks`` counts the chunks kept, ``state.gaps`` the byte
    ranges skipped to resynchronise on the next plausible record.
    """
    magic = stream.read(len(MCAP_MAGIC))
    if magic != MCAP_MAGIC:
        raise BagFormatError(f"{path}: not an MCAP file (bad magic at byte 0); nothing to recover", path, 0)
    state.offset = len(MCAP_MAGIC)
    position = state.offset  # where the next record is expected
    while True:
        problem, records, end = _read_record(stream, size, path, position, state)
        if end < 0:  # end of file
            return
        if problem is None:
            state.offset = end
            position = end
            yield from records
            if state.stop_reason == "end of data section":
                return
            continue
        # A record running past the end of the file is the truncated tail, unless an intact chunk
        # follows (then its length field was damaged): inside the tail, only a chunk counts.
        found = find_record(stream, size, position + 1, chunks_only=problem.startswith("truncated"))
        if found is None:
            state.stop_reason = problem
            return
        state.gaps.append(Gap(position, found, problem))
        state.header_seen = True  # the header is behind us (or lost); read on without it
        position = found


def _read_record(
    stream: IO[bytes], size: int, path: Path, start: int, state: ScanState
) -> tuple[str | None, list[Salvaged | SkippedRecord | IndexCount], int]:
    """``(problem, records, end)`` of the record at ``start``: problem None when it was read."""
    stream.seek(start)
    prefix = stream.read(RECORD_PREFIX.size)
    if not prefix:
        state.stop_reason = "end of file without footer"
        return None, [], -1
    if len(prefix) < RECORD_PREFIX.size:
        return f"truncated record header at byte {start}", [], start
    opcode, length = RECORD_PREFIX.unpack(prefix)
    if opcode not in _VALID_OPCODES and opcode < 0x80:
        return f"invalid record opcode 0x{opcode:02x} at byte {start}", [], start
    if length > size - start - RECORD_PREFIX.size:
        return (
            f"truncated {opcode_name(opcode)} record at byte {start} "
            f"({length} bytes announced, {size - start - RECORD_PREFIX.size} present)",
            [],
            start,
        )
    body = stream.read(length)
    if len(body) < length:
        return f"truncated {opcode_name(opcode)} record at byte {start}", [], start
    try:
        salvaged: list[Salvaged | SkippedRecord | IndexCount] = list(_parse(opcode, body, state.header_seen))
    except DECODE_ERRORS as error:
        if opcode != Opcode.CHUNK:
            what = "MCAP header" if not state.header_seen else f"{opcode_name(opcode)} record"
            return f"corrupt {what} at byte {start} ({error})", [], start
        times = struct.unpack_from("<QQ", body) if len(body) >= 16 else (0, 0)
        salvaged = [SkippedRecord(start, f"{type(error).__name__}: {error}", times[0], times[1])]
    except HeaderError as error:
        if opcode == Opcode.HEADER:  # a readable header of a foreign profile: not ours to rewrite
            raise BagFormatError(f"{path}: {error}; nothing to recover", path, start) from None
        return f"{error} (byte {start})", [], start
    if opcode == Opcode.HEADER:
        state.header_seen = True
    if opcode == Opcode.CHUNK and not (salvaged and isinstance(salvaged[0], SkippedRecord)):
        state.chunks += 1
    if opcode in (Opcode.DATA_END, Opcode.FOOTER):
        state.stop_reason = "end of data section"
    return None, salvaged, start + RECORD_PREFIX.size + length


_CANDIDATE = re.compile(b"[\x03\x04\x06]")
_CHUNK_CANDIDATE = re.compile(b"\x06")
_SEARCH_BLOCK = 1 << 20
_CHUNK_HEAD = struct.Struct("<QQQII")
_MAX_NAME = 1 << 16  # a schema name, topic or encoding longer than this is not a ros2 record


def find_record(stream: IO[bytes], size: int, start: int, *, chunks_only: bool = False) -> int | None:
    """The offset of the first plausible record at or after ``start``, or None.

    Plausible: a chunk whose length fields agree with each other and with the file and whose
    content decompresses to its announced size with a matching CRC (or parses as records when it
    has no CRC); unless ``chunks_only``, a schema or channel record whose fields fill it exactly
    and look like ros2's.
    """
    candidate = _CHUNK_CANDIDATE if chunks_only else _CANDIDATE
    at = start
    while at < size - RECORD_PREFIX.size:
        stream.seek(at)
        block = stream.read(_SEARCH_BLOCK)
        if not block:
            return None
        for match in candidate.finditer(block):
            offset = at + match.start()
            if offset >= size - RECORD_PREFIX.size:
                return None
            if _plausible(stream, size, offset):
                return offset
        at += len(block)
    return None


def _plausible(stream: IO[bytes], size: int, offset: int) -> bool:
    stream.seek(offset)
    prefix = stream.read(RECORD_PREFIX.size)
    if len(prefix) < RECORD_PREFIX.size:
        return False
    opcode, length = RECORD_PREFIX.unpack(prefix)
    if length > size - offset - RECORD_PREFIX.size:
        return False
    if opcode == Opcode.CHUNK:
        return _plausible_chunk(stream, prefix, length)
    if length > 4 * _MAX_NAME + (16 << 20):
        return False
    body = stream.read(length)
    try:
        if opcode == Opcode.SCHEMA:
            schema = Schema.read(ReadDataStream(io.BytesIO(body)))
            used = (
                2 + 4 + len(schema.name.encode()) + 4 + len(schema.encoding.encode()) + 4 + len(schema.data)
            )
            return (
                used == length
                and schema.id > 0
                and schema.encoding in SCHEMA_ENCODINGS
                and _ros_name(schema.name)
                and "/" in schema.name
            )
        channel = Channel.read(ReadDataStream(io.BytesIO(body)))
    except DECODE_ERRORS:
        return False
    return (
        channel.message_encoding == MESSAGE_ENCODING
        and channel.topic.startswith("/")
        and _ros_name(channel.topic)
        and length >= 2 + 2 + 4 + len(channel.topic.encode()) + 4 + len(MESSAGE_ENCODING) + 4
    )


def _ros_name(text: str) -> bool:
    return 0 < len(text) <= _MAX_NAME and text.isascii() and text.isprintable() and " " not in text


def _plausible_chunk(stream: IO[bytes], prefix: bytes, length: int) -> bool:
    head = stream.read(_CHUNK_HEAD.size)
    if len(head) < _CHUNK_HEAD.size:
        return False
    start_ns, end_ns, uncompressed, _crc, name_length = _CHUNK_HEAD.unpack(head)
    if start_ns > end_ns or name_length > 8 or uncompressed > (1 << 34):
        return False
    name = stream.read(name_length)
    if name not in (b"", b"zstd", b"lz4"):
        return False
    raw_length = stream.read(8)
    if len(raw_length) < 8:
        return False
    (records_length,) = struct.unpack("<Q", raw_length)
    if _CHUNK_HEAD.size + name_length + 8 + records_length != length:
        return False
    body = head + name + raw_length + stream.read(records_length)
    try:
        data = chunk_records(prefix + body, RECORD_PREFIX.size + length)
        chunk_messages(data)  # the records inside must parse too (a chunk written without CRC)
    except CHUNK_ERRORS:
        return False
    return True


def _parse(opcode: int, body: bytes, header_seen: bool) -> Iterator[Salvaged | IndexCount]:
    stream = ReadDataStream(io.BytesIO(body))
    if not header_seen:
        if opcode != Opcode.HEADER:
            raise HeaderError(f"first record is {opcode_name(opcode)}, not an MCAP header")
        header = Header.read(stream)
        if header.profile != ROS2_PROFILE:
            raise HeaderError(f"MCAP profile is {header.profile!r}, not 'ros2'")
        yield Salvaged(header)
        return
    if opcode == Opcode.CHUNK:
        chunk = Chunk.read(stream)
        records = breakup_chunk(chunk, validate_crc=True)
        yield from (Salvaged(r) for r in records if isinstance(r, Schema | Channel | Message))
    elif opcode == Opcode.MESSAGE_INDEX and len(body) >= _INDEX_HEAD.size:
        channel_id, records_length = _INDEX_HEAD.unpack_from(body)
        yield IndexCount(channel_id, records_length // 16)
    elif opcode == Opcode.SCHEMA:
        yield Salvaged(Schema.read(stream))
    elif opcode == Opcode.CHANNEL:
        yield Salvaged(Channel.read(stream))
    elif opcode == Opcode.MESSAGE:
        yield Salvaged(Message.read(stream, len(body)))
    elif opcode == Opcode.METADATA:
        yield Salvaged(Metadata.read(stream))
    # Indexes, statistics, attachments' indexes, summary offsets: rebuilt by the writer.
