"""Sequential salvage of a damaged MCAP file: every complete record, every chunk that decodes.

Used by :mod:`recover` when the file has no usable summary (its writer was killed, or it was
cut short). The file is read record by record from the start: schemas, channels, messages and
metadata outside chunks, and the content of every complete chunk whose CRC matches, are
kept. A complete chunk that does not decode (CRC mismatch, bad compression) is skipped, and the
message indexes after it tell how many messages of which channel it held; the scan goes on with
the next record. The first incomplete record or invalid record header ends the scan (the
truncated tail).
"""

from __future__ import annotations

import io
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Header, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk

from walker_analysis.bag.chunks import RECORD_PREFIX, chunk_records
from walker_analysis.bag.errors import BagFormatError
from walker_analysis.bag.mcapfile import CHUNK_ERRORS, DECODE_ERRORS, MCAP_MAGIC, ROS2_PROFILE

_VALID_OPCODES = frozenset(int(op) for op in Opcode)
_INDEX_HEAD = struct.Struct("<HI")


@dataclass
class Salvaged:
    """A record found complete and decodable."""

    record: Schema | Channel | Message | Metadata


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
class ScanState:
    offset: int = 0
    chunks: int = 0
    stop_reason: str = "end of file"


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
    """Yield the complete records of a (possibly truncated) MCAP stream, in file order.

    ``state.offset`` is left at the end of the last complete record, ``state.stop_reason``
    says why the scan ended; ``state.chunks`` counts the chunks kept.
    """
    magic = stream.read(len(MCAP_MAGIC))
    if magic != MCAP_MAGIC:
        raise BagFormatError(f"{path}: not an MCAP file (bad magic at byte 0); nothing to recover", path, 0)
    state.offset = len(MCAP_MAGIC)
    header_seen = False
    while True:
        start = state.offset
        prefix = stream.read(RECORD_PREFIX.size)
        if not prefix:
            state.stop_reason = "end of file without footer"
            return
        if len(prefix) < RECORD_PREFIX.size:
            state.stop_reason = f"truncated record header at byte {start}"
            return
        opcode, length = RECORD_PREFIX.unpack(prefix)
        if opcode not in _VALID_OPCODES and opcode < 0x80:
            state.stop_reason = f"invalid record opcode 0x{opcode:02x} at byte {start}"
            return
        if length > size - start - RECORD_PREFIX.size:
            state.stop_reason = (
                f"truncated {opcode_name(opcode)} record at byte {start} "
                f"({length} bytes announced, {size - start - RECORD_PREFIX.size} present)"
            )
            return
        body = stream.read(length)
        if len(body) < length:
            state.stop_reason = f"truncated {opcode_name(opcode)} record at byte {start}"
            return
        try:
            salvaged: list[Salvaged | SkippedRecord | IndexCount] = list(_parse(opcode, body, header_seen))
        except DECODE_ERRORS as error:
            if opcode != Opcode.CHUNK:
                state.stop_reason = f"corrupt {opcode_name(opcode)} record at byte {start} ({error})"
                return
            times = struct.unpack_from("<QQ", body) if len(body) >= 16 else (0, 0)
            salvaged = [SkippedRecord(start, f"{type(error).__name__}: {error}", times[0], times[1])]
        except HeaderError as error:
            raise BagFormatError(f"{path}: {error}; nothing to recover", path, start) from None
        if opcode == Opcode.HEADER:
            header_seen = True
        if opcode == Opcode.CHUNK and not (salvaged and isinstance(salvaged[0], SkippedRecord)):
            state.chunks += 1
        state.offset = start + RECORD_PREFIX.size + length
        yield from salvaged
        if opcode in (Opcode.DATA_END, Opcode.FOOTER):
            state.stop_reason = "end of data section"
            return


def _parse(opcode: int, body: bytes, header_seen: bool) -> Iterator[Salvaged | IndexCount]:
    stream = ReadDataStream(io.BytesIO(body))
    if not header_seen:
        if opcode != Opcode.HEADER:
            raise HeaderError(f"first record is {opcode_name(opcode)}, not an MCAP header")
        header = Header.read(stream)
        if header.profile != ROS2_PROFILE:
            raise HeaderError(f"MCAP profile is {header.profile!r}, not 'ros2'")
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


def count_recoverable(path: Path) -> tuple[int, int]:
    """``(messages, chunks)`` that :func:`scan` would keep from the file at ``path``, cheaply.

    Reads the record headers, checks each chunk's CRC and counts the entries of the message
    indexes after each intact chunk (and messages outside chunks); nothing is parsed.
    """
    size = path.stat().st_size
    messages = chunks = 0
    with open(path, "rb") as stream:
        if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            return 0, 0
        offset = len(MCAP_MAGIC)
        intact_chunk = False
        while True:
            prefix = stream.read(RECORD_PREFIX.size)
            if len(prefix) < RECORD_PREFIX.size:
                break
            opcode, length = RECORD_PREFIX.unpack(prefix)
            if (
                opcode not in _VALID_OPCODES and opcode < 0x80
            ) or length > size - offset - RECORD_PREFIX.size:
                break
            body = stream.read(length)
            if len(body) < length or opcode in (Opcode.DATA_END, Opcode.FOOTER):
                break
            if opcode == Opcode.CHUNK:
                try:
                    chunk_records(prefix + body, RECORD_PREFIX.size + length)
                    intact_chunk = True
                    chunks += 1
                except CHUNK_ERRORS:
                    intact_chunk = False
            elif opcode == Opcode.MESSAGE_INDEX:
                if intact_chunk and len(body) >= _INDEX_HEAD.size:
                    messages += _INDEX_HEAD.unpack_from(body)[1] // 16
            else:
                intact_chunk = False
                messages += opcode == Opcode.MESSAGE
            offset += RECORD_PREFIX.size + length
    return messages, chunks
