"""Recover a damaged bag: keep every intact chunk of every file, rebuild indexes and metadata.yaml.

Each MCAP file of the bag (one, or several for a split bag) is checked (it opens, and every
chunk passes :mod:`verify`). A file that fails is rewritten (:mod:`rebuild`, which ``walker bag
info`` counts with too):

* its summary is intact (bytes flipped inside a chunk): every chunk listed in the summary's
  chunk index is decoded; the ones that fail (CRC, decompression, records) are skipped and
  reported with the topics, message counts (from their message indexes) and log-time range
  they held; every other chunk is kept;
* no summary (writer killed, file cut short): :mod:`salvage` reads it record by record, skips
  complete chunks that do not decode, resynchronises after garbage and stops at the truncated
  tail; channels whose records were lost come from the summary or metadata.yaml, and messages of
  channels nothing names are reported as skipped.

In place (the default) nothing is destroyed: the damaged file is renamed to
``<name>.mcap.damaged`` and the salvaged records written to a new ``<name>.mcap`` with summary
and footer. For a bag directory metadata.yaml is rebuilt from the MCAP files (the old one kept as
``metadata.yaml.damaged``) whenever a file was rewritten or it was missing, garbage or
inconsistent. If anything fails, the new files are removed and the original names restored.

With ``out`` the bag is left as it is (it may be on a read-only medium) and the recovered bag is
written there: for a bag directory a new directory with every file (the rewritten ones, the intact
ones copied) and a rebuilt metadata.yaml, made in a temporary directory beside it and renamed
into place once complete; for a bare .mcap a new file (``out``, or ``out/<name>`` for an existing
directory), written in a private temporary directory beside it and hard-linked into place, never
over a file that appeared there meanwhile. The source and an existing path are refused.
"""

from __future__ import annotations

import errno
import os
import shutil
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from walker_analysis.bag.errors import (
    BagExistsError,
    BagFormatError,
    BagPathError,
    BagWriteError,
    KeptCopyExistsError,
)
from walker_analysis.bag.layout import MCAP_SUFFIX, BagLayout, resolve_bag
from walker_analysis.bag.mcapfile import MCAP_MAGIC, McapFile, recover_hint
from walker_analysis.bag.metadata import (
    METADATA_FILENAME,
    BagMetadata,
    FileInformation,
    TopicInformation,
    TopicMetadata,
    write_metadata,
)
from walker_analysis.bag.qos import parse_qos_profiles
from walker_analysis.bag.rebuild import (
    FileRecovery,
    SkippedChunk,
    file_problem,
    nothing_recovered,
    salvage_file,
)
from walker_analysis.bag.staging import link_into_place, rename_no_replace, staging_directory
from walker_analysis.bag.writer import DEFAULT_CHUNK_SIZE, BagWriter

DAMAGED_SUFFIX = ".damaged"


