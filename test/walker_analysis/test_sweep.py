"""`walker sweep`: continuation along a parameter, CSV rows (unconverged ones with a reason), PNG."""

from __future__ import annotations

import argparse
import csv
import io
import math
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path
from typing import Any

import pytest

from walker_analysis import sweep
from walker_analysis.model_args import UsageError


def _sweep(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        code = sweep.main(list(argv))
    return code, out.getvalue(), err.getvalue()


def test_mu_sweep_in_parallel_with_an_unconverged_point(tmp_path: Path) -> None:
    code, _out, err = _sweep(
        "--param",
        "mu",
        "--values",
        "8.5:9.5:0.5",
        "--feet",
        "flat",
        "--phi",
        "0.01",
        "--out",
        str(tmp_path),
        "--jobs",
        "2",
    )
    assert code == 0, err
    assert "sweep [" in err and "3/3" in err  # the progress bar
    rows = list(csv.DictReader((tmp_path / "sweep_mu.csv").read_text().splitlines()))
    assert [float(r["value"]) for r in rows] == [8.5, 9.0, 9.5]
    assert [r["converged"] for r in rows] == ["True", "True", "False"]
    assert rows[2]["reason"] and "grid:" in rows[2]["reason"]  # why, for each attempt
    assert rows[2]["speed"] == ""
    speeds = [float(r["speed"]) for r in rows[:2]]
    assert speeds[1] > speeds[0] > 0.4  # larger mu walks faster (phi = 0.01)
    assert all(float(r["max_multiplier"]) < 1.0 for r in rows[:2])
    assert rows[1]["start"] == "continued"  # from the previous value's fixed point
    assert (tmp_path / "sweep_mu.png").stat().st_size > 10_000


def test_phi_sweep_uvpdw_specific_resistance_is_tan_phi(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    titles: list[str] = []
    real_plot = sweep.plot

    def plot(rows: Any, param: str, path: Path, title: str) -> None:
        titles.append(title)
        real_plot(rows, param, path, title)

    monkeypatch.setattr(sweep, "plot", plot)
    code, _, err = _sweep(
        "--param",
        "phi",
        "--values",
        "0.01:0.02:0.005",
        "--out",
        str(tmp_path),
        "--jobs",
        "1",
        "--no-progress",
    )
    assert code == 0, err
    assert err == ""
    rows = list(csv.DictReader((tmp_path / "sweep_phi.csv").read_text().splitlines()))
    assert len(rows) == 3
    for r in rows:
        assert float(r["specific_resistance"]) == pytest.approx(math.tan(float(r["value"])), rel=1e-4)
    assert [r["start"] for r in rows] == ["grid", "continued", "continued"]
    assert titles == ["uvpdw on semicircular feet: limit cycles vs phi"]  # no empty ", :" field


@pytest.mark.parametrize(
    ("param", "ctrl", "feet", "expected"),
    [
        ("phi", "uvpdw", "semicircular", "uvpdw on semicircular feet: limit cycles vs phi"),
        ("phi", "ctr", "flat", "ctr on flat feet, mu=8: limit cycles vs phi"),
        ("mu", "ctr", "flat", "ctr on flat feet, phi=0.02: limit cycles vs mu"),
        ("radius", "uvpdw", "virtual_flat", "uvpdw on virtual_flat feet, phi=0.02: limit cycles vs radius"),
    ],
)
def test_sweep_title_names_only_the_fixed_gains(param: str, ctrl: str, feet: str, expected: str) -> None:
    args = argparse.Namespace(param=param, feet=feet, phi=0.02, mu=8.0)
    assert sweep.sweep_title(args, ctrl) == expected


@pytest.mark.parametrize(
    ("values", "needle"),
    [
        ("1:2:0", "STEP must not be 0"),
        ("3:2:0.5", "STEP 0.5 goes away from STOP 2 (START 3); flip its sign: --values 3:2:-0.5"),
        ("-0.1:-0.3:+0.05", "flip its sign: --values -0.1:-0.3:-0.05"),
        ("nan:2:0.5", "finite"),
        ("0:2000:1", "at most 1000"),
        ("1:2", "START:STOP:STEP"),
        ("a:2:1", "numbers"),
    ],
)
def test_bad_values_one_line_exit_2(values: str, needle: str, tmp_path: Path) -> None:
    code, _out, err = _sweep("--param", "phi", "--values", values, "--out", str(tmp_path / "x"))
    assert code == 2
    assert needle in err and err.count("\n") == 1 and err.startswith("walker sweep: error:")
    assert not (tmp_path / "x").exists()


def test_bad_second_values_name_their_own_flag(tmp_path: Path) -> None:
    argv = ("--param", "phi", "--values", "0.01:0.02:0.01", "--param2", "radius", "--values2", "0.5:0.2:0.1")
    code, _, err = _sweep(*argv, "--out", str(tmp_path / "x"))
    assert code == 2 and err.count("\n") == 1, err
    assert err.startswith("walker sweep: error: --values2 '0.5:0.2:0.1': STEP 0.1 goes away from STOP 0.2")
    assert err.rstrip().endswith("flip its sign: --values2 0.5:0.2:-0.1") and not (tmp_path / "x").exists()


def test_bad_combinations(tmp_path: Path) -> None:
    code, _, err = _sweep("--param", "mu", "--values", "1:2:1", "--out", str(tmp_path))  # uvpdw: no mu
    assert code == 2 and "needs --controller ctr" in err and err.count("\n") == 1
    code, _, err = _sweep(
        "--param", "radius", "--values", "0.1:0.2:0.1", "--feet", "flat", "--out", str(tmp_path)
    )
    assert code == 2 and "semicircular" in err
    with pytest.raises(UsageError):
        sweep.parse_values("1:2:inf")


def test_parse_values_and_chunks() -> None:
    assert sweep.parse_values("0.1:0.3:0.1") == pytest.approx([0.1, 0.2, 0.3])
    assert sweep.parse_values("3:1:-1") == [3.0, 2.0, 1.0]
    assert sweep.parse_values("1:1:0.5") == [1.0]
    chunks = sweep.split_chunks([float(i) for i in range(7)], 2)
    assert [[i for i, _ in c] for c in chunks] == [[0, 1, 2, 3], [4, 5, 6]]  # contiguous
    assert len(sweep.split_chunks([1.0], 4)) == 1
