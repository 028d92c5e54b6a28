"""BagReader: topics and raw messages of a rosbag2 MCAP bag (a bag directory or a bare .mcap).

A bag directory may hold several MCAP files (a split bag, as ``ros2 bag record --max-bag-size``
writes it): they are read in order (see :mod:`walker_analysis.bag.layout`) as one bag. Opening
reads only each file's header, footer and summary section, so it is fast on any size. Messages
come back as raw CDR bytes in log-time order; nothing is deserialized. Every chunk read is CRC
checked; a corrupt one raises BagChunkError (a BagFormatError) naming the file, the chunk offset,
the topics and the time range it holds.
"""

from __future__ import annotations

import heapq
import warnings as python_warnings
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import NamedTuple

from mcap.records import Header, Statistics
from mcap.summary import Summary

from walker_analysis.bag.errors import BagError, BagWarning
from walker_analysis.bag.layout import BagLayout, resolve_bag
from walker_analysis.bag.mcapfile import (
    DECODE_ERRORS,
    MCAP_MAGIC,
    ROS2_PROFILE,
    McapFile,
    RawMessage,
    recover_hint,
)
from walker_analysis.bag.metadata import BagMetadata, read_metadata
from walker_analysis.bag.qos import QosProfile, parse_qos_profiles

__all__ = [
    "DECODE_ERRORS",
    "MCAP_MAGIC",
    "ROS2_PROFILE",
    "BagMessage",
    "BagReader",
    "TopicSummary",
    "recover_hint",
    "resolve_bag_path",
]


@dataclass(frozen=True)
class TopicSummary:
    """A topic of the bag: name, ROS type, message count, serialization format, offered QoS."""

    name: str
    type: str
    count: int
    serialization_format: str
    qos: tuple[QosProfile, ...]
    qos_yaml: str
    type_description_hash: str


class BagMessage(NamedTuple):
    """One recorded message: topic, ROS type, log time (ns since epoch), raw CDR bytes."""

    topic: str
    type: str
    log_time_ns: int
    data: bytes


def resolve_bag_path(path: Path | str) -> tuple[Path, Path | None]:
    """``(first mcap file, bag directory or None)`` for a bag directory or a bare .mcap file."""
    layout = resolve_bag(path)
    return layout.files[0], layout.directory


