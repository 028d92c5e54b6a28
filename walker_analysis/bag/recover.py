"""Recover a damaged bag: keep every intact chunk of every file, rebuild indexes and metadata.yaml.

Each MCAP file of the bag (one, or several for a split bag) is checked (it opens, and every
chunk passes :mod:`verify`). A file that fails is rewritten:

* its summary is intact (bytes flipped inside a chunk): every chunk listed in the summary's
  chunk index is decoded; the ones that fail (CRC, decompression, records) are skipped and
  reported with the topics, message counts (from their message indexes) and log-time range
  they held; every other chunk is kept;
* no summary (writer killed, file cut short): :mod:`salvage` reads it record by record, skips
  complete chunks that do not decode and stops at the truncated tail.

Nothing is destroyed: the damaged file is renamed to ``<name>.mcap.damaged`` and the salvaged
records written to a new ``<name>.mcap`` with summary and footer. For a bag directory
metadata.yaml is rebuilt from the MCAP files (the old one kept as ``metadata.yaml.damaged``)
whenever a file was rewritten or it was missing, garbage or inconsistent. If anything fails,
the new files are removed and the original names restored.
"""

from __future__ import annotations

import errno
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.reader import SeekingReader
from mcap.records import Channel, Message, Schema

from walker_analysis.bag.chunks import ChunkMessage
from walker_analysis.bag.errors import BagChunkError, BagError, BagFormatError, BagWriteError
from walker_analysis.bag.layout import BagLayout, resolve_bag
from walker_analysis.bag.mcapfile import MCAP_MAGIC, READ_ERRORS, McapFile, recover_hint
from walker_analysis.bag.metadata import (
    METADATA_FILENAME,
    BagMetadata,
    FileInformation,
    TopicInformation,
    TopicMetadata,
    write_metadata,
)
from walker_analysis.bag.qos import parse_qos_profiles
from walker_analysis.bag.salvage import Gap, IndexCount, ScanState, SkippedRecord, scan
from walker_analysis.bag.verify import bad_chunk, check_file
from walker_analysis.bag.writer import DEFAULT_CHUNK_SIZE, BagWriter

DAMAGED_SUFFIX = ".damaged"


@dataclass
class SkippedChunk:
    """A chunk that could not be kept: where, why, what it held."""

    path: str
    offset: int
    reason: str
    start_ns: int
    end_ns: int
    messages: dict[str, int] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "path": self.path,
            "offset": self.offset,
            "reason": self.reason,
            "start_ns": self.start_ns,
            "end_ns": self.end_ns,
            "messages": dict(self.messages),
        }


@dataclass
class FileRecovery:
    """What was salvaged from one MCAP file (``bytes_kept``: up to the end of the last complete record)."""

    output: Path
    damaged: Path
    problem: str
    messages_recovered: int = 0
    chunks_recovered: int = 0
    messages_without_channel: int = 0
    bytes_total: int = 0
    bytes_kept: int = 0
    stop_reason: str = ""
    topics: dict[str, int] = field(default_factory=dict)
    skipped: list[SkippedChunk] = field(default_factory=list)
    gaps: list[Gap] = field(default_factory=list)

    @property
    def bytes_dropped(self) -> int:
        return self.bytes_total - self.bytes_kept


