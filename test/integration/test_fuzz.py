"""Fuzz: random content, random lengths, random names and wrong types thrown for a few seconds at
every topic the stack's nodes subscribe (fuzz_publisher.py finds them in the graph), with the stack
run by `walker bringup` (simulator, controller, analysis, recorder, and bringup's own node). No
node may die, and in lockstep the walker keeps its gait: after the fuzz it walks at the limit
cycle's speed. A stranger's "fall" or "finished" on status does not end the run, and the analysis
node analyses the simulator's inputs only: the fuzz's are refused by sender, none is analysed;
the controller answers the simulator's states only (the fuzz's joint_states and model_description
are refused by sender, on its /diagnostics).

ROS_DOMAIN_ID 154.
"""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import String

from walker_analysis.limit_cycle import find_limit_cycle
from walker_control.laws import make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import WalkerParameters
from walker_sim.ros_contract import stream_qos

HERE = Path(__file__).resolve().parent
NODES = ("simulator", "uvpdw_controller", "analysis", "recorder", "walker_bringup")
BRINGUP = [
    sys.executable,
    "-m",
    "walker_analysis.bringup",
    "--duration",
    "0",
    "--quiet",
    "--startup-timeout",
    "60",
]
FUZZER = [sys.executable, str(HERE / "fuzz_publisher.py"), "--seconds", "3", "--rate", "800", "--seed", "9"]
FUZZER += ["--skip", "tester"]


def _cycle_speed() -> float:
    model = WalkerModel(WalkerParameters())
    cycle = find_limit_cycle(model, make_law("uvpdw", model, phi=0.01).torque_flagged)
    assert cycle.step is not None
    return float(cycle.step.speed)


