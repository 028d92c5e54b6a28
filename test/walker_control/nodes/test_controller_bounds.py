"""Every controller node bounds torque_limit as the simulator and the CLIs do (walker_sim.parameters.
TORQUE_LIMIT, (0, 1e6] N m): a set_parameters out of range is refused with the range and changes
nothing; an out-of-range start-up value is one line on stderr and exit 2.

ROS_DOMAIN_IDs 166 (the nodes in this process), 167 (the node processes).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from rclpy.parameter import Parameter
from std_msgs.msg import String

from walker_control.errors import ControlError
from walker_control.laws import check_gain
from walker_sim.parameters import TORQUE_LIMIT, Feet, WalkerParameters

REPO = Path(__file__).resolve().parents[3]
LAWS = ("passive", "vpdw", "ctr", "uvpdw")
BOUND = "expected (0, 1e+06] N m"


def _node_class(law: str) -> Any:
    import importlib

    module = importlib.import_module(f"walker_control.nodes.{law}_controller")
    return next(
        v for v in vars(module).values() if isinstance(v, type) and getattr(v, "law_name", None) == law
    )


def test_the_bound_is_the_models() -> None:
    assert TORQUE_LIMIT.high == 1e6 and TORQUE_LIMIT.range_text() == "(0, 1e+06]"
    check_gain("torque_limit", 1e6)  # the bound itself is a limit
    for bad in (1e7, 0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ControlError, match=r"torque_limit=.* is invalid: expected .*\(0, 1e\+06\]"):
            check_gain("torque_limit", bad)


@pytest.mark.parametrize("law", LAWS)
def test_set_parameters_out_of_range_is_refused_and_changes_nothing(law: str, ros_domain: Any) -> None:
    ctx = ros_domain(166)
    node = _node_class(law)(context=ctx, namespace="/walker")
    try:
        # with a model, so that the law itself is there to keep its limit
        feet = Feet.FLAT if law in ("vpdw", "ctr") else Feet.SEMICIRCULAR
        params = WalkerParameters(feet=feet, radius=0.0 if feet is Feet.FLAT else 0.5)
        node._on_model(String(data=json.dumps({**params.to_dict(), "torque_limit": 20.0})))
        assert node.law is not None and node.law.torque_limit == 20.0
        result = node.set_parameters([Parameter("torque_limit", value=1e7)])[0]
        assert not result.successful
        assert result.reason == f"torque_limit=10000000.0 is invalid: {BOUND}"
        assert node.get_parameter("torque_limit").value == 20.0
        assert node.values["torque_limit"] == 20.0 and node.law.torque_limit == 20.0
        # the bound itself is accepted: the refusal above was the range, not the parameter
        assert node.set_parameters([Parameter("torque_limit", value=1e6)])[0].successful
        assert node.law.torque_limit == 1e6 and node.get_parameter("torque_limit").value == 1e6
    finally:
        node.destroy_node()


def _run(argv: list[str]) -> subprocess.CompletedProcess[str]:
    env = dict(
        os.environ, PYTHONPATH=str(REPO), ROS_DOMAIN_ID="167", ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"
    )
    return subprocess.run([sys.executable, *argv], capture_output=True, text=True, timeout=60, env=env)


@pytest.mark.parametrize("law", LAWS)
def test_an_out_of_range_start_up_value_is_one_line_and_exit_2(law: str) -> None:
    # the node's main, as its console script runs it (setup.py: <law>_controller = ...:main)
    code = f"import sys; from walker_control.nodes.{law}_controller import main; sys.exit(main())"
    out = _run(["-c", code, "--ros-args", "-p", "torque_limit:=1e7"])
    assert out.returncode == 2, out.stderr
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert lines == [f"{law}_controller: error: torque_limit=10000000.0 is invalid: {BOUND}"], out.stderr


def test_the_container_refuses_it_too() -> None:
    node = "uvpdw_controller --ros-args -p torque_limit:=1e7"
    out = _run(["-m", "walker_control.nodes.container", "--node", "simulator", "--node", node])
    assert out.returncode == 2, out.stderr
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    # the node named as it was given, among the container's others
    assert lines == [
        f"container: error: --node uvpdw_controller: torque_limit=10000000.0 is invalid: {BOUND}"
    ], out.stderr