@dataclass
class RecoveryReport:
    """What :func:`recover` did. ``files`` has one entry per rewritten MCAP file."""

    output: Path
    damaged: Path | None
    already_intact: bool
    files: list[FileRecovery] = field(default_factory=list)
    metadata_rebuilt: bool = False
    metadata_problem: str = ""

    @property
    def messages_recovered(self) -> int:
        return sum(f.messages_recovered for f in self.files)

    @property
    def chunks_recovered(self) -> int:
        return sum(f.chunks_recovered for f in self.files)

    @property
    def bytes_total(self) -> int:
        return sum(f.bytes_total for f in self.files)

    @property
    def bytes_kept(self) -> int:
        return sum(f.bytes_kept for f in self.files)

    @property
    def bytes_dropped(self) -> int:
        return sum(f.bytes_dropped for f in self.files)

    @property
    def stop_reason(self) -> str:
        return "; ".join(f"{f.damaged.name}: {f.stop_reason}" for f in self.files)

    @property
    def topics(self) -> dict[str, int]:
        return _merge(f.topics for f in self.files)

    @property
    def skipped_chunks(self) -> list[SkippedChunk]:
        return [s for f in self.files for s in f.skipped]

    @property
    def messages_skipped(self) -> dict[str, int]:
        return _merge(s.messages for s in self.skipped_chunks)

    def summary(self) -> str:
        if self.already_intact:
            return (
                f"{self.output}: intact (every file has its summary, every chunk checks); nothing to recover"
            )
        lines: list[str] = []
        for f in self.files:
            lines.append(
                f"{f.output}: recovered {f.messages_recovered} messages on {len(f.topics)} topics from "
                f"{f.chunks_recovered} chunks ({f.problem}); dropped {f.bytes_dropped} bytes of "
                f"{'unreadable ranges and ' if f.gaps else ''}truncated tail ({f.stop_reason}); damaged "
                f"original kept as {f.damaged}"
            )
            for g in f.gaps:
                lines.append(
                    f"  skipped bytes {g.start}..{g.end} ({g.reason}); resumed at the next intact record"
                )
            for s in f.skipped:
                counts = ", ".join(f"{t} {n}" for t, n in sorted(s.messages.items())) or "unknown messages"
                lines.append(
                    f"  skipped the chunk at byte {s.offset} ({s.reason}): {counts}, logged "
                    f"{s.start_ns}..{s.end_ns} ns"
                )
        if self.metadata_rebuilt:
            why = f" ({self.metadata_problem})" if self.metadata_problem else ""
            lines.append(f"{self.output}: metadata.yaml rebuilt from the MCAP files{why}")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        return {
            "output": str(self.output),
            "damaged": str(self.damaged) if self.damaged else None,
            "already_intact": self.already_intact,
            "messages_recovered": self.messages_recovered,
            "chunks_recovered": self.chunks_recovered,
            "bytes_dropped": self.bytes_dropped,
            "stop_reason": self.stop_reason,
            "topics": self.topics,
            "skipped_chunks": [s.to_dict() for s in self.skipped_chunks],
            "skipped_bytes": [
                {"path": str(f.damaged), "start": g.start, "end": g.end, "reason": g.reason}
                for f in self.files
                for g in f.gaps
            ],
            "messages_skipped": self.messages_skipped,
            "metadata_rebuilt": self.metadata_rebuilt,
            "files": [
                {
                    "output": str(f.output),
                    "damaged": str(f.damaged),
                    "problem": f.problem,
                    "messages_recovered": f.messages_recovered,
                    "chunks_recovered": f.chunks_recovered,
                    "bytes_dropped": f.bytes_dropped,
                    "stop_reason": f.stop_reason,
                    "topics": f.topics,
                }
                for f in self.files
            ],
        }


def _merge(parts: Iterable[dict[str, int]]) -> dict[str, int]:
    merged: dict[str, int] = {}
    for part in parts:
        for topic, count in part.items():
            merged[topic] = merged.get(topic, 0) + count
    return merged


def _problem(path: Path, hint: str) -> str | None:
    """Why the MCAP file ``path`` needs recovering, or None when it is intact."""
    try:
        file = McapFile(path, hint, allow_scan=False)
    except BagFormatError as error:
        return str(error).split(": ", 1)[-1].split(";", 1)[0]
    try:
        bad = check_file(file).bad_chunks
    finally:
        file.close()
    return f"{len(bad)} corrupt chunk(s)" if bad else None


def _metadata_problem(layout: BagLayout) -> str:
    if layout.directory is None:
        return ""
    if not (layout.directory / METADATA_FILENAME).exists():
        return "there was none"
    if layout.metadata is None or layout.warnings:
        return layout.warnings[0] if layout.warnings else "unusable"
    return ""


