"""`walker animate` never loses or corrupts an existing output: it writes a temporary beside the
target and moves it on only when complete (a full disk, a failing writer or Ctrl-C leave the old
file byte for byte and no temporary); bad flags are rejected at once, before anything is simulated
or read, in one line with exit 2 (frame and duration limits, --swap-at, --namespace naming what the
bag has), an --out that cannot be written with exit 1. The temporary is walker_analysis.outputs'
(``.<name>.<random>.tmp``), as every other command's."""

from __future__ import annotations

import errno
import os
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from animate_bags import run_animate, write_track_bag

from walker_analysis import outputs
from walker_analysis.animate import cli as animate_cli
from walker_analysis.animate import sources, writers
from walker_analysis.animate.sources import simulate_track
from walker_analysis.animate.track import Track
from walker_control.laws import make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters

SHORT = ["--duration", "0.6", "--fps", "10", "--width", "640", "--no-progress"]  # 6 frames


_animate = run_animate


def _one_line(err: str, *needles: str) -> str:
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    for needle in needles:
        assert needle in lines[0], err
    return lines[0]


def _leftovers(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir() if p.name.endswith(".tmp"))


@pytest.fixture(scope="module")
def old_files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    """A good GIF and MP4 of a short offline run: what a re-render must not harm."""
    d = tmp_path_factory.mktemp("old")
    blobs = {}
    for suffix in (".gif", ".mp4"):
        out = d / f"y{suffix}"
        code, _, err = _animate("--out", str(out), *SHORT)
        assert code == 0, err
        blobs[suffix] = out.read_bytes()
    return blobs


def _existing(tmp_path: Path, old_files: dict[str, bytes], suffix: str) -> Path:
    out = tmp_path / f"y{suffix}"
    out.write_bytes(old_files[suffix])
    return out


# --- 1: the old output survives a failure or an interrupt -----------------------------------------
@pytest.mark.parametrize(
    "error",
    [OSError(errno.ENOSPC, os.strerror(errno.ENOSPC)), KeyboardInterrupt()],
    ids=["ENOSPC", "SIGINT"],
)
def test_gif_save_failing_midway_keeps_the_old_gif(
    error: BaseException, tmp_path: Path, old_files: dict[str, bytes], monkeypatch: pytest.MonkeyPatch
) -> None:
    out = _existing(tmp_path, old_files, ".gif")
    original = writers.GifWriter._images

    def images(self: writers.GifWriter) -> Iterator[Any]:  # Pillow has written some frames by then
        for i, im in enumerate(original(self)):
            if i == 2:
                raise error
            yield im

    monkeypatch.setattr(writers.GifWriter, "_images", images)
    code, stdout, err = _animate("--out", str(out), *SHORT)
    if isinstance(error, KeyboardInterrupt):
        assert code == 130
        _one_line(err, "interrupted", str(out), "old file is kept")
    else:
        assert code == 1
        _one_line(err, "walker animate:", "No space left on device")
    assert stdout == ""
    assert out.read_bytes() == old_files[".gif"]
    assert _leftovers(tmp_path) == []


@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_interrupt_while_rendering_keeps_the_old_file(
    suffix: str, tmp_path: Path, old_files: dict[str, bytes], monkeypatch: pytest.MonkeyPatch
) -> None:
    out = _existing(tmp_path, old_files, suffix)
    cls = writers.GifWriter if suffix == ".gif" else writers.Mp4Writer
    original = cls.write

    def write(self: writers.FrameWriter, rgba: memoryview | bytes) -> None:
        if self.frames == 3:
            raise KeyboardInterrupt
        original(self, rgba)  # type: ignore[arg-type]

    monkeypatch.setattr(cls, "write", write)
    code, stdout, err = _animate("--out", str(out), *SHORT)
    assert code == 130 and stdout == ""
    _one_line(err, "walker animate: interrupted", "old file is kept")
    assert out.read_bytes() == old_files[suffix]
    assert _leftovers(tmp_path) == []


def test_a_new_output_replaces_the_old_one_whole(
    tmp_path: Path, old_files: dict[str, bytes], monkeypatch: pytest.MonkeyPatch
) -> None:
    out = _existing(tmp_path, old_files, ".gif")
    seen: list[Path] = []
    original = writers.GifWriter.close

    def close(self: writers.GifWriter, failed: bool = False) -> None:
        seen.append(self.temporary.path)
        assert self.temporary.path.exists()  # the frames' file, made before the first frame
        assert out.read_bytes() == old_files[".gif"]  # untouched until the new one is complete
        original(self, failed)

    monkeypatch.setattr(writers.GifWriter, "close", close)
    code, _, err = _animate("--out", str(out), *SHORT, "--fps", "5")
    assert code == 0, err
    assert seen and seen[0].parent == tmp_path and re.fullmatch(r"\.y\.gif\.\w{8}\.tmp", seen[0].name)
    assert out.read_bytes() != old_files[".gif"] and out.read_bytes()[:6] == b"GIF89a"
    assert _leftovers(tmp_path) == []


def test_replace_refused_keeps_the_old_file(
    tmp_path: Path, old_files: dict[str, bytes], monkeypatch: pytest.MonkeyPatch
) -> None:
    out = _existing(tmp_path, old_files, ".mp4")

    def replace(src: Any, dst: Any) -> None:
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES))

    monkeypatch.setattr(outputs.os, "replace", replace)
    code, _, err = _animate("--out", str(out), *SHORT)
    assert code == 1
    _one_line(err, str(out), "Permission denied")
    assert out.read_bytes() == old_files[".mp4"]
    assert _leftovers(tmp_path) == []


