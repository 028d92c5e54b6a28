"""`walker simulate` with disturbances: --push, --step-down, --terrain-sigma/--terrain-seed.

Run in-process through walker_analysis.cli.main (the same parser and error path as the command).
"""

from __future__ import annotations

import json

import pytest

from walker_analysis.cli import main

START = ["--initial", "-0.3001310130093143", "0.3001310130093143", "1.1185826004828414", "0.8408012079056443"]


def run(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


def rows(text: str) -> list[dict[str, object]]:
    return [json.loads(line) for line in text.splitlines()]


def test_simulate_records_show_where_disturbances_acted(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "simulate", "--steps", "6", *START, "--json")
    assert code == 0
    plain = rows(out)
    code, out, _ = run(
        capsys, "simulate", "--steps", "6", *START, "--json", "--push", "1:2.5,-0.5", "--step-down", "3:0.01"
    )
    assert code == 0
    got = rows(out)
    assert [r["disturbance"] for r in got] == ["", "push +2.5,-0.5 N s", "", "step down 0.01 m", "", ""]
    assert got[1]["push_px"] == 2.5 and got[1]["push_pz"] == -0.5
    assert isinstance(got[1]["push_energy"], float) and got[1]["push_energy"] > 0.0
    assert got[0] == plain[0]  # before the push nothing changed
    assert got[1]["period"] != plain[1]["period"]
    assert [r["z_offset"] for r in got] == pytest.approx([0.0, 0.0, 0.0, 0.0, -0.01, -0.01], abs=1e-15)
    assert all(r["push_px"] is None for i, r in enumerate(got) if i != 1)


def test_simulate_random_terrain_is_reproducible(capsys: pytest.CaptureFixture[str]) -> None:
    args = ["simulate", "--steps", "5", *START, "--json", "--terrain-sigma", "0.002", "--terrain-seed", "11"]
    _, a, _ = run(capsys, *args)
    _, b, _ = run(capsys, *args)
    _, c, _ = run(capsys, *args[:-1], "12")
    assert a == b and a != c
    steps = [r["ground_step"] for r in rows(a)]
    assert all(isinstance(h, float) and h != 0.0 and abs(h) < 0.01 for h in steps)
    # an explicit --step-down replaces the random step at its heel strike
    _, d, _ = run(capsys, *args, "--step-down", "2:0.004")
    assert [r["ground_step"] for r in rows(d)][:3] == [*steps[:2], 0.004]


def test_simulate_text_marks_disturbed_steps(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "simulate", "--steps", "3", *START, "--push", "0:-1")
    assert code == 0
    lines = out.splitlines()
    assert lines[0].endswith("disturbance")
    assert lines[1].endswith("push -1,+0 N s") and not lines[2].endswith("s")


def test_simulate_a_large_push_fails(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "simulate", "--steps", "4", *START, "--json", "--push", "1:-60")
    assert code == 1
    assert len(rows(out)) == 1 and "failed in step 1" in err


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--push=-1:3"], "--push STEP=-1 is in the past: expected a step index in [0, 5]"),
        (["--push", "6:3"], "--push STEP=6 is never reached: expected a step index in [0, 5]"),
        (["--push", "x:3"], "--push STEP='x' is not an integer"),
        (
            ["--push", "2:nan"],
            "--push PX='nan' is not finite: expected a finite impulse with |P| <= 1000 N s",
        ),
        (["--push", "2:1,inf"], "--push PZ='inf' is not finite"),
        (["--push", "2:1e9"], "|P| = 1e+09 N s is too large: expected a finite impulse with |P| <= 1000 N s"),
        (["--push", "2"], "--push '2': expected STEP:PX[,PZ]"),
        (["--push", "2:"], "--push '2:': expected STEP:PX[,PZ]"),
        (["--push", "2:1,2,3"], "expected STEP:PX[,PZ]"),
        (["--push", "2:1", "--push", "2:3"], "step 2 already has a push"),
        (["--step-down", "3:0.6"], "H=0.6 m is too large: expected a finite height with |H| < 0.5 m"),
        (["--step-down", "3:-inf"], "--step-down H='-inf' is not finite"),
        (["--step-down=-2:0.01"], "--step-down STEP=-2 is in the past"),
        (["--step-down", "3"], "--step-down '3': expected STEP:H"),
        (["--step-down", "1:0.01", "--step-down", "1:0.02"], "step 1 is given twice"),
        (
            ["--terrain-sigma", "nan"],
            "--terrain-sigma M='nan' is not finite: expected a finite number in [0, 0.166667)",
        ),
        (["--terrain-sigma", "0.5"], "expected a finite number in [0, 0.166667) m"),
        (["--terrain-sigma", "-0.1"], "expected a finite number in [0, 0.166667) m"),
        (["--terrain-seed", "3"], "--terrain-seed needs --terrain-sigma"),
        (
            ["--terrain-sigma", "0.01", "--terrain-seed", "-3"],
            "--terrain-seed -3: expected an integer in [0, 2**63)",
        ),
        (["--terrain-sigma", "0.01", "--terrain-seed", "x"], "--terrain-seed 'x': expected an integer"),
    ],
)
def test_simulate_bad_disturbance_flags(
    capsys: pytest.CaptureFixture[str], args: list[str], needle: str
) -> None:
    code, out, err = run(capsys, "simulate", "--steps", "6", *START, *args)
    assert code == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], err
    assert lines[0].startswith("walker simulate: error: ")