@dataclass
class RecoveryReport:
    """What :func:`recover` did. ``files`` has one entry per rewritten MCAP file; ``source`` is the
    bag read and left as it was when the recovered one went elsewhere (``out``), ``copied`` the
    intact files copied there unchanged."""

    output: Path
    damaged: Path | None
    already_intact: bool
    files: list[FileRecovery] = field(default_factory=list)
    metadata_rebuilt: bool = False
    metadata_problem: str = ""
    source: Path | None = None
    copied: list[Path] = field(default_factory=list)
    unwritten: Path | None = None  # the --out of an intact bag: nothing written there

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
    def messages_without_channel(self) -> int:
        return sum(f.messages_without_channel for f in self.files)

    @property
    def messages_skipped(self) -> dict[str, int]:
        """Per topic, the messages of skipped chunks and (as ``#<channel id>``) of unnamed channels."""
        unnamed = ({f"#{u.channel_id}": u.messages} for f in self.files for u in f.unresolved.values())
        return _merge([*(s.messages for s in self.skipped_chunks), *unnamed])

    def summary(self) -> str:
        if self.already_intact:
            unwritten = (
                f" ({self.unwritten} not written; --force rewrites it there)" if self.unwritten else ""
            )
            return (
                f"{self.output}: intact (every file has its summary, every chunk checks); nothing to "
                f"recover{unwritten}"
            )
        lines: list[str] = []
        for f in self.files:
            kept = (
                f"read from {f.damaged}, left as it was"
                if self.source is not None
                else f"damaged original kept as {f.damaged}"
            )
            lines.append(
                f"{f.output}: recovered {f.messages_recovered} messages on {len(f.topics)} topics from "
                f"{f.chunks_recovered} chunks ({f.problem}); dropped {f.bytes_dropped} bytes of "
                f"{'unreadable ranges and ' if f.gaps else ''}truncated tail ({f.stop_reason}); {kept}"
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
            for u in f.unresolved.values():
                if u.messages:
                    lines.append(f"  skipped {u.messages} messages of channel {u.channel_id}: {u.reason}")
        if self.copied:
            names = ", ".join(p.name for p in self.copied)
            lines.append(f"{self.output}: copied the intact {names} from {self.source} unchanged")
        if self.metadata_rebuilt:
            why = f" ({self.metadata_problem})" if self.metadata_problem else ""
            lines.append(f"{self.output}: metadata.yaml rebuilt from the MCAP files{why}")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        return {
            "output": str(self.output),
            "source": str(self.source) if self.source else None,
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
            "unnamed_channels": [
                {
                    "path": str(f.damaged),
                    "channel_id": u.channel_id,
                    "messages": u.messages,
                    "reason": u.reason,
                }
                for f in self.files
                for u in f.unresolved.values()
                if u.messages
            ],
            "messages_skipped": self.messages_skipped,
            "metadata_rebuilt": self.metadata_rebuilt,
            "copied": [str(p) for p in self.copied],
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
                    "messages_without_channel": f.messages_without_channel,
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


def _metadata_problem(layout: BagLayout) -> str:
    if layout.directory is None:
        return ""
    if not (layout.directory / METADATA_FILENAME).exists():
        return "there was none"
    if layout.metadata is None or layout.warnings:
        return layout.warnings[0] if layout.warnings else "unusable"
    return ""


def _same(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def _destination(layout: BagLayout, out: Path | str) -> Path:
    """Where ``out`` puts the recovered bag; BagPathError for the source itself or an empty path,
    BagExistsError for a path that exists (nothing is ever written over)."""
    if not str(out).strip():
        raise BagPathError("--out '': expected the path of the recovered bag, e.g. --out /tmp/run1", None)
    destination = Path(out)
    if layout.directory is None and destination.is_dir():
        destination = destination / layout.target.name  # a bare .mcap into an existing directory
    if os.path.lexists(destination):
        if _same(destination, layout.target):
            raise BagPathError(
                f"--out {destination}: is the bag being recovered; give a new path (without --out the "
                f"bag is recovered in place, the damaged files kept as <name>{DAMAGED_SUFFIX})",
                destination,
            )
        raise BagExistsError(destination)
    if layout.directory is not None and destination.suffix == MCAP_SUFFIX:
        raise BagPathError(
            f"--out {destination}: a bag directory is recovered into a new directory, not a .mcap file "
            f"(e.g. --out {destination.with_suffix('')})",
            destination,
        )
    return destination


def recover(
    path: Path | str,
    *,
    chunk_size: int = DEFAULT_CHUNK_SIZE,
    force: bool = False,
    out: Path | str | None = None,
) -> RecoveryReport:
    """Repair the bag at ``path`` (bag directory or bare .mcap): see the module docstring.

    An intact bag is left alone (``already_intact``) unless ``force`` (then every file is
    rewritten). ``out``: write the recovered bag there and leave ``path`` as it is. Raises
    BagFormatError for a non-MCAP file, KeptCopyExistsError when a previous recovery's ``.damaged``
    file is in the way, BagPathError/BagExistsError for an unusable ``out`` (never replaced). On any
    failure the bag is put back (in place) or nothing is left at ``out``.
    """
    layout = resolve_bag(path)
    destination = _destination(layout, out) if out is not None else None
    directory = layout.directory
    hint = recover_hint(directory if directory is not None else layout.files[0])
    problems = {p: file_problem(p, hint) for p in layout.files}
    if force:
        problems = {p: reason or "intact, rewritten on request (--force)" for p, reason in problems.items()}
    broken = [p for p in layout.files if problems[p] is not None]
    metadata_problem = _metadata_problem(layout)
    rebuild_metadata = directory is not None and (bool(broken) or bool(metadata_problem))
    target = directory if directory is not None else layout.files[0]
    if not broken and not rebuild_metadata:
        return RecoveryReport(output=target, damaged=None, already_intact=True, unwritten=destination)
    for p in broken:
        with open(p, "rb") as probe:
            if probe.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                raise BagFormatError(f"{p}: not an MCAP file (bad magic at byte 0); nothing to recover", p, 0)
    if destination is not None:
        report = RecoveryReport(output=destination, damaged=None, already_intact=False, source=layout.target)
        _recover_elsewhere(layout, destination, problems, hint, chunk_size, report)
        report.metadata_problem = metadata_problem if report.metadata_rebuilt else ""
        return report
    return _recover_in_place(layout, target, broken, problems, hint, chunk_size, metadata_problem)


def _recover_in_place(
    layout: BagLayout,
    target: Path,
    broken: list[Path],
    problems: dict[Path, str | None],
    hint: str,
    chunk_size: int,
    metadata_problem: str,
) -> RecoveryReport:
    directory = layout.directory
    rebuild_metadata = directory is not None and (bool(broken) or bool(metadata_problem))
    metadata_path = directory / METADATA_FILENAME if directory is not None else None
    metadata_backup = directory / (METADATA_FILENAME + DAMAGED_SUFFIX) if directory is not None else None
    had_metadata = metadata_path is not None and os.path.lexists(metadata_path)
    blockers = [p.with_name(p.name + DAMAGED_SUFFIX) for p in broken]
    if rebuild_metadata and had_metadata and metadata_backup is not None:
        blockers.append(metadata_backup)
    for blocker in blockers:
        if os.path.lexists(blocker):
            raise KeptCopyExistsError(blocker)
    report = RecoveryReport(output=target, damaged=None, already_intact=False)
    moved: list[tuple[Path, Path]] = []
    created: list[Path] = []
    try:
        for p in broken:
            damaged = p.with_name(p.name + DAMAGED_SUFFIX)
            _move_aside(p, damaged)
            moved.append((p, damaged))
            created.append(p)
            report.files.append(
                _rewrite(damaged, p, p, p, str(problems[p]), hint, chunk_size, layout.metadata)
            )
        report.damaged = report.files[0].damaged if report.files else None
        if rebuild_metadata and directory is not None and metadata_path is not None:
            if had_metadata and metadata_backup is not None:
                _move_aside(metadata_path, metadata_backup)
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
                f"{broken[0].name}{DAMAGED_SUFFIX}); write it to a writable directory instead, e.g. "
                f"`walker bag recover {target} --out /tmp/{target.name}` (the bag is left as it is)",
                where,
            ) from None
        raise


def _move_aside(path: Path, aside: Path) -> None:
    """``path`` renamed to ``aside``, never over a file that appeared there since the check."""
    try:
        rename_no_replace(path, aside)
    except BagExistsError:
        raise KeptCopyExistsError(aside) from None


def _recover_elsewhere(
    layout: BagLayout,
    destination: Path,
    problems: dict[Path, str | None],
    hint: str,
    chunk_size: int,
    report: RecoveryReport,
) -> None:
    """Write the recovered bag to ``destination`` (see the module docstring); the bag is not touched."""
    try:
        if layout.directory is None:
            _into_new_file(
                layout.files[0], destination, str(problems[layout.files[0]]), hint, chunk_size, report
            )
        else:
            _into_new_directory(layout, destination, problems, hint, chunk_size, report)
    except BagWriteError as error:  # the writer's, naming its temporary file
        raise _unwritable(destination, layout.target, error.why) from None
    except OSError as error:
        if error.filename is not None and str(error.filename) in {str(p) for p in layout.files}:
            raise  # reading the bag failed, not writing the new one
        raise _unwritable(destination, layout.target, error.strerror or str(error)) from None


def _unwritable(destination: Path, source: Path, why: str) -> BagWriteError:
    return BagWriteError(
        f"{destination}: cannot write the recovered bag there ({why}); nothing was written and {source} "
        "is unchanged: choose a writable --out with room for the bag",
        destination,
    )


def _into_new_file(
    source: Path, destination: Path, problem: str, hint: str, chunk_size: int, report: RecoveryReport
) -> None:
    """The recovered .mcap, written in a private directory beside ``destination`` (where BagWriter
    makes its file, O_EXCL, and nobody else can take the name), then linked into place (staging)."""
    staging = staging_directory(destination)
    try:
        staged = staging / destination.name
        result = _rewrite(source, staged, destination, source, problem, hint, chunk_size, None)
        link_into_place(staged, destination)
        report.files.append(result)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _into_new_directory(
    layout: BagLayout,
    destination: Path,
    problems: dict[Path, str | None],
    hint: str,
    chunk_size: int,
    report: RecoveryReport,
) -> None:
    """The recovered bag directory, made as a temporary directory beside ``destination`` and
    renamed to it once complete (removed on any failure, Ctrl-C included)."""
    destination.parent.mkdir(parents=True, exist_ok=True)
    staging = staging_directory(destination, mode_of_mkdir=True)
    try:
        for p in layout.files:
            problem = problems[p]
            if problem is None:
                shutil.copyfile(p, staging / p.name)
                report.copied.append(destination / p.name)
            else:
                new = destination / p.name
                report.files.append(
                    _rewrite(p, staging / p.name, new, p, problem, hint, chunk_size, layout.metadata)
                )
        write_metadata(staging, metadata_from_files([staging / p.name for p in layout.files], hint))
        report.metadata_rebuilt = True
        rename_no_replace(staging, destination)  # rename(2) would replace an empty directory there
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


def _rewrite(
    source: Path,
    write_to: Path,
    output: Path,
    original: Path,
    problem: str,
    hint: str,
    chunk_size: int,
    metadata: BagMetadata | None,
) -> FileRecovery:
    """Salvage ``source`` into the new file ``write_to`` (reported as ``output``); BagFormatError
    naming ``original`` when nothing could be kept."""
    writer = BagWriter.into_directory(
        write_to.parent, write_to.name, write_metadata_yaml=False, chunk_size=chunk_size
    )
    try:
        result = salvage_file(source, output, problem, hint, writer, metadata)
    finally:
        writer.close()
    if writer.failed is not None:
        raise writer.failed
    error = nothing_recovered(result, original)
    if error is not None:
        raise BagFormatError(error, original)
    return result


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