def recover(path: Path | str, *, chunk_size: int = DEFAULT_CHUNK_SIZE, force: bool = False) -> RecoveryReport:
    """Repair the bag at ``path`` (bag directory or bare .mcap): see the module docstring.

    An intact bag is left alone (``already_intact``) unless ``force`` (then every file is
    rewritten). Raises BagFormatError for a file that is not a ros2 MCAP at all and BagError when
    a previous recovery's ``.damaged`` file is in the way. On any failure the bag is put back.
    """
    layout = resolve_bag(path)
    directory = layout.directory
    hint = recover_hint(directory if directory is not None else layout.files[0])
    problems = {p: _problem(p, hint) for p in layout.files}
    if force:
        problems = {p: reason or "intact, rewritten on request (--force)" for p, reason in problems.items()}
    broken = [p for p in layout.files if problems[p] is not None]
    metadata_problem = _metadata_problem(layout)
    rebuild_metadata = directory is not None and (bool(broken) or bool(metadata_problem))
    target = directory if directory is not None else layout.files[0]
    if not broken and not rebuild_metadata:
        return RecoveryReport(output=target, damaged=None, already_intact=True)
    metadata_path = directory / METADATA_FILENAME if directory is not None else None
    metadata_backup = directory / (METADATA_FILENAME + DAMAGED_SUFFIX) if directory is not None else None
    had_metadata = metadata_path is not None and os.path.lexists(metadata_path)
    blockers = [p.with_name(p.name + DAMAGED_SUFFIX) for p in broken]
    if rebuild_metadata and had_metadata and metadata_backup is not None:
        blockers.append(metadata_backup)
    for blocker in blockers:
        if os.path.lexists(blocker):
            raise BagError(
                f"{blocker}: exists already (kept by an earlier recovery); move it away to recover again",
                blocker,
            )
    for p in broken:
        with open(p, "rb") as probe:
            if probe.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                raise BagFormatError(f"{p}: not an MCAP file (bad magic at byte 0); nothing to recover", p, 0)

    report = RecoveryReport(output=target, damaged=None, already_intact=False)
    moved: list[tuple[Path, Path]] = []
    created: list[Path] = []
    try:
        for p in broken:
            damaged = p.with_name(p.name + DAMAGED_SUFFIX)
            os.rename(p, damaged)
            moved.append((p, damaged))
            created.append(p)
            result = _rewrite(damaged, p, str(problems[p]), hint, chunk_size)
            if result.messages_recovered == 0 and (result.bytes_dropped > 0 or result.gaps):
                raise BagFormatError(
                    f"{p}: nothing recovered: no intact record with messages in its {result.bytes_total} "
                    f"bytes ({result.stop_reason}); a recoverable file has MCAP chunks that pass their "
                    "CRC check. The file is left as it was",
                    p,
                )
            report.files.append(result)
        report.damaged = report.files[0].damaged if report.files else None
        if rebuild_metadata and directory is not None and metadata_path is not None:
            if had_metadata and metadata_backup is not None:
                os.rename(metadata_path, metadata_backup)
                moved.append((metadata_path, metadata_backup))
            created.append(metadata_path)
            write_metadata(directory, metadata_from_files(layout.files, hint))
            report.metadata_rebuilt = True
            report.metadata_problem = metadata_problem
        return report
    except BaseException as error:
        for p in created:
            if p.exists():
                p.unlink()
        for original, moved_to in reversed(moved):
            os.replace(moved_to, original)
        if isinstance(error, OSError) and error.errno in (errno.EROFS, errno.EACCES, errno.EPERM):
            where = target if directory is not None else target.parent
            raise BagWriteError(
                f"{where}: cannot write the recovered bag there ({error.strerror}): recover rewrites the "
                f"files in place (new {broken[0].name}, the old one kept as "
                f"{broken[0].name}{DAMAGED_SUFFIX}); "
                f"copy the bag to a writable directory (e.g. `cp -r {target} /tmp/`) and recover "
                "the copy",
                where,
            ) from None
        raise


def _rewrite(damaged: Path, output: Path, problem: str, hint: str, chunk_size: int) -> FileRecovery:
    size = damaged.stat().st_size
    result = FileRecovery(output=output, damaged=damaged, problem=problem, bytes_total=size)
    writer = BagWriter.into_directory(
        output.parent, output.name, write_metadata_yaml=False, chunk_size=chunk_size
    )
    try:
        try:
            file = McapFile(damaged, hint, allow_scan=False)
        except BagFormatError:
            _from_scan(damaged, size, writer, result)
        else:
            try:
                if file.summary.chunk_indexes:
                    _from_summary(file, writer, result)
                else:
                    _from_scan(damaged, size, writer, result)
            finally:
                file.close()
    finally:
        writer.close()
    if writer.failed is not None:
        raise writer.failed
    return result


def _from_summary(file: McapFile, writer: BagWriter, result: FileRecovery) -> None:
    """Keep every chunk the intact summary lists that decodes; skip and describe the others."""
    for channel in sorted(file.summary.channels.values(), key=lambda c: c.id):
        _add_channel(writer, channel, file.summary.schemas, file.path)
    for index in sorted(file.summary.chunk_indexes, key=lambda i: i.chunk_start_offset):
        try:
            messages = file.load_chunk(index)
        except BagChunkError as error:
            bad = bad_chunk(file, index, error.reason)
            result.skipped.append(
                SkippedChunk(bad.path, bad.offset, bad.reason, bad.start_ns, bad.end_ns, dict(bad.messages))
            )
            continue
        result.chunks_recovered += 1
        for message in messages:
            _write(writer, file.summary.channels[message.channel_id].topic, message, result)
    result.bytes_kept = result.bytes_total
    result.stop_reason = "summary intact"


