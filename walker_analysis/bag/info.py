"""``walker bag info``: what ``ros2 bag info`` shows, plus what is wrong with the bag.

The counts, times and topics come from each MCAP file's summary section. Unless ``check`` is
False (``--no-check``), every chunk is then verified (:mod:`verify`: CRC, decompression, the
message index) and the stamps of per-tick topics are read from the same bytes, to count the
ticks missing per topic (:mod:`ticks`); that reads the whole file but parses no record in
Python (0.2 s for 100 MiB, see the README). Problems (a truncated file, bad chunks) are listed
and make ``walker bag info`` exit 1, pointing to ``walker bag recover``. A truncated file's
counts come from metadata.yaml, labelled as such. For a damaged bag ``recoverable`` is what
``walker bag recover`` then keeps, counted by the same code (:mod:`rebuild`): it reads the
damaged files through. A garbage metadata.yaml is a warning.
"""

from __future__ import annotations

import datetime
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from walker_analysis.bag.errors import BagChunkError, BagFormatError, BagTruncatedError
from walker_analysis.bag.layout import BagLayout, resolve_bag
from walker_analysis.bag.metadata import METADATA_FILENAME, BagMetadata
from walker_analysis.bag.reader import BagReader
from walker_analysis.bag.rebuild import recoverable_messages
from walker_analysis.bag.ticks import count_missing, is_model_description, is_stamped, rate_from_description
from walker_analysis.bag.verify import BadChunk, check_file
from walker_analysis.bag.writer import MCAP_METADATA_NAME

NS_PER_S = 1_000_000_000
SOURCE_SUMMARY = "mcap summary"
SOURCE_METADATA = "metadata.yaml"


@dataclass(frozen=True)
class TopicInfo:
    """One line of the topic table."""

    name: str
    type: str
    count: int
    serialization_format: str


@dataclass(frozen=True)
class BagInfo:
    """The summary of a bag. ``source`` is ``mcap summary`` or ``metadata.yaml``.

    ``missing_ticks`` has the per-tick topics (those whose stamps follow a tick grid) and the
    ticks missing in each, ``tick_step_ns`` their grid step; ``problems`` are one-line errors
    (truncated file, bad chunks: also in ``bad_chunks``), ``warnings`` what could be worked
    around. ``checked`` says whether the chunks were verified. ``recoverable``: the messages the bag
    has after ``walker bag recover`` (None when it is not known to be damaged, or unreadable).
    """

    path: Path
    files: tuple[str, ...]
    bag_size_bytes: int
    storage_identifier: str
    ros_distro: str
    start_ns: int
    end_ns: int
    message_count: int
    topics: tuple[TopicInfo, ...]
    compression: str
    chunk_count: int | None
    source: str
    truncated: bool = False
    checked: bool = False
    bad_chunks: tuple[BadChunk, ...] = ()
    missing_ticks: dict[str, int] = field(default_factory=dict)
    tick_step_ns: dict[str, float] = field(default_factory=dict)
    problems: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    recoverable: int | None = None

    @property
    def duration_ns(self) -> int:
        return self.end_ns - self.start_ns


def _bag_size(layout: BagLayout) -> int:
    """The bytes of the bag's own files: its MCAP files and metadata.yaml (not ``*.damaged``)."""
    paths = list(layout.files)
    if layout.directory is not None and (layout.directory / METADATA_FILENAME).is_file():
        paths.append(layout.directory / METADATA_FILENAME)
    return sum(p.stat().st_size for p in paths)


def _file_names(layout: BagLayout) -> tuple[str, ...]:
    return tuple(p.name for p in layout.files)


def _rates(reader: BagReader) -> list[float]:
    """The tick rates the bag's model_description topics announce."""
    rates: list[float] = []
    for topic in reader.topics():
        if not is_model_description(topic.name, topic.type) or topic.count == 0:
            continue
        try:
            first = next(iter(reader.messages(topics=[topic.name])), None)
        except BagChunkError:
            continue
        rate = rate_from_description(first.data) if first is not None else None
        if rate is not None and rate not in rates:
            rates.append(rate)
    return rates