class BagReader:
    """Read a rosbag2 MCAP bag: ``BagReader(path)`` with a bag directory or a bare .mcap file.

    Raises BagNotFoundError, BagPermissionError, BagFormatError (not MCAP, not ros2/cdr,
    corrupt) or BagTruncatedError (writer killed: run ``walker bag recover``). An MCAP file with
    footer but without summary section is scanned once to list its topics, unless
    ``allow_scan`` is False (then BagFormatError). What was wrong but could be worked around (a
    garbage metadata.yaml, counts that disagree with it) is in ``warnings`` and, when ``warn``,
    issued as :class:`BagWarning`. Chunk CRCs are always checked (``validate_crcs`` is accepted
    for compatibility).
    """

    def __init__(
        self,
        path: Path | str,
        *,
        validate_crcs: bool = True,
        allow_scan: bool = True,
        warn: bool = True,
        layout: BagLayout | None = None,
    ) -> None:
        del validate_crcs
        self.path = Path(path)
        self.layout = layout if layout is not None else resolve_bag(path)
        self.directory = self.layout.directory
        self._hint = recover_hint(self.directory if self.directory is not None else self.layout.files[0])
        self.files: list[McapFile] = []
        try:
            for file_path in self.layout.files:
                self.files.append(McapFile(file_path, self._hint, allow_scan=allow_scan))
        except BaseException:
            self.close()
            raise
        self.mcap_path = self.files[0].path
        self.size_bytes = sum(f.size_bytes for f in self.files)
        self.header: Header = self.files[0].header
        self._topics = self._merge_topics()
        notes = list(self.layout.warnings)
        metadata = self.layout.metadata
        if metadata is not None and metadata.message_count != self.message_count:
            notes.append(
                f"{self.directory}/metadata.yaml: says {metadata.message_count} messages, the MCAP files "
                f"hold {self.message_count}; using the MCAP counts"
            )
        self.warnings: tuple[str, ...] = tuple(notes)
        if warn:
            for note in self.warnings:
                python_warnings.warn(note, BagWarning, stacklevel=2)

    def _merge_topics(self) -> list[TopicSummary]:
        """The topics of every file, in first appearance order; counts summed over the files."""
        merged: dict[str, TopicSummary] = {}
        for file in self.files:
            counts = file.statistics.channel_message_counts
            for channel_id, channel in sorted(file.summary.channels.items()):
                count = int(counts.get(channel_id, 0))
                known = merged.get(channel.topic)
                if known is not None:
                    merged[channel.topic] = TopicSummary(
                        known.name,
                        known.type,
                        known.count + count,
                        known.serialization_format,
                        known.qos,
                        known.qos_yaml,
                        known.type_description_hash,
                    )
                    continue
                qos_yaml = channel.metadata.get("offered_qos_profiles", "")
                try:
                    qos = tuple(parse_qos_profiles(qos_yaml))
                except BagError:
                    qos = ()
                merged[channel.topic] = TopicSummary(
                    name=channel.topic,
                    type=file.types.get(channel_id, ""),
                    count=count,
                    serialization_format=channel.message_encoding,
                    qos=qos,
                    qos_yaml=qos_yaml,
                    type_description_hash=channel.metadata.get("topic_type_hash", ""),
                )
        return list(merged.values())

    # -- context manager ------------------------------------------------------------------------
    def close(self) -> None:
        for file in self.files:
            file.close()

    def __enter__(self) -> BagReader:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()

    # -- queries --------------------------------------------------------------------------------
    @property
    def summary(self) -> Summary:
        """The first file's MCAP summary (each file of a split bag has its own: ``files[i].summary``)."""
        return self.files[0].summary

    @property
    def statistics(self) -> Statistics:
        return self.files[0].statistics

    @property
    def message_count(self) -> int:
        return sum(int(f.statistics.message_count) for f in self.files)

    @property
    def start_ns(self) -> int:
        starts = [int(f.statistics.message_start_time) for f in self.files if f.statistics.message_count]
        return min(starts) if starts else 0

    @property
    def end_ns(self) -> int:
        ends = [int(f.statistics.message_end_time) for f in self.files if f.statistics.message_count]
        return max(ends) if ends else 0

    @property
    def chunk_count(self) -> int:
        return sum(len(f.summary.chunk_indexes) for f in self.files)

    @property
    def compression(self) -> str:
        """The chunk compression ('' for none, 'lz4', 'zstd'; several joined by ',')."""
        kinds = sorted({i.compression for f in self.files for i in f.summary.chunk_indexes})
        return ",".join(kinds)

    def topics(self) -> list[TopicSummary]:
        """The bag's topics in channel order (of the first file that has each)."""
        return list(self._topics)

    def schema_text(self, type_name: str) -> str:
        """The stored message definition (``ros2msg`` text) of ``type_name``, or ''."""
        for file in self.files:
            for schema in file.summary.schemas.values():
                if schema.name == type_name:
                    return bytes(schema.data).decode("utf-8", errors="replace")
        return ""

    def mcap_metadata(self) -> dict[str, dict[str, str]]:
        """The first file's MCAP metadata records by name (``rosbag2``: serialized_metadata, ROS_DISTRO)."""
        return self.files[0].mcap_metadata()

    def bag_metadata(self) -> BagMetadata | None:
        """The bag directory's metadata.yaml, if there is one and it parses."""
        if self.directory is None:
            return None
        try:
            return read_metadata(self.directory)
        except BagError:
            return None

    def messages(
        self,
        topics: Iterable[str] | None = None,
        start_ns: int | None = None,
        stop_ns: int | None = None,
    ) -> Iterator[BagMessage]:
        """Messages with ``start_ns <= log_time < stop_ns`` on ``topics`` (all when None), in log-time order.

        The files of a split bag are merged (ties in file order). A corrupt chunk met on the way
        raises BagChunkError (a BagFormatError).
        """
        wanted = set(topics) if topics is not None else None
        streams: list[Iterator[tuple[int, int, RawMessage, McapFile]]] = []
        for number, file in enumerate(self.files):
            channels = (
                {c for c, channel in file.summary.channels.items() if channel.topic in wanted}
                if wanted is not None
                else None
            )
            if channels is not None and not channels:
                continue
            streams.append(self._tagged(number, file, channels, start_ns, stop_ns))
        merged = (
            streams[0] if len(streams) == 1 else heapq.merge(*streams, key=lambda item: (item[0], item[1]))
        )
        for _time, _number, raw, file in merged:
            channel = file.summary.channels[raw.channel_id]
            yield BagMessage(channel.topic, file.types.get(raw.channel_id, ""), raw.log_time_ns, raw.data)

    @staticmethod
    def _tagged(
        number: int, file: McapFile, channels: set[int] | None, start_ns: int | None, stop_ns: int | None
    ) -> Iterator[tuple[int, int, RawMessage, McapFile]]:
        for raw in file.raw_messages(channels, start_ns, stop_ns):
            yield raw.log_time_ns, number, raw, file
