"""``walker bag recover --out PATH``: the recovered bag written elsewhere, whole or not at all, the
damaged bag (e.g. on a read-only medium) left exactly as it was; the source and existing paths
refused."""

from __future__ import annotations

import ctypes
import errno
import json
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader
from rclpy.serialization import serialize_message
from std_msgs.msg import String

import walker_analysis.bag._durable as durable
from walker_analysis.bag.cli import main as bag_main
from walker_analysis.bag.errors import BagWriteError
from walker_analysis.bag.reader import BagReader
from walker_analysis.bag.recover import recover
from walker_analysis.bag.writer import BagWriter

REPO = Path(__file__).resolve().parents[3]
WALKER = [sys.executable, "-m", "walker_analysis.cli"]
T0 = 1_700_000_000_000_000_000
MS = 1_000_000
Message = tuple[str, int, bytes]


def payload(k: int) -> bytes:
    return serialize_message(String(data=f"tick {k:06d} " + "x" * (k % 37)))


def split_bag(path: Path) -> tuple[list[Message], list[Message]]:
    """A bag of two files (split by duration); its second file cut in the middle of a chunk.
    Returns the messages of the first file and those the cut second file keeps."""
    with BagWriter(path, chunk_size=1500, max_bag_duration=1.0) as writer:
        writer.add_topic("/a", "std_msgs/msg/String")
        writer.add_topic("/b", "std_msgs/msg/String")
        for k in range(300):
            writer.write("/a" if k % 3 else "/b", payload(k), T0 + k * 5 * MS)  # 1.5 s: two files
    second = path / f"{path.name}_1.mcap"
    with BagReader(path / f"{path.name}_0.mcap") as reader:
        first = [(m.topic, m.log_time_ns, m.data) for m in reader.messages()]
    with BagReader(second) as reader:
        held = [(m.topic, m.log_time_ns, m.data) for m in reader.messages()]
        index = sorted(reader.summary.chunk_indexes, key=lambda i: i.chunk_start_offset)[4]
    second.write_bytes(second.read_bytes()[: index.chunk_start_offset + index.chunk_length // 2])
    return first, [m for m in held if m[1] < index.message_start_time]


def snapshot(directory: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir())}


def mcap_messages(path: Path) -> list[Message]:
    with open(path, "rb") as stream:
        return [(c.topic, m.log_time, bytes(m.data)) for _s, c, m in make_reader(stream).iter_messages()]


def bag_messages(bag: Path) -> list[Message]:
    with BagReader(bag) as reader:
        assert not reader.warnings
        return [(m.topic, m.log_time_ns, m.data) for m in reader.messages()]


def _without_dac_override() -> None:
    """preexec_fn: the child runs as root without CAP_DAC_OVERRIDE/CAP_DAC_READ_SEARCH, so file
    modes apply to it (the tests run as root); as in test_damaged_bags."""
    libc = ctypes.CDLL(None, use_errno=True)
    for capability in (1, 2):
        if libc.prctl(24, capability, 0, 0, 0) != 0:  # PR_CAPBSET_DROP
            raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP)")


def walker(*args: str, read_only: bool = False) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*WALKER, *args],
        env={**os.environ, "PYTHONPATH": str(REPO)},
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
        preexec_fn=_without_dac_override if read_only else None,
    )


def one_line(result: subprocess.CompletedProcess[str]) -> str:
    assert "Traceback" not in result.stderr, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    return lines[0]


