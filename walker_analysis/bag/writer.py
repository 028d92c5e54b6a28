"""BagWriter: a rosbag2 (Jazzy, metadata v9) bag directory of MCAP files, from raw CDR bytes.

Layout: ``<dir>/metadata.yaml`` and ``<dir>/<basename(dir)>_0.mcap``; with ``max_bag_size``
(bytes) or ``max_bag_duration`` (seconds) the bag is split as ``ros2 bag record
--max-bag-size/--max-bag-duration`` splits it: a new ``<basename>_<n>.mcap`` is started before
the message that would make the current file's header, schemas, channels and chunks reach the
size (counting the chunk in progress; what closing a file adds, the rosbag2 metadata record,
the summary section and the footer, a few KiB, comes on top, as with rosbag2) or span the
duration, every file is a complete MCAP (all topics
registered in each) and metadata.yaml, rewritten at each split, lists them in order with each
file's start, duration and message count. 0 means no split. The MCAP file uses the
``ros2`` profile, schemas in ``ros2msg`` encoding (full .msg text with dependencies), channels in
``cdr`` with the ``offered_qos_profiles`` and ``topic_type_hash`` metadata rosbag2 writes, and is
chunked, message-indexed and summarized; a ``rosbag2`` metadata record carries the serialized
metadata as rosbag2 does.

Crash safety: the MCAP writer hands each completed chunk (and its message indexes) to an
unbuffered file, so after SIGKILL every complete chunk is in the file (``fsync=True`` also makes
it survive a power cut); :func:`walker_analysis.bag.recover.recover` turns such a file back into
an indexed bag. A failed write (disk full) truncates the file back to the last complete record,
raises BagWriteError and leaves the file for ``walker bag recover``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import IO, Any, cast

from mcap.writer import CompressionType, IndexType, Writer

from walker_analysis.bag._durable import DurableFile as _DurableFile
from walker_analysis.bag.errors import BagExistsError, BagWriteError
from walker_analysis.bag.metadata import (
    ROS_DISTRO,
    SERIALIZATION_FORMAT,
    BagMetadata,
    FileInformation,
    TopicInformation,
    TopicMetadata,
    serialized_metadata,
    write_metadata,
)
from walker_analysis.bag.msgdefs import SCHEMA_ENCODING, MessageDefinitions
from walker_analysis.bag.qos import QosProfile, dump_qos_profiles, parse_qos_profiles

PROFILE = "ros2"
LIBRARY = "compass_walker walker_analysis.bag"
DEFAULT_CHUNK_SIZE = 1 << 20
MCAP_METADATA_NAME = "rosbag2"
_COMPRESSIONS = {"none": CompressionType.NONE, "lz4": CompressionType.LZ4, "zstd": CompressionType.ZSTD}
_MAX_TIME = (1 << 64) - 1
_MESSAGE_OVERHEAD = 31 + 16  # message record header + its message index entry
MIN_BAG_SIZE = 4096
_CHUNK_HEAD = 9 + 8 + 8 + 8 + 4 + 4 + 4 + 8  # record prefix, times, size, crc, compression, length
_INDEX_HEAD = 9 + 2 + 4  # record prefix, channel id, records length


def mcap_file_name(directory: Path | str, index: int = 0) -> str:
    """The storage file name rosbag2 gives file ``index`` (0, 1, ...) of bag ``directory``."""
    return f"{Path(directory).name}_{index}.mcap"


@dataclass
class _Topic:
    metadata: TopicMetadata
    definition: str
    schema_encoding: str
    count: int = 0


@dataclass
class _Storage:
    """One MCAP file being written, with its channel ids and what it holds so far."""

    file: _DurableFile
    writer: Any
    channels: dict[str, int] = field(default_factory=dict)
    schemas: dict[str, int] = field(default_factory=dict)
    count: int = 0
    start_ns: int | None = None
    end_ns: int = 0
    pending_bytes: int = 0  # message bytes in the chunk in progress (not in the file yet)
    flushed_at: int = 0

    def information(self) -> FileInformation:
        start = self.start_ns if self.start_ns is not None else 0
        return FileInformation(
            self.file.path.name, start, self.end_ns - start if self.count else 0, self.count
        )

    def size_estimate(self) -> int:
        position = self.file.tell()
        if position != self.flushed_at:
            self.flushed_at, self.pending_bytes = position, 0
        if not self.pending_bytes:
            return position
        # The chunk record's header and one message index record per channel come with the chunk.
        return position + self.pending_bytes + _CHUNK_HEAD + _INDEX_HEAD * len(self.channels)


def _validate_split(max_bag_size: int, max_bag_duration: float) -> None:
    if isinstance(max_bag_size, bool) or not isinstance(max_bag_size, int) or max_bag_size < 0:
        raise ValueError(
            f"max_bag_size must be an integer number of bytes >= 0 (0 = no split), got {max_bag_size!r}"
        )
    if 0 < max_bag_size < MIN_BAG_SIZE:
        raise ValueError(f"max_bag_size must be 0 (no split) or >= {MIN_BAG_SIZE} bytes, got {max_bag_size}")
    if isinstance(max_bag_duration, bool) or not isinstance(max_bag_duration, int | float):
        raise ValueError(f"max_bag_duration must be a number of seconds, got {max_bag_duration!r}")
    if not (max_bag_duration >= 0.0 and math.isfinite(max_bag_duration)):
        raise ValueError(
            f"max_bag_duration must be >= 0 s and finite (0 = no split), got {max_bag_duration!r}"
        )


class BagWriter:
    """Writes one rosbag2 bag directory. Use as a context manager; not thread-safe.

    ``BagWriter(directory)`` creates ``directory`` (never an existing one: BagExistsError) and
    ``directory/<name>_0.mcap``. ``chunk_size`` bytes of messages make a chunk; ``compression``
    is ``none`` (rosbag2's default), ``lz4`` or ``zstd``; ``fsync`` syncs every chunk to disk;
    ``max_bag_size`` [bytes] / ``max_bag_duration`` [s] split the bag (0: never).
    """

    def __init__(
        self,
        directory: Path | str,
        *,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        compression: str = "none",
        fsync: bool = False,
        definitions: MessageDefinitions | None = None,
        custom_data: Mapping[str, str] | None = None,
        max_bag_size: int = 0,
        max_bag_duration: float = 0.0,
        _into_existing: tuple[str, bool] | None = None,
    ) -> None:
        if chunk_size <= 0:
            raise ValueError(f"chunk_size must be > 0, got {chunk_size}")
        if compression not in _COMPRESSIONS:
            raise ValueError(f"compression must be one of {', '.join(_COMPRESSIONS)}, got {compression!r}")
        _validate_split(max_bag_size, max_bag_duration)
        self.directory = Path(directory)
        file_name, self._write_metadata_yaml = (
            _into_existing if _into_existing is not None else (mcap_file_name(self.directory), True)
        )
        self.custom_data = dict(custom_data or {})
        self._definitions = definitions if definitions is not None else MessageDefinitions()
        self._fsync = fsync
        self._chunk_size = chunk_size
        self._compression = compression
        self._max_bag_size = max_bag_size
        self._max_bag_duration_ns = round(max_bag_duration * 1e9)
        if _into_existing is None:
            try:
                self.directory.mkdir(parents=True, exist_ok=False)
            except FileExistsError:
                raise BagExistsError(self.directory) from None
            except OSError as error:
                raise BagWriteError(
                    f"{self.directory}: cannot create bag directory: {error.strerror}", self.directory
                ) from None
        self._topics: dict[str, _Topic] = {}
        self._finished: list[FileInformation] = []
        self._bytes_finished = 0
        self._message_count = 0
        self._start_ns: int | None = None
        self._end_ns = 0
        self._closed = False
        self._metadata: BagMetadata | None = None
        self._storage = self._open_storage(file_name)

    @classmethod
    def into_directory(
        cls,
        directory: Path | str,
        file_name: str,
        *,
        write_metadata_yaml: bool = True,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        compression: str = "none",
        fsync: bool = False,
        definitions: MessageDefinitions | None = None,
        custom_data: Mapping[str, str] | None = None,
    ) -> BagWriter:
        """A writer of the new file ``directory/file_name`` in an existing directory (for recovery).

        The file must not exist (BagExistsError). ``write_metadata_yaml`` False writes only the MCAP.
        """
        return cls(
            directory,
            chunk_size=chunk_size,
            compression=compression,
            fsync=fsync,
            definitions=definitions,
            custom_data=custom_data,
            _into_existing=(file_name, write_metadata_yaml),
        )

    # -- storage files --------------------------------------------------------------------------
    def _open_storage(self, file_name: str) -> _Storage:
        path = self.directory / file_name
        try:
            file = _DurableFile(path, self._fsync)
        except FileExistsError:
            raise BagExistsError(path) from None
        except OSError as error:
            raise BagWriteError(f"{path}: cannot create: {error.strerror}", path) from None
        # The MCAP writer only calls write/tell/flush on its output; _DurableFile provides them.
        writer: Any = Writer(
            cast(IO[bytes], file),
            chunk_size=self._chunk_size,
            compression=_COMPRESSIONS[self._compression],
            index_types=IndexType.ALL,
            repeat_channels=True,
            repeat_schemas=True,
            use_chunking=True,
            use_statistics=True,
            use_summary_offsets=True,
        )
        storage = _Storage(file, writer)
        self._storage = storage
        self._call(writer.start, PROFILE, LIBRARY)
        for name in self._topics:
            self._register(storage, name)
        return storage

    def _register(self, storage: _Storage, name: str) -> int:
        topic = self._topics[name]
        schema_id = storage.schemas.get(topic.metadata.type)
        if schema_id is None:
            schema_id = self._call(
                storage.writer.register_schema,
                topic.metadata.type,
                topic.schema_encoding,
                topic.definition.encode("utf-8"),
            )
            storage.schemas[topic.metadata.type] = schema_id
        channel_id: int = self._call(
            storage.writer.register_channel,
            name,
            SERIALIZATION_FORMAT,
            schema_id,
            {
                "offered_qos_profiles": dump_qos_profiles(topic.metadata.offered_qos_profiles),
                "topic_type_hash": topic.metadata.type_description_hash,
            },
        )
        storage.channels[name] = channel_id
        return channel_id

    def _finish_storage(self) -> None:
        """Write the current file's metadata record, summary and footer."""
        storage = self._storage
        self._call(storage.writer.flush)  # the last chunk before the metadata record
        self._call(
            storage.writer.add_metadata,
            MCAP_METADATA_NAME,
            {"serialized_metadata": serialized_metadata(self.metadata()), "ROS_DISTRO": ROS_DISTRO},
        )
        self._call(storage.writer.finish)
        if self._fsync:
            storage.file.flush()
        storage.file.close()

    def _split(self) -> None:
        """Close the current file and go on in ``<name>_<n+1>.mcap`` (metadata.yaml updated)."""
        finished = self._storage.information()
        self._finish_storage()
        self._bytes_finished += self._storage.file.tell()
        self._finished.append(finished)
        self._open_storage(mcap_file_name(self.directory, len(self._finished)))
        self._write_yaml()

    def _needs_split(self, log_time_ns: int, size: int) -> bool:
        storage = self._storage
        if storage.count == 0:
            return False
        if self._max_bag_size and storage.size_estimate() + size >= self._max_bag_size:
            return True
        start = storage.start_ns if storage.start_ns is not None else log_time_ns
        return bool(self._max_bag_duration_ns) and log_time_ns - start >= self._max_bag_duration_ns

    # -- context manager ------------------------------------------------------------------------
    def __enter__(self) -> BagWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()

    # -- properties -----------------------------------------------------------------------------
    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def mcap_path(self) -> Path:
        """The MCAP file being written (the last one of a split bag)."""
        return self._storage.file.path

    @property
    def file_paths(self) -> list[Path]:
        """Every MCAP file of the bag so far, in order."""
        return [self.directory / f.path for f in self._finished] + [self.mcap_path]

    @property
    def bytes_written(self) -> int:
        """Bytes handed to the files so far (complete chunks; the chunk in progress not yet)."""
        return self._bytes_finished + self._storage.file.tell()

    @property
    def failed(self) -> BagWriteError | None:
        """The write error that broke this writer, if any (the file then needs recovering)."""
        return self._storage.file.failed

    @property
    def message_count(self) -> int:
        return self._message_count

    @property
    def topics(self) -> dict[str, TopicMetadata]:
        return {name: topic.metadata for name, topic in self._topics.items()}

    def topic_message_count(self, name: str) -> int:
        topic = self._topics.get(name)
        return topic.count if topic is not None else 0

    def message_definition(self, name: str) -> str:
        """The .msg text stored for topic ``name`` ('' when unknown or not added)."""
        topic = self._topics.get(name)
        return topic.definition if topic is not None else ""

    # -- writing --------------------------------------------------------------------------------
    def _call(self, function: Any, *args: Any, **kwargs: Any) -> Any:
        """Call into the MCAP writer, turning OS errors it did not route through us into BagWriteError."""
        try:
            return function(*args, **kwargs)
        except OSError as error:
            raise BagWriteError(f"{self.mcap_path}: {error.strerror or error}", self.mcap_path) from None

    def _check_open(self) -> None:
        if self._closed:
            raise BagWriteError(f"{self.mcap_path}: writer is closed", self.mcap_path)
        if self._storage.file.failed is not None:
            raise self._storage.file.failed

    def add_topic(
        self,
        name: str,
        type: str,
        qos_profiles: str | Sequence[QosProfile] = "",
        *,
        type_description_hash: str | None = None,
        message_definition: str | None = None,
        schema_encoding: str | None = None,
    ) -> int:
        """Register ``name`` of ROS type ``type`` and return its MCAP channel id (in the current file).

        ``qos_profiles`` is the publishers' offered QoS (the YAML string rosbag2 stores, or
        profiles). ``message_definition`` defaults to the installed .msg text with its
        dependencies (MessageDefinitionError when not installed); pass ``""`` to record a type
        whose definition is unknown (empty schema). ``type_description_hash`` defaults to the
        RIHS01 hash of the installed type, or ''. Adding a topic again with the same type
        returns the same channel; with another type raises BagWriteError. ``schema_encoding``
        defaults to ``ros2msg`` (``""`` for an empty definition).
        """
        self._check_open()
        existing = self._topics.get(name)
        if existing is not None:
            if existing.metadata.type != type:
                raise BagWriteError(
                    f"{self.mcap_path}: topic {name} is already {existing.metadata.type}, not {type}",
                    self.mcap_path,
                )
            return self._storage.channels[name]
        profiles = parse_qos_profiles(qos_profiles) if isinstance(qos_profiles, str) else list(qos_profiles)
        type_hash = (
            type_description_hash if type_description_hash is not None else self._definitions.type_hash(type)
        )
        known = next((t for t in self._topics.values() if t.metadata.type == type), None)
        if known is not None:
            text, encoding = known.definition, known.schema_encoding
        else:
            text = message_definition if message_definition is not None else self._definitions.full_text(type)
            encoding = schema_encoding if schema_encoding is not None else (SCHEMA_ENCODING if text else "")
        self._topics[name] = _Topic(
            TopicMetadata(
                name=name,
                type=type,
                serialization_format=SERIALIZATION_FORMAT,
                offered_qos_profiles=tuple(profiles),
                type_description_hash=type_hash,
            ),
            text,
            encoding,
        )
        try:
            return self._register(self._storage, name)
        except BaseException:
            del self._topics[name]
            raise

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        """Append one serialized (CDR) message of ``topic`` received at ``log_time_ns``."""
        self._check_open()
        entry = self._topics.get(topic)
        if entry is None:
            raise BagWriteError(
                f"{self.mcap_path}: topic {topic} was not added (call add_topic first)", self.mcap_path
            )
        if not 0 <= log_time_ns <= _MAX_TIME:
            raise BagWriteError(
                f"{self.mcap_path}: log time {log_time_ns} ns is outside 0..2**64-1", self.mcap_path
            )
        publish = log_time_ns if publish_time_ns is None else publish_time_ns
        if not 0 <= publish <= _MAX_TIME:
            publish = log_time_ns
        record_size = len(data) + _MESSAGE_OVERHEAD
        if (self._max_bag_size or self._max_bag_duration_ns) and self._needs_split(log_time_ns, record_size):
            self._split()
        storage = self._storage
        self._call(
            storage.writer.add_message,
            storage.channels[topic],
            log_time_ns,
            bytes(data),
            publish,
            entry.count & 0xFFFFFFFF,
        )
        storage.pending_bytes += record_size
        storage.count += 1
        if storage.start_ns is None or log_time_ns < storage.start_ns:
            storage.start_ns = log_time_ns
        storage.end_ns = max(storage.end_ns, log_time_ns)
        entry.count += 1
        self._message_count += 1
        if self._start_ns is None or log_time_ns < self._start_ns:
            self._start_ns = log_time_ns
        self._end_ns = max(self._end_ns, log_time_ns)

    def flush(self) -> None:
        """Close the chunk in progress and hand it to the file (a crash then loses nothing so far)."""
        self._check_open()
        self._call(self._storage.writer.flush)

    def metadata(self) -> BagMetadata:
        """The metadata of what has been written so far."""
        start = self._start_ns if self._start_ns is not None else 0
        duration = self._end_ns - start if self._start_ns is not None else 0
        files = (*self._finished, self._storage.information())
        return BagMetadata(
            duration_ns=duration,
            starting_time_ns=start,
            message_count=self._message_count,
            topics_with_message_count=tuple(
                TopicInformation(topic.metadata, topic.count) for topic in self._topics.values()
            ),
            relative_file_paths=tuple(f.path for f in files),
            files=files,
            custom_data=self.custom_data,
            ros_distro=ROS_DISTRO,
        )

    def _write_yaml(self) -> BagMetadata:
        metadata = self.metadata()
        if self._write_metadata_yaml:
            try:
                write_metadata(self.directory, metadata, fsync=self._fsync)
            except OSError as error:
                raise BagWriteError(
                    f"{self.directory}: cannot write metadata.yaml: {error.strerror or error}", self.directory
                ) from None
        return metadata

    def close(self) -> BagMetadata | None:
        """Finish the MCAP file (summary, footer) and write metadata.yaml. Idempotent.

        Returns the metadata written, or None when an earlier write error broke the writer (the
        file is then left as it is, for ``walker bag recover``).
        """
        if self._closed:
            return self._metadata
        self._closed = True
        try:
            if self._storage.file.failed is not None:
                return None
            self._finish_storage()
            self._metadata = self._write_yaml()
            return self._metadata
        finally:
            self._storage.file.close()
