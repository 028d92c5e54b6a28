"""rosbag2 ``metadata.yaml`` (version 9, as ROS 2 Jazzy writes it): model, writing, reading.

Jazzy's layout (rosbag2_storage/yaml.hpp), keys in this order::

    rosbag2_bagfile_information:
      version: 9
      storage_identifier: mcap
      duration: {nanoseconds: N}
      starting_time: {nanoseconds_since_epoch: N}
      message_count: N
      topics_with_message_count:
        - topic_metadata: {name, type, serialization_format, offered_qos_profiles, type_description_hash}
          message_count: N
      compression_format: ""
      compression_mode: ""
      relative_file_paths: [..]
      files: [{path, starting_time, duration, message_count}]
      custom_data: ~
      ros_distro: jazzy

From version 9 on ``offered_qos_profiles`` is a YAML sequence of profiles; older versions (read
here too) stored it as one YAML string.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from walker_analysis.bag._yaml import dump_yaml, load_yaml
from walker_analysis.bag.errors import BagFormatError, MetadataError
from walker_analysis.bag.qos import QosProfile, dump_qos_profiles, parse_qos_profiles, profiles_to_list

METADATA_FILENAME = "metadata.yaml"
METADATA_VERSION = 9
TOP_LEVEL_KEY = "rosbag2_bagfile_information"
STORAGE_IDENTIFIER = "mcap"
SERIALIZATION_FORMAT = "cdr"
ROS_DISTRO = "jazzy"


@dataclass(frozen=True)
class TopicMetadata:
    """What rosbag2 knows of a topic: name, type, encoding, the publishers' QoS, type hash."""

    name: str
    type: str
    serialization_format: str = SERIALIZATION_FORMAT
    offered_qos_profiles: tuple[QosProfile, ...] = ()
    type_description_hash: str = ""


@dataclass(frozen=True)
class TopicInformation:
    """A topic and how many messages the bag holds on it."""

    topic_metadata: TopicMetadata
    message_count: int


@dataclass(frozen=True)
class FileInformation:
    """One storage file of the bag."""

    path: str
    starting_time_ns: int
    duration_ns: int
    message_count: int


@dataclass(frozen=True)
class BagMetadata:
    """The content of ``metadata.yaml``."""

    duration_ns: int
    starting_time_ns: int
    message_count: int
    topics_with_message_count: tuple[TopicInformation, ...]
    relative_file_paths: tuple[str, ...]
    files: tuple[FileInformation, ...]
    version: int = METADATA_VERSION
    storage_identifier: str = STORAGE_IDENTIFIER
    compression_format: str = ""
    compression_mode: str = ""
    custom_data: Mapping[str, str] = field(default_factory=dict)
    ros_distro: str = ROS_DISTRO

    @property
    def end_time_ns(self) -> int:
        return self.starting_time_ns + self.duration_ns

    def topic(self, name: str) -> TopicInformation | None:
        for info in self.topics_with_message_count:
            if info.topic_metadata.name == name:
                return info
        return None


def _time(ns: int) -> dict[str, int]:
    return {"nanoseconds_since_epoch": ns}


def _duration(ns: int) -> dict[str, int]:
    return {"nanoseconds": ns}


def metadata_to_dict(metadata: BagMetadata) -> dict[str, Any]:
    """The mapping under ``rosbag2_bagfile_information``, keys in Jazzy's order."""
    version = metadata.version
    topics: list[dict[str, Any]] = []
    for info in metadata.topics_with_message_count:
        topic = info.topic_metadata
        qos: Any = (
            profiles_to_list(topic.offered_qos_profiles)
            if version >= 9
            else dump_qos_profiles(topic.offered_qos_profiles)
        )
        topics.append(
            {
                "topic_metadata": {
                    "name": topic.name,
                    "type": topic.type,
                    "serialization_format": topic.serialization_format,
                    "offered_qos_profiles": qos,
                    "type_description_hash": topic.type_description_hash,
                },
                "message_count": info.message_count,
            }
        )
    return {
        "version": version,
        "storage_identifier": metadata.storage_identifier,
        "duration": _duration(metadata.duration_ns),
        "starting_time": _time(metadata.starting_time_ns),
        "message_count": metadata.message_count,
        "topics_with_message_count": topics,
        "compression_format": metadata.compression_format,
        "compression_mode": metadata.compression_mode,
        "relative_file_paths": list(metadata.relative_file_paths),
        "files": [
            {
                "path": f.path,
                "starting_time": _time(f.starting_time_ns),
                "duration": _duration(f.duration_ns),
                "message_count": f.message_count,
            }
            for f in metadata.files
        ],
        "custom_data": dict(metadata.custom_data) if metadata.custom_data else None,
        "ros_distro": metadata.ros_distro,
    }


def dump_metadata(metadata: BagMetadata) -> str:
    """The full text of ``metadata.yaml``."""
    return dump_yaml({TOP_LEVEL_KEY: metadata_to_dict(metadata)})


def serialized_metadata(metadata: BagMetadata) -> str:
    """The text rosbag2 stores in the MCAP ``rosbag2`` metadata record (no top-level key)."""
    return dump_yaml(metadata_to_dict(metadata)).rstrip("\n")


