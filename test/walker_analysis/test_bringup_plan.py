"""``walker bringup``'s plan (walker_analysis.bringup_plan): what the simulator is told to wait for,
and which gain flags reach which controller (a gain no controller of the run reads is refused)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from walker_analysis import bringup
from walker_analysis.model_args import gain_refusal


def _sim_params(*flags: str) -> dict[str, object]:
    plan = bringup.make_plan(bringup.build_parser().parse_args(list(flags)), available=lambda exe: True)
    return plan.simulator().params


def test_recording_makes_tick_0_wait_for_the_recorder_on_the_commands_too() -> None:
    sim = _sim_params("--record", "/tmp/bag")
    assert "recorder" in sim["wait_for_nodes"]  # type: ignore[operator]
    assert sim["wait_for_recorders"] == ["recorder"]


def test_without_a_recorder_nothing_waits_for_one() -> None:
    sim = _sim_params()
    assert "recorder" not in sim["wait_for_nodes"]  # type: ignore[operator]
    assert "wait_for_recorders" not in sim


# --- gain flags no controller of the run reads (the rule of walker gait and simulate) --------------
def _plan(*flags: str) -> bringup.Plan:
    return bringup.make_plan(bringup.build_parser().parse_args(list(flags)), available=lambda exe: True)


def _controller_params(plan: bringup.Plan) -> dict[str, dict[str, object]]:
    return {n.name: n.params for n in plan.nodes if n.name in plan.controllers}


@pytest.mark.parametrize(
    ("flags", "expected"),
    [
        (
            ["--controller", "passive", "--phi", "0.02"],
            "--phi does not apply to --controller passive (it reads no gain): "
            "drop it or use --controller vpdw or uvpdw or ctr",
        ),
        (
            ["--controller", "passive", "--mu", "3"],
            "--mu does not apply to --controller passive (it reads no gain): drop it or use --controller ctr",
        ),
        (  # uvpdw is bringup's default controller
            ["--mu", "3"],
            "--mu does not apply to --controller uvpdw (it reads --phi): drop it or use --controller ctr",
        ),
        (  # the swapped-in controller runs --controller's law
            ["--swap-at", "5", "--swap-mu", "3"],
            "--swap-mu does not apply to --controller uvpdw (it reads --swap-phi): "
            "drop it or use --controller ctr",
        ),
        (
            ["--controller", "passive", "--swap-at", "5", "--swap-phi", "0.02"],
            "--swap-phi does not apply to --controller passive (it reads no gain)",
        ),
    ],
)
def test_a_gain_no_controller_of_the_run_reads_is_refused(flags: list[str], expected: str) -> None:
    with pytest.raises(bringup.UsageError) as exc:
        _plan(*flags)
    assert str(exc.value).startswith(expected), str(exc.value)


def test_a_gain_a_controller_of_the_run_reads_reaches_it() -> None:
    plan = _plan(
        *("--feet", "flat", "--controller", "ctr", "--phi", "0.02", "--mu", "3"),
        *("--swap-at", "5", "--swap-mu", "8"),
    )
    assert _controller_params(plan) == {
        "ctr_controller": {"phi": 0.02, "mu": 3.0},
        "ctr_controller_b": {"phi": 0.02, "mu": 8.0},
    }
    sim = plan.simulator().params
    assert (sim["initial_gait.law"], sim["initial_gait.phi"], sim["initial_gait.mu"]) == ("ctr", 0.02, 3.0)
    plan = _plan("--phi", "0.015", "--swap-at", "5", "--swap-phi", "0.02")
    assert _controller_params(plan) == {
        "uvpdw_controller": {"phi": 0.015},
        "uvpdw_controller_b": {"phi": 0.02},
    }
    assert _controller_params(_plan("--controller", "passive")) == {"passive_controller": {}}


def test_the_rule_accepts_a_gain_any_controller_of_the_run_reads() -> None:
    # bringup's swap runs the same law; the rule itself takes every law a run starts or swaps to
    assert gain_refusal("--mu", "mu", ["uvpdw", "ctr"]) is None
    assert gain_refusal("--phi", "phi", ["passive", "uvpdw"]) is None
    why = gain_refusal("--mu", "mu", ["passive", "uvpdw", "uvpdw"])
    assert why == (
        "--mu does not apply to --controller passive, uvpdw (they read --phi): "
        "drop it or use --controller ctr"
    )


def test_the_cli_refuses_it_with_one_line_and_exit_2() -> None:
    env = dict(os.environ, ROS_DOMAIN_ID="169", ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    code = "import sys; from walker_analysis.cli import main; sys.exit(main())"
    argv = ["bringup", "--controller", "passive", "--phi", "0.02", "--duration", "1"]
    out = subprocess.run(
        [sys.executable, "-c", code, *argv], capture_output=True, text=True, timeout=120, env=env
    )
    assert out.returncode == 2, out.stderr
    assert out.stdout == ""  # nothing started
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in out.stderr, out.stderr
    assert lines[0].startswith("walker bringup: error: --phi does not apply to --controller passive")
    assert "use --controller vpdw or uvpdw or ctr" in lines[0]
