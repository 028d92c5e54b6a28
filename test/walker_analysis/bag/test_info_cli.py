"""``walker bag info`` / ``walker bag recover``: content, summary-only reading, fallbacks, exit codes."""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from rclpy.serialization import serialize_message
from std_msgs.msg import String

import walker_analysis.bag.reader as reader_module
from walker_analysis.bag.cli import add_bag_parser, main, run_bag
from walker_analysis.bag.errors import BagFormatError
from walker_analysis.bag.info import bag_info, format_info, format_size, info_to_dict
from walker_analysis.bag.writer import BagWriter

REPO = Path(__file__).resolve().parents[3]
T0 = 1_700_000_000_000_000_000


@pytest.fixture
def bag(tmp_path: Path) -> Path:
    path = tmp_path / "walk"
    with BagWriter(path, chunk_size=1024) as writer:
        writer.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        writer.add_topic("/chatter", "std_msgs/msg/String")
        for k in range(200):
            writer.write("/chatter", serialize_message(String(data=f"m{k}")), T0 + k * 10_000_000)
    return path


def test_info_reports_what_ros2_bag_info_reports(bag: Path) -> None:
    info = bag_info(bag)
    assert info.files == ("walk_0.mcap",) and info.storage_identifier == "mcap" and info.ros_distro == "jazzy"
    assert info.message_count == 200 and info.start_ns == T0 and info.duration_ns == 199 * 10_000_000
    assert [(t.name, t.type, t.count, t.serialization_format) for t in info.topics] == [
        ("/joint_states", "sensor_msgs/msg/JointState", 0, "cdr"),
        ("/chatter", "std_msgs/msg/String", 200, "cdr"),
    ]
    assert info.bag_size_bytes == sum(p.stat().st_size for p in bag.iterdir())
    text = format_info(info)
    assert "Duration:          1.990000000s" in text
    assert f"({T0 // 10**9}.000000000)" in text
    assert "Topic information: Topic: /joint_states | Type: sensor_msgs/msg/JointState | Count: 0 |" in text
    second = " " * 19 + "Topic: /chatter | Type: std_msgs/msg/String | Count: 200 | Serialization Format: cdr"
    assert second in text.splitlines()
    assert info_to_dict(info)["topics"][1] == {
        "name": "/chatter",
        "type": "std_msgs/msg/String",
        "count": 200,
        "serialization_format": "cdr",
    }


def test_info_parses_no_record(bag: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """--no-check reads the summary only; the default check reads the chunks' bytes but parses no
    record in Python (CRC, message index arrays, stamps at the indexed offsets)."""

    def forbidden(*_args: object, **_kwargs: object) -> None:
        raise AssertionError("info must not parse chunk records")

    monkeypatch.setattr("mcap.stream_reader.breakup_chunk", forbidden)
    monkeypatch.setattr("mcap.reader.breakup_chunk", forbidden)
    monkeypatch.setattr("walker_analysis.bag.mcapfile.chunk_messages", forbidden)
    monkeypatch.setattr(reader_module.BagReader, "messages", forbidden)
    assert bag_info(bag, check=False).message_count == 200
    checked = bag_info(bag)
    assert checked.message_count == 200 and checked.checked and not checked.bad_chunks


def test_info_falls_back_to_metadata_yaml_then_fails_clearly(bag: Path) -> None:
    mcap = bag / "walk_0.mcap"
    mcap.write_bytes(mcap.read_bytes()[:3000])  # as if killed after metadata.yaml had been written
    info = bag_info(bag)
    assert info.source == "metadata.yaml" and info.message_count == 200
    assert "Source:" in format_info(info)
    (bag / "metadata.yaml").unlink()
    with pytest.raises(BagFormatError, match=r"truncated.*walker bag recover"):
        bag_info(bag)


def test_format_size() -> None:
    assert (format_size(512), format_size(2048), format_size(25_000), format_size(3 * 1024**3)) == (
        "512 B",
        "2.0 KiB",
        "24.4 KiB",
        "3.0 GiB",
    )


def test_cli_info_text_and_json(bag: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info", str(bag)]) == 0
    assert "Messages:          200" in capsys.readouterr().out
    assert main(["info", str(bag), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["message_count"] == 200


def test_cli_errors_are_one_line_with_exit_codes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info", str(tmp_path / "missing")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no such bag" in err and "Traceback" not in err
    foreign = tmp_path / "x.mcap"
    foreign.write_text("plain text")
    assert main(["info", str(foreign)]) == 1
    assert "not an MCAP file" in capsys.readouterr().err
    assert main(["frobnicate"]) == 2
    assert main([]) == 2
    assert main(["info"]) == 2


def test_cli_recover_then_info(bag: Path, capsys: pytest.CaptureFixture[str]) -> None:
    mcap = bag / "walk_0.mcap"
    mcap.write_bytes(mcap.read_bytes()[:3000])
    (bag / "metadata.yaml").unlink()
    assert main(["info", str(bag)]) == 1
    assert "walker bag recover" in capsys.readouterr().err
    assert main(["recover", str(bag), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["messages_recovered"] > 0 and report["damaged"].endswith("walk_0.mcap.damaged")
    assert main(["info", str(bag)]) == 0
    assert main(["recover", str(bag)]) == 0
    assert "nothing to recover" in capsys.readouterr().out


def test_add_bag_parser_plugs_into_a_main_parser(bag: Path, capsys: pytest.CaptureFixture[str]) -> None:
    parser = argparse.ArgumentParser(prog="walker")
    subparsers = parser.add_subparsers(dest="command", required=True)
    add_bag_parser(subparsers)
    args = parser.parse_args(["bag", "info", str(bag)])
    assert args.func is run_bag and args.func(args) == 0
    assert "walk_0.mcap" in capsys.readouterr().out


def test_module_entry_point_exit_codes_and_no_traceback(bag: Path, tmp_path: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    command = [sys.executable, "-m", "walker_analysis.bag.cli"]
    ok = subprocess.run([*command, "info", str(bag)], env=env, capture_output=True, text=True, timeout=60)
    assert ok.returncode == 0 and "Bag size:" in ok.stdout
    broken = tmp_path / "broken"
    shutil.copytree(bag, broken)
    (broken / "walk_0.mcap").write_bytes(b"\x89MCAP0\r\n")
    (broken / "metadata.yaml").write_text("rosbag2_bagfile_information: [")
    bad = subprocess.run([*command, "info", str(broken)], env=env, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 1 and "Traceback" not in bad.stderr and bad.stderr.count("\n") == 1
    usage = subprocess.run([*command, "nope"], env=env, capture_output=True, text=True, timeout=60)
    assert usage.returncode == 2
