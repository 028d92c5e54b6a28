"""A disturbed run, end to end: `walker bringup --push-at ... --record` with the analysis and the
recorder, then `walker analyze` of its bag (issue 11).

The push reaches the simulator even though the recorder subscribes to every topic first (bringup
used to send the push as soon as any subscriber matched: the recorder got it, the simulator did
not, and the run walked undisturbed); the bag's analysis marks the same step as the live table,
with the same recovery, in the one step numbering (walker_analysis.steps; `walker analyze` used
to print the list position, one less).
ROS_DOMAIN_ID 94; localhost discovery only.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from walker_analysis.cli import main

REPO = Path(__file__).resolve().parents[2]


def test_a_pushed_run_is_marked_alike_live_and_in_its_bag(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / "pushed"
    env = dict(
        os.environ, ROS_DOMAIN_ID="94", PYTHONPATH=str(REPO), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"
    )
    args = ["--quiet", "--duration", "12", "--push-at", "2.1", "--push-impulse", "1.5", "--record", str(bag)]
    run = subprocess.run(
        [sys.executable, "-m", "walker_analysis.bringup", *args],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        cwd=REPO,
    )
    out = run.stdout
    assert run.returncode == 0, out + run.stderr
    assert re.search(r"bringup: push \(1\.5, 0\) N s at t = 2\.100 s", out), out
    marked = [line.split() for line in out.splitlines() if "<- push" in line]
    assert len(marked) == 1, out
    step = int(marked[0][0])
    live = [line for line in out.splitlines() if line.startswith(f"step {step} (push +1.5,+0 N s)")]
    assert len(live) == 1, out
    live_after = re.search(r"recovered_after (\d+)", live[0])
    assert live_after is not None, live[0]  # 1.5 N s: back within 1 % in 12 s

    capsys.readouterr()
    assert main(["analyze", str(bag)]) == 0
    text = capsys.readouterr().out
    assert f"step {step}: push +1.5,+0 N s; recovered_after {live_after.group(1)} steps" in text, text
    assert main(["analyze", str(bag), "--json"]) == 0
    records = json.loads(capsys.readouterr().out)["steps"]
    pushed = [r for r in records if r.get("disturbance")]
    assert [(r["step"], r["disturbance"], r["recovered_after"]) for r in pushed] == [
        (step, "push +1.5,+0 N s", int(live_after.group(1)))
    ]
