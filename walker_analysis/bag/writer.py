"""BagWriter: a rosbag2 (Jazzy, metadata v9) bag directory with one MCAP file, from raw CDR bytes.

Layout: ``<dir>/metadata.yaml`` and ``<dir>/<basename(dir)>_0.mcap``. The MCAP file uses the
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

import errno
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import IO, Any, cast

from mcap.writer import CompressionType, IndexType, Writer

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
_DISK_FULL = {errno.ENOSPC, errno.EDQUOT, errno.EFBIG}
_MAX_TIME = (1 << 64) - 1


def _write_fd(fd: int, data: memoryview) -> int:
    """One ``os.write`` (a seam for tests that simulate a full disk)."""
    return os.write(fd, data)


def mcap_file_name(directory: Path | str) -> str:
    """The storage file name rosbag2 gives the first file of bag ``directory``."""
    return f"{Path(directory).name}_0.mcap"


class _DurableFile:
    """The MCAP writer's output: every write goes straight to the kernel (no user-space buffer).

    The MCAP writer writes a whole record group per call (header, a chunk, its message indexes,
    the summary), so a write that fails is undone by truncating back to where it started: the
    file always ends on a record boundary.
    """

    def __init__(self, path: Path, fsync: bool) -> None:
        self.path = path
        self.fsync = fsync
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0), 0o644)
        self._position = 0
        self.failed: BagWriteError | None = None

    def write(self, data: bytes | bytearray | memoryview) -> int:
        if self.failed is not None:
            raise self.failed
        view = memoryview(data)
        start = self._position
        try:
            while view:
                written = _write_fd(self._fd, view)
                view = view[written:]
                self._position += written
            if self.fsync:
                os.fsync(self._fd)
        except OSError as error:
            self._undo(start)
            reason = "disk full" if error.errno in _DISK_FULL else "write failed"
            self.failed = BagWriteError(
                f"{self.path}: {reason} ({error.strerror or error}) at byte {start}; the file keeps every "
                f"complete chunk before that: run `walker bag recover {self.path.parent}` to index it",
                self.path,
            )
            raise self.failed from None
        return len(data)

    def _undo(self, position: int) -> None:
        try:
            os.ftruncate(self._fd, position)
            os.lseek(self._fd, position, os.SEEK_SET)
            self._position = position
        except OSError:
            pass

    def tell(self) -> int:
        return self._position

    def flush(self) -> None:
        if self.fsync and self.failed is None:
            os.fsync(self._fd)

    def seekable(self) -> bool:
        return False

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


@dataclass
class _Topic:
    channel_id: int
    metadata: TopicMetadata
    count: int = 0


class BagWriter:
    """Writes one rosbag2 bag directory. Use as a context manager; not thread-safe.

    ``BagWriter(directory)`` creates ``directory`` (never an existing one: BagExistsError) and
    ``directory/<name>_0.mcap``. ``chunk_size`` bytes of messages make a chunk; ``compression``
    is ``none`` (rosbag2's default), ``lz4`` or ``zstd``; ``fsync`` syncs every chunk to disk.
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
        _into_existing: tuple[str, bool] | None = None,
    ) -> None:
        if chunk_size <= 0:
            raise ValueError(f"chunk_size must be > 0, got {chunk_size}")
        if compression not in _COMPRESSIONS:
            raise ValueError(f"compression must be one of {', '.join(_COMPRESSIONS)}, got {compression!r}")
        self.directory = Path(directory)
        file_name, self._write_metadata_yaml = (
            _into_existing if _into_existing is not None else (mcap_file_name(self.directory), True)
        )
        self.mcap_path = self.directory / file_name
        self.custom_data = dict(custom_data or {})
        self._definitions = definitions if definitions is not None else MessageDefinitions()
        self._fsync = fsync
        if _into_existing is None:
            try:
                self.directory.mkdir(parents=True, exist_ok=False)
            except FileExistsError:
                raise BagExistsError(self.directory) from None
            except OSError as error:
                raise BagWriteError(
                    f"{self.directory}: cannot create bag directory: {error.strerror}", self.directory
                ) from None
        try:
            self._file = _DurableFile(self.mcap_path, fsync)
        except FileExistsError:
            raise BagExistsError(self.mcap_path) from None
        except OSError as error:
            raise BagWriteError(
                f"{self.mcap_path}: cannot create: {error.strerror}", self.mcap_path
            ) from None
        # The MCAP writer only calls write/tell/flush on its output; _DurableFile provides them.
        self._writer: Any = Writer(
            cast(IO[bytes], self._file),
            chunk_size=chunk_size,
            compression=_COMPRESSIONS[compression],
            index_types=IndexType.ALL,
            repeat_channels=True,
            repeat_schemas=True,
            use_chunking=True,
            use_statistics=True,
            use_summary_offsets=True,
        )
        self._topics: dict[str, _Topic] = {}
        self._schemas: dict[str, int] = {}
        self._message_count = 0
        self._start_ns: int | None = None
        self._end_ns = 0
        self._closed = False
        self._metadata: BagMetadata | None = None
        self._call(self._writer.start, PROFILE, LIBRARY)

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
    def failed(self) -> BagWriteError | None:
        """The write error that broke this writer, if any (the file then needs recovering)."""
        return self._file.failed

    @property
    def message_count(self) -> int:
        return self._message_count

    @property
    def topics(self) -> dict[str, TopicMetadata]:
        return {name: topic.metadata for name, topic in self._topics.items()}

    def topic_message_count(self, name: str) -> int:
        topic = self._topics.get(name)
        return topic.count if topic is not None else 0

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
        if self._file.failed is not None:
            raise self._file.failed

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
        """Register ``name`` of ROS type ``type`` and return its MCAP channel id.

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
            return existing.channel_id
        profiles = parse_qos_profiles(qos_profiles) if isinstance(qos_profiles, str) else list(qos_profiles)
        type_hash = (
            type_description_hash if type_description_hash is not None else self._definitions.type_hash(type)
        )
        schema_id = self._schemas.get(type)
        if schema_id is None:
            text = message_definition if message_definition is not None else self._definitions.full_text(type)
            encoding = schema_encoding if schema_encoding is not None else (SCHEMA_ENCODING if text else "")
            schema_id = self._call(self._writer.register_schema, type, encoding, text.encode("utf-8"))
            self._schemas[type] = schema_id
        channel_id: int = self._call(
            self._writer.register_channel,
            name,
            SERIALIZATION_FORMAT,
            schema_id,
            {"offered_qos_profiles": dump_qos_profiles(profiles), "topic_type_hash": type_hash},
        )
        self._topics[name] = _Topic(
            channel_id,
            TopicMetadata(
                name=name,
                type=type,
                serialization_format=SERIALIZATION_FORMAT,
                offered_qos_profiles=tuple(profiles),
                type_description_hash=type_hash,
            ),
        )
        return channel_id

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
        self._call(
            self._writer.add_message,
            entry.channel_id,
            log_time_ns,
            bytes(data),
            publish,
            entry.count & 0xFFFFFFFF,
        )
        entry.count += 1
        self._message_count += 1
        if self._start_ns is None or log_time_ns < self._start_ns:
            self._start_ns = log_time_ns
        self._end_ns = max(self._end_ns, log_time_ns)

    def flush(self) -> None:
        """Close the chunk in progress and hand it to the file (a crash then loses nothing so far)."""
        self._check_open()
        self._call(self._writer.flush)

    def metadata(self) -> BagMetadata:
        """The metadata of what has been written so far."""
        start = self._start_ns if self._start_ns is not None else 0
        duration = self._end_ns - start if self._start_ns is not None else 0
        return BagMetadata(
            duration_ns=duration,
            starting_time_ns=start,
            message_count=self._message_count,
            topics_with_message_count=tuple(
                TopicInformation(topic.metadata, topic.count) for topic in self._topics.values()
            ),
            relative_file_paths=(self.mcap_path.name,),
            files=(FileInformation(self.mcap_path.name, start, duration, self._message_count),),
            custom_data=self.custom_data,
            ros_distro=ROS_DISTRO,
        )

    def close(self) -> BagMetadata | None:
        """Finish the MCAP file (summary, footer) and write metadata.yaml. Idempotent.

        Returns the metadata written, or None when an earlier write error broke the writer (the
        file is then left as it is, for ``walker bag recover``).
        """
        if self._closed:
            return self._metadata
        self._closed = True
        try:
            if self._file.failed is not None:
                return None
            metadata = self.metadata()
            self._call(
                self._writer.add_metadata,
                MCAP_METADATA_NAME,
                {"serialized_metadata": serialized_metadata(metadata), "ROS_DISTRO": ROS_DISTRO},
            )
            self._call(self._writer.finish)
            if self._fsync:
                self._file.flush()
            if not self._write_metadata_yaml:
                self._metadata = metadata
                return metadata
            try:
                write_metadata(self.directory, metadata, fsync=self._fsync)
            except OSError as error:
                raise BagWriteError(
                    f"{self.directory}: cannot write metadata.yaml: {error.strerror or error}", self.directory
                ) from None
            self._metadata = metadata
            return metadata
        finally:
            self._file.close()