def _steps(strikes: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [s for s in strikes if s.get("first_step") is False and isinstance(s.get("com_x"), float)]


def _alive(stack: Any) -> set[str]:
    return {name for name, ns in stack.node.get_node_names_and_namespaces() if ns == stack.namespace}


def test_fuzz_every_subscribed_topic_no_node_dies_and_the_gait_holds(make_stack: Any, tmp_path: Path) -> None:
    expected = _cycle_speed()
    stack = make_stack(154)
    out_path = tmp_path / "bringup.out"
    with open(out_path, "w") as out:
        bringup = subprocess.Popen(
            [*BRINGUP, "--record", str(tmp_path / "bag")],
            env=stack.env,
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    stack.procs["bringup"] = bringup
    stack.logs["bringup"] = (open(out_path, "ab"), str(out_path))  # noqa: SIM115 - closed by stack.close()
    assert stack.spin_until(lambda: len(_steps(stack.strikes)) >= 2, 90.0), stack.log_text("bringup")
    # This process's graph cache may learn a node's name after the node is serving (the walker
    # walks, so bringup's nodes are all up; once the recorder was not in it yet here)
    all_up = stack.spin_until(lambda: set(NODES) <= _alive(stack), 30.0)
    assert all_up, (_alive(stack), stack.log_text("bringup"))
    analysis: list[dict[str, str]] = []  # the analysis node's /diagnostics values
    controller: list[dict[str, str]] = []  # the controller's

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == f"{stack.namespace}/analysis":
                analysis.append({kv.key: kv.value for kv in status.values})
            elif status.name == f"{stack.namespace}/uvpdw_controller":
                controller.append({kv.key: kv.value for kv in status.values})

    stack.node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, stream_qos(100))
    # A stranger announcing the end of the run: bringup only listens to the simulator.
    fake = stack.node.create_publisher(String, "status", stream_qos(10))

    def fake_reaches_bringup() -> bool:  # this test's own status subscription matches it at once
        infos = stack.node.get_subscriptions_info_by_topic(f"{stack.namespace}/status")
        named = any(i.node_name == "walker_bringup" for i in infos)
        return named and fake.get_subscription_count() >= len(infos)

    assert stack.spin_until(fake_reaches_bringup, 30.0)
    for event in ({"event": "fall", "reason": "fake", "time": 1.0}, {"event": "finished", "time": 1.0}):
        fake.publish(String(data=json.dumps(event)))
    log = tmp_path / "fuzzer.log"
    with open(log, "w") as fuzz_out:
        fuzzer = subprocess.Popen(
            [*FUZZER, "--expect", *NODES, "--ros-args", "-r", f"__ns:={stack.namespace}"],
            env=stack.env,
            stdout=fuzz_out,
            stderr=subprocess.STDOUT,
        )
        try:
            assert stack.spin_until(lambda: fuzzer.poll() is not None, 60.0)
        finally:
            if fuzzer.poll() is None:
                fuzzer.kill()
    report = log.read_text()
    assert fuzzer.returncode == 0, report
    for topic, node in (
        ("select_controller", "simulator"),
        ("uvpdw_controller/effort_command", "simulator"),
        ("joint_states", "uvpdw_controller"),
        ("joint_states", "analysis"),
        ("model_description", "uvpdw_controller"),
        ("model_description", "analysis"),
        ("heel_strike", "analysis"),
        ("status", "walker_bringup"),
        ("heel_strike", "walker_bringup"),
        ("analysis/steps", "walker_bringup"),
        ("status", "recorder"),
    ):
        line = next((x for x in report.splitlines() if f"/walker/{topic} [" in x), "")
        assert f"/walker/{node}" in line, f"{topic} was not fuzzed for {node}:\n{report}"
    # The analysis node took none of the fuzz (none dropped as unusable, as before: only the
    # simulator's messages are analysed) and says by topic and sender what it refused.
    wanted = [
        f"{t} from {stack.namespace}/fuzzer" for t in ("joint_states", "heel_strike", "model_description")
    ]
    wanted.append(f"status from {stack.namespace}/tester")  # the fake fall and finished

    def refusals_reported() -> bool:
        by_sender = json.loads(analysis[-1].get("refused_by_sender", "{}")) if analysis else {}
        return all(by_sender.get(key, 0) > 0 for key in wanted)

    assert stack.spin_until(refusals_reported, 10.0), analysis[-1:]
    assert analysis[-1]["dropped"] == "0" and int(analysis[-1]["refused"]) > 0, analysis[-1]
    # ... and the controller answered none of the fuzz's states, nor took its model descriptions
    fuzzed = [f"{t} from {stack.namespace}/fuzzer" for t in ("joint_states", "model_description")]

    def controller_refused() -> bool:
        by_sender = json.loads(controller[-1].get("refused_by_sender", "{}")) if controller else {}
        return all(by_sender.get(key, 0) > 0 for key in fuzzed)

    assert stack.spin_until(controller_refused, 10.0), controller[-1:]
    stack.spin_for(0.5)
    assert bringup.poll() is None, stack.log_text("bringup")
    assert set(NODES) <= _alive(stack), stack.log_text("bringup")
    # After the fuzz: the gait of the limit cycle (speed within 1 %), no fall.
    after = len(stack.strikes)
    assert stack.spin_until(lambda: len(_steps(stack.strikes[after:])) >= 6, 60.0)
    steps = _steps(stack.strikes[after:])
    speed = (steps[-1]["com_x"] - steps[0]["com_x"]) / (steps[-1]["time"] - steps[0]["time"])
    assert speed == pytest.approx(expected, rel=0.01)
    assert all(s.get("controller") == "uvpdw_controller" for s in steps)
    stats = [e for e in stack.events("stats") if isinstance(e.get("rejected"), dict)][-1]
    assert stats["rejected"]["foreign_publisher"] > 0, "the fuzz reached the command topic"
    assert stats["falls"] == 0
    # Ctrl-C: bringup stops every node cleanly (a node that died or failed to stop is exit 1).
    bringup.send_signal(signal.SIGINT)
    t_stop = time.monotonic()
    assert stack.spin_until(lambda: bringup.poll() is not None, 120.0), stack.log_text("bringup")
    print(f"bringup stopped in {time.monotonic() - t_stop:.1f} s")
    assert bringup.returncode == 0, stack.log_text("bringup")
    text = stack.log_text("bringup")
    assert "Traceback" not in text and "died" not in text and "FELL" not in text, text
    assert "per-step table" in text
    # what bringup did not count is reported by topic and sender (the fake status, the fuzzer's)
    for topic in ("status", "heel_strike", "analysis/steps"):
        assert re.search(rf"bringup: ignored \d+ message\(s\) on {topic} from /walker/\w+", text), text
    # ... the fake fall and finished among them: they reached bringup, and did not end the run
    assert re.search(r"bringup: ignored \d+ message\(s\) on status from /walker/tester ", text), text
