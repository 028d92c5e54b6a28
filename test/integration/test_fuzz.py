"""Fuzz: random content, random lengths, random names and wrong types thrown for a few seconds at
every topic the stack's nodes subscribe (fuzz_publisher.py finds them in the graph). No node may
die, and in lockstep the walker keeps its gait: after the fuzz it walks at the limit cycle's speed.

ROS_DOMAIN_ID 154.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from walker_analysis.limit_cycle import find_limit_cycle
from walker_control.laws import make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import WalkerParameters

HERE = Path(__file__).resolve().parent
NODES = ("simulator", "uvpdw_controller", "analysis", "recorder")


def _cycle_speed() -> float:
    model = WalkerModel(WalkerParameters())
    cycle = find_limit_cycle(model, make_law("uvpdw", model, phi=0.01).torque_flagged)
    assert cycle.step is not None
    return float(cycle.step.speed)


def _steps(strikes: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [s for s in strikes if s.get("first_step") is False and isinstance(s.get("com_x"), float)]


def test_fuzz_every_subscribed_topic_no_node_dies_and_the_gait_holds(make_stack: Any, tmp_path: Path) -> None:
    expected = _cycle_speed()
    stack = make_stack(154)
    stack.start("uvpdw_controller")
    stack.start("analysis")
    stack.start("recorder", params={"output": str(tmp_path / "bag")})
    stack.start(
        "simulator",
        params={
            "mode": "lockstep",
            "controller": "uvpdw_controller",
            "wait_for_nodes": ["uvpdw_controller", "analysis", "recorder"],
            "stats_period": 0.5,
        },
    )
    assert stack.spin_until(lambda: len(_steps(stack.strikes)) >= 2, 60.0), "the walker did not start walking"
    log = tmp_path / "fuzzer.log"
    with open(log, "w") as out:
        fuzzer = subprocess.Popen(
            [
                sys.executable,
                str(HERE / "fuzz_publisher.py"),
                "--seconds",
                "4",
                "--rate",
                "800",
                "--seed",
                "9",
                "--skip",
                "tester",
                "--expect",
                *NODES,
                "--ros-args",
                "-r",
                f"__ns:={stack.namespace}",
            ],
            env=stack.env,
            stdout=out,
            stderr=subprocess.STDOUT,
        )
        try:
            assert stack.spin_until(lambda: fuzzer.poll() is not None, 60.0)
        finally:
            if fuzzer.poll() is None:
                fuzzer.kill()
    report = log.read_text()
    assert fuzzer.returncode == 0, report
    for topic in (
        "select_controller",
        "uvpdw_controller/effort_command",
        "joint_states",
        "model_description",
    ):
        assert f"/walker/{topic} [" in report, f"{topic} was not fuzzed:\n{report}"
    stack.spin_for(0.5)
    for name in NODES:
        assert stack.procs[name].poll() is None, f"{name} died:\n{stack.log_text(name)[-3000:]}"
    # After the fuzz: the gait of the limit cycle (speed within 1 %), no fall.
    after = len(stack.strikes)
    assert stack.spin_until(lambda: len(_steps(stack.strikes[after:])) >= 6, 60.0)
    steps = _steps(stack.strikes[after:])
    speed = (steps[-1]["com_x"] - steps[0]["com_x"]) / (steps[-1]["time"] - steps[0]["time"])
    assert speed == pytest.approx(expected, rel=0.01)
    assert not [e for e in stack.events("fall") if "reason" in e and "tick" in e]
    stats = [e for e in stack.events("stats") if isinstance(e.get("rejected"), dict)][-1]
    assert stats["rejected"]["foreign_publisher"] > 0, "the fuzz reached the command topic"
    for name in NODES:
        assert "Traceback" not in stack.log_text(name), f"{name}:\n{stack.log_text(name)[-3000:]}"
    for name in ("simulator", "uvpdw_controller", "analysis", "recorder"):
        assert stack.stop(name) == 0, f"{name} did not stop cleanly:\n{stack.log_text(name)[-3000:]}"
