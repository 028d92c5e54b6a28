"""Outputs of sweep, basin, figures and robustness: written whole or not at all, one line and
exit 1 when they cannot be, exit 2 for an empty --out, Ctrl-C ends the run and its workers."""

from __future__ import annotations

import errno
import os
import re
import signal
import subprocess
import sys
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
