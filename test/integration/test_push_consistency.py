"""The largest survivable push is the same number offline and over ROS (issue 11).

`walker robustness`'s max forward push at midstance (here with --after 10), `walker simulate
--push` (with the simulator's falls) and a lockstep `walker bringup --push-at` run of the same
gait: survived 3 % below, fell 3 % above. The ROS run differs from the offline one by the
zero-order hold of the controller's torque (500 Hz) and by the push acting at the tick nearest
midstance, hence the 3 % (measured: the boundaries agree to about 1 %). Also: a bringup run with
a push records the disturbed step and its recovery, and bad push flags exit 2.
ROS_DOMAIN_IDs 65, 66; localhost discovery only.
"""

from __future__ import annotations

import functools
import os
import subprocess
import sys
from pathlib import Path

import pytest

from walker_analysis.cli import main
from walker_analysis.limit_cycle import find_limit_cycle
from walker_analysis.robustness import Gait, max_push, walk
from walker_control.laws import make_law
from walker_sim.disturbances import Push
from walker_sim.model import WalkerModel
from walker_sim.parameters import WalkerParameters

REPO = Path(__file__).resolve().parents[2]
AFTER = 10
DT = 0.002  # 500 Hz


@functools.cache
def boundary() -> tuple[Gait, float, float]:
    """The default gait, its max forward push with AFTER heel strikes, and the midstance time."""
    model = WalkerModel(WalkerParameters())
    law = make_law("uvpdw", model, phi=0.01).torque_flagged
    gait = Gait(model, law, find_limit_cycle(model, law))
    records, _ = walk(gait, 0, push=Push(1e-9))
    assert records[0].push is not None
    return gait, max_push(gait, 1.0, AFTER).survived, records[0].push.time


def bringup(domain: int, *args: str) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONPATH=str(REPO))
    return subprocess.run(
        [sys.executable, "-m", "walker_analysis.bringup", "--quiet", "--no-analysis", *args],
        env=env,
        capture_output=True,
        text=True,
        timeout=240,
        cwd=REPO,
    )


def test_max_push_agrees_offline_and_over_ros(capsys: pytest.CaptureFixture[str]) -> None:
    gait, top, t_mid = boundary()
    below, above = 0.97 * top, 1.03 * top
    fp = gait.start
    initial = ["--initial", *(repr(v) for v in fp)]
    steps = ["--steps", str(AFTER + 1), "--falls", "simulator"]
    assert main(["simulate", *steps, *initial, "--push", f"0:{below!r}"]) == 0
    assert main(["simulate", *steps, *initial, "--push", f"0:{above!r}"]) == 1
    capsys.readouterr()
    # lockstep over ROS: the push at the tick nearest midstance, the run as long as AFTER + 1 steps
    at = round(t_mid / DT) * DT
    duration = (AFTER + 1) * gait.step.period + 0.2
    common = ["--duration", f"{duration:.3f}", "--push-at", f"{at:.3f}"]
    ok = bringup(65, *common, "--push-impulse", f"{below:.6f}")
    assert ok.returncode == 0, ok.stdout + ok.stderr
    assert f"push ({below:.6g}, 0) N s at t = {at:.3f} s" in ok.stdout
    fell = bringup(65, *common, "--push-impulse", f"{above:.6f}")
    assert fell.returncode == 3, fell.stdout + fell.stderr
    assert "the walker FELL" in fell.stdout


def test_bringup_marks_the_pushed_step_and_its_recovery() -> None:
    gait, top, t_mid = boundary()
    # the push at midstance of step 2 (the table starts at step 1: step 0 began at the start)
    at = round((t_mid + 2 * gait.step.period) / DT) * DT
    out = bringup(66, "--duration", "12", "--push-at", f"{at:.3f}", "--push-impulse", f"{0.25 * top:.4f}")
    assert out.returncode == 0, out.stdout + out.stderr
    marked = [line for line in out.stdout.splitlines() if "<- push" in line]
    assert len(marked) == 1 and marked[0].split()[0] == "3", out.stdout  # rows count steps from 1
    recovered = [line for line in out.stdout.splitlines() if "recovered_after" in line]
    assert len(recovered) == 1 and recovered[0].startswith("step 3 (push "), out.stdout
    n = recovered[0].rsplit("recovered_after", 1)[1].split()[0]
    assert n.isdigit() and 1 <= int(n) < 10, recovered  # back within 1 % of the speed before


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--push-at", "1.0"], "--push-at SIM_SECONDS and --push-impulse NS go together"),
        (["--push-impulse", "2.0"], "go together"),
        (["--push-at", "-1", "--push-impulse", "2"], "--push-at=-1: expected sim seconds in [0, 20)"),
        (["--push-at", "30", "--push-impulse", "2"], "--push-at=30: expected sim seconds in [0, 20)"),
        (["--push-at", "1", "--push-impulse", "nan"], "--push-impulse"),
        (["--push-at", "1", "--push-impulse", "5000"], "|P| = 5000 N s: expected at most 1000 N s"),
        (["--push-normal", "1"], "--push-normal needs --push-at"),
        (["--terrain-sigma", "0.5"], "--terrain-sigma=0.5: expected a number in (0, 0.166667) m"),
        (["--terrain-seed", "3"], "--terrain-seed needs --terrain-sigma"),
        (["--step-down", "2:0.9"], "H=0.9 m is too large"),
        (["--step-down=-1:0.01"], "STEP=-1 is in the past"),
        (["--terrain-sigma", "0.01", "--step-down", "1:0.01"], "expected one of them"),
    ],
)
def test_bringup_bad_disturbance_flags(args: list[str], needle: str) -> None:
    res = subprocess.run(
        [sys.executable, "-m", "walker_analysis.cli", "bringup", *args],
        capture_output=True, text=True, timeout=60, cwd=REPO,
        env=dict(os.environ, PYTHONPATH=str(REPO), ROS_DOMAIN_ID="66"),
    )  # fmt: skip
    assert res.returncode == 2, res.stdout + res.stderr
    assert needle in res.stderr.strip().splitlines()[-1]
