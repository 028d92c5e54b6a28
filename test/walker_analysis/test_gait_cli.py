"""The `walker gait` / `walker simulate` contract: JSON keys, exit codes, one-line errors."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from walker_analysis.cli import main

GAIT_KEYS = {
    "converged",
    "period",
    "step_length",
    "speed",
    "specific_resistance",
    "fixed_point",
    "floquet_multipliers",
    "stable",
    "input_work",
    "impact_loss",
    "reason",
}


def walker(*args: str) -> subprocess.CompletedProcess[str]:
    """Run the CLI as a user does (a new process: exit code and streams as they are)."""
    return subprocess.run(
        [sys.executable, "-m", "walker_analysis.cli", *args], capture_output=True, text=True, timeout=120
    )


def test_gait_json_uvpdw_fig8() -> None:
    res = walker("gait", "--json", "--radius", "0.5", "--phi", "0.01")
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert set(out) == GAIT_KEYS
    assert out["converged"] and out["stable"] and out["reason"] is None
    # Eq. (27): UVPDW always achieves the minimum specific resistance tan(phi); 1e-6 relative
    # (quadrature of the input power and the 1e-11 integration tolerance are far below that).
    assert out["specific_resistance"] == pytest.approx(math.tan(0.01), rel=1e-6)
    assert out["speed"] == pytest.approx(out["step_length"] / out["period"], rel=1e-12)
    fp = out["fixed_point"]
    assert set(fp) == {"theta1", "theta2", "dtheta1", "dtheta2"}
    assert fp["theta1"] == pytest.approx(-fp["theta2"], abs=1e-12)  # just after heel strike
    assert all(len(m) == 2 for m in out["floquet_multipliers"])
    assert max(math.hypot(*m) for m in out["floquet_multipliers"]) < 1.0


def test_gait_without_gait_exits_1_with_reason() -> None:
    res = walker("gait", "--json", "--feet", "semicircular", "--radius", "0", "--controller", "uvpdw")
    assert res.returncode == 1
    out = json.loads(res.stdout)
    assert out["converged"] is False and out["period"] is None
    assert isinstance(out["reason"], str) and out["reason"]


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--feet", "semicircular", "--controller", "ctr"], "ankle"),
        (["--radius", "1.0"], "--radius"),
        (["--mass-leg", "-5"], "--mass-leg"),
        (["--mass-hip", "nan"], "--mass-hip"),
        (["--feet", "flat", "--radius", "0.3"], "--radius"),
        (["--feet", "round"], "--feet"),
        (["--slope", "0.9"], "--slope"),
        (["--phi", "inf"], "--phi"),
        (["--controller", "ctr", "--feet", "flat", "--mu", "-1"], "mu"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(args: list[str], needle: str) -> None:
    res = walker("gait", *args)
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    last = res.stderr.strip().splitlines()[-1]
    assert needle in last and "error" in last


def test_simulate_records_one_per_step_and_continue_the_cycle(capsys: pytest.CaptureFixture[str]) -> None:
    fp = [-0.27127461799231717, 0.27127461799231717, 1.0928668105488477, 0.3761345933977209]
    argv = ["simulate", "--steps", "3", "--feet", "flat", "--controller", "passive", "--slope", "0.0525"]
    rc = main([*argv, "--initial", *map(str, fp), "--json"])
    assert rc == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r["step"] for r in rows] == [1, 2, 3]  # step k ends with heel strike k
    assert [r["partial"] for r in rows] == [True, False, False]  # step 1 begins at the start
    # On the passive fixed point every step repeats: 1e-8 (the cycle is known to ~1e-10).
    assert rows[2]["theta1"] == pytest.approx(fp[0], abs=1e-8)
    assert rows[1]["t_start"] == pytest.approx(rows[0]["period"], rel=1e-12)


def test_simulate_csv_and_failure_exit_1(capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(
        [
            "simulate",
            "--steps",
            "20",
            "--feet",
            "flat",
            "--controller",
            "passive",
            "--initial",
            "-0.3",
            "0.3",
            "0.2",
            "0",
            "--csv",
        ]
    )
    captured = capsys.readouterr()
    assert rc == 1
    lines = captured.out.splitlines()
    assert lines[0].startswith("step,partial,t_start,period")
    assert [line.split(",")[:2] for line in lines[1:]] == [
        [str(k), str(k == 1)] for k in range(1, len(lines))
    ]
    # the step that fails is the one after the last completed (numbered) step
    assert f"failed in step {len(lines)} " in captured.err


def test_simulate_bad_initial_and_steps() -> None:
    res = walker("simulate", "--steps", "0")
    assert res.returncode == 2 and "--steps" in res.stderr
    res = walker("simulate", "--steps", "2", "--initial", "2", "0", "0", "0")
    assert res.returncode == 2 and "theta" in res.stderr and "Traceback" not in res.stderr


def test_unknown_command_exits_2() -> None:
    res = walker("fly")
    assert res.returncode == 2 and "unknown command" in res.stderr