def test_recover_out_from_a_read_only_bag(tmp_path: Path) -> None:
    medium = tmp_path / "medium"
    medium.mkdir()
    bag = medium / "run"
    first, kept = split_bag(bag)
    before = snapshot(bag)
    for path in (*bag.iterdir(), bag, medium):
        path.chmod(0o555 if path.is_dir() else 0o444)
    try:
        probe = walker("bag", "info", str(bag), read_only=True)  # reading works, writing does not
        if subprocess.run(["touch", str(bag / "probe")], preexec_fn=_without_dac_override).returncode == 0:
            pytest.skip("cannot drop CAP_DAC_OVERRIDE here: file modes do not apply")
        assert probe.returncode == 1 and "truncated" in probe.stderr

        in_place = walker("bag", "recover", str(bag), read_only=True)
        assert in_place.returncode == 1
        line = one_line(in_place)
        assert "Permission denied" in line and f"walker bag recover {bag} --out " in line

        out = tmp_path / "elsewhere" / "run_fixed"
        done = walker("bag", "recover", str(bag), "--out", str(out), "--json", read_only=True)
        assert done.returncode == 0, done.stderr
    finally:
        for path in (medium, bag, *bag.iterdir()):
            path.chmod(0o755 if path.is_dir() else 0o644)
    report = json.loads(done.stdout)
    assert report["output"] == str(out) and report["source"] == str(bag) and report["damaged"] is None
    assert report["messages_recovered"] == len(kept) and report["copied"] == [str(out / "run_0.mcap")]
    assert snapshot(bag) == before  # not a byte changed, nothing added
    assert sorted(p.name for p in out.iterdir()) == ["metadata.yaml", "run_0.mcap", "run_1.mcap"]
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(out.stat().st_mode) == 0o777 & ~mask  # as mkdir makes it, not a temporary's 0700
    assert (out / "run_0.mcap").read_bytes() == before["run_0.mcap"]
    assert mcap_messages(out / "run_1.mcap") == kept
    assert bag_messages(out) == first + kept
    assert walker("bag", "info", str(out)).returncode == 0
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")]  # no temporary left


