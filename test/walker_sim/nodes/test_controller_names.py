"""Controller names from anyone: select_controller names that rcl cannot resolve (225+ characters,
non-ASCII letters) are refused with one warning and the simulator keeps ticking; the same names as
start-up parameters give one line on stderr and exit 2. Refusals are rate-limited per reason.

ROS_DOMAIN_IDs 151..152.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from std_msgs.msg import String

from walker_sim.ros_contract import stream_qos

REPO = Path(__file__).resolve().parents[3]
LONG = "c" * 225
UNICODE = "ünïcødé_控制器"


@pytest.mark.parametrize(
    "arg",
    [
        f"controller:={LONG}",
        f"controller:={UNICODE}",
        f"controllers:=[{LONG}]",
        f"controllers:=[ok_controller, {UNICODE}]",
    ],
)
def test_bad_controller_names_at_startup_give_one_line_and_exit_2(arg: str) -> None:
    env = dict(os.environ, ROS_DOMAIN_ID="151", ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env["PYTHONPATH"] = str(REPO)
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "walker_sim.nodes.simulator_node",
            "--ros-args",
            "-r",
            "__ns:=/walker",
            "-p",
            arg,
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert out.returncode == 2, out.stderr
    assert len(lines) == 1 and "Traceback" not in out.stderr, out.stderr
    assert lines[0].startswith("simulator: error: controller name ") and "invalid" in lines[0]
    assert len(lines[0]) < 300, "the name is shortened in the message"


def _refusal_warnings(stack: Any) -> list[str]:
    return [line for line in stack.log_text("simulator").splitlines() if "select_controller" in line]


def test_unresolvable_names_on_select_controller_are_refused_and_the_simulator_keeps_ticking(
    make_stack: Any,
) -> None:
    stack = make_stack(152)
    stack.record_states()
    stack.start("uvpdw_controller")
    stack.start(
        "simulator",
        params={"mode": "lockstep", "controller": "uvpdw_controller", "wait_for_nodes": ["uvpdw_controller"]},
    )
    assert stack.spin_until(lambda: len(stack.states) > 50, 30.0)
    select = stack.node.create_publisher(String, "select_controller", stream_qos(100))
    assert stack.spin_until(lambda: select.get_subscription_count() > 0, 10.0)
    select.publish(String(data=LONG))
    first = stack.wait_event("swap_refused", 10.0)
    assert first["kind"] == "invalid_name" and first["active"] == "uvpdw_controller"
    assert first["controller"].endswith("(225 characters)")
    # A burst of the same: counted, but reported at most once a second.
    for _ in range(30):
        select.publish(String(data=LONG))
    stack.spin_for(0.5)
    # After a second, the non-ASCII name is refused and reported again, with the count so far.
    stack.spin_for(0.6)
    select.publish(String(data=UNICODE))
    assert stack.spin_until(lambda: len(stack.events("swap_refused")) >= 2, 10.0)
    events = stack.events("swap_refused")
    assert len(events) <= 3, "refusals are rate-limited"
    last = events[-1]
    assert last["controller"] == UNICODE and "ASCII" in last["reason"]
    # (select_controller is a 10-deep queue: part of the burst may be dropped before it is read)
    assert 3 <= last["counts"]["invalid_name"] <= 32
    # Alive and ticking, still under its controller.
    n = len(stack.states)
    assert stack.spin_until(lambda: len(stack.states) > n + 100, 20.0)
    assert stack.procs["simulator"].poll() is None
    warnings = _refusal_warnings(stack)
    assert len(warnings) == len(events), warnings
    assert "Traceback" not in stack.log_text("simulator")