def _from_scan(damaged: Path, size: int, writer: BagWriter, result: FileRecovery) -> None:
    """Keep every complete, decodable record of a file without usable summary."""
    state = ScanState()
    schemas: dict[int, Schema] = {}
    channels: dict[int, str] = {}
    last_skipped: SkippedChunk | None = None
    spare_schemas, spare_channels = _summary_definitions(damaged)
    with open(damaged, "rb") as stream:
        for item in scan(stream, size, damaged, state):
            if isinstance(item, SkippedRecord):
                last_skipped = SkippedChunk(
                    str(damaged), item.offset, item.reason, item.start_ns, item.end_ns
                )
                result.skipped.append(last_skipped)
                continue
            if isinstance(item, IndexCount):
                if last_skipped is not None:
                    topic = channels.get(item.channel_id, f"#{item.channel_id}")
                    last_skipped.messages[topic] = last_skipped.messages.get(topic, 0) + item.count
                continue
            last_skipped = None
            record = item.record
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                _add_channel(writer, record, schemas, damaged)
                channels[record.id] = record.topic
            elif isinstance(record, Message):
                name = channels.get(record.channel_id)
                spare = spare_channels.get(record.channel_id)
                if name is None and spare is not None and spare.schema_id in spare_schemas:
                    # Its channel record was in the damaged part: the summary section repeats it.
                    schemas.setdefault(spare.schema_id, spare_schemas[spare.schema_id])
                    _add_channel(writer, spare, schemas, damaged)
                    name = channels[spare.id] = spare.topic
                if name is None:
                    result.messages_without_channel += 1
                    continue
                _write(writer, name, record, result)
            # Metadata records (rosbag2's serialized metadata) are rewritten by the writer.
    result.gaps = list(state.gaps)
    # Past the data section's end only the summary follows, which the writer rebuilds.
    end = size if state.stop_reason == "end of data section" else state.offset
    result.bytes_kept = end - state.skipped_bytes
    result.chunks_recovered = state.chunks
    result.stop_reason = state.stop_reason


def _summary_definitions(path: Path) -> tuple[dict[int, Schema], dict[int, Channel]]:
    """The schemas and channels of the file's summary section, when it is still readable."""
    try:
        with open(path, "rb") as stream:
            summary = SeekingReader(stream).get_summary()
    except READ_ERRORS:
        return {}, {}
    if summary is None:
        return {}, {}
    return dict(summary.schemas), dict(summary.channels)


def _write(writer: BagWriter, topic: str, message: Message | ChunkMessage, result: FileRecovery) -> None:
    writer.write(topic, message.data, message.log_time, message.publish_time)
    result.messages_recovered += 1
    result.topics[topic] = result.topics.get(topic, 0) + 1


def _add_channel(writer: BagWriter, channel: Channel, schemas: dict[int, Schema], path: Path) -> None:
    schema = schemas.get(channel.schema_id)
    if schema is None:
        raise BagFormatError(
            f"{path}: channel {channel.topic} refers to schema {channel.schema_id}, which is not in the file",
            path,
        )
    qos = channel.metadata.get("offered_qos_profiles", "")
    try:
        parse_qos_profiles(qos)
    except BagFormatError:
        qos = ""
    writer.add_topic(
        channel.topic,
        schema.name,
        qos,
        type_description_hash=channel.metadata.get("topic_type_hash", ""),
        message_definition=bytes(schema.data).decode("utf-8", errors="replace"),
        schema_encoding=schema.encoding,
    )


def metadata_from_files(paths: Iterable[Path], hint: str) -> BagMetadata:
    """metadata.yaml content describing the (intact) MCAP files ``paths``, in order."""
    topics: dict[str, TopicMetadata] = {}
    counts: dict[str, int] = {}
    files: list[FileInformation] = []
    for path in paths:
        file = McapFile(path, hint, allow_scan=False)
        try:
            stats = file.statistics
            start = int(stats.message_start_time) if stats.message_count else 0
            end = int(stats.message_end_time) if stats.message_count else 0
            files.append(FileInformation(path.name, start, end - start, int(stats.message_count)))
            for channel_id, channel in sorted(file.summary.channels.items()):
                if channel.topic not in topics:
                    try:
                        qos = tuple(parse_qos_profiles(channel.metadata.get("offered_qos_profiles", "")))
                    except BagFormatError:
                        qos = ()
                    topics[channel.topic] = TopicMetadata(
                        name=channel.topic,
                        type=file.types.get(channel_id, ""),
                        offered_qos_profiles=qos,
                        type_description_hash=channel.metadata.get("topic_type_hash", ""),
                    )
                count = int(stats.channel_message_counts.get(channel_id, 0))
                counts[channel.topic] = counts.get(channel.topic, 0) + count
        finally:
            file.close()
    timed = [f for f in files if f.message_count]
    start = min((f.starting_time_ns for f in timed), default=0)
    end = max((f.starting_time_ns + f.duration_ns for f in timed), default=0)
    return BagMetadata(
        duration_ns=end - start,
        starting_time_ns=start,
        message_count=sum(f.message_count for f in files),
        topics_with_message_count=tuple(TopicInformation(t, counts[name]) for name, t in topics.items()),
        relative_file_paths=tuple(f.path for f in files),
        files=tuple(files),
    )
