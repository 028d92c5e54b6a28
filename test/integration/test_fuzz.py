"""Fuzz: random content, random lengths, random names and wrong types thrown for a few seconds at
every topic the stack's nodes subscribe (fuzz_publisher.py finds them in the graph), with the stack
run by `walker bringup` (simulator, controller, analysis, recorder, and bringup's own node). No
node may die, and in lockstep the walker keeps its gait: after the fuzz it walks at the limit
cycle's speed. A stranger's "fall" or "finished" on status does not end the run, and the analysis
node analyses the simulator's inputs only: the fuzz's are refused by sender, none is analysed;
the controller answers the simulator's states only (the fuzz's joint_states and model_description
are refused by sender, on its /diagnostics).

Delivery is proven, not assumed: the fuzzer sends nothing before each of its publishers matched
every subscription the graph lists for the topic, and reports per topic what it sent (with the
SHA-1 of each message). Anyone may push, step the ground or select a controller (docs/topics.md,
"Who may command the walker"), so there the fuzz is out of range or names no live standby, and the
simulator must reject each (push_rejected, ground_step_rejected, swaps_refused) without moving
the walker; it refuses every command on the controller's topic by sender (foreign_publisher), the
fuzz's well-formed ones stamped at the next ticks among them; the recorder's bag holds every
message the fuzz sent on a topic it subscribed (status among them), byte for byte. The stack runs
in lockstep, a pure function of its parameters: the simulator's joint_states of the whole fuzzed
run (the bag's, less the fuzz's by SHA-1) equal bit for bit those of an unfuzzed run of the same
parameters and length.

ROS_DOMAIN_ID 154; 155 for the unfuzzed reference run.
"""

from __future__ import annotations

import hashlib
import json
import re
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.serialization import serialize_message
from std_msgs.msg import String

from walker_analysis.bag.reader import BagReader
from walker_analysis.codec import decode_joint_state
from walker_analysis.limit_cycle import find_limit_cycle
from walker_control.laws import make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import WalkerParameters
from walker_sim.ros_contract import stream_qos

HERE = Path(__file__).resolve().parent
NODES = ("simulator", "uvpdw_controller", "analysis", "recorder", "walker_bringup")
BRINGUP = [sys.executable, "-m", "walker_analysis.bringup", "--quiet", "--startup-timeout", "60"]
RATE = 500.0  # Hz: the simulator's default tick rate (bringup does not set it)
PERIOD_NS = round(1e9 / RATE)
NS = "/walker"
FUZZER = [sys.executable, str(HERE / "fuzz_publisher.py"), "--seconds", "3", "--rate", "800", "--seed", "9"]
FUZZER += ["--skip", "tester", "--tick-rate", f"{RATE:g}"]


def _cycle_speed() -> float:
    model = WalkerModel(WalkerParameters())
    cycle = find_limit_cycle(model, make_law("uvpdw", model, phi=0.01).torque_flagged)
    assert cycle.step is not None
    return float(cycle.step.speed)


