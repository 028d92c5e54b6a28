"""BagReader: topics and raw messages of a rosbag2 MCAP bag (a bag directory or a bare .mcap).

Opening reads only the MCAP header, footer and summary section, so it is fast on any size.
Messages come back as raw CDR bytes in log-time order; nothing is deserialized.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import IO, NamedTuple

from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Footer, Header, Message, Metadata, Schema, Statistics
from mcap.stream_reader import StreamReader
from mcap.summary import Summary

from walker_analysis.bag.errors import BagError, BagFormatError, BagNotFoundError, BagTruncatedError
from walker_analysis.bag.metadata import METADATA_FILENAME, BagMetadata, read_metadata
from walker_analysis.bag.qos import QosProfile, parse_qos_profiles

MCAP_MAGIC = b"\x89MCAP0\r\n"
FOOTER_RECORD_SIZE = 1 + 8 + 8 + 8 + 4
ROS2_PROFILE = "ros2"
MESSAGE_ENCODING = "cdr"
SCHEMA_ENCODINGS = frozenset({"ros2msg", "ros2idl", ""})


def _decompression_errors() -> tuple[type[BaseException], ...]:
    try:
        from zstandard import ZstdError
    except ImportError:  # pragma: no cover - zstandard comes with the mcap requirements here
        return ()
    return (ZstdError,)


# Failures of the MCAP library or of decompression (lz4 raises RuntimeError) on a damaged file.
DECODE_ERRORS: tuple[type[BaseException], ...] = (
    McapError,
    struct.error,
    zlib.error,
    ValueError,
    KeyError,
    EOFError,
    RuntimeError,
    UnicodeDecodeError,
    *_decompression_errors(),
)


def recover_hint(target: Path) -> str:
    """The advice for a bag whose MCAP file lacks its summary."""
    return f"run `walker bag recover {target}`"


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
    """``(mcap file, bag directory or None)`` for a bag directory or a bare .mcap file."""
    target = Path(path)
    if target.is_dir():
        candidates: list[Path] = []
        metadata_path = target / METADATA_FILENAME
        if metadata_path.is_file():
            try:
                for relative in read_metadata(target).relative_file_paths:
                    candidate = target / relative
                    if candidate.is_file():
                        candidates.append(candidate)
            except BagError:
                candidates = []
        if not candidates:
            candidates = sorted(p for p in target.glob("*.mcap") if p.is_file())
        if not candidates:
            raise BagNotFoundError(f"{target}: no .mcap file in this directory (not a bag?)", target)
        if len(candidates) > 1:
            preferred = target / f"{target.name}_0.mcap"
            if preferred in candidates:
                return preferred, target
            names = ", ".join(p.name for p in candidates)
            raise BagFormatError(
                f"{target}: several MCAP files ({names}); split bags are not supported", target
            )
        return candidates[0], target
    if target.is_file():
        return target, None
    raise BagNotFoundError(f"{target}: no such bag (neither a bag directory nor a file)", target)


def _check_magic(stream: IO[bytes], path: Path, size: int, hint: str) -> None:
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
            f"probably killed; {hint}",
            path,
            size,
        )
    footer_at = size - len(MCAP_MAGIC) - FOOTER_RECORD_SIZE
    stream.seek(footer_at)
    if stream.read(1) != b"\x02":
        raise BagTruncatedError(
            f"{path}: MCAP file does not end with a footer record (byte {footer_at}); {hint}",
            path,
            size,
        )


class BagReader:
    """Read a rosbag2 MCAP bag: ``BagReader(path)`` with a bag directory or a bare .mcap file.

    Raises BagNotFoundError, BagFormatError (not MCAP, not ros2/cdr, corrupt) or
    BagTruncatedError (writer killed: run ``walker bag recover``). An MCAP file with footer but
    without summary section is scanned once to list its topics, unless ``allow_scan`` is False
    (then BagFormatError).
    """

    def __init__(self, path: Path | str, *, validate_crcs: bool = False, allow_scan: bool = True) -> None:
        self.path = Path(path)
        self.mcap_path, self.directory = resolve_bag_path(self.path)
        self._validate_crcs = validate_crcs
        self._allow_scan = allow_scan
        self._hint = recover_hint(self.directory if self.directory is not None else self.mcap_path)
        try:
            # Closed by close()/__exit__: the stream lives as long as the reader.
            self._stream: IO[bytes] = open(self.mcap_path, "rb")  # noqa: SIM115
        except OSError as error:
            raise BagNotFoundError(
                f"{self.mcap_path}: cannot open: {error.strerror}", self.mcap_path
            ) from None
        try:
            self.size_bytes = self.mcap_path.stat().st_size
            _check_magic(self._stream, self.mcap_path, self.size_bytes, self._hint)
            self._stream.seek(0)
            self._reader = SeekingReader(self._stream, validate_crcs=validate_crcs)
            self.header: Header = self._read_header()
            self._summary = self._read_summary()
            self._check_ros2()
        except BaseException:
            self._stream.close()
            raise

    # -- opening --------------------------------------------------------------------------------
    def _read_header(self) -> Header:
        try:
            header = self._reader.get_header()
        except DECODE_ERRORS as error:
            raise BagFormatError(
                f"{self.mcap_path}: cannot read the MCAP header: {error}", self.mcap_path, 8
            ) from None
        if not isinstance(header, Header):
            raise BagFormatError(
                f"{self.mcap_path}: the first record is not an MCAP header", self.mcap_path, 8
            )
        if header.profile != ROS2_PROFILE:
            raise BagFormatError(
                f"{self.mcap_path}: MCAP profile is {header.profile!r}, expected 'ros2' (not a ROS 2 bag)",
                self.mcap_path,
                8,
            )
        return header

    def _read_summary(self) -> Summary:
        try:
            summary: Summary | None = self._reader.get_summary()
        except DECODE_ERRORS as error:
            raise BagFormatError(
                f"{self.mcap_path}: the MCAP summary section is corrupt ({error}); {self._hint}",
                self.mcap_path,
            ) from None
        if summary is not None and summary.statistics is not None:
            return summary
        if not self._allow_scan:
            raise BagFormatError(
                f"{self.mcap_path}: MCAP file has no summary section (written without index); {self._hint}",
                self.mcap_path,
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
                    message = record
                    if stats.message_count == 0:
                        stats.message_start_time = message.log_time
                        stats.message_end_time = message.log_time
                    stats.message_start_time = min(stats.message_start_time, message.log_time)
                    stats.message_end_time = max(stats.message_end_time, message.log_time)
                    stats.message_count += 1
                    counts = stats.channel_message_counts
                    counts[message.channel_id] = counts.get(message.channel_id, 0) + 1
        except DECODE_ERRORS as error:
            raise BagFormatError(
                f"{self.mcap_path}: corrupt MCAP data ({error}); {self._hint}", self.mcap_path
            ) from None
        summary.statistics = stats
        return summary

    def _check_ros2(self) -> None:
        for channel in self._summary.channels.values():
            if channel.message_encoding != MESSAGE_ENCODING:
                raise BagFormatError(
                    f"{self.mcap_path}: channel {channel.topic} has message encoding "
                    f"{channel.message_encoding!r}, expected 'cdr' (not a ROS 2 bag)",
                    self.mcap_path,
                )
            schema = self._summary.schemas.get(channel.schema_id)
            if schema is None:
                raise BagFormatError(
                    f"{self.mcap_path}: channel {channel.topic} has no schema (id {channel.schema_id}); "
                    "a ROS 2 bag names the message type in the schema",
                    self.mcap_path,
                )
            if schema.encoding not in SCHEMA_ENCODINGS:
                raise BagFormatError(
                    f"{self.mcap_path}: schema {schema.name} has encoding {schema.encoding!r}, expected "
                    "'ros2msg' or 'ros2idl' (not a ROS 2 bag)",
                    self.mcap_path,
                )

    # -- context manager ------------------------------------------------------------------------
    def close(self) -> None:
        self._stream.close()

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
        return self._summary

    @property
    def statistics(self) -> Statistics:
        stats = self._summary.statistics
        assert stats is not None  # _read_summary guarantees it
        return stats

    @property
    def message_count(self) -> int:
        return int(self.statistics.message_count)

    @property
    def start_ns(self) -> int:
        return int(self.statistics.message_start_time) if self.message_count else 0

    @property
    def end_ns(self) -> int:
        return int(self.statistics.message_end_time) if self.message_count else 0

    @property
    def chunk_count(self) -> int:
        return len(self._summary.chunk_indexes)

    @property
    def compression(self) -> str:
        """The chunk compression ('' for none, 'lz4', 'zstd'; several joined by ',')."""
        kinds = sorted({index.compression for index in self._summary.chunk_indexes})
        return ",".join(kinds)

    def topics(self) -> list[TopicSummary]:
        """The bag's topics in channel order."""
        counts = self.statistics.channel_message_counts
        result: list[TopicSummary] = []
        for channel_id, channel in sorted(self._summary.channels.items()):
            schema = self._summary.schemas.get(channel.schema_id)
            qos_yaml = channel.metadata.get("offered_qos_profiles", "")
            try:
                qos = tuple(parse_qos_profiles(qos_yaml))
            except BagFormatError:
                qos = ()
            result.append(
                TopicSummary(
                    name=channel.topic,
                    type=schema.name if schema is not None else "",
                    count=int(counts.get(channel_id, 0)),
                    serialization_format=channel.message_encoding,
                    qos=qos,
                    qos_yaml=qos_yaml,
                    type_description_hash=channel.metadata.get("topic_type_hash", ""),
                )
            )
        return result

    def schema_text(self, type_name: str) -> str:
        """The stored message definition (``ros2msg`` text) of ``type_name``, or ''."""
        for schema in self._summary.schemas.values():
            if schema.name == type_name:
                return bytes(schema.data).decode("utf-8", errors="replace")
        return ""

    def mcap_metadata(self) -> dict[str, dict[str, str]]:
        """The MCAP metadata records by name (e.g. ``rosbag2``: serialized_metadata, ROS_DISTRO)."""
        result: dict[str, dict[str, str]] = {}
        try:
            for record in self._reader.iter_metadata():
                if isinstance(record, Metadata):
                    result[record.name] = dict(record.metadata)
        except DECODE_ERRORS:
            return result
        return result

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

        A corrupt chunk met on the way raises BagFormatError.
        """
        wanted = list(topics) if topics is not None else None
        types = {
            channel_id: (schema.name if (schema := self._summary.schemas.get(channel.schema_id)) else "")
            for channel_id, channel in self._summary.channels.items()
        }
        iterator = self._reader.iter_messages(
            topics=wanted, log_time_order=True, starting_at=start_ns, ending_before=stop_ns
        )
        while True:
            try:
                item = next(iterator)
            except StopIteration:
                return
            except DECODE_ERRORS as error:
                raise BagFormatError(
                    f"{self.mcap_path}: corrupt MCAP data while reading messages ({error}); {self._hint}",
                    self.mcap_path,
                ) from None
            _schema, channel, message = item
            yield BagMessage(channel.topic, types.get(channel.id, ""), message.log_time, bytes(message.data))
