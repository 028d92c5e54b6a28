"""Outputs of sweep, basin, figures and robustness: written whole or not at all, one line and
exit 1 when they cannot be, exit 2 for an empty --out, Ctrl-C ends the run and its workers."""

from __future__ import annotations

import contextlib
import errno
import os
import re
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

import walker_analysis.sweep as sweep
from walker_analysis import outputs
from walker_analysis.cli import main
from walker_analysis.model_args import UsageError

FLAT_CTR = ("--feet", "flat", "--controller", "ctr")
OLD = b"index,param,value\n0,phi,0.01\n1,phi,0.02\n" * 50


def _enospc_midway(path: Path, data: bytes) -> None:
    """Write half of ``data`` to ``path``, then fail as a full disk does."""
    with open(path, "wb") as f:
        f.write(data[: max(1, len(data) // 2)])
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def _fake_rows(args: Any, values: Any, jobs: int, progress: Any, values2: Any = None) -> list[dict[str, Any]]:
    rows = []
    for i, v in enumerate(values):
        row = sweep._row(i, args.param, v)
        row["reason"] = "no cycle (test)"
        rows.append(row)
    return rows


def _only_old(d: Path, name: str, old: bytes) -> None:
    assert (d / name).read_bytes() == old
    assert sorted(p.name for p in d.iterdir()) == [name], "a temporary file was left behind"


def test_sweep_csv_on_a_full_disk_keeps_the_old_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "sweep_phi.csv").write_bytes(OLD)
    monkeypatch.setattr(sweep, "run_sweep", _fake_rows)
    monkeypatch.setattr(Path, "write_text", lambda self, text, **kw: _enospc_midway(self, text.encode()))
    code = main(["sweep", "--param", "phi", "--values", "0.01:0.05:0.01", "--out", str(tmp_path), *FLAT_CTR])
    err = capsys.readouterr().err
    assert code == 1
    assert err.strip().splitlines() == [
        f"walker sweep: error: cannot write {tmp_path / 'sweep_phi.csv'}: No space left on device"
    ]
    assert "Traceback" not in err
    _only_old(tmp_path, "sweep_phi.csv", OLD)


def test_sweep_png_on_a_full_disk_keeps_the_old_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from matplotlib.figure import Figure

    (tmp_path / "sweep_phi.png").write_bytes(OLD)
    monkeypatch.setattr(sweep, "run_sweep", _fake_rows)
    monkeypatch.setattr(
        Figure, "savefig", lambda self, fname, **kw: _enospc_midway(Path(fname), b"\x89PNG" * 9000)
    )
    code = main(["sweep", "--param", "phi", "--values", "0.01:0.05:0.01", "--out", str(tmp_path), *FLAT_CTR])
    err = capsys.readouterr().err
    assert code == 1
    assert f"cannot write {tmp_path / 'sweep_phi.png'}: No space left on device" in err
    assert (tmp_path / "sweep_phi.png").read_bytes() == OLD
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_basin_png_on_a_full_disk_keeps_the_old_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from PIL import Image

    (tmp_path / "basin.png").write_bytes(OLD)
    monkeypatch.setattr(
        Image.Image, "save", lambda self, fp, **kw: _enospc_midway(Path(fp), b"\x89PNG" * 9000)
    )
    code = main(
        [
            *("basin", "--x", "theta1:-0.4:-0.2:2", "--y", "dtheta1:1:1.2:2", "--steps", "2"),
            *("--workers", "1", "--no-progress", "--out", str(tmp_path)),
        ]
    )
    err = capsys.readouterr().err
    assert code == 1
    assert err.strip().splitlines() == [
        f"walker basin: error: cannot write {tmp_path / 'basin.png'}: No space left on device"
    ]
    assert (tmp_path / "basin.png").read_bytes() == OLD
    assert sorted(p.name for p in tmp_path.iterdir()) == ["basin.csv", "basin.png"]  # the CSV is whole


def test_save_figure_failing_midway_leaves_the_target_and_no_temporary(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.figure import Figure

    target = tmp_path / "fig4_projections.png"
    target.write_bytes(OLD)
    fig = plt.figure()
    monkeypatch.setattr(Figure, "savefig", lambda self, fname, **kw: _enospc_midway(Path(fname), b"x" * 9000))
    with pytest.raises(outputs.OutputError, match="No space left on device"):
        outputs.save_figure(fig, target)
    plt.close(fig)
    _only_old(tmp_path, target.name, OLD)


def test_atomic_write_keeps_the_mode_open_would_give(tmp_path: Path) -> None:
    outputs.write_text(tmp_path / "a.csv", "x\n")
    mask = os.umask(0)
    os.umask(mask)
    assert (tmp_path / "a.csv").stat().st_mode & 0o777 == 0o666 & ~mask
    assert (tmp_path / "a.csv").read_text() == "x\n"


# --- the one primitive: outputs.Temporary (also animate's GIF/MP4 writers') -----------------------
TMP_NAME = re.compile(r"\.(?P<stem>.+)\.\w{8}\.tmp")


def _names(d: Path) -> list[str]:
    return sorted(p.name for p in d.iterdir())


def test_temporary_commit_moves_it_onto_the_target(tmp_path: Path) -> None:
    target = tmp_path / "y.gif"
    target.write_bytes(OLD)
    tmp = outputs.Temporary(target)
    match = TMP_NAME.fullmatch(tmp.path.name)
    assert tmp.path.parent == tmp_path and match and match["stem"] == "y.gif"
    assert tmp.path.read_bytes() == b"" and tmp.pending
    tmp.path.write_bytes(b"new")
    assert target.read_bytes() == OLD  # untouched until the commit
    tmp.commit()
    assert target.read_bytes() == b"new" and not tmp.pending
    assert _names(tmp_path) == ["y.gif"]
    tmp.discard()  # a no-op once committed: never the target
    assert target.read_bytes() == b"new"
    with pytest.raises(RuntimeError, match="already committed or discarded"):
        tmp.commit()


def test_temporary_discard_removes_it_and_keeps_the_target(tmp_path: Path) -> None:
    target = tmp_path / "y.mp4"
    target.write_bytes(OLD)
    tmp = outputs.Temporary(target)
    tmp.path.write_bytes(b"half")
    tmp.discard()
    tmp.discard()
    assert target.read_bytes() == OLD and _names(tmp_path) == ["y.mp4"]
    with pytest.raises(RuntimeError, match="already committed or discarded"):
        tmp.commit()
    assert target.read_bytes() == OLD


def test_temporary_as_a_context_manager(tmp_path: Path) -> None:
    target = tmp_path / "a.csv"
    target.write_bytes(OLD)
    with pytest.raises(ValueError, match="mid-block"), outputs.Temporary(target) as tmp:
        tmp.path.write_bytes(b"half")
        raise ValueError("mid-block")
    assert target.read_bytes() == OLD and _names(tmp_path) == ["a.csv"]
    with pytest.raises(outputs.OutputError) as exc, outputs.Temporary(target) as tmp:
        tmp.path.write_bytes(b"half")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    assert str(exc.value) == f"cannot write {target}: No space left on device"
    assert exc.value.errno == errno.ENOSPC and exc.value.path == target
    assert target.read_bytes() == OLD and _names(tmp_path) == ["a.csv"]
    with pytest.raises(KeyboardInterrupt), outputs.Temporary(target) as tmp:
        tmp.path.write_bytes(b"half")
        raise KeyboardInterrupt
    assert target.read_bytes() == OLD and _names(tmp_path) == ["a.csv"]
    with outputs.Temporary(target) as tmp:
        tmp.path.write_bytes(b"whole")
    assert target.read_bytes() == b"whole" and _names(tmp_path) == ["a.csv"]
    with outputs.Temporary(target) as tmp:  # discarded in the block: nothing to commit on exit
        tmp.discard()
    assert target.read_bytes() == b"whole" and _names(tmp_path) == ["a.csv"]


@pytest.mark.parametrize("mask", [0o022, 0o077, 0o002, 0o027], ids=lambda m: f"umask{m:03o}")
def test_temporary_has_the_mode_open_would_create(mask: int, tmp_path: Path) -> None:
    old = os.umask(mask)
    try:
        with open(tmp_path / "by_open", "w"):
            pass
        tmp = outputs.Temporary(tmp_path / "y.gif")
        mode = tmp.path.stat().st_mode & 0o7777
        tmp.commit()
    finally:
        os.umask(old)
    assert mode == (tmp_path / "by_open").stat().st_mode & 0o7777 == 0o666 & ~mask
    assert (tmp_path / "y.gif").stat().st_mode & 0o7777 == mode


def test_a_failing_rename_leaves_the_old_file_and_no_temporary(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    target = tmp_path / "y.gif"
    target.write_bytes(OLD)

    def replace(src: Any, dst: Any) -> None:
        raise OSError(errno.EXDEV, os.strerror(errno.EXDEV))

    monkeypatch.setattr(outputs.os, "replace", replace)
    tmp = outputs.Temporary(target)
    tmp.path.write_bytes(b"new")
    with pytest.raises(outputs.OutputError) as exc:
        tmp.commit()
    assert str(exc.value) == f"cannot write {target}: {os.strerror(errno.EXDEV)}"
    assert not tmp.pending and target.read_bytes() == OLD and _names(tmp_path) == ["y.gif"]
    with pytest.raises(outputs.OutputError, match="Invalid cross-device link"):
        outputs.write_text(target, "new")  # atomic_path is the same primitive
    assert target.read_bytes() == OLD and _names(tmp_path) == ["y.gif"]


def test_a_temporary_of_a_long_multibyte_name_fits(tmp_path: Path) -> None:
    target = tmp_path / ("\u00e9" * 120 + ".gif")  # 244 bytes: a valid name, 64 characters too many
    tmp = outputs.Temporary(target)
    assert len(os.fsencode(tmp.path.name)) <= outputs.NAME_MAX
    assert tmp.path.name.startswith("." + "\u00e9" * 64 + ".")
    tmp.commit()
    assert _names(tmp_path) == [target.name]
    wide = tmp_path / ("\U0001f600" * 60 + ".gif")  # 244 bytes; 64 characters would be 245 bytes
    with outputs.Temporary(wide) as t:
        assert len(os.fsencode(t.path.name)) <= outputs.NAME_MAX
    assert wide.exists()


def test_temporary_in_a_directory_that_is_not_there(tmp_path: Path) -> None:
    with pytest.raises(outputs.OutputError) as exc:
        outputs.Temporary(tmp_path / "nope" / "y.gif")
    assert str(exc.value) == f"cannot write {tmp_path / 'nope' / 'y.gif'}: No such file or directory"


# --- the one pre-flight: check_writable (animate's file) and out_dir (the others' directory) --------
def _read_only(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Creating a file in tmp_path fails as in a read-only directory (root ignores chmod)."""
    real_open = os.open

    def read_only(path: Any, flags: int, *args: Any, **kwargs: Any) -> int:
        if Path(path).parent == tmp_path and flags & os.O_CREAT:
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(path))
        return real_open(path, flags, *args, **kwargs)

    monkeypatch.setattr(outputs.os, "open", read_only)


def test_check_writable(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    assert outputs.check_writable(tmp_path / "x.gif") == tmp_path / "x.gif"
    (tmp_path / "afile").write_text("x")
    (tmp_path / "d.gif").mkdir()
    cases = {
        tmp_path / "afile" / "x.gif": f"{tmp_path / 'afile'} is a file, not a directory",
        tmp_path / "none" / "x.gif": f"the directory {tmp_path / 'none'} does not exist: create it first",
        tmp_path / "d.gif": "it is a directory: expected the name of a file to write",
        tmp_path / ("a" * 300 + ".gif"): "the file name is 304 bytes long: expected at most 255",
    }
    for path, why in cases.items():
        with pytest.raises(outputs.OutputError) as exc:
            outputs.check_writable(path)
        assert str(exc.value).endswith(f": {why}") and str(exc.value).startswith("cannot write ")
        assert len(str(exc.value)) < 300
    assert _names(tmp_path) == ["afile", "d.gif"]
    _read_only(tmp_path, monkeypatch)
    with pytest.raises(outputs.OutputError, match="Permission denied"):
        outputs.check_writable(tmp_path / "x.gif")


def test_out_dir_probes_and_leaves_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    assert outputs.out_dir(str(tmp_path / "new")) == tmp_path / "new"
    assert _names(tmp_path / "new") == []
    _read_only(tmp_path / "new", monkeypatch)
    with pytest.raises(outputs.OutputError) as exc:
        outputs.out_dir(str(tmp_path / "new"))
    assert str(exc.value) == f"cannot write in the directory {tmp_path / 'new'}: Permission denied"


UNWRITABLE_RUNS = {
    "sweep": ["sweep", "--param", "phi", "--values", "0.01:0.02:0.01", *FLAT_CTR],
    "basin": ["basin", "--x", "theta1:-0.4:-0.2:2", "--y", "dtheta1:1:1.2:2"],
    "robustness": ["robustness"],
    "figures": ["figures", "--only", "fig4"],
}


@pytest.mark.parametrize("command", sorted(UNWRITABLE_RUNS))
def test_an_out_that_cannot_be_created_is_exit_1_for_all_four(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "file").write_text("not a directory")
    code = main([*UNWRITABLE_RUNS[command], "--out", str(tmp_path / "file" / "sub")])
    err = capsys.readouterr().err
    assert code == 1
    assert err.strip().splitlines() == [
        f"walker {command}: error: cannot create the directory {tmp_path / 'file' / 'sub'}: Not a directory"
    ]


@pytest.mark.parametrize("command", sorted(UNWRITABLE_RUNS))
def test_an_out_that_cannot_be_written_in_is_exit_1_before_the_run(
    command: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import walker_analysis.limit_cycle as limit_cycle

    def no_run(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("ran before --out was checked")

    monkeypatch.setattr(sweep, "run_sweep", no_run)
    monkeypatch.setattr(limit_cycle, "find_limit_cycle", no_run)  # basin, robustness, figures: lazy imports
    _read_only(tmp_path, monkeypatch)
    code = main([*UNWRITABLE_RUNS[command], "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 1
    assert err.strip().splitlines() == [
        f"walker {command}: error: cannot write in the directory {tmp_path}: Permission denied"
    ]
    assert _names(tmp_path) == []


@pytest.mark.parametrize("command", sorted(UNWRITABLE_RUNS))
def test_an_empty_out_is_a_usage_error(
    command: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    code = main([*UNWRITABLE_RUNS[command], "--out", ""])
    err = capsys.readouterr().err
    assert code == 2
    assert err.strip().splitlines() == [
        f"walker {command}: error: --out '': expected a directory name, e.g. --out results (--out . for here)"
    ]
    assert list(tmp_path.iterdir()) == []


# --- sweep's values ---------------------------------------------------------------------------
def test_values_outside_the_parameters_range_are_refused_up_front(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    code = main(["sweep", "--param", "phi", "--values", "0:1:0.1", "--out", "never", *FLAT_CTR])
    err = capsys.readouterr().err
    assert code == 2
    assert "phi=0.5 is outside the valid range" in err and "(-0.5, 0.5) rad" in err
    assert not Path("never").exists()


def test_a_tiny_step_gives_a_short_count() -> None:
    with pytest.raises(UsageError) as exc:
        sweep.parse_values("0.005:0.02:1e-300")
    message = str(exc.value)
    assert "about 1.5e+298" in message and len(message) < 200
    assert not re.search(r"\d{20}", message)


def test_a_negative_start_is_a_value_not_a_flag() -> None:
    from walker_analysis.cli import build_parser

    args = build_parser("sweep").parse_args(
        ["sweep", "--param", "phi", "--values", "-0.02:0.02:0.01", "--out", "d"]
    )
    assert args.values == "-0.02:0.02:0.01"
    assert sweep.parse_values(args.values) == [-0.02, -0.01, 0.0, 0.01, 0.02]


# --- Ctrl-C and a dying parent ----------------------------------------------------------------
BIG_BASIN = ["basin", "--x", "theta1:-0.5:-0.1:300", "--y", "dtheta1:0.5:1.5:300", "--workers", "2"]


def _start_and_wait_for_progress(out: Path) -> tuple[subprocess.Popen[bytes], list[int]]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "walker_analysis.cli", *BIG_BASIN, "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    assert proc.stderr is not None
    seen = b""
    while not re.search(rb"\rbasin \[[#.]+\] \d+/90000 cells", seen):
        chunk = os.read(proc.stderr.fileno(), 256)
        if not chunk:
            proc.kill()
            raise AssertionError(f"no progress line before exit: {seen[-500:]!r}")
        seen += chunk
    kids = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True, text=True).stdout.split()
    return proc, [int(k) for k in kids]


def _alive(pid: int) -> bool:
    """Running (not gone, not a zombie waiting for its new parent to reap it)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    return "\nState:\tZ" not in status and "\nState:\tX" not in status


def _wait_dead(pids: list[int], timeout: float) -> list[int]:
    import time

    end = time.monotonic() + timeout
    while time.monotonic() < end and any(_alive(p) for p in pids):
        time.sleep(0.05)
    return [p for p in pids if _alive(p)]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_ctrl_c_stops_basin_and_its_workers_and_writes_nothing(tmp_path: Path) -> None:
    (tmp_path / "basin.csv").write_bytes(OLD)
    proc, kids = _start_and_wait_for_progress(tmp_path)
    assert kids, "expected worker processes"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130
    lines = err.decode().strip().split("\n")
    assert re.fullmatch(r"walker basin: interrupted: \d+ of 90000 cells done, nothing written", lines[-1])
    assert "Traceback" not in err.decode()
    assert _wait_dead(kids, 10.0) == []
    _only_old(tmp_path, "basin.csv", OLD)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG, /proc")
def test_workers_die_with_a_killed_parent(tmp_path: Path) -> None:
    proc, kids = _start_and_wait_for_progress(tmp_path)
    assert kids, "expected worker processes"
    proc.kill()
    proc.communicate(timeout=30)
    assert _wait_dead(kids, 10.0) == []


# 1000 values: 63 chunks of limit cycles on 2 workers, far longer than the wait for the first
BIG_SWEEP = ["sweep", "--param", "phi", "--values", "0.0002:0.2:0.0002", "--workers", "2", *FLAT_CTR]


@contextlib.contextmanager
def _session(argv: list[str]) -> Iterator[subprocess.Popen[bytes]]:
    """`walker ARGV` in a session of its own; whatever of it is left at the end (a test that
    failed, a worker that outlived it) is killed with its process group."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "walker_analysis.cli", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    try:
        yield proc
    finally:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(proc.pid, signal.SIGKILL)
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def _wait_for(condition: Any, proc: subprocess.Popen[bytes], what: str, timeout: float = 120.0) -> None:
    """Poll ``condition()`` until true; fail if the process ends first or after ``timeout`` s."""
    import time

    end = time.monotonic() + timeout
    while not condition():
        if proc.poll() is not None or time.monotonic() > end:
            proc.kill()
            _out, err = proc.communicate()
            raise AssertionError(f"{what} never happened (exit {proc.returncode}): {err[-800:]!r}")
        time.sleep(0.02)


def _children(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout
    return [int(k) for k in out.split()]


def _cpu_seconds(pid: int) -> float:
    """utime + stime of a process [s]; 0 if it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime + stime


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_ctrl_c_stops_sweep_and_its_workers_and_writes_nothing(tmp_path: Path) -> None:
    (tmp_path / "sweep_phi.csv").write_bytes(OLD)
    with _session([*BIG_SWEEP, "--out", str(tmp_path)]) as proc:
        assert proc.stderr is not None
        seen = b""
        while not re.search(rb"\rsweep \[[#.]+\] \d+/1000 ", seen):  # a chunk done: mid-run
            chunk = os.read(proc.stderr.fileno(), 256)
            assert chunk, f"no progress line before exit: {seen[-500:]!r}"
            seen += chunk
        kids = _children(proc.pid)
        assert len(kids) == 2, kids  # the two local workers
        proc.send_signal(signal.SIGINT)
        out, rest = proc.communicate(timeout=60)
    err = (seen + rest).decode()
    assert proc.returncode == 130, err[-800:]
    assert "Traceback" not in err and out == b""
    match = re.fullmatch(
        r"walker sweep: interrupted: (\d+) of 1000 points done, nothing written", err.strip().split("\n")[-1]
    )
    assert match and 0 < int(match.group(1)) < 1000, err[-300:]
    assert _wait_dead(kids, 30.0) == []
    _only_old(tmp_path, "sweep_phi.csv", OLD)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_ctrl_c_stops_robustness_with_one_line(tmp_path: Path) -> None:
    # --after 1000 and --out: about 3 s of CPU for the indicators, 10 s more for the figures' curve
    with _session(["robustness", "--after", "1000", "--out", str(tmp_path)]) as proc:
        _wait_for(lambda: _cpu_seconds(proc.pid) >= 1.5, proc, "1.5 s of CPU")  # past the imports, the gait
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err[-800:]
    assert out == b"" and "Traceback" not in err.decode()
    lines = err.decode().strip().split("\n")
    match = re.fullmatch(
        r"walker robustness: interrupted: (\d) of 8 measures done, nothing written", lines[-1]
    )
    assert match and len(lines) == 1 and int(match.group(1)) < 8, err
    assert list(tmp_path.iterdir()) == []  # the figures are drawn only once their curve is known


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_ctrl_c_stops_figures_with_one_line_naming_what_was_written(tmp_path: Path) -> None:
    first = tmp_path / "fig3_virtual_gravity_ctr.png"
    with _session(["figures", "--out", str(tmp_path)]) as proc:
        _wait_for(first.exists, proc, "the first figure")  # six more to go, each a gait and a plot
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err[-800:]
    assert "Traceback" not in err.decode()
    lines = err.decode().strip().split("\n")
    match = re.fullmatch(r"walker figures: interrupted: (\d) of 7 figures done, wrote (.+)", lines[-1])
    assert match and len(lines) == 1, err
    listed = match.group(2).split(", ")
    assert int(match.group(1)) == len(listed) < 7 and str(first) in listed
    assert out.decode().split() == listed  # the paths printed as they were written
    on_disk = sorted(str(p) for p in tmp_path.iterdir())
    assert set(listed) <= set(on_disk) and all(p.endswith(".png") for p in on_disk), on_disk  # no temporary
    for p in listed:
        assert Path(p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_ctrl_c_ends_sweep_workers_in_the_middle_of_long_chunks(tmp_path: Path) -> None:
    # two chunks of 1000 gaits with their robustness columns, minutes each: only ending the
    # workers (not waiting for them) frees them within the wait below
    long_map = [
        *("sweep", "--param", "phi", "--values", "0.005:0.01499:0.00001", "--param2", "radius"),
        *("--values2", "0.4:0.5:0.1", "--metrics", "robustness", "--workers", "2", "--no-progress"),
    ]
    with _session([*long_map, "--out", str(tmp_path)]) as proc:
        # mid-run: both workers computing their chunk (0.3 s of CPU each, not just started)
        def busy() -> bool:
            kids = _children(proc.pid)
            return len(kids) == 2 and all(_cpu_seconds(k) >= 0.3 for k in kids)

        _wait_for(busy, proc, "2 busy workers")
        workers = _children(proc.pid)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
        assert proc.returncode == 130, err[-800:]
        assert out == b"" and err.decode().strip().split("\n") == [
            "walker sweep: interrupted: 0 of 2000 points done, nothing written"
        ]
        assert _wait_dead(workers, 30.0) == []
    assert list(tmp_path.iterdir()) == []
