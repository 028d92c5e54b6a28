"""Recover a bag whose writer was killed: salvage every complete record into a new indexed MCAP.

The damaged file is read sequentially from the start. Every complete record is kept: schemas,
channels, messages and metadata outside chunks, and the content of every chunk that is complete
and whose CRC matches. The first incomplete or corrupt record ends the scan; everything from
there on (the truncated tail: at most the chunk being written when the writer died) is dropped.
Indexes and statistics are not copied but rebuilt.

Nothing is destroyed: the damaged file is renamed to ``<name>.mcap.damaged`` (an existing
metadata.yaml to ``metadata.yaml.damaged``), then the salvaged records are written to a new
``<name>.mcap`` with summary and footer, and, for a bag directory, a fresh metadata.yaml. If
anything fails, the new file is removed and the original name restored.
"""

from __future__ import annotations

import io
import os
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Header, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk

from walker_analysis.bag.errors import BagError, BagFormatError
from walker_analysis.bag.metadata import METADATA_FILENAME
from walker_analysis.bag.reader import DECODE_ERRORS, MCAP_MAGIC, ROS2_PROFILE, BagReader, resolve_bag_path
from walker_analysis.bag.writer import DEFAULT_CHUNK_SIZE, BagWriter

DAMAGED_SUFFIX = ".damaged"
_RECORD_PREFIX = struct.Struct("<BQ")
_VALID_OPCODES = frozenset(int(op) for op in Opcode)
_PARSE_ERRORS = DECODE_ERRORS


@dataclass
class RecoveryReport:
    """What :func:`recover` salvaged.

    ``bytes_dropped`` counts the damaged file's bytes after the last complete record (its
    truncated tail); ``stop_reason`` says what ended the scan.
    """

    output: Path
    damaged: Path | None
    already_intact: bool
    messages_recovered: int = 0
    chunks_recovered: int = 0
    messages_without_channel: int = 0
    bytes_total: int = 0
    bytes_kept: int = 0
    stop_reason: str = ""
    topics: dict[str, int] = field(default_factory=dict)

    @property
    def bytes_dropped(self) -> int:
        return self.bytes_total - self.bytes_kept

    def summary(self) -> str:
        if self.already_intact:
            return f"{self.output}: intact (footer and summary present); nothing to recover"
        return (
            f"recovered {self.messages_recovered} messages on {len(self.topics)} topics from "
            f"{self.chunks_recovered} complete chunks into {self.output}; dropped {self.bytes_dropped} bytes "
            f"of truncated tail ({self.stop_reason}); damaged original kept as {self.damaged}"
        )


@dataclass
class _Salvage:
    """A record found complete in the damaged file."""

    record: Schema | Channel | Message | Metadata


@dataclass
class _ScanState:
    offset: int = 0
    chunks: int = 0
    stop_reason: str = "end of file"


def _scan(stream: IO[bytes], size: int, path: Path, state: _ScanState) -> Iterator[_Salvage]:
    """Yield the complete records of a (possibly truncated) MCAP stream, in file order.

    ``state.offset`` is left at the end of the last complete record, ``state.stop_reason``
    says why the scan ended.
    """
    magic = stream.read(len(MCAP_MAGIC))
    if magic != MCAP_MAGIC:
        raise BagFormatError(f"{path}: not an MCAP file (bad magic at byte 0); nothing to recover", path, 0)
    state.offset = len(MCAP_MAGIC)
    header_seen = False
    while True:
        start = state.offset
        prefix = stream.read(_RECORD_PREFIX.size)
        if not prefix:
            state.stop_reason = "end of file without footer"
            return
        if len(prefix) < _RECORD_PREFIX.size:
            state.stop_reason = f"truncated record header at byte {start}"
            return
        opcode, length = _RECORD_PREFIX.unpack(prefix)
        if opcode not in _VALID_OPCODES and opcode < 0x80:
            state.stop_reason = f"invalid record opcode 0x{opcode:02x} at byte {start}"
            return
        if length > size - start - _RECORD_PREFIX.size:
            state.stop_reason = (
                f"truncated {_opcode_name(opcode)} record at byte {start} "
                f"({length} bytes announced, {size - start - _RECORD_PREFIX.size} present)"
            )
            return
        body = stream.read(length)
        if len(body) < length:
            state.stop_reason = f"truncated {_opcode_name(opcode)} record at byte {start}"
            return
        try:
            salvaged = list(_parse(opcode, body, header_seen))
        except _PARSE_ERRORS as error:
            state.stop_reason = f"corrupt {_opcode_name(opcode)} record at byte {start} ({error})"
            return
        except _HeaderError as error:
            raise BagFormatError(f"{path}: {error}; nothing to recover", path, start) from None
        if opcode == Opcode.HEADER:
            header_seen = True
        if opcode == Opcode.CHUNK:
            state.chunks += 1
        state.offset = start + _RECORD_PREFIX.size + length
        yield from salvaged
        if opcode in (Opcode.DATA_END, Opcode.FOOTER):
            state.stop_reason = "end of data section"
            return


class _HeaderError(Exception):
    pass


def _opcode_name(opcode: int) -> str:
    try:
        return Opcode(opcode).name.lower()
    except ValueError:
        return f"0x{opcode:02x}"