def test_recover_out_of_a_bare_mcap_to_a_file_or_into_a_directory(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, kept = split_bag(tmp_path / "run")
    source = tmp_path / "run" / "run_1.mcap"
    content = source.read_bytes()
    assert bag_main(["recover", str(source), "--out", str(tmp_path / "fixed.mcap")]) == 0
    assert "left as it was" in capsys.readouterr().out
    assert mcap_messages(tmp_path / "fixed.mcap") == bag_messages(tmp_path / "fixed.mcap") == kept
    into = tmp_path / "into"
    into.mkdir()
    assert bag_main(["recover", str(source), "--out", str(into), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["output"] == str(into / "run_1.mcap")
    assert mcap_messages(into / "run_1.mcap") == kept and sorted(os.listdir(into)) == ["run_1.mcap"]
    assert source.read_bytes() == content and not source.with_name("run_1.mcap.damaged").exists()

    intact = tmp_path / "run" / "run_0.mcap"  # nothing to recover: nothing written, unless --force
    assert bag_main(["recover", str(intact), "--out", str(tmp_path / "copy.mcap")]) == 0
    assert "nothing to recover" in capsys.readouterr().out and not (tmp_path / "copy.mcap").exists()
    assert bag_main(["recover", str(intact), "--out", str(tmp_path / "copy.mcap"), "--force"]) == 0
    assert bag_messages(tmp_path / "copy.mcap") == bag_messages(intact)


def test_recover_out_refuses_the_source_an_existing_path_and_bad_names(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / "run"
    split_bag(bag)
    before = snapshot(bag)
    existing = tmp_path / "existing"
    existing.mkdir()
    (existing / "keep.txt").write_text("mine")
    taken = tmp_path / "taken.mcap"
    taken.write_text("mine")
    cases = [
        (["recover", str(bag), "--out", str(bag)], 2, "is the bag being recovered"),
        (["recover", str(bag), "--out", f"{tmp_path}/./run"], 2, "is the bag being recovered"),
        (["recover", str(bag / "run_1.mcap"), "--out", str(bag)], 2, "is the bag being recovered"),
        (["recover", str(bag), "--out", str(existing)], 1, "already exists"),
        (["recover", str(bag), "--out", str(existing), "--force"], 1, "already exists"),
        (["recover", str(bag / "run_1.mcap"), "--out", str(taken)], 1, "already exists"),
        (["recover", str(bag), "--out", ""], 2, "--out '': expected the path"),
        (["recover", str(bag), "--out", str(tmp_path / "new.mcap")], 2, "not a .mcap file"),
    ]
    for args, code, message in cases:
        assert bag_main(args) == code, args
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and message in err and "Traceback" not in err, (args, err)
    assert snapshot(bag) == before
    assert snapshot(existing) == {"keep.txt": b"mine"} and taken.read_text() == "mine"
    assert not (tmp_path / "new.mcap").exists()


@pytest.mark.parametrize("what", ["directory", "file"])
@pytest.mark.parametrize("failure", ["disk full", "ctrl-c"])
def test_recover_out_that_fails_leaves_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, what: str, failure: str
) -> None:
    bag = tmp_path / "run"
    split_bag(bag)
    before = snapshot(bag)
    source = bag if what == "directory" else bag / "run_1.mcap"
    out = tmp_path / "out" / ("fixed" if what == "directory" else "fixed.mcap")
    out.parent.mkdir()
    written = [0]
    real_write = durable._write_fd

    seen: list[bool] = []

    def failing_write(fd: int, data: memoryview) -> int:
        seen.append(os.path.lexists(out))  # written whole or not at all: not there while written
        written[0] += len(data)
        if written[0] > 3000:  # after the header and a chunk or two
            if failure == "ctrl-c":
                raise KeyboardInterrupt
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_write(fd, data)

    monkeypatch.setattr(durable, "_write_fd", failing_write)
    if failure == "ctrl-c":
        with pytest.raises(KeyboardInterrupt):
            recover(source, out=out)
    else:
        with pytest.raises(BagWriteError) as caught:
            recover(source, out=out)
        message = str(caught.value)
        assert message.startswith(f"{out}: cannot write the recovered bag there (disk full")
        assert "nothing was written" in message and ".tmp" not in message
    assert seen and not any(seen)
    assert os.listdir(out.parent) == []  # neither the bag nor a temporary
    assert snapshot(bag) == before
    shutil.rmtree(out.parent)


@pytest.mark.parametrize("taken", ["file", "empty directory"])
def test_recover_out_never_replaces_what_appears_at_out_while_it_writes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, taken: str
) -> None:
    # a bare .mcap is linked into place, a bag directory renamed with RENAME_NOREPLACE: a plain
    # rename(2) overwrote the file, and replaced the empty directory with the bag
    from walker_analysis.bag.errors import BagExistsError

    bag = tmp_path / "run"
    split_bag(bag)
    before = snapshot(bag)
    out = tmp_path / "out" / ("fixed.mcap" if taken == "file" else "fixed")
    out.parent.mkdir()
    real_write = durable._write_fd

    def racing_write(fd: int, data: memoryview) -> int:
        if out.exists():
            pass
        elif taken == "file":  # another process takes the name after the up-front check
            out.write_bytes(b"theirs")
        else:
            out.mkdir()
        return real_write(fd, data)

    monkeypatch.setattr(durable, "_write_fd", racing_write)
    with pytest.raises(BagExistsError) as caught:
        recover(bag / "run_1.mcap" if taken == "file" else bag, out=out)
    assert str(caught.value).startswith(f"{out}: already exists; refusing to overwrite")
    assert os.listdir(out.parent) == [out.name]  # theirs, and no temporary
    assert (out.read_bytes() == b"theirs") if taken == "file" else (os.listdir(out) == [])
    assert snapshot(bag) == before


def test_recover_in_place_never_renames_over_a_damaged_copy_made_meanwhile(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from walker_analysis.bag.errors import KeptCopyExistsError

    bag = tmp_path / "run"
    split_bag(bag)
    before = snapshot(bag)
    aside = bag / "run_1.mcap.damaged"
    import walker_analysis.bag.staging as staging

    real_renameat2 = staging._renameat2

    def racing_renameat2(*args: object) -> int:
        if not aside.exists():  # made between the up-front check and the move
            aside.write_bytes(b"theirs")
        return int(real_renameat2(*args))

    monkeypatch.setattr(staging, "_renameat2", racing_renameat2)
    with pytest.raises(KeptCopyExistsError) as caught:
        recover(bag)
    assert str(caught.value).startswith(f"{aside}: exists already (kept by an earlier recovery)")
    assert aside.read_bytes() == b"theirs"
    assert {k: v for k, v in snapshot(bag).items() if k != aside.name} == before


def test_recover_out_on_a_filesystem_without_hard_links_renames(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import walker_analysis.bag.staging as staging

    _, kept = split_bag(tmp_path / "run")

    def no_links(src: object, dst: object) -> None:
        raise OSError(errno.EPERM, "Operation not permitted")  # as link(2) on FAT

    monkeypatch.setattr(staging.os, "link", no_links)
    out = tmp_path / "out" / "fixed.mcap"
    out.parent.mkdir()
    recover(tmp_path / "run" / "run_1.mcap", out=out)
    assert mcap_messages(out) == kept and os.listdir(out.parent) == ["fixed.mcap"]
