"""Bad input at every `walker` subcommand: one line naming what was wrong, the right exit code,
no traceback, and nothing started (each case fails before a node or a worker would run)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest


def walker(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "walker_analysis.cli", *args], capture_output=True, text=True, timeout=60
    )


@pytest.mark.parametrize(
    ("args", "code", "needle"),
    [
        (["bringup", "--rate", "-5"], 2, "--rate"),
        (["bringup", "--rate", "nan"], 2, "--rate"),
        (["bringup", "--duration", "nan"], 2, "--duration"),
        (["bringup", "--phi", "inf"], 2, "phi"),
        (["bringup", "--controller", "ctr", "--feet", "semicircular"], 2, "ankle"),
        (["analyze", "/nonexistent/bag"], 1, "no such bag"),
        (["analyze", "BAG", "--phi", "nan"], 2, "--phi"),
        (["sweep", "--param", "mu", "--values", "1:2:0", "--out", "OUT"], 2, "STEP"),
        (["sweep", "--param", "mu", "--values", "1:nan:0.1", "--out", "OUT"], 2, "finite"),
        (["sweep", "--param", "theta", "--values", "1:2:0.5", "--out", "OUT"], 2, "--param"),
        (["figures", "--out", "OUT", "--only", "fig99"], 2, "--only"),
        (["bag", "info", "GARBAGE"], 1, "not an MCAP file"),
        (["bag", "recover", "/nonexistent/bag"], 1, "/nonexistent/bag"),
        (["run", "no_such_node"], 2, "no_such_node"),
        (["bringup", "--foxglove-port", "9000"], 2, "--foxglove-port needs --foxglove"),
        (["bringup", "--foxglove", "--foxglove-port", "70000"], 2, "--foxglove-port 70000"),
        (["bringup", "--foxglove", "--foxglove-port", "x"], 2, "--foxglove-port"),
        (["animate", "--out", "OUT/x.webm"], 2, "unknown suffix '.webm'"),
        (["animate", "/nonexistent/bag", "--out", "x.gif"], 2, "no such bag"),
    ],
)
def test_bad_input_is_one_clear_line(args: list[str], code: int, needle: str, tmp_path: Path) -> None:
    garbage = tmp_path / "garbage.mcap"
    garbage.write_text("not a bag\n")
    args = [
        {"BAG": str(garbage), "GARBAGE": str(garbage), "OUT": str(tmp_path / "out")}.get(a, a) for a in args
    ]
    res = walker(*args)
    assert res.returncode == code, (res.returncode, res.stdout, res.stderr)
    assert "Traceback" not in res.stderr
    assert needle in res.stderr.strip().splitlines()[-1]
    assert not (tmp_path / "out").exists()  # nothing written for a rejected command
