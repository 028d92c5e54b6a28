"""Damaged bags: corrupt chunks, unreadable directories, garbage metadata.yaml, truncated files.

Every tool (BagReader, ``walker bag info``, ``walker bag recover``, ``walker analyze``, the
player node) gives one line and a non-zero exit, or a one-line warning, never a traceback; and
recover keeps every chunk that can be kept.
"""

from __future__ import annotations

import ctypes
import json
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from walker_analysis.bag.cli import main as bag_main
from walker_analysis.bag.errors import BagChunkError, BagPermissionError
from walker_analysis.bag.info import bag_info, info_to_dict
from walker_analysis.bag.mcapfile import RECORD_PREFIX
from walker_analysis.bag.reader import BagReader
from walker_analysis.bag.recover import recover
from walker_analysis.bag.writer import BagWriter

REPO = Path(__file__).resolve().parents[3]
T0 = 1_700_000_000_000_000_000
STEP = 2_000_000  # 500 Hz
DOMAIN = "171"  # the player subprocesses below (they exit before publishing, or play alone)
PLAYER = [sys.executable, "-m", "walker_analysis.nodes.player_node", "--ros-args"]
WALKER = [sys.executable, "-m", "walker_analysis.cli"]


def stamped(k: int) -> bytes:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * STEP, 1_000_000_000)
    msg.name = ["theta1", "theta_h"]
    msg.position = [0.1 * k, 0.2]
    msg.velocity = [0.0, 0.0]
    msg.effort = [0.0, 0.0]
    return serialize_message(msg)


def write_bag(
    path: Path, n: int = 600, compression: str = "none", **options: object
) -> list[tuple[str, bytes]]:
    """A bag of /walker/joint_states (stamped, 500 Hz) and /walker/chatter; returns what was written."""
    written: list[tuple[str, bytes]] = []
    with BagWriter(path, chunk_size=2048, compression=compression, **options) as writer:  # type: ignore[arg-type]
        writer.add_topic("/walker/joint_states", "sensor_msgs/msg/JointState")
        writer.add_topic("/walker/chatter", "std_msgs/msg/String")
        for k in range(n):
            topic = "/walker/chatter" if k % 5 == 4 else "/walker/joint_states"
            data = serialize_message(String(data=f"m{k}")) if topic == "/walker/chatter" else stamped(k)
            writer.write(topic, data, T0 + k * STEP)
            written.append((topic, data))
    return written


def corrupt_chunk(bag: Path, which: int, how: str = "length") -> tuple[int, dict[str, int]]:
    """Damage chunk ``which`` of the bag's first file; returns its offset and messages per topic."""
    with BagReader(bag) as reader:
        index = sorted(reader.summary.chunk_indexes, key=lambda i: i.chunk_start_offset)[which]
        file = reader.files[0]
        counts: dict[str, int] = {}
        for message in file.load_chunk(index):
            topic = file.summary.channels[message.channel_id].topic
            counts[topic] = counts.get(topic, 0) + 1
        path = reader.mcap_path
    data = bytearray(path.read_bytes())
    records = index.chunk_start_offset + RECORD_PREFIX.size + 8 + 8 + 8 + 4 + 4 + len(index.compression) + 8
    if how == "length":  # the first record's length: 2**64 - 1 (mcap raised OverflowError on it)
        data[records + 1 : records + 9] = b"\xff" * 8
    else:  # flip bytes in the middle of the (compressed) records
        middle = records + index.compressed_size // 2
        for k in range(middle, middle + 6):
            data[k] ^= 0x5A
    path.write_bytes(bytes(data))
    return index.chunk_start_offset, counts


def run(args: list[str], **kwargs: object) -> subprocess.CompletedProcess[str]:
    env = {
        **os.environ,
        "PYTHONPATH": str(REPO),
        "ROS_DOMAIN_ID": DOMAIN,
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
    }
    return subprocess.run(args, env=env, capture_output=True, text=True, timeout=120, **kwargs)  # type: ignore[call-overload,no-any-return]


