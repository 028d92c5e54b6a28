"""``walker bag info``: what ``ros2 bag info`` shows, from the MCAP summary section only.

Opening the MCAP reads its footer and summary (statistics, channels, schemas, chunk indexes),
never the messages, so the time does not grow with the bag. A file without summary falls back to
the bag's metadata.yaml; with neither the error says to run ``walker bag recover``.
"""

from __future__ import annotations

import datetime
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from walker_analysis.bag.errors import BagError, BagFormatError
from walker_analysis.bag.metadata import BagMetadata, read_metadata
from walker_analysis.bag.reader import BagReader, resolve_bag_path
from walker_analysis.bag.writer import MCAP_METADATA_NAME

NS_PER_S = 1_000_000_000


@dataclass(frozen=True)
class TopicInfo:
    """One line of the topic table."""

    name: str
    type: str
    count: int
    serialization_format: str


@dataclass(frozen=True)
class BagInfo:
    """The summary of a bag. ``source`` is ``mcap summary`` or ``metadata.yaml``."""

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

    @property
    def duration_ns(self) -> int:
        return self.end_ns - self.start_ns


def _bag_size(mcap_path: Path, directory: Path | None) -> int:
    if directory is None:
        return mcap_path.stat().st_size
    return sum(p.stat().st_size for p in directory.iterdir() if p.is_file())


def _from_reader(reader: BagReader, path: Path) -> BagInfo:
    records = reader.mcap_metadata()
    distro = records.get(MCAP_METADATA_NAME, {}).get("ROS_DISTRO", "")
    if not distro:
        metadata = reader.bag_metadata()
        distro = metadata.ros_distro if metadata is not None else ""
    return BagInfo(
        path=path,
        files=(reader.mcap_path.name,),
        bag_size_bytes=_bag_size(reader.mcap_path, reader.directory),
        storage_identifier="mcap",
        ros_distro=distro,
        start_ns=reader.start_ns,
        end_ns=reader.end_ns,
        message_count=reader.message_count,
        topics=tuple(TopicInfo(t.name, t.type, t.count, t.serialization_format) for t in reader.topics()),
        compression=reader.compression,
        chunk_count=reader.chunk_count,
        source="mcap summary",
    )


def _from_metadata(metadata: BagMetadata, directory: Path, mcap_path: Path) -> BagInfo:
    return BagInfo(
        path=directory,
        files=metadata.relative_file_paths,
        bag_size_bytes=_bag_size(mcap_path, directory),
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
        source="metadata.yaml",
    )


def bag_info(path: Path | str) -> BagInfo:
    """The summary of the bag at ``path`` (directory or .mcap). Raises BagError."""
    target = Path(path)
    mcap_path, directory = resolve_bag_path(target)
    try:
        with BagReader(target, allow_scan=False) as reader:
            return _from_reader(reader, target)
    except BagFormatError as error:
        if directory is None:
            raise
        try:
            metadata = read_metadata(directory)
        except BagError:
            raise error from None
        return _from_metadata(metadata, directory, mcap_path)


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
    if info.source != "mcap summary":
        lines.append(f"{'Source:':<{label}}{info.source} (the MCAP file has no summary)")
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