def write_metadata(directory: Path | str, metadata: BagMetadata, *, fsync: bool = True) -> Path:
    """Write ``<directory>/metadata.yaml`` atomically (temporary file, then rename): an OSError
    (a full disk) leaves the previous metadata.yaml, if any, and no temporary behind."""
    path = Path(directory) / METADATA_FILENAME
    tmp = path.with_name(METADATA_FILENAME + ".tmp")
    text = dump_metadata(metadata).encode("utf-8")
    try:
        with open(tmp, "wb") as stream:
            stream.write(text)
            stream.flush()
            if fsync:
                os.fsync(stream.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        raise
    return path


# --- reading ---------------------------------------------------------------------------------


class _Fields:
    """Typed access to a YAML mapping, raising MetadataError that names the key path."""

    def __init__(self, data: Any, where: str, path: Path | None) -> None:
        if not isinstance(data, dict):
            raise MetadataError(f"{path}: {where} must be a mapping, got {type(data).__name__}", path)
        self.data: dict[Any, Any] = data
        self.where = where
        self.path = path

    def _get(self, key: str) -> Any:
        if key not in self.data:
            raise MetadataError(f"{self.path}: {self.where}.{key} is missing", self.path)
        return self.data[key]

    def has(self, key: str) -> bool:
        return key in self.data

    def get_int(self, key: str) -> int:
        value = self._get(key)
        if isinstance(value, bool) or not isinstance(value, int):
            raise MetadataError(
                f"{self.path}: {self.where}.{key} must be an integer, got {value!r}", self.path
            )
        return value

    def get_str(self, key: str, default: str | None = None) -> str:
        if default is not None and key not in self.data:
            return default
        value = self._get(key)
        if value is None:
            return ""
        if not isinstance(value, str):
            raise MetadataError(f"{self.path}: {self.where}.{key} must be a string, got {value!r}", self.path)
        return value

    def sub(self, key: str) -> _Fields:
        return _Fields(self._get(key), f"{self.where}.{key}", self.path)

    def get_list(self, key: str) -> list[Any]:
        value = self._get(key)
        if value is None:
            return []
        if not isinstance(value, list):
            raise MetadataError(
                f"{self.path}: {self.where}.{key} must be a sequence, got {value!r}", self.path
            )
        return value


def parse_metadata(text: str, path: Path | str | None = None) -> BagMetadata:
    """Parse the text of a ``metadata.yaml`` (any version rosbag2 wrote; 9 from Jazzy)."""
    where_path = Path(path) if path is not None else None
    try:
        document = load_yaml(text)
    except yaml.YAMLError as error:
        raise MetadataError(f"{where_path}: not YAML: {error}".replace("\n", " "), where_path) from None
    root = _Fields(document, "document", where_path)
    info = root.sub(TOP_LEVEL_KEY)
    version = info.get_int("version")
    if version < 1:
        raise MetadataError(f"{where_path}: unsupported metadata version {version}", where_path)

    topics: list[TopicInformation] = []
    for index, item in enumerate(info.get_list("topics_with_message_count")):
        entry = _Fields(item, f"topics_with_message_count[{index}]", where_path)
        meta = entry.sub("topic_metadata")
        qos_value: Any = meta.data.get("offered_qos_profiles") if version >= 4 else None
        try:
            qos = parse_qos_profiles(qos_value)
        except BagFormatError as error:
            raise MetadataError(f"{where_path}: {meta.where}: {error}", where_path) from None
        topics.append(
            TopicInformation(
                TopicMetadata(
                    name=meta.get_str("name"),
                    type=meta.get_str("type"),
                    serialization_format=meta.get_str("serialization_format"),
                    offered_qos_profiles=tuple(qos),
                    type_description_hash=meta.get_str("type_description_hash", "") if version >= 7 else "",
                ),
                entry.get_int("message_count"),
            )
        )

    files: list[FileInformation] = []
    if version >= 5 and info.has("files"):
        for index, item in enumerate(info.get_list("files")):
            entry = _Fields(item, f"files[{index}]", where_path)
            files.append(
                FileInformation(
                    path=entry.get_str("path"),
                    starting_time_ns=entry.sub("starting_time").get_int("nanoseconds_since_epoch"),
                    duration_ns=entry.sub("duration").get_int("nanoseconds"),
                    message_count=entry.get_int("message_count"),
                )
            )

    custom: dict[str, str] = {}
    if version >= 6 and info.has("custom_data") and info.data["custom_data"] is not None:
        raw_custom = info.data["custom_data"]
        if not isinstance(raw_custom, dict):
            raise MetadataError(f"{where_path}: custom_data must be a mapping", where_path)
        custom = {str(k): str(v) for k, v in raw_custom.items()}

    return BagMetadata(
        version=version,
        storage_identifier=info.get_str("storage_identifier"),
        duration_ns=info.sub("duration").get_int("nanoseconds"),
        starting_time_ns=info.sub("starting_time").get_int("nanoseconds_since_epoch"),
        message_count=info.get_int("message_count"),
        topics_with_message_count=tuple(topics),
        compression_format=info.get_str("compression_format", "") if version >= 3 else "",
        compression_mode=info.get_str("compression_mode", "") if version >= 3 else "",
        relative_file_paths=tuple(str(p) for p in info.get_list("relative_file_paths")),
        files=tuple(files),
        custom_data=custom,
        ros_distro=info.get_str("ros_distro", "") if version >= 8 else "",
    )


def read_metadata(directory: Path | str) -> BagMetadata:
    """Read ``<directory>/metadata.yaml``. Raises MetadataError (a BagFormatError)."""
    path = Path(directory) / METADATA_FILENAME
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MetadataError(f"{path}: no metadata.yaml", path) from None
    except (OSError, UnicodeDecodeError) as error:
        raise MetadataError(f"{path}: cannot read: {error}", path) from None
    return parse_metadata(text, path)