def one_error_line(stderr: str) -> str:
    lines = [line for line in stderr.splitlines() if line.strip() and "[INFO]" not in line]
    assert "Traceback" not in stderr, stderr
    assert len(lines) == 1, stderr
    return lines[0]


# --- corrupt chunks -------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("compression", "how"), [("none", "length"), ("none", "flip"), ("zstd", "flip"), ("lz4", "flip")]
)
def test_corrupt_chunk_raises_bag_chunk_error_naming_file_offset_topics_and_times(
    tmp_path: Path, compression: str, how: str
) -> None:
    bag = tmp_path / "walk"
    write_bag(bag, compression=compression)
    offset, counts = corrupt_chunk(bag, 3, how)
    with BagReader(bag) as reader, pytest.raises(BagChunkError) as caught:
        for _ in reader.messages():
            pass
    error = caught.value
    assert error.offset == offset and error.path == bag / "walk_0.mcap"
    assert set(error.topics) == set(counts) and error.start_ns < error.end_ns
    assert f"walk_0.mcap: chunk at byte {offset} is corrupt" in str(error)
    assert "/walker/joint_states" in str(error) and "walker bag recover --force" in str(error)


def test_info_detects_a_corrupt_chunk_and_exits_1(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "walk"
    write_bag(bag)
    offset, counts = corrupt_chunk(bag, 4, "flip")
    info = bag_info(bag)
    [bad] = info.bad_chunks
    assert bad.offset == offset and "CRC" in bad.reason and bad.messages == counts
    assert bag_main(["info", str(bag)]) == 1
    captured = capsys.readouterr()
    assert "Chunks checked:" in captured.out and "1 corrupt" in captured.out
    line = one_error_line(captured.err)
    assert f"chunk at byte {offset} is corrupt" in line and "walker bag recover --force" in line
    assert bag_main(["info", str(bag), "--json"]) == 1
    report = json.loads(capsys.readouterr().out)
    assert report["bad_chunks"][0]["offset"] == offset and report["bad_chunks"][0]["messages"] == counts
    assert bag_main(["info", str(bag), "--no-check"]) == 0  # the summary alone cannot tell


def test_recover_skips_only_the_corrupt_chunk_and_reports_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / "walk"
    written = write_bag(bag, n=900)
    with BagReader(bag) as reader:
        third = reader.chunk_count // 3
        kept_before = list(reader.messages())
    offset, counts = corrupt_chunk(bag, third, "length")
    assert bag_main(["recover", str(bag), "--json"]) == 0  # not "intact": no --force needed
    report = json.loads(capsys.readouterr().out)
    assert not report["already_intact"] and report["metadata_rebuilt"]
    [skipped] = report["skipped_chunks"]
    assert skipped["offset"] == offset and skipped["messages"] == counts
    assert skipped["start_ns"] <= skipped["end_ns"]
    assert report["messages_skipped"] == counts
    assert report["messages_recovered"] == len(written) - sum(counts.values())
    lost = {
        (m.log_time_ns, m.topic)
        for m in kept_before
        if skipped["start_ns"] <= m.log_time_ns <= skipped["end_ns"]
    }
    with BagReader(bag) as reader:
        got = [(m.topic, m.data) for m in reader.messages()]
    expected = [(m.topic, m.data) for m in kept_before if (m.log_time_ns, m.topic) not in lost]
    assert got == expected and len(got) == report["messages_recovered"]
    assert bag_main(["info", str(bag)]) == 0
    capsys.readouterr()
    assert (bag / "walk_0.mcap.damaged").exists() and (bag / "metadata.yaml").exists()


def test_recover_text_report_lists_skipped_chunk_counts_and_times(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / "walk"
    write_bag(bag)
    offset, counts = corrupt_chunk(bag, 2, "flip")
    assert bag_main(["recover", str(bag)]) == 0
    out = capsys.readouterr().out
    assert f"skipped the chunk at byte {offset}" in out
    for topic, count in counts.items():
        assert f"{topic} {count}" in out
    assert "logged" in out and "metadata.yaml rebuilt" in out


def test_analyze_and_player_on_a_corrupt_bag_print_one_line_and_exit_1(tmp_path: Path) -> None:
    bag = tmp_path / "walk"
    write_bag(bag)
    offset, _ = corrupt_chunk(bag, 1, "length")
    done = run([*WALKER, "analyze", str(bag), "--feet", "flat"])
    assert done.returncode == 1
    assert f"chunk at byte {offset} is corrupt" in one_error_line(done.stderr)
    done = run([*PLAYER, "-p", f"bag:={bag}", "-p", "wait_for_subscribers:=0.0", "-p", "rate:=0.0"])
    assert done.returncode == 1
    errors = [line for line in done.stderr.splitlines() if "error" in line]
    assert "Traceback" not in done.stderr and len(errors) == 1 and f"chunk at byte {offset}" in errors[0]


# --- unreadable bag directory (root ignores modes: drop its override capabilities) -------------
def _without_dac_override() -> None:
    """preexec_fn: run the child as root without CAP_DAC_OVERRIDE/CAP_DAC_READ_SEARCH, so file
    modes apply to it as to any user (the tests run as root)."""
    libc = ctypes.CDLL(None, use_errno=True)
    for capability in (1, 2):  # CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH
        if libc.prctl(24, capability, 0, 0, 0) != 0:  # PR_CAPBSET_DROP
            raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP)")


@pytest.fixture
def unreadable_bag() -> Iterator[Path]:
    root = Path(tempfile.mkdtemp(prefix="bag_perm_"))
    root.chmod(0o755)
    bag = root / "walk"
    write_bag(bag, n=50)
    bag.chmod(0)
    try:
        yield bag
    finally:
        bag.chmod(0o755)
        shutil.rmtree(root)


def test_unreadable_bag_directory_is_one_line_in_every_tool(unreadable_bag: Path) -> None:
    probe = run(
        [sys.executable, "-c", f"import os; os.listdir({str(unreadable_bag)!r})"],
        preexec_fn=_without_dac_override,
    )
    if probe.returncode == 0:
        pytest.skip("cannot drop CAP_DAC_OVERRIDE here: file modes do not apply")
    for args in (
        [*WALKER, "bag", "info", str(unreadable_bag)],
        [*WALKER, "bag", "recover", str(unreadable_bag)],
        [*WALKER, "analyze", str(unreadable_bag), "--feet", "flat"],
        [*PLAYER, "-p", f"bag:={unreadable_bag}", "-p", "wait_for_subscribers:=0.0"],
    ):
        done = run(args, preexec_fn=_without_dac_override)
        assert done.returncode == 1, (args, done.stderr)
        errors = [line for line in done.stderr.splitlines() if line.strip()]
        assert "Traceback" not in done.stderr and len(errors) == 1, (args, done.stderr)
        assert f"{unreadable_bag}: permission denied" in errors[0], errors


def test_unreadable_mcap_file_is_a_bag_permission_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The file-level path, injected (root can open any file): open() raising EACCES."""
    bag = tmp_path / "walk"
    write_bag(bag, n=20)
    real_open = open

    def denying_open(file: object, *args: object, **kwargs: object) -> object:
        if str(file).endswith(".mcap"):
            raise PermissionError(13, "Permission denied", str(file))
        return real_open(file, *args, **kwargs)  # type: ignore[call-overload]

    monkeypatch.setattr("builtins.open", denying_open)
    with pytest.raises(BagPermissionError, match=r"walk_0\.mcap: permission denied"):
        BagReader(bag)


# --- garbage metadata.yaml: warn, use the MCAP summary -------------------------------------------
GARBAGE = {
    "not yaml": "rosbag2_bagfile_information: [unclosed\n  - :\n",
    "wrong shape": "just a string\n",
    "missing file": None,  # a valid metadata.yaml naming a file that is not there
}


@pytest.fixture(params=sorted(GARBAGE))
def garbage_bag(request: pytest.FixtureRequest, tmp_path: Path) -> tuple[Path, int]:
    bag = tmp_path / "walk"
    written = write_bag(bag, n=300)
    text = GARBAGE[request.param]
    metadata = bag / "metadata.yaml"
    if text is None:
        text = metadata.read_text().replace("walk_0.mcap", "elsewhere_0.mcap")
    metadata.write_text(text)
    return bag, len(written)


def test_garbage_metadata_info_warns_and_uses_the_summary(
    garbage_bag: tuple[Path, int], capsys: pytest.CaptureFixture[str]
) -> None:
    bag, count = garbage_bag
    assert bag_main(["info", str(bag)]) == 0
    captured = capsys.readouterr()
    assert f"Messages:          {count}" in captured.out
    line = one_error_line(captured.err)
    assert line.startswith("walker bag: warning: ") and "metadata.yaml" in line and "ignored it" in line
    assert info_to_dict(bag_info(bag))["warnings"] == [line.removeprefix("walker bag: warning: ")]


def test_garbage_metadata_analyze_warns_in_one_line(garbage_bag: tuple[Path, int]) -> None:
    bag, _ = garbage_bag
    done = run([*WALKER, "analyze", str(bag), "--feet", "flat"])
    assert done.returncode == 0, done.stderr
    line = one_error_line(done.stderr)
    assert line.startswith("walker analyze: warning: ") and "metadata.yaml" in line


def test_garbage_metadata_player_warns_and_plays(garbage_bag: tuple[Path, int]) -> None:
    bag, count = garbage_bag
    done = run([*PLAYER, "-p", f"bag:={bag}", "-p", "wait_for_subscribers:=0.0", "-p", "rate:=0.0"])
    assert done.returncode == 0, done.stderr
    warnings = [line for line in done.stderr.splitlines() if "WARN" in line]
    assert "Traceback" not in done.stderr and len(warnings) == 1 and "metadata.yaml" in warnings[0]
    assert f"played {count} messages" in done.stderr


def test_garbage_metadata_recover_rebuilds_it(
    garbage_bag: tuple[Path, int], capsys: pytest.CaptureFixture[str]
) -> None:
    bag, count = garbage_bag
    garbage = (bag / "metadata.yaml").read_text()
    assert bag_main(["recover", str(bag)]) == 0
    assert "metadata.yaml rebuilt" in capsys.readouterr().out
    assert (bag / "metadata.yaml.damaged").read_text() == garbage
    with BagReader(bag) as reader:
        assert not reader.warnings and reader.message_count == count
    assert bag_main(["info", str(bag)]) == 0 and capsys.readouterr().err == ""


# --- truncated file with an intact metadata.yaml -------------------------------------------------
def test_truncated_mcap_with_metadata_yaml_is_reported_truncated(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / "walk"
    write_bag(bag, n=600)
    mcap = bag / "walk_0.mcap"
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    assert bag_main(["info", str(bag)]) == 1
    captured = capsys.readouterr()
    assert "Messages:          600" in captured.out and "Source:            metadata.yaml" in captured.out
    assert "truncated" in captured.out
    line = one_error_line(captured.err)
    assert "truncated" in line and f"walker bag recover {bag}" in line
    assert bag_main(["info", str(bag), "--json"]) == 1
    report = json.loads(capsys.readouterr().out)
    assert report["truncated"] and report["source"] == "metadata.yaml"
    assert 0 < report["recoverable"] < 600
    assert f"Recoverable:       {report['recoverable']} of 600 messages" in captured.out
    assert recover(bag).messages_recovered == report["recoverable"]  # the estimate is exact


def test_bag_size_after_recover_leaves_out_the_damaged_file(tmp_path: Path) -> None:
    bag = tmp_path / "walk"
    write_bag(bag, n=600)
    mcap = bag / "walk_0.mcap"
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    recover(bag)
    own = (bag / "walk_0.mcap").stat().st_size + (bag / "metadata.yaml").stat().st_size
    assert (bag / "walk_0.mcap.damaged").exists()
    assert bag_info(bag).bag_size_bytes == own
