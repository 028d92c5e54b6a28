"""Message definitions: lookup of installed .msg files and the rosbag2 ``ros2msg`` schema text."""

from __future__ import annotations

from pathlib import Path

import pytest
from rosbags.typesys import get_types_from_msg

from walker_analysis.bag.errors import MessageDefinitionError
from walker_analysis.bag.msgdefs import (
    DELIMITER_LINE,
    MessageDefinitions,
    normalize_type_name,
    parse_dependencies,
    split_type_name,
)


def _write_msg(prefix: Path, package: str, name: str, text: str) -> None:
    directory = prefix / "share" / package / "msg"
    directory.mkdir(parents=True, exist_ok=True)
    (directory / f"{name}.msg").write_text(text)


def test_split_and_normalize_type_names() -> None:
    assert split_type_name("sensor_msgs/msg/JointState") == ("sensor_msgs", "msg", "JointState")
    assert split_type_name("std_msgs/Header") == ("std_msgs", "msg", "Header")
    assert normalize_type_name("std_msgs/Header") == "std_msgs/msg/Header"
    for bad in ("JointState", "sensor_msgs/msg/", "a/b/c/d", "1pkg/msg/X", ""):
        with pytest.raises(MessageDefinitionError):
            split_type_name(bad)


def test_dependencies_skip_primitives_comments_constants_and_bounded_strings() -> None:
    text = (
        "# a comment mentioning geometry_msgs/Point fields\n"
        "uint8 MODE_A=1  # constant\n"
        "string<=10 short_name\n"
        "wstring wide\n"
        "float64[3] fixed\n"
        "float64[<=5] bounded\n"
        "Header header\n"
        "Pose[] poses\n"
        "builtin_interfaces/Duration[<=2] waits\n"
        "  std_msgs/ColorRGBA color\n"
    )
    assert parse_dependencies(text, "geometry_msgs") == [
        "builtin_interfaces/Duration",
        "geometry_msgs/Pose",
        "std_msgs/ColorRGBA",
        "std_msgs/Header",
    ]


def test_full_text_of_installed_pose_stamped_matches_rosbag2_layout() -> None:
    defs = MessageDefinitions()
    text = defs.full_text("geometry_msgs/msg/PoseStamped")
    main = defs.msg_text("geometry_msgs/msg/PoseStamped")
    assert text.startswith(main)
    # Depth first, each dependency's own dependencies in sorted order, every type once.
    headers = [line[5:] for line in text.splitlines() if line.startswith("MSG: ")]
    assert headers == [
        "geometry_msgs/Pose",
        "geometry_msgs/Point",
        "geometry_msgs/Quaternion",
        "std_msgs/Header",
        "builtin_interfaces/Time",
    ]
    assert f"\n{DELIMITER_LINE}\nMSG: geometry_msgs/Pose\n" in text
    assert len(DELIMITER_LINE) == 80 and set(DELIMITER_LINE) == {"="}
    # A third-party parser understands the concatenation and finds every type.
    types = get_types_from_msg(text, "geometry_msgs/msg/PoseStamped")
    assert set(types) >= {
        "geometry_msgs/msg/PoseStamped",
        "geometry_msgs/msg/Pose",
        "std_msgs/msg/Header",
        "builtin_interfaces/msg/Time",
    }


def test_each_dependency_appears_once(tmp_path: Path) -> None:
    _write_msg(tmp_path, "pkg", "Leaf", "int32 x\n")
    _write_msg(tmp_path, "pkg", "Mid", "Leaf a\nLeaf b\n")
    _write_msg(tmp_path, "pkg", "Top", "Mid m\nLeaf l\npkg/Mid again\n")
    text = MessageDefinitions([tmp_path]).full_text("pkg/msg/Top")
    assert text == (
        "Mid m\nLeaf l\npkg/Mid again\n"
        f"\n{DELIMITER_LINE}\nMSG: pkg/Leaf\nint32 x\n"
        f"\n{DELIMITER_LINE}\nMSG: pkg/Mid\nLeaf a\nLeaf b\n"
    )


def test_header_shorthand_resolves_to_std_msgs(tmp_path: Path) -> None:
    _write_msg(tmp_path, "std_msgs", "Header", "string frame_id\n")
    _write_msg(tmp_path, "pkg", "Stamped", "Header header\nfloat64 value\n")
    text = MessageDefinitions([tmp_path]).full_text("pkg/msg/Stamped")
    assert "MSG: std_msgs/Header\nstring frame_id\n" in text


def test_ament_prefix_path_is_searched_first(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _write_msg(tmp_path, "std_msgs", "String", "string shadowed\n")
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path))
    defs = MessageDefinitions()
    assert defs.prefixes[0] == tmp_path
    assert defs.msg_text("std_msgs/msg/String") == "string shadowed\n"


def test_missing_type_and_missing_dependency_raise(tmp_path: Path) -> None:
    _write_msg(tmp_path, "pkg", "Broken", "other_pkg/Missing m\n")
    defs = MessageDefinitions([tmp_path])
    with pytest.raises(MessageDefinitionError, match=r"no \.msg file for pkg/msg/Nope"):
        defs.full_text("pkg/msg/Nope")
    with pytest.raises(MessageDefinitionError, match="other_pkg/Missing") as info:
        defs.full_text("pkg/msg/Broken")
    assert info.value.type_name == "other_pkg/Missing"


def test_type_hash_from_installed_json() -> None:
    defs = MessageDefinitions()
    assert defs.type_hash("sensor_msgs/msg/JointState").startswith("RIHS01_")
    assert len(defs.type_hash("sensor_msgs/msg/JointState")) == len("RIHS01_") + 64
    assert defs.type_hash("nonexistent_pkg/msg/Nope") == ""
