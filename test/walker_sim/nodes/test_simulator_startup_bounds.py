"""The simulator process refuses out-of-range model parameters at start-up: exit 2 and one line on
stderr naming the parameter and its range (docs/topics.md: "Invalid startup values -> one line
`simulator: error: ...` on stderr and exit code 2"), no traceback. The ranges are
walker_sim.parameters' (SPECS, TORQUE_LIMIT); their validators are unit-tested in
test_parameters.py and test_flag_bounds.py, this is the process around them.

ROS_DOMAIN_ID 168.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from walker_sim.parameters import SPECS, TORQUE_LIMIT

REPO = Path(__file__).resolve().parents[3]
# the node's main, as its console script runs it (setup.py: simulator = ...simulator_node:main)
MAIN = "import sys; from walker_sim.nodes.simulator_node import main; sys.exit(main())"


@pytest.mark.parametrize(
    ("parameter", "text", "expected"),
    [
        ("mass_leg", "1e-300", "mass_leg=1e-300 is invalid: expected [0.001, 10000] kg"),
        ("mass_hip", "1e-300", "mass_hip=1e-300 is invalid: expected [0.001, 10000] kg"),
        ("torque_limit", "1e10", "torque_limit=10000000000.0 is invalid: expected (0, 1e+06] N m"),
    ],
)
def test_out_of_range_model_parameter_exits_2_with_one_line(parameter: str, text: str, expected: str) -> None:
    spec = TORQUE_LIMIT if parameter == "torque_limit" else SPECS[parameter]
    assert spec.range_text() in expected  # the message names the one source's range
    env = dict(
        os.environ, PYTHONPATH=str(REPO), ROS_DOMAIN_ID="168", ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"
    )
    out = subprocess.run(
        [sys.executable, "-c", MAIN, "--ros-args", "-p", f"{parameter}:={text}"],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 2, out.stderr
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert lines == [f"simulator: error: {expected}"], out.stderr
    assert out.stdout == ""