def test_an_unfinished_mp4_is_not_taken_for_a_whole_one(tmp_path: Path, old_files: dict[str, bytes]) -> None:
    whole = tmp_path / "whole.mp4"
    whole.write_bytes(old_files[".mp4"])
    assert writers._mp4_incomplete(whole) == ""
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(old_files[".mp4"][: len(old_files[".mp4"]) * 2 // 3])
    assert "cut short" in writers._mp4_incomplete(cut)
    empty = tmp_path / "empty.mp4"
    empty.write_bytes(b"")
    assert "no moov or mdat" in writers._mp4_incomplete(empty)


# --- 2: frame and duration limits before anything is simulated ------------------------------------
@pytest.mark.parametrize(
    ("flags", "needle"),
    [
        (["--speed", "1e-6"], "expected at most 20000"),
        (["--speed", "1e-308"], "expected at most 20000"),
        (["--speed", "1e-3"], "expected at most 20000"),
        (["--fps", "50", "--duration", "500"], "25000 frames"),
        (["--duration", "1e5"], "at most 600 s"),
        (["--duration", "1e9"], "at most 600 s"),
        (["--duration", "1e308"], "at most 600 s"),
        (["--duration", "1e308", "--speed", "1e300"], "at most 600 s"),
    ],
)
def test_limits_are_checked_from_the_flags(
    flags: list[str], needle: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def no_run(*args: Any, **kwargs: Any) -> Track:
        raise AssertionError("simulated before the flags were checked")

    monkeypatch.setattr(sources, "simulate_track", no_run)
    code, out, err = _animate("--out", str(tmp_path / "x.gif"), *flags)
    assert code == 2 and out == ""
    _one_line(err, "walker animate: error:", needle)
    assert list(tmp_path.iterdir()) == []


def test_frame_count_guards_overflow() -> None:
    with pytest.raises(animate_cli.UsageError, match="too many frames"):
        animate_cli.frame_times(0.0, 1e300, 1e-300, 25.0)
    assert animate_cli.frame_count(0.0, 10.0, 1.0, 25.0) == 250


# --- 3: an --out that cannot be written: exit 1 (the job cannot be done), as the other commands --
def test_out_under_a_regular_file(tmp_path: Path) -> None:
    (tmp_path / "afile").write_text("x")
    code, _, err = _animate("--out", str(tmp_path / "afile" / "x.gif"), *SHORT)
    assert code == 1
    _one_line(err, "walker animate: error: cannot write", "afile is a file, not a directory")
    assert "does not exist" not in err


def test_out_name_too_long(tmp_path: Path) -> None:
    code, _, err = _animate("--out", str(tmp_path / ("a" * 5000 + ".gif")), *SHORT)
    assert code == 1
    line = _one_line(
        err, "walker animate: error: cannot write", "the file name is 5004 bytes long", "at most 255"
    )
    assert len(line) < 300
    assert list(tmp_path.iterdir()) == []


def test_out_is_a_directory(tmp_path: Path) -> None:
    (tmp_path / "d.gif").mkdir()
    code, _, err = _animate("--out", str(tmp_path / "d.gif"), *SHORT)
    assert code == 1
    _one_line(err, "walker animate: error: cannot write", "it is a directory")


def test_out_in_a_read_only_directory(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    real_open = os.open

    def read_only(path: Any, flags: int, *args: Any, **kwargs: Any) -> int:
        if Path(path).parent == tmp_path and flags & os.O_CREAT:
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(path))
        return real_open(path, flags, *args, **kwargs)

    def no_run(*args: Any, **kwargs: Any) -> Track:
        raise AssertionError("simulated before --out was checked")

    monkeypatch.setattr(outputs.os, "open", read_only)
    monkeypatch.setattr(sources, "simulate_track", no_run)
    code, _, err = _animate("--out", str(tmp_path / "x.gif"), *SHORT)
    assert code == 1
    _one_line(err, "walker animate: error: cannot write", "Permission denied")


def test_gif_save_refused_leaves_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from PIL import Image

    def save(self: Any, fp: Any, *args: Any, **kwargs: Any) -> None:
        Path(fp).write_bytes(b"GIF89a")  # what Pillow left before failing
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES))

    monkeypatch.setattr(Image.Image, "save", save)
    code, _, err = _animate("--out", str(tmp_path / "x.gif"), *SHORT)
    assert code == 1
    _one_line(err, "cannot write the GIF", "Permission denied")
    assert list(tmp_path.iterdir()) == []


# --- 4: --swap-at within the run -----------------------------------------------------------------
@pytest.mark.parametrize("at", ["-1", "50", "0.6"])
def test_swap_at_outside_the_run(at: str, tmp_path: Path) -> None:
    code, _, err = _animate("--out", str(tmp_path / "x.gif"), *SHORT, "--swap-at", at, "--swap-phi", "0.02")
    assert code == 2
    _one_line(err, f"--swap-at {at}", "[0, 0.6) s")
    assert list(tmp_path.iterdir()) == []


# --- 5: --namespace names what the bag has --------------------------------------------------------
@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    model = WalkerModel(WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5))
    law = make_law("uvpdw", model, phi=0.01).torque_flagged
    tr = simulate_track(model, law, "a", 0.6, rate=250.0)
    return write_track_bag(tr, tmp_path_factory.mktemp("bag") / "run")


def test_unknown_namespace_names_it_and_the_bags(bag: Path, tmp_path: Path) -> None:
    code, _, err = _animate(str(bag), "--out", str(tmp_path / "x.gif"), "--namespace", "/nope")
    assert code == 2
    _one_line(err, "--namespace /nope", "/nope/joint_states", "in /walker", "/walker/joint_states")
    code, _, err = _animate(
        str(bag), "--out", str(tmp_path / "x.gif"), "--namespace", "walker", "--no-progress"
    )
    assert code == 0, err
