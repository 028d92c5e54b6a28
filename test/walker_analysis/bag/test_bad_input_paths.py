"""Bad input to the bag tools: a damaged header (resynchronised), random bytes, FIFOs, empty paths,
a metadata.yaml listing a missing file, an unwritable bag directory, out-of-range analyze flags.

Every CLI case runs in a subprocess with a timeout, so a regression that blocks (a FIFO opened for
reading waits for a writer forever) fails instead of hanging the suite.
"""

from __future__ import annotations

import errno
import os
import subprocess
import sys
from pathlib import Path

import pytest
from rclpy.serialization import serialize_message
from std_msgs.msg import String

from walker_analysis.bag.errors import BagFormatError, BagNotFoundError, BagPathError, BagWriteError
from walker_analysis.bag.reader import BagReader
from walker_analysis.bag.recover import recover
from walker_analysis.bag.writer import BagWriter
from walker_analysis.nodes.player_node import validate_parameter

REPO = Path(__file__).resolve().parents[3]
WALKER = [sys.executable, "-m", "walker_analysis.cli"]
T0 = 1_700_000_000_000_000_000


def payload(k: int) -> bytes:
    return serialize_message(String(data=f"tick {k:06d} " + "x" * (k % 37)))


def walker(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run(
        [*WALKER, *args], env=env, capture_output=True, text=True, timeout=60, cwd=cwd, check=False
    )


def error_line(result: subprocess.CompletedProcess[str]) -> str:
    assert "Traceback" not in result.stderr, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    return lines[0]


def make_bag(
    root: Path, name: str = "src", compression: str = "none"
) -> tuple[Path, list[tuple[str, bytes]]]:
    bag = root / name
    with BagWriter(bag, chunk_size=1500, compression=compression) as writer:
        writer.add_topic("/a", "std_msgs/msg/String")
        writer.add_topic("/b", "std_msgs/msg/String")
        for k in range(400):
            writer.write("/a" if k % 3 else "/b", payload(k), T0 + k)
    with BagReader(bag) as reader:
        messages = [(m.topic, m.data) for m in reader.messages()]
    assert len(messages) == 400
    return bag, messages


def read_all(bag: Path) -> list[tuple[str, bytes]]:
    with BagReader(bag) as reader:
        return [(m.topic, m.data) for m in reader.messages()]


# --- 1. a damaged header: resynchronise on the next intact record ----------------------------------
@pytest.mark.parametrize("compression", ["none", "zstd"])
def test_recover_resynchronises_after_a_corrupt_header(tmp_path: Path, compression: str) -> None:
    bag, original = make_bag(tmp_path, compression=compression)
    mcap = bag / "src_0.mcap"
    data = bytearray(mcap.read_bytes())
    data[9:49] = bytes((k * 37 + 11) % 256 for k in range(40))  # the header record's length and body
    mcap.write_bytes(bytes(data))
    report = recover(bag)
    assert report.messages_recovered == 400
    assert read_all(bag) == original  # every message, bytes identical, in order
    assert report.files[0].gaps and report.files[0].gaps[0].start == 8
    result = walker("bag", "info", str(bag))
    assert result.returncode == 0, result.stderr
    assert "Messages:          400" in result.stdout


def test_recover_after_garbage_over_header_and_first_chunk_uses_the_summarys_channels(
    tmp_path: Path,
) -> None:
    """The schemas/channels were in the first chunk, overwritten: the summary section repeats them."""
    bag, original = make_bag(tmp_path)
    mcap = bag / "src_0.mcap"
    with BagReader(bag) as reader:
        first = reader.summary.chunk_indexes[0]
        second = sorted(reader.summary.chunk_indexes, key=lambda i: i.chunk_start_offset)[1]
        lost = sum(1 for m in reader.messages() if m.log_time_ns <= first.message_end_time)
    data = bytearray(mcap.read_bytes())
    garbage = bytes((k * 131 + 7) % 256 for k in range(second.chunk_start_offset - 8))
    data[8 : second.chunk_start_offset] = garbage  # random bytes right after the magic
    mcap.write_bytes(bytes(data))
    report = recover(bag)
    assert report.messages_recovered == 400 - lost > 0
    assert read_all(bag) == original[lost:]


def test_recover_random_bytes_after_the_magic_fails_and_leaves_the_file(tmp_path: Path) -> None:
    path = tmp_path / "noise.mcap"
    content = b"\x89MCAP0\r\n" + bytes((k * 7919 + 13) % 251 for k in range(50_000))
    path.write_bytes(content)
    with pytest.raises(BagFormatError, match="nothing recovered"):
        recover(path)
    assert path.read_bytes() == content
    assert not path.with_name("noise.mcap.damaged").exists()
    result = walker("bag", "recover", str(path))
    assert result.returncode == 1
    assert "nothing recovered" in error_line(result)
    (tmp_path / "all_noise.mcap").write_bytes(content[8:])
    result = walker("bag", "recover", str(tmp_path / "all_noise.mcap"))
    assert result.returncode == 1 and "not an MCAP file" in error_line(result)


# --- 2. a FIFO is refused before it is opened -----------------------------------------------------
@pytest.mark.parametrize(
    "command",
    [["bag", "info"], ["bag", "recover"], ["analyze"], ["animate", "--out", "{tmp}/a.gif"]],
    ids=["info", "recover", "analyze", "animate"],
)
def test_a_fifo_is_refused_in_one_line_exit_2(tmp_path: Path, command: list[str]) -> None:
    fifo = tmp_path / "x.mcap"
    os.mkfifo(fifo)
    args = [a.replace("{tmp}", str(tmp_path)) for a in command]
    result = walker(*args, str(fifo))
    assert result.returncode == 2, result.stderr
    line = error_line(result)
    assert "x.mcap" in line and "FIFO" in line and "regular file" in line


def test_a_fifo_inside_a_bag_directory_is_refused(tmp_path: Path) -> None:
    bag = tmp_path / "run"
    bag.mkdir()
    os.mkfifo(bag / "run_0.mcap")
    with pytest.raises(BagPathError, match=r"run_0\.mcap: is a FIFO"):
        BagReader(bag)
    result = walker("bag", "info", str(bag))
    assert result.returncode == 2 and "FIFO" in error_line(result)


def test_mcapfile_refuses_a_fifo_even_past_the_layout(tmp_path: Path) -> None:
    """McapFile itself checks (in a subprocess: opening a FIFO in this process would block it)."""
    fifo = tmp_path / "x.mcap"
    os.mkfifo(fifo)
    code = (
        "import sys\n"
        "from pathlib import Path\n"
        "from walker_analysis.bag.mcapfile import McapFile\n"
        "from walker_analysis.bag.errors import BagPathError\n"
        "try:\n"
        "    McapFile(Path(sys.argv[1]), '')\n"
        "except BagPathError as error:\n"
        "    print(error)\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code, str(fifo)],
        env={**os.environ, "PYTHONPATH": str(REPO)},
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert result.returncode == 0 and "FIFO" in result.stdout, result.stderr


# --- 4. empty paths ---------------------------------------------------------------------------------
@pytest.mark.parametrize("command", [["bag", "info"], ["bag", "recover"], ["analyze"]])
def test_an_empty_bag_path_is_refused_not_the_current_directory(tmp_path: Path, command: list[str]) -> None:
    make_bag(tmp_path, "cwd_bag")
    (tmp_path / "cwd_bag" / "cwd_bag_0.mcap").rename(tmp_path / "here_0.mcap")  # cwd looks like a bag
    result = walker(*command, "", cwd=tmp_path)
    assert result.returncode == 2, result.stdout + result.stderr
    assert "empty bag path" in error_line(result)
    with pytest.raises(BagPathError, match="empty bag path"):
        BagReader("")


# --- 4. analyze flags and namespaces ----------------------------------------------------------------
@pytest.mark.parametrize(
    ("flags", "expected"),
    [
        (["--phi", "1"], "--phi=1.0 is invalid: expected a virtual slope in (-0.5, 0.5) rad"),
        (["--mass-leg", "0"], "--mass-leg=0.0 is invalid: expected"),
        (["--a", "-1"], "--a=-1.0 is invalid: expected"),
    ],
)
def test_analyze_rejects_out_of_range_model_flags(tmp_path: Path, flags: list[str], expected: str) -> None:
    bag, _ = make_bag(tmp_path)
    result = walker("analyze", str(bag), *flags)
    assert result.returncode == 2
    assert expected in error_line(result)


def test_analyze_unknown_namespace_names_it_and_the_bags_namespaces(tmp_path: Path) -> None:
    from sensor_msgs.msg import JointState

    bag = tmp_path / "ns"
    with BagWriter(bag) as writer:
        writer.add_topic("/walker/joint_states", "sensor_msgs/msg/JointState")
        writer.write("/walker/joint_states", serialize_message(JointState()), T0)
    result = walker("analyze", str(bag), "--namespace", "/nope")
    assert result.returncode == 2
    line = error_line(result)
    assert "'/nope'" in line and "/walker" in line
    other, _ = make_bag(tmp_path, "plain")
    line = error_line(walker("analyze", str(other), "--namespace", "/nope"))
    assert "'/nope'" in line and "/a, /b" in line


# --- 5. metadata.yaml listing a missing file; an unwritable bag directory ---------------------------
def test_metadata_listing_a_missing_mcap_names_it(tmp_path: Path) -> None:
    bag, _ = make_bag(tmp_path)
    (bag / "src_0.mcap").unlink()
    with pytest.raises(BagNotFoundError, match=r"lists src_0\.mcap, which is missing"):
        BagReader(bag)
    result = walker("bag", "info", str(bag))
    assert result.returncode == 1 and "src_0.mcap, which is missing" in error_line(result)


def test_recover_in_a_read_only_directory_names_the_place_and_the_fix(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    bag, _ = make_bag(tmp_path)
    mcap = bag / "src_0.mcap"
    content = mcap.read_bytes()[:5000]
    mcap.write_bytes(content)

    import ctypes

    import walker_analysis.bag.staging as staging

    def read_only(src: object, dst: object) -> None:
        raise OSError(errno.EROFS, "Read-only file system", str(src))

    def read_only_renameat2(*args: object) -> int:
        ctypes.set_errno(errno.EROFS)
        return -1

    monkeypatch.setattr(os, "rename", read_only)
    monkeypatch.setattr(staging, "_renameat2", read_only_renameat2)
    with pytest.raises(BagWriteError) as caught:
        recover(bag)
    message = str(caught.value)
    assert str(bag) in message and "Read-only file system" in message and "writable directory" in message
    assert f"walker bag recover {bag} --out /tmp/src" in message  # recover it elsewhere, not a copy
    assert mcap.read_bytes() == content


# --- 3. the player's start_offset is bounded --------------------------------------------------------
@pytest.mark.parametrize("value", [1e308, float("inf"), 1e10])
def test_player_start_offset_out_of_range_is_refused(value: float) -> None:
    reason = validate_parameter("start_offset", value)
    assert reason is not None and "start_offset must be in [0, 9.2e+09] s" in reason
    assert validate_parameter("start_offset", 3600.0) is None