def _parse(opcode: int, body: bytes, header_seen: bool) -> Iterator[_Salvage]:
    stream = ReadDataStream(io.BytesIO(body))
    if not header_seen:
        if opcode != Opcode.HEADER:
            raise _HeaderError(f"first record is {_opcode_name(opcode)}, not an MCAP header")
        header = Header.read(stream)
        if header.profile != ROS2_PROFILE:
            raise _HeaderError(f"MCAP profile is {header.profile!r}, not 'ros2'")
        return
    if opcode == Opcode.CHUNK:
        chunk = Chunk.read(stream)
        records = breakup_chunk(chunk, validate_crc=True)
        for record in records:
            if isinstance(record, Schema | Channel | Message):
                yield _Salvage(record)
    elif opcode == Opcode.SCHEMA:
        yield _Salvage(Schema.read(stream))
    elif opcode == Opcode.CHANNEL:
        yield _Salvage(Channel.read(stream))
    elif opcode == Opcode.MESSAGE:
        yield _Salvage(Message.read(stream, len(body)))
    elif opcode == Opcode.METADATA:
        yield _Salvage(Metadata.read(stream))
    # Indexes, statistics, attachments' indexes, summary offsets: rebuilt by the writer.


def _is_intact(path: Path) -> bool:
    try:
        with BagReader(path, allow_scan=False):
            return True
    except BagFormatError:  # includes BagTruncatedError
        return False


def recover(path: Path | str, *, chunk_size: int = DEFAULT_CHUNK_SIZE, force: bool = False) -> RecoveryReport:
    """Rewrite the bag at ``path`` (bag directory or bare .mcap) whose writer was killed.

    A bag that opens cleanly is left alone (``already_intact``) unless ``force``. Raises
    BagFormatError for a file that is not a ros2 MCAP at all and BagError when a previous
    recovery's ``.damaged`` file is in the way. On any failure the bag is put back as it was.
    """
    mcap_path, directory = resolve_bag_path(path)
    if not force and _is_intact(mcap_path):
        return RecoveryReport(output=mcap_path, damaged=None, already_intact=True)
    damaged = mcap_path.with_name(mcap_path.name + DAMAGED_SUFFIX)
    metadata_path = directory / METADATA_FILENAME if directory is not None else None
    metadata_backup = directory / (METADATA_FILENAME + DAMAGED_SUFFIX) if directory is not None else None
    had_metadata = metadata_path is not None and metadata_path.exists()
    for blocker in (damaged, metadata_backup if had_metadata else None):
        if blocker is not None and blocker.exists():
            raise BagError(
                f"{blocker}: exists already (kept by an earlier recovery); move it away to recover again",
                blocker,
            )
    size = mcap_path.stat().st_size
    with open(mcap_path, "rb") as probe:
        if probe.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise BagFormatError(
                f"{mcap_path}: not an MCAP file (bad magic at byte 0); nothing to recover", mcap_path, 0
            )

    moved: list[tuple[Path, Path]] = []
    try:
        os.rename(mcap_path, damaged)
        moved.append((mcap_path, damaged))
        if had_metadata and metadata_path is not None and metadata_backup is not None:
            os.rename(metadata_path, metadata_backup)
            moved.append((metadata_path, metadata_backup))
        return _rewrite(damaged, mcap_path, directory is not None, size, chunk_size)
    except BaseException:
        if mcap_path.exists():
            mcap_path.unlink()
        if metadata_path is not None and not had_metadata and metadata_path.exists():
            metadata_path.unlink()
        for original, moved_to in reversed(moved):
            os.replace(moved_to, original)
        raise


def _rewrite(damaged: Path, output: Path, write_yaml: bool, size: int, chunk_size: int) -> RecoveryReport:
    report = RecoveryReport(output=output, damaged=damaged, already_intact=False, bytes_total=size)
    state = _ScanState()
    writer = BagWriter.into_directory(
        output.parent, output.name, write_metadata_yaml=write_yaml, chunk_size=chunk_size
    )
    schemas: dict[int, Schema] = {}
    channels: dict[int, str] = {}
    try:
        with open(damaged, "rb") as stream:
            for item in _scan(stream, size, damaged, state):
                record = item.record
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    _add_channel(writer, record, schemas, damaged)
                    channels[record.id] = record.topic
                elif isinstance(record, Message):
                    topic = channels.get(record.channel_id)
                    if topic is None:
                        report.messages_without_channel += 1
                        continue
                    writer.write(topic, record.data, record.log_time, record.publish_time)
                    report.messages_recovered += 1
                    report.topics[topic] = report.topics.get(topic, 0) + 1
                # Metadata records (rosbag2's serialized metadata) are rewritten by the writer.
    finally:
        writer.close()
    if writer.failed is not None:
        raise writer.failed
    report.bytes_kept = state.offset
    report.chunks_recovered = state.chunks
    report.stop_reason = state.stop_reason
    return report


def _add_channel(writer: BagWriter, channel: Channel, schemas: dict[int, Schema], path: Path) -> None:
    schema = schemas.get(channel.schema_id)
    if schema is None:
        raise BagFormatError(
            f"{path}: channel {channel.topic} refers to schema {channel.schema_id}, which is not in the file",
            path,
        )
    qos = channel.metadata.get("offered_qos_profiles", "")
    try:
        writer.add_topic(
            channel.topic,
            schema.name,
            qos,
            type_description_hash=channel.metadata.get("topic_type_hash", ""),
            message_definition=bytes(schema.data).decode("utf-8", errors="replace"),
            schema_encoding=schema.encoding,
        )
    except BagFormatError:
        writer.add_topic(
            channel.topic,
            schema.name,
            "",
            type_description_hash=channel.metadata.get("topic_type_hash", ""),
            message_definition=bytes(schema.data).decode("utf-8", errors="replace"),
            schema_encoding=schema.encoding,
        )
