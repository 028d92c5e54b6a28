"""The largest survivable push is the same number offline and over ROS (issue 11).

`walker robustness`'s max forward push at midstance (here with --after 4), `walker simulate
--push` (with the simulator's falls) and a lockstep `walker bringup --push-at` run of the same
gait: survived 3 % below, fell 3 % above. The ROS run differs from the offline one by the
zero-order hold of the controller's torque (500 Hz) and by the push acting at the tick nearest
midstance, hence the 3 % (measured: the boundaries agree to about 1 %). Also: a bringup run with
a push marks the disturbed step and its recovery, and bad push flags exit 2.
ROS_DOMAIN_ID 65; localhost discovery only.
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
AFTER = 4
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
    # Lockstep over ROS from the same fixed point: the push at the tick nearest the midstance of
    # step 2 (so that the per-step table, which starts at step 1, has a step before it), the run
    # as long as AFTER more steps.
    at = round((t_mid + 2 * gait.step.period) / DT) * DT
    duration = (AFTER + 3) * gait.step.period + 0.2
    common = ["--duration", f"{duration:.3f}", "--push-at", f"{at:.3f}"]
    ok = bringup(65, *common, "--push-impulse", f"{below:.6f}")
    assert ok.returncode == 0, ok.stdout + ok.stderr
    assert f"push ({below:.6g}, 0) N s at t = {at:.3f} s" in ok.stdout
    # the table marks the pushed step (rows count steps from 1) and says when it recovered
    marked = [line for line in ok.stdout.splitlines() if "<- push" in line]
    assert len(marked) == 1 and marked[0].split()[0] == "3", ok.stdout
    recovered = [line for line in ok.stdout.splitlines() if "recovered_after" in line]
    assert len(recovered) == 1 and recovered[0].startswith(f"step 3 (push +{below:.6g},+0 N s)"), ok.stdout
    fell = bringup(65, *common, "--push-impulse", f"{above:.6f}")
    assert fell.returncode == 3, fell.stdout + fell.stderr
    assert "the walker FELL" in fell.stdout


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
def test_bringup_bad_disturbance_flags(
    args: list[str], needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    try:
        code = main(["bringup", *args])
    except SystemExit as exc:  # argparse's own type errors
        code = int(exc.code or 0)
    err = capsys.readouterr().err
    assert code == 2, err
    assert needle in err.strip().splitlines()[-1]
