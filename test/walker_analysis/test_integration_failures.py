"""Every `walker` command that integrates turns a failed integration (parameters that make the
dynamics too stiff or singular) into one line on stderr and exit 1, never a traceback; the
commands of many cells (basin, sweep, robustness) record it as that cell's outcome and go on."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from walker_analysis.cli import main

LIGHT_LEG = ("--controller", "uvpdw", "--mass-leg", "1e-3", "--torque-limit", "1e6")
SHORT_B = ("--controller", "uvpdw", "--b", "1e-3", "--radius", "0")


def _one_line(err: str, command: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(
        f"walker {command}: error: the integration failed: step size underflow at t = "
    )
    return lines[0]


def test_simulate_of_a_light_leg_at_a_huge_torque_limit_is_one_line(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code = main(["simulate", "--steps", "5", *LIGHT_LEG])
    out, err = capsys.readouterr()
    assert code == 1 and out == ""
    line = _one_line(err, "simulate")
    assert "in a trial step of the limit-cycle search from theta1 -0.14 rad" in line
    assert "the torque limit 1e+06 N m can accelerate the legs by 4e+09 rad/s^2" in line
    assert "try --torque-limit 0.25 N m or less or a heavier --mass-leg" in line


def test_gait_of_point_feet_and_a_short_b_is_one_line_saying_why() -> None:
    # as a user runs it: a process whose stderr holds no traceback
    proc = subprocess.run(
        [sys.executable, "-m", "walker_analysis.cli", "gait", *SHORT_B], capture_output=True, text=True
    )
    assert proc.returncode == 1 and proc.stdout == "", proc.stderr
    line = _one_line(proc.stderr, "gait")
    assert "Traceback" not in proc.stderr
    assert "the walker came to rest before midstance" in line and "--b 0.001 m puts the leg mass" in line
    assert "a larger --b (Table I: 0.5 m)" in line


@pytest.mark.parametrize("command", ["robustness", "basin"])
def test_the_gait_search_of_the_many_cell_commands_fails_as_one_line(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    extra = (
        ["--x", "dtheta1:1:1.2:2", "--y", "dtheta2:0.5:1:2", "--workers", "1"] if command == "basin" else []
    )
    code = main([command, *SHORT_B, *extra, "--out", str(tmp_path)])
    assert code == 1
    _one_line(capsys.readouterr().err, command)
    assert list(tmp_path.iterdir()) == []


def test_basin_records_the_failing_cells_and_maps_the_rest(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from walker_analysis import basin
    from walker_analysis.model_args import add_model_arguments, model_and_law

    # the default gait at a 1e6 N m torque limit: the cells where theta_H' reaches 0 underflow
    flags = ["--torque-limit", "1e6"]
    argv = ["basin", *flags, "--x", "dtheta1:0.2:2:3", "--y", "dtheta2:0.2:2:3", "--steps", "20"]
    code = main([*argv, "--workers", "1", "--no-progress", "--json", "--out", str(tmp_path)])
    out, err = capsys.readouterr()
    assert code == 0, err
    summary = json.loads(out)
    with open(tmp_path / "basin.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    errors = [r for r in rows if r["outcome"] == "error"]
    assert summary["error"] == len(errors) and 0 < len(errors) < len(rows) == 9
    assert summary["converged"] > 0  # the fixed point's neighbourhood is mapped all the same
    for r in errors:
        assert r["reason"].startswith(f"step size underflow in step {int(r['steps']) + 1} (there theta1 ")
        assert "try --torque-limit 1.1e+03 N m or less" in r["reason"]
    # the same outcome cell by cell as the Python path (walk_cell)
    p = __import__("argparse").ArgumentParser()
    add_model_arguments(p)
    model, law = model_and_law(p.parse_args(flags))
    fp = summary["fixed_point"]
    fixed = (fp["theta1"], fp["dtheta1"], fp["dtheta2"])
    for r in rows:
        z = (float(r["theta1"]), float(r["dtheta1"]), float(r["dtheta2"]))
        assert basin.walk_cell(model, law.torque_flagged, z, fixed, 20, 1e-3) == (
            r["outcome"],
            int(r["steps"]),
            r["reason"],
        )
    assert (tmp_path / "basin.png").stat().st_size > 10_000


def test_sweep_records_the_failing_values_and_goes_on(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # short b on feet of R = 0 and 0.1 underflows in the gait search; from R = 0.2 the walker
    # rolls over instead (no gait, an ordinary reason): every value gets its own row
    code = main(
        [
            *("sweep", "--param", "radius", "--values", "0:0.2:0.1", "--b", "1e-3", "--controller", "uvpdw"),
            *("--workers", "1", "--no-progress", "--out", str(tmp_path)),
        ]
    )
    out, err = capsys.readouterr()
    assert code == 1 and err == "" and out.startswith("0/3 limit cycles found; wrote ")
    with open(tmp_path / "sweep_radius.csv", newline="") as f:
        rows = {float(r["value"]): r["reason"] for r in csv.DictReader(f)}
    assert sorted(rows) == [0.0, 0.1, 0.2]
    for r in (0.0, 0.1):
        assert rows[r].startswith("grid: the integration failed: step size underflow at t = "), rows[r]
        assert "--b 0.001 m puts the leg mass next to the hip" in rows[r]
    assert rows[0.2].startswith("grid: no gait: every trial walk") and "integration" not in rows[0.2]


def test_robustness_counts_an_underflowing_trial_as_not_survived(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["robustness", "--torque-limit", "1e6", "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    result = json.loads(out)
    back = result["boundaries"]["max_push_backward"]
    assert back["reason"].startswith("the integration failed: step size underflow at t = ")
    assert " in step 0 (there " in back["reason"]  # numbered as its falls are: the pushed step is 0
    assert 0 < result["max_push_backward"] == back["survived"] < back["fell"]
    assert result["max_push_forward"] > 0 and result["recovery_steps"] is not None


def test_sweep_with_robustness_metrics_keeps_its_rows(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # the same underflowing backward pushes inside a sweep's robustness columns: rows, not
    # "worker failed" for the whole chunk
    code = main(
        [
            *("sweep", "--param", "phi", "--values", "0.01:0.01:0.01", "--torque-limit", "1e6"),
            *("--metrics", "robustness", "--workers", "1", "--no-progress", "--out", str(tmp_path)),
        ]
    )
    assert code == 0, capsys.readouterr().err
    with open(tmp_path / "sweep_phi.csv", newline="") as f:
        (row,) = list(csv.DictReader(f))
    assert row["converged"] == "True" and float(row["max_push_backward"]) > 0, row


# a start of the default UVPDW gait's section at a 1e6 N m torque limit (a cell of a 30 x 30
# basin) that walks one step, then underflows where theta_H' crosses 0 in step 2
MID_WALK = (
    *("--torque-limit", "1e6", "--falls", "simulator", "--initial"),
    *("-0.30013101300915884", "0.30013101300915884", "1.1379310344827587", "1.324137931034483"),
)


@pytest.mark.parametrize("form", ["--json", "--csv", "table"])
def test_simulate_failing_mid_walk_prints_the_steps_walked_before_the_error(
    form: str, capsys: pytest.CaptureFixture[str]
) -> None:
    flags = [] if form == "table" else [form]
    assert main(["simulate", "--steps", "1", *MID_WALK, *flags]) == 0
    one_step = capsys.readouterr().out
    code = main(["simulate", "--steps", "5", *MID_WALK, *flags])
    out, err = capsys.readouterr()
    assert code == 1
    assert out == one_step and out.count("\n") == (1 if form == "--json" else 2)  # the walked step
    line = _one_line(err, "simulate")
    assert "in step 2 (there theta1 " in line and "uvpdw divides by theta_H' (Eq. 23)" in line