def _steps(strikes: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [s for s in strikes if s.get("first_step") is False and isinstance(s.get("com_x"), float)]


def _alive(stack: Any) -> set[str]:
    return {name for name, ns in stack.node.get_node_names_and_namespaces() if ns == stack.namespace}


def _sha1(data: bytes) -> str:
    """As fuzz_publisher.wire_sha1: of the data padded to 4 bytes (a payload on the wire is)."""
    return hashlib.sha1(data + bytes(-len(data) % 4)).hexdigest()


def _recorded(bag: Path, topic: str) -> list[bytes]:
    with BagReader(bag) as reader:
        return [m.data for m in reader.messages(topics=[topic])]


def _reference_states(tmp_path: Path, env: dict[str, str], ticks: int) -> list[bytes]:
    """joint_states of an unfuzzed bringup (same command line) of ``ticks`` ticks, from its bag."""
    env = dict(env, ROS_DOMAIN_ID="155")
    bag = tmp_path / "reference"
    argv = [*BRINGUP, "--duration", f"{ticks / RATE:.6f}", "--record", str(bag)]
    out = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    return _recorded(bag, f"{NS}/joint_states")


def _first_difference(a: list[bytes], b: list[bytes]) -> int:
    return next((i for i, (x, y) in enumerate(zip(a, b, strict=False)) if x != y), min(len(a), len(b)))


def test_fuzz_every_subscribed_topic_no_node_dies_and_the_gait_holds(make_stack: Any, tmp_path: Path) -> None:
    expected = _cycle_speed()
    stack = make_stack(154)
    out_path = tmp_path / "bringup.out"
    with open(out_path, "w") as out:
        bringup = subprocess.Popen(
            [*BRINGUP, "--duration", "0", "--record", str(tmp_path / "bag")],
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
    # the fuzz starts after this tick (the last heel strike's: all the simulator's before the fuzz)
    tick_before = max(s["tick"] for s in stack.strikes if isinstance(s.get("tick"), int))
    log = tmp_path / "fuzzer.log"
    report_path = tmp_path / "fuzz.json"
    ros_args = ["--ros-args", "-r", f"__ns:={stack.namespace}"]
    with open(log, "w") as fuzz_out:
        fuzzer = subprocess.Popen(
            [*FUZZER, "--expect", *NODES, "--report", str(report_path), *ros_args],
            env=stack.env,
            stdout=fuzz_out,
            stderr=subprocess.STDOUT,
        )
        try:
            assert stack.spin_until(lambda: fuzzer.poll() is not None, 60.0)
        finally:
            if fuzzer.poll() is None:
                fuzzer.kill()
    n_stats = len(stack.events("stats"))
    assert stack.spin_until(lambda: len(stack.events("stats")) > n_stats, 10.0)
    tick_after = stack.events("stats")[-1]["tick"]  # ... and ended before this one
    text = log.read_text()
    assert fuzzer.returncode == 0, text
    sent: dict[str, dict[str, Any]] = json.loads(report_path.read_text())
    # Every topic was fuzzed for its subscribers, each publisher matched every subscription the
    # graph lists for the topic before the first message, and every message was acknowledged.
    for topic, e in sent.items():
        assert e["matched"] >= e["expected"] >= 1 and e["sent"] > 0 and e["acked"], (topic, e, text)
    for topic, node in (
        ("select_controller", "simulator"),
        ("push", "simulator"),
        ("ground_step", "simulator"),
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
        entry = sent.get(f"{NS}/{topic}", {})
        assert f"{NS}/{node}" in entry.get("subscribers", []), f"{topic} was not fuzzed for {node}:\n{text}"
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
    # The simulator took the fuzz's pushes, ground steps and controller selections (anyone may send
    # them: the fuzz's are out of range, or name no live standby) and rejected every one: each
    # rejected push and ground step is a status event, each refused selection is counted in stats
    # (a selection of the active controller is no swap, and no refusal). And it refused every
    # command on the controller's topic, the well-formed ones aimed at the next ticks among them,
    # by sender (keep-all: none is lost).
    active = String(data="uvpdw_controller")
    no_swap = _sha1(serialize_message(active))
    selections = sent[f"{NS}/select_controller"]["sha1"]
    wanted_counts = {
        "push_rejected": sent[f"{NS}/push"]["sent"],
        "ground_step_rejected": sent[f"{NS}/ground_step"]["sent"],
        "swaps_refused": sum(1 for h in selections if h != no_swap),
        "foreign_publisher": sent[f"{NS}/uvpdw_controller/effort_command"]["sent"],
    }
    assert sent[f"{NS}/uvpdw_controller/effort_command"]["aimed"] > 0, text

    def simulator_counts() -> dict[str, int]:
        return {
            "push_rejected": len(stack.events("push_rejected")),
            "ground_step_rejected": len(stack.events("ground_step_rejected")),
            "swaps_refused": stack.events("stats")[-1]["swaps_refused"],
            "foreign_publisher": stack.events("stats")[-1]["rejected"]["foreign_publisher"],
        }

    stack.spin_until(lambda: simulator_counts() == wanted_counts, 10.0)
    print(f"fuzz sent {wanted_counts}, simulator counted {simulator_counts()}")
    assert simulator_counts() == wanted_counts, (simulator_counts(), wanted_counts)
    for kind in ("push_queued", "push", "ground_step", "controller_swap"):
        assert not stack.events(kind), stack.events(kind)[:3]
    assert stack.events("stats")[-1]["swaps"] == 0
    assert stack.events("stats")[-1]["active_controller"] == "uvpdw_controller"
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
    # The recorder got every message the fuzz sent on a topic it subscribes, status among them,
    # byte for byte (each publisher had matched it and had every message acknowledged).
    recorded: dict[str, list[bytes]] = {}
    with BagReader(tmp_path / "bag") as reader:
        for m in reader.messages():
            recorded.setdefault(m.topic, []).append(m.data)
    to_recorder = [t for t, e in sent.items() if f"{NS}/recorder" in e["subscribers"]]
    assert f"{NS}/status" in to_recorder and f"{NS}/joint_states" in to_recorder, to_recorder
    lost = {
        t: sum((Counter(sent[t]["sha1"]) - Counter(map(_sha1, recorded.get(t, [])))).values())
        for t in to_recorder
    }
    assert not any(lost.values()), f"fuzz messages not recorded, by topic: {lost}"
    # The simulator's joint_states (the bag's, less the fuzz's) of the whole run, the fuzz (after
    # tick tick_before, before tick tick_after) included, are bit for bit those of an unfuzzed run.
    fuzz_states = set(sent[f"{NS}/joint_states"]["sha1"])
    states = [d for d in recorded[f"{NS}/joint_states"] if _sha1(d) not in fuzz_states]
    stamps = [decode_joint_state(d).stamp_ns for d in states]
    assert stamps == [k * PERIOD_NS for k in range(len(stamps))], "a tick missing or added"
    assert len(states) > tick_after > tick_before >= 0, (len(states), tick_before, tick_after)
    reference = _reference_states(tmp_path, stack.env, len(states) - 1)
    i = _first_difference(states, reference)
    assert i == len(states) == len(reference), (
        f"joint_states differ from the unfuzzed run's from tick {i} on (the fuzz ran between ticks "
        f"{tick_before} and {tick_after}; {len(states)} ticks, {len(reference)} in the reference)"
    )