def _check(reader: BagReader) -> tuple[list[BadChunk], dict[str, int], dict[str, float]]:
    """Bad chunks, then missing ticks and grid step per per-tick topic."""
    rates = _rates(reader)
    bad: list[BadChunk] = []
    stamps: dict[str, list[tuple[Any, Any]]] = {}
    for file in reader.files:
        channels = {
            channel_id
            for channel_id, channel in file.summary.channels.items()
            if is_stamped(file.types.get(channel_id, ""), reader.schema_text(file.types.get(channel_id, "")))
        }
        result = check_file(file, channels)
        bad.extend(result.bad_chunks)
        for channel_id, pairs in result.stamps.items():
            stamps.setdefault(file.summary.channels[channel_id].topic, []).extend(pairs)
    missing: dict[str, int] = {}
    steps: dict[str, float] = {}
    for topic, pairs in stamps.items():
        times = np.concatenate([t for t, _ in pairs])
        values = np.concatenate([s for _, s in pairs])
        order = np.argsort(times, kind="stable")
        step, count = count_missing(values[order], rates)
        if step is not None:
            missing[topic], steps[topic] = count, step
    return bad, missing, steps


def _bad_chunk_line(bad: BadChunk, target: Path) -> str:
    counts = ", ".join(f"{t} {n}" for t, n in sorted(bad.messages.items())) or ", ".join(bad.topics)
    return (
        f"{bad.path}: chunk at byte {bad.offset} is corrupt ({bad.reason}): {counts} messages logged "
        f"{bad.start_ns}..{bad.end_ns} ns are lost; `walker bag recover --force {target}` keeps the rest"
    )


def _from_reader(reader: BagReader, target: Path, check: bool) -> BagInfo:
    records = reader.mcap_metadata()
    distro = records.get(MCAP_METADATA_NAME, {}).get("ROS_DISTRO", "")
    if not distro and reader.layout.metadata is not None:
        distro = reader.layout.metadata.ros_distro
    bad: list[BadChunk] = []
    missing: dict[str, int] = {}
    steps: dict[str, float] = {}
    if check:
        bad, missing, steps = _check(reader)
    return BagInfo(
        path=target,
        files=_file_names(reader.layout),
        bag_size_bytes=_bag_size(reader.layout),
        storage_identifier="mcap",
        ros_distro=distro,
        start_ns=reader.start_ns,
        end_ns=reader.end_ns,
        message_count=reader.message_count,
        topics=tuple(TopicInfo(t.name, t.type, t.count, t.serialization_format) for t in reader.topics()),
        compression=reader.compression,
        chunk_count=reader.chunk_count,
        source=SOURCE_SUMMARY,
        checked=check,
        bad_chunks=tuple(bad),
        missing_ticks=missing,
        tick_step_ns=steps,
        problems=tuple(_bad_chunk_line(b, target) for b in bad),
        warnings=reader.warnings,
        recoverable=recoverable_messages(reader.layout) if bad else None,
    )


def _from_metadata(metadata: BagMetadata, layout: BagLayout, error: BagFormatError) -> BagInfo:
    return BagInfo(
        path=layout.target,
        files=metadata.relative_file_paths,
        bag_size_bytes=_bag_size(layout),
        storage_identifier=metadata.storage_identifier,
        ros_distro=metadata.ros_distro,
        start_ns=metadata.starting_time_ns,
        end_ns=metadata.end_time_ns,
        message_count=metadata.message_count,
        topics=tuple(
            TopicInfo(
                t.topic_metadata.name,
                t.topic_metadata.type,
                t.message_count,
                t.topic_metadata.serialization_format,
            )
            for t in metadata.topics_with_message_count
        ),
        compression=metadata.compression_format,
        chunk_count=None,
        source=SOURCE_METADATA,
        truncated=isinstance(error, BagTruncatedError),
        problems=(str(error).replace("\n", " "),),
        warnings=layout.warnings,
        recoverable=recoverable_messages(layout),
    )


def bag_info(path: Path | str, *, check: bool = True) -> BagInfo:
    """The summary of the bag at ``path`` (directory or .mcap). Raises BagError.

    An MCAP file that cannot be opened (truncated, no summary) is described from metadata.yaml
    when there is one, with the error in ``problems``; without metadata.yaml the error is raised.
    """
    target = Path(path)
    layout = resolve_bag(path)
    try:
        reader = BagReader(target, allow_scan=False, warn=False, layout=layout)
    except BagFormatError as error:
        if layout.metadata is None:
            raise
        return _from_metadata(layout.metadata, layout, error)
    with reader:
        return _from_reader(reader, target, check)


def format_size(size: int) -> str:
    """``24.4 KiB`` style, as rosbag2 prints sizes."""
    units = ("B", "KiB", "MiB", "GiB", "TiB")
    value = float(size)
    for unit in units:
        if value < 1024.0 or unit == units[-1]:
            return f"{size} B" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024.0
    raise AssertionError("unreachable")


