"""`walker robustness` (walker_analysis.robustness): max pushes and steps, gait sensitivity norm,
recovery steps; consistency with `walker simulate --push`; `walker sweep --metrics robustness`."""

from __future__ import annotations

import csv
import functools
import json
import math
from pathlib import Path
from typing import Any

import pytest

import walker_analysis.robustness as rb
from walker_analysis.cli import main
from walker_analysis.limit_cycle import find_limit_cycle
from walker_control.laws import make_law
from walker_sim.disturbances import Push
from walker_sim.model import WalkerModel
from walker_sim.parameters import WalkerParameters

AFTER = 10  # heel strikes after the disturbance (the CLI's default is 20)


def run(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    try:
        code = main(list(args))
    except SystemExit as exc:  # argparse's own errors (a flag's type)
        code = int(exc.code or 0)
    out = capsys.readouterr()
    return code, out.out, out.err


@functools.cache
def default_gait() -> rb.Gait:
    model = WalkerModel(WalkerParameters())
    law = make_law("uvpdw", model, phi=0.01).torque_flagged
    cycle = find_limit_cycle(model, law)
    assert cycle.converged and cycle.stable
    return rb.Gait(model, law, cycle)


@pytest.fixture(scope="module")
def report() -> dict[str, Any]:
    return rb.robustness(default_gait(), AFTER)


def test_bisection_finds_a_known_threshold() -> None:
    calls: list[float] = []

    def fails(x: float) -> str | None:
        calls.append(x)
        return None if x <= 3.7 else "too big"

    b = rb.bisect_boundary(fails, 0.1, 100.0)
    assert b.survived <= 3.7 < b.fell
    assert (b.fell - b.survived) <= 1e-3 * b.fell
    assert b.reason == "too big" and b.runs == len(calls)
    capped = rb.bisect_boundary(lambda x: None, 1.0, 10.0)
    assert capped.survived == 10.0 and capped.fell == math.inf
    never = rb.bisect_boundary(lambda x: "always", 1.0, 10.0)
    assert never.survived == 0.0


def test_boundaries_bracket_within_a_tenth_of_a_percent(report: dict[str, Any]) -> None:
    for key in ("max_push_forward", "max_push_backward", "max_step_down", "max_step_up"):
        b = report["boundaries"][key]
        assert report[key] == b["survived"] > 0.0
        assert b["survived"] < b["fell"] <= b["survived"] * (1 + 1.001e-3)
        assert b["reason"]
    assert report["definitions"]["gait_sensitivity"]["indicators"] == ["period", "step_length"]
    assert report["definitions"]["gait_sensitivity"]["step_height"] == rb.GSN_STEP


def test_max_push_survived_just_below_fell_just_above(report: dict[str, Any]) -> None:
    g = default_gait()
    for direction, key in ((1.0, "max_push_forward"), (-1.0, "max_push_backward")):
        b = report["boundaries"][key]
        below, f_below = rb.walk(g, AFTER, push=Push(direction * b["survived"]))
        above, f_above = rb.walk(g, AFTER, push=Push(direction * b["fell"]))
        assert f_below is None and len(below) == AFTER + 1
        assert f_above is not None and len(above) <= AFTER


def test_walker_simulate_agrees_with_the_max_push(
    report: dict[str, Any], capsys: pytest.CaptureFixture[str]
) -> None:
    fp = default_gait().start
    initial = ["--initial", *(repr(v) for v in fp)]
    b = report["boundaries"]["max_push_forward"]
    falls = ["--falls", "simulator"]  # the falls walker robustness counts
    steps = ["--steps", str(AFTER + 1)]
    code, _, _ = run(capsys, "simulate", *steps, *initial, *falls, "--push", f"0:{b['survived']!r}")
    assert code == 0
    code, _, err = run(capsys, "simulate", *steps, *initial, *falls, "--push", f"0:{b['fell']!r}")
    assert code == 1 and "failed" in err


def test_gait_sensitivity_norm_is_the_linear_response(report: dict[str, Any]) -> None:
    # one-sided differences with a 10x larger step agree with the central one to O(h)
    g = default_gait()
    base = [(g.step.period, g.step.step_length)]
    down, failure = rb.walk(g, rb.GSN_STEPS, ground_step=1e-3)
    assert failure is None
    one_sided = math.sqrt(
        sum(
            ((r.period - base[0][0]) / 1e-3) ** 2 + ((r.step_length - base[0][1]) / 1e-3) ** 2
            for r in down[1:]
        )
    )
    gsn = report["gait_sensitivity_norm"]
    assert gsn > 0.0
    assert one_sided == pytest.approx(gsn, rel=0.05)


def test_recovery_steps_count_heel_strikes_to_the_tolerance(report: dict[str, Any]) -> None:
    g = default_gait()
    n = report["recovery_steps"]
    assert isinstance(n, int) and n > 1
    records, failure = rb.walk(g, n, push=Push(0.5 * report["max_push_forward"]), steps=n)
    assert failure is None
    devs = [rb.deviation(g, r.next_start) for r in records]
    assert devs[n - 1] < rb.RECOVERY_TOLERANCE <= devs[n - 2]


def test_robustness_json_has_the_gait_and_every_indicator(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setattr(rb, "PHASES", (0.5,))
    code, out, _ = run(capsys, "robustness", "--json", "--after", "2", "--out", str(tmp_path / "figs"))
    assert code == 0
    r = json.loads(out)
    code, gait_out, _ = run(capsys, "gait", "--json")
    assert r["gait"] == json.loads(gait_out)
    for key in (
        "max_push_forward",
        "max_push_backward",
        "max_step_down",
        "max_step_up",
        "gait_sensitivity_norm",
    ):
        assert isinstance(r[key], float) and r[key] > 0.0
    assert r["definitions"]["after"] == 2 and r["wall_time"] > 0.0
    assert sorted(Path(p).name for p in r["figures"]) == ["push_phase.png", "recovery.png"]
    assert all(Path(p).stat().st_size > 10_000 for p in r["figures"])
    assert [p["phase"] for p in r["push_phase"]] == [0.5]


def test_robustness_without_a_gait_exits_1(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, "robustness", "--feet", "semicircular", "--radius", "0.0")
    assert code == 1 and "no gait" in err


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--after", "0"], "--after 0: expected an integer in [1, 1000]"),
        (["--after", "5000"], "--after 5000: expected an integer in [1, 1000]"),
        (["--after", "nan"], "--after 'nan': expected an integer in [1, 1000]"),
        (["--after", "2.5"], "--after '2.5': expected an integer"),
        (["--phi", "nan"], "--phi"),
        (["--radius", "7"], "--radius"),
    ],
)
def test_robustness_bad_input(
    capsys: pytest.CaptureFixture[str], args: list[str], needle: str, tmp_path: Path
) -> None:
    code, out, err = run(capsys, "robustness", *args, "--out", str(tmp_path / "o"))
    assert code == 2 and out == ""
    assert needle in err.strip().splitlines()[-1]
    assert not (tmp_path / "o").exists()


def test_sweep_metrics_robustness_adds_the_columns(
    report: dict[str, Any], capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    code, out, _ = run(
        capsys, "sweep", "--param", "phi", "--values", "0.01:0.01:0.005", "--metrics", "robustness",
        "--out", str(tmp_path), "--no-progress", "--jobs", "1",
    )  # fmt: skip
    assert code == 0 and "sweep_phi_robustness.png" in out
    with open(tmp_path / "sweep_phi.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 1
    # the column at phi = 0.01 is a 0.1 % boundary of the max push with --after 20, as walker robustness's
    top = float(rows[0]["max_push_forward"])
    assert rb.walk(default_gait(), 20, push=Push(top))[1] is None
    assert rb.walk(default_gait(), 20, push=Push(top * (1 + 1.001e-3)))[1] is not None
    for key in (
        "max_push_backward",
        "max_step_down",
        "max_step_up",
        "gait_sensitivity_norm",
        "recovery_steps",
    ):
        assert float(rows[0][key]) > 0.0
    assert (tmp_path / "sweep_phi_robustness.png").stat().st_size > 10_000
