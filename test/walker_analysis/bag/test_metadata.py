"""metadata.yaml v9 and offered QoS profiles: Jazzy's layout, round trip, older versions, errors."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from walker_analysis.bag.errors import BagFormatError, MetadataError
from walker_analysis.bag.metadata import (
    BagMetadata,
    FileInformation,
    TopicInformation,
    TopicMetadata,
    dump_metadata,
    parse_metadata,
    read_metadata,
    write_metadata,
)
from walker_analysis.bag.qos import (
    DURATION_INFINITE_NS,
    QosProfile,
    dump_qos_profiles,
    parse_qos_profiles,
)

LATCHED = QosProfile(history="keep_last", depth=1, reliability="reliable", durability="transient_local")


def _metadata() -> BagMetadata:
    return BagMetadata(
        duration_ns=2_000_000_000,
        starting_time_ns=1_700_000_000_123_456_789,
        message_count=7,
        topics_with_message_count=(
            TopicInformation(
                TopicMetadata(
                    "/joint_states", "sensor_msgs/msg/JointState", "cdr", (QosProfile(),), "RIHS01_a"
                ),
                6,
            ),
            TopicInformation(TopicMetadata("/walker/model", "std_msgs/msg/String", "cdr", (LATCHED,), ""), 1),
        ),
        relative_file_paths=("run_0.mcap",),
        files=(FileInformation("run_0.mcap", 1_700_000_000_123_456_789, 2_000_000_000, 7),),
    )


def test_dump_has_jazzy_keys_in_jazzy_order() -> None:
    text = dump_metadata(_metadata())
    document = yaml.safe_load(text)
    info = document["rosbag2_bagfile_information"]
    assert list(info) == [
        "version",
        "storage_identifier",
        "duration",
        "starting_time",
        "message_count",
        "topics_with_message_count",
        "compression_format",
        "compression_mode",
        "relative_file_paths",
        "files",
        "custom_data",
        "ros_distro",
    ]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap" and info["ros_distro"] == "jazzy"
    assert info["duration"] == {"nanoseconds": 2_000_000_000}
    assert info["starting_time"] == {"nanoseconds_since_epoch": 1_700_000_000_123_456_789}
    topic = info["topics_with_message_count"][0]
    assert list(topic) == ["topic_metadata", "message_count"]
    assert list(topic["topic_metadata"]) == [
        "name",
        "type",
        "serialization_format",
        "offered_qos_profiles",
        "type_description_hash",
    ]
    # Version 9: the profiles are a YAML sequence with policies by name.
    qos = topic["topic_metadata"]["offered_qos_profiles"]
    assert qos[0]["history"] == "keep_last" and qos[0]["reliability"] == "reliable"
    assert qos[0]["deadline"] == {"sec": 9223372036, "nsec": 854775807}
    assert info["files"][0] == {
        "path": "run_0.mcap",
        "starting_time": {"nanoseconds_since_epoch": 1_700_000_000_123_456_789},
        "duration": {"nanoseconds": 2_000_000_000},
        "message_count": 7,
    }
    # yaml-cpp style scalars for empty values.
    assert 'compression_format: ""' in text and "custom_data: ~" in text


def test_round_trip_through_file(tmp_path: Path) -> None:
    original = _metadata()
    write_metadata(tmp_path, original)
    assert not (tmp_path / "metadata.yaml.tmp").exists()
    assert read_metadata(tmp_path) == original


def test_a_failed_write_keeps_the_old_metadata_and_leaves_no_temporary(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    write_metadata(tmp_path, _metadata())
    before = (tmp_path / "metadata.yaml").read_bytes()

    def full_disk(fd: int) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("walker_analysis.bag.metadata.os.fsync", full_disk)
    changed = BagMetadata(**{**_metadata().__dict__, "message_count": 99})
    with pytest.raises(OSError, match="No space"):
        write_metadata(tmp_path, changed)
    assert (tmp_path / "metadata.yaml").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metadata.yaml"]


def test_reads_version_8_with_qos_as_string_of_integers() -> None:
    qos_v8 = (
        "- history: 1\n  depth: 10\n  reliability: 1\n  durability: 1\n"
        "  deadline:\n    sec: 2147483647\n    nsec: 4294967295\n"
        "  lifespan:\n    sec: 0\n    nsec: 5\n  liveliness: 1\n"
        "  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n  avoid_ros_namespace_conventions: false"
    )
    text = yaml.safe_dump(
        {
            "rosbag2_bagfile_information": {
                "version": 8,
                "storage_identifier": "sqlite3",
                "duration": {"nanoseconds": 5},
                "starting_time": {"nanoseconds_since_epoch": 10},
                "message_count": 1,
                "topics_with_message_count": [
                    {
                        "topic_metadata": {
                            "name": "/a",
                            "type": "std_msgs/msg/String",
                            "serialization_format": "cdr",
                            "offered_qos_profiles": qos_v8,
                            "type_description_hash": "",
                        },
                        "message_count": 1,
                    }
                ],
                "compression_format": "",
                "compression_mode": "",
                "relative_file_paths": ["a_0.db3"],
                "files": [],
                "custom_data": {"note": "x"},
                "ros_distro": "iron",
            }
        }
    )
    metadata = parse_metadata(text)
    profile = metadata.topics_with_message_count[0].topic_metadata.offered_qos_profiles[0]
    policies = (profile.history, profile.reliability, profile.durability)
    assert policies == ("keep_last", "reliable", "transient_local")
    assert profile.deadline_ns == DURATION_INFINITE_NS  # Foxy-era Fast DDS "infinite"
    assert profile.lifespan_ns == 5
    assert metadata.custom_data == {"note": "x"} and metadata.ros_distro == "iron"


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("just a string", "must be a mapping"),
        ("{}", "rosbag2_bagfile_information is missing"),
        ("rosbag2_bagfile_information: {version: 9}", "storage_identifier|duration|message_count|topics"),
        ("rosbag2_bagfile_information: {version: nine}", "version must be an integer"),
        ("a: [unclosed", "not YAML"),
    ],
)
def test_malformed_metadata_raises_metadata_error(text: str, match: str) -> None:
    with pytest.raises(MetadataError, match=match):
        parse_metadata(text, "bag/metadata.yaml")


def test_missing_metadata_file(tmp_path: Path) -> None:
    with pytest.raises(MetadataError, match=r"no metadata\.yaml"):
        read_metadata(tmp_path)


def test_qos_yaml_round_trip_and_layout() -> None:
    profiles = [QosProfile(), LATCHED, QosProfile(history="unknown", depth=0, reliability="best_effort")]
    text = dump_qos_profiles(profiles)
    assert text.startswith("- history: keep_last\n  depth: 10\n  reliability: reliable\n")
    assert parse_qos_profiles(text) == profiles
    assert dump_qos_profiles([]) == "[]" and parse_qos_profiles("[]") == [] and parse_qos_profiles("") == []


@pytest.mark.parametrize(
    "bad",
    ["{a: 1}", "- history: sometimes\n  depth: 1", "- [1, 2]", "- history: keep_last"],
)
def test_bad_qos_yaml_raises(bad: str) -> None:
    with pytest.raises(BagFormatError):
        parse_qos_profiles(bad)