def format_time(ns: int) -> str:
    """``Apr 23 2024 18:17:07.862085779 (1713889027.862085779)`` in local time."""
    seconds, nanos = divmod(ns, NS_PER_S)
    moment = datetime.datetime.fromtimestamp(seconds)
    return f"{moment:%b %d %Y %H:%M:%S}.{nanos:09d} ({seconds}.{nanos:09d})"


def format_duration(ns: int) -> str:
    seconds, nanos = divmod(ns, NS_PER_S)
    return f"{seconds}.{nanos:09d}s"


def format_info(info: BagInfo) -> str:
    """The text ``walker bag info`` prints (the layout of ``ros2 bag info``)."""
    label = 19
    lines = [
        f"{'Files:':<{label}}{', '.join(info.files)}",
        f"{'Bag size:':<{label}}{format_size(info.bag_size_bytes)}",
        f"{'Storage id:':<{label}}{info.storage_identifier}",
        f"{'ROS Distro:':<{label}}{info.ros_distro or 'unknown'}",
        f"{'Duration:':<{label}}{format_duration(info.duration_ns)}",
        f"{'Start:':<{label}}{format_time(info.start_ns)}",
        f"{'End:':<{label}}{format_time(info.end_ns)}",
        f"{'Messages:':<{label}}{info.message_count}",
    ]
    if not info.topics:
        lines.append(f"{'Topic information:':<{label}}")
    for index, topic in enumerate(info.topics):
        prefix = "Topic information:" if index == 0 else ""
        lines.append(
            f"{prefix:<{label}}Topic: {topic.name} | Type: {topic.type} | Count: {topic.count} | "
            f"Serialization Format: {topic.serialization_format}"
        )
    if info.checked:
        if not info.missing_ticks:
            lines.append(f"{'Missing ticks:':<{label}}no per-tick topic (no stamps on a tick grid)")
        for index, (name, count) in enumerate(sorted(info.missing_ticks.items())):
            prefix = "Missing ticks:" if index == 0 else ""
            rate = NS_PER_S / info.tick_step_ns[name]
            lines.append(f"{prefix:<{label}}Topic: {name} | Missing: {count} | Grid: {rate:.6g} Hz")
        verdict = f"{len(info.bad_chunks)} corrupt" if info.bad_chunks else "all intact (CRC, index)"
        lines.append(f"{'Chunks checked:':<{label}}{info.chunk_count}: {verdict}")
    if info.source != SOURCE_SUMMARY:
        what = "truncated" if info.truncated else "unreadable"
        lines.append(
            f"{'Source:':<{label}}{info.source} (the MCAP file is {what}: these counts are not all there)"
        )
    if info.recoverable is not None:
        kept = f"{info.recoverable} of {info.message_count} messages (what `walker bag recover` keeps)"
        lines.append(f"{'Recoverable:':<{label}}{kept}")
    return "\n".join(lines)


def info_to_dict(info: BagInfo) -> dict[str, Any]:
    """A JSON-ready mapping of ``info`` (times in ns)."""
    return {
        "path": str(info.path),
        "files": list(info.files),
        "bag_size_bytes": info.bag_size_bytes,
        "storage_identifier": info.storage_identifier,
        "ros_distro": info.ros_distro,
        "duration_ns": info.duration_ns,
        "start_ns": info.start_ns,
        "end_ns": info.end_ns,
        "message_count": info.message_count,
        "compression": info.compression,
        "chunk_count": info.chunk_count,
        "source": info.source,
        "truncated": info.truncated,
        "checked": info.checked,
        "missing_ticks": dict(sorted(info.missing_ticks.items())),
        "tick_rate_hz": {t: NS_PER_S / step for t, step in sorted(info.tick_step_ns.items())},
        "bad_chunks": [
            {
                "path": b.path,
                "offset": b.offset,
                "reason": b.reason,
                "topics": list(b.topics),
                "start_ns": b.start_ns,
                "end_ns": b.end_ns,
                "messages": b.messages,
            }
            for b in info.bad_chunks
        ],
        "recoverable": info.recoverable,
        "problems": list(info.problems),
        "warnings": list(info.warnings),
        "topics": [
            {
                "name": t.name,
                "type": t.type,
                "count": t.count,
                "serialization_format": t.serialization_format,
            }
            for t in info.topics
        ],
    }
