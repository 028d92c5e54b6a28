"""The simulator and controllers composed into one process (executable ``container``,
``walker bringup --compose``): the same contract as one process per node.

* lockstep joint_states of a composed run equal a separate-process run's, bit for bit;
* controllers swap at runtime inside the container and to a controller in its own process, and
  every applied torque is the active controller's law, while a stranger answering every tick on
  the first controller's topic is refused (foreign_publisher);
* a recorder frozen (SIGSTOP) for 3 s of a composed lockstep run loses no tick;
* ``walker bringup --compose`` records a bag with every tick, from tick 0 to the last, of every
  per-tick topic (read from the bag, not only the holes between its stamps).

ROS_DOMAIN_IDs 170..174; localhost discovery only.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from geometry_msgs.msg import PoseStamped
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from walker_analysis import executables
from walker_analysis.bag.reader import BagReader
from walker_sim.laws import make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import WalkerParameters
from walker_sim.ros_contract import REJECT_REASONS, saturate, stream_qos

REPO = Path(__file__).resolve().parents[2]
ROGUE = REPO / "test" / "walker_sim" / "nodes" / "rogue_publisher.py"
CTL = "uvpdw_controller"
PERIOD_NS = 2_000_000  # 500 Hz: tick k is stamped k * PERIOD_NS exactly


def _lockstep(duration: float, **extra: Any) -> dict[str, Any]:
    return {
        "mode": "lockstep",
        "controller": CTL,
        "duration": duration,
        "wait_for_nodes": ["tester"],
        "stats_period": 0.5,
        "command_timeout": 5.0,  # a loaded 2-core machine may stall a process for a while
        **extra,
    }


def _states(stack: Any, ticks: int) -> list[Any]:
    stack.wait_event("finished", 90.0)
    assert stack.spin_until(lambda: len(stack.states) >= ticks + 1, 10.0)
    return sorted(stack.states)


def test_composed_lockstep_equals_the_separate_processes_bit_for_bit(make_stack: Any) -> None:
    separate = make_stack(170)
    separate.record_states()
    separate.start(CTL)
    separate.start("simulator", params=_lockstep(2.0))
    first = _states(separate, 1000)
    separate.close()

    composed = make_stack(171)
    composed.record_states()
    composed.start_container([("simulator", "simulator", _lockstep(2.0)), (CTL, CTL, {})])
    second = _states(composed, 1000)
    finished = composed.events("finished")[0]
    assert [s[0] for s in first] == [k * 2_000_000 for k in range(1001)]  # no tick lost
    assert second == first  # stamps, positions, velocities, efforts: bit for bit
    assert sum(finished["rejected"].values()) == 0 and finished["watchdog"] == 0


def _law(desc: dict[str, Any], phi: float) -> Any:
    params = WalkerParameters.from_dict({k: desc[k] for k in WalkerParameters.__dataclass_fields__})
    return make_law("uvpdw", WalkerModel(params), phi=phi)


def test_composed_controllers_swap_and_a_stranger_is_refused(make_stack: Any) -> None:
    stack = make_stack(172)
    stack.record_states()
    model = stack.latched("model_description")
    select = stack.node.create_publisher(String, "select_controller", stream_qos(10))
    rogue_argv = [sys.executable, str(ROGUE), f"{CTL}/effort_command", "--answer"]
    stack.start_process("rogue", [*rogue_argv, "--ros-args", "-r", f"__ns:={stack.namespace}"])
    # A controller in its own process beside the container (ros2 run still works).
    stack.start(CTL, name="uvpdw_own_process", params={"phi": 0.015})
    # No duration: a composed lockstep run is too fast to select by wall time within a few sim
    # seconds; the duration is set once both swaps are done.
    sim = _lockstep(
        0.0,
        controllers=["uvpdw_fast", "uvpdw_own_process"],
        wait_for_nodes=["tester", "rogue", "uvpdw_fast", "uvpdw_own_process"],
    )
    stack.start_container(
        [("simulator", "simulator", sim), (CTL, CTL, {"phi": 0.01}), (CTL, "uvpdw_fast", {"phi": 0.02})],
    )
    # volatile: a selection sent before the simulator's subscription matched would be lost
    assert stack.spin_until(lambda: select.get_subscription_count() > 0, 60.0), "select_controller unmatched"
    after = 0.5
    for name in ("uvpdw_fast", "uvpdw_own_process"):
        assert stack.spin_until(lambda t=after: bool(stack.states) and max(stack.states)[0] >= t * 1e9, 60.0)
        select.publish(String(data=name))
        assert stack.spin_until(
            lambda name=name: any(e["to"] == name for e in stack.events("controller_swap")), 20.0
        ), [e for e in stack.status if e.get("event") != "stats"]
        after = stack.events("controller_swap")[-1]["time"] + 0.5
    assert stack.spin_until(lambda: bool(stack.states) and max(stack.states)[0] >= after * 1e9, 60.0)
    end = round(max(stack.states)[0] * 1e-9 + 1.0, 3)
    ok, reason = stack.set_parameter(
        "simulator", "duration", Parameter("duration", value=end).get_parameter_value()
    )
    assert ok, reason
    finished = stack.wait_event("finished", 90.0)
    ticks = finished["ticks"]
    assert stack.spin_until(lambda: len(stack.states) >= ticks + 1, 10.0)
    states = sorted(stack.states)
    assert [s[0] for s in states] == [k * 2_000_000 for k in range(ticks + 1)], "a tick is missing"
    assert stack.spin_until(lambda: bool(model), 5.0)
    desc = json.loads(model[0])
    laws = {CTL: _law(desc, 0.01), "uvpdw_fast": _law(desc, 0.02), "uvpdw_own_process": _law(desc, 0.015)}
    # Which controller's command produced each tick: the swap events say from which tick on.
    swaps = sorted((e["tick"], e["to"]) for e in stack.events("controller_swap"))
    assert [name for _, name in swaps] == ["uvpdw_fast", "uvpdw_own_process"]
    off = []
    for k in range(1, len(states)):
        active = CTL
        for tick, name in swaps:
            if k - 1 >= tick:
                active = name
        _, pos, vel, _ = states[k - 1]
        u = laws[active].torque(pos[0], pos[0] - pos[1], vel[0], vel[0] - vel[1])
        (_, u2), _ = saturate(u, desc["torque_limit"])
        if states[k][3] != (0.0, u2):
            off.append(k)
    assert off == [], f"{len(off)} ticks off the active law, first {off[:5]} (swaps {swaps})"
    rejected = finished["rejected"]
    assert rejected["foreign_publisher"] > 100, rejected  # the stranger reached the simulator
    # The standby in its own process may answer a state out of order while it catches up after
    # its start (seen in 1 of ~4 runs: stale 79 and flood 1 from it, the first at tick 108, before
    # any swap); every applied torque is the active law's all the same (checked above).
    allowed = ("foreign_publisher", "stale", "flood")
    assert all(rejected[r] == 0 for r in REJECT_REASONS if r not in allowed), json.dumps(rejected)
    assert finished["swaps"] == 2 and finished["watchdog"] == 0 and finished["falls"] == 0


def test_composed_run_with_a_frozen_recorder_loses_no_tick(make_stack: Any, tmp_path: Path) -> None:
    """SIGSTOP the recorder for 3 s of a composed lockstep run: the bag holds every tick of every
    per-tick topic and every command (the simulator waits for its acknowledgements)."""
    stack = make_stack(174)
    bag = tmp_path / "frozen"
    recorder = stack.start("recorder", params={"output": str(bag)})
    sim = _lockstep(6.0, wait_for_nodes=["tester", "recorder"], wait_for_recorders=["recorder"])
    stack.start_container([("simulator", "simulator", sim), (CTL, CTL, {})])
    stack.wait_event("started", 60.0)
    stack.frozen_for(recorder.pid, 3.0)
    finished = stack.finished_after_freeze(120.0)
    ticks = finished["tick"]
    assert ticks == 3000
    assert finished["ack_wait_total_s"] > 1.0  # the freeze did hold the run up (it is ~1 s unfrozen)
    # the container exits once the recorder has acknowledged the last ticks (flush_publishers)
    assert stack.procs["container"].wait(timeout=30.0) == 0
    assert stack.stop("recorder", timeout=30.0) == 0
    expected = [k * 2_000_000 for k in range(ticks + 1)]
    with BagReader(bag) as reader:
        assert stack.bag_stamps(reader, "/walker/joint_states", JointState) == expected
        assert stack.bag_stamps(reader, "/walker/com_pose", PoseStamped) == expected
        assert stack.bag_stamps(reader, "/clock", Clock) == expected
        commands = stack.bag_stamps(reader, f"/walker/{CTL}/effort_command", JointState)
    assert commands[:ticks] == expected[:ticks]  # the answer to every tick that was run


def test_bringup_compose_records_every_tick(tmp_path: Path, bag_stamps: Any) -> None:
    bag = tmp_path / "bag"
    env = executables.child_env()
    env["ROS_DOMAIN_ID"] = "173"
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    cmd = [sys.executable, "-m", "walker_analysis.cli", "bringup", "--compose", "--duration", "3"]
    run = subprocess.run(
        [*cmd, "--swap-at", "1.5", "--swap-phi", "0.02", "--record", str(bag), "--quiet"],
        env=env,
        capture_output=True,
        text=True,
        timeout=180,
        check=False,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    assert "simulator+uvpdw_controller+uvpdw_controller_b" in run.stdout
    assert "controller_swap" in run.stdout
    info = subprocess.run(
        [sys.executable, "-m", "walker_analysis.cli", "bag", "info", str(bag)],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert info.returncode == 0, info.stderr
    missing = [line for line in info.stdout.splitlines() if "Missing:" in line]
    assert len(missing) == 5, info.stdout  # /clock, com_pose, joint_states, two effort_commands
    assert all("Missing: 0 " in line for line in missing), info.stdout
    # "Missing: 0" counts only holes between recorded stamps: a recorder that lost the first ticks
    # (or the last) passes it. The bag itself must hold ticks 0..duration * rate, each once.
    ticks = 1500  # 3 s at 500 Hz
    expected = [k * PERIOD_NS for k in range(ticks + 1)]
    with BagReader(bag) as reader:
        [description] = list(reader.messages(topics=["/walker/model_description"]))
        assert json.loads(deserialize_message(description.data, String).data)["rate"] == 500.0
        for topic, msg_type in (
            ("/walker/joint_states", JointState),
            ("/walker/com_pose", PoseStamped),
            ("/clock", Clock),
        ):
            stamps = bag_stamps(reader, topic, msg_type)
            assert stamps == expected, (topic, len(stamps), stamps[:2], stamps[-2:])
        for controller in (CTL, f"{CTL}_b"):  # the active one and the standby swapped to
            topic = f"/walker/{controller}/effort_command"
            commands = bag_stamps(reader, topic, JointState)
            # the answer to every tick the simulator ran; the one to its final state (after which
            # it stops) may come too late for the composed controller's own stop
            assert commands[:ticks] == expected[:ticks], (topic, len(commands), commands[:2])
            assert len(commands) in (ticks, ticks + 1), (topic, len(commands), commands[-2:])


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        ([], "no --node given"),
        (["--node", "walker"], "unknown executable 'walker'"),
        (["--node", "simulator", "--node", "simulator"], "at most one simulator"),
        (["--node", "simulator -p rate:=500"], "expected 'simulator --ros-args ...'"),
        (["--node", "simulator", "--ros-args", "-r", "__node:=x"], "process-wide '-r __node:=NAME'"),
        (["--bogus"], "unexpected argument '--bogus'"),
    ],
)
def test_container_usage_errors(argv: list[str], message: str) -> None:
    run = subprocess.run(
        executables.command("container", argv),
        env=executables.child_env(),
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert run.returncode == 2, run.stdout + run.stderr
    assert message in run.stderr, run.stderr


@pytest.mark.parametrize(
    ("node", "label", "why"),
    [
        # a parameter the node refuses, with its reason (sim_config's)
        ("simulator --ros-args -p rate:=-5.0", "simulator", "rate=-5.0 is invalid: expected [1, 10000] Hz"),
        # arguments rcl itself refuses, of a renamed node
        (
            "passive_controller --ros-args -r __node:=standby -p",
            "passive_controller named standby",
            "invalid node arguments: ",
        ),
    ],
)
def test_the_container_names_the_node_it_cannot_start(node: str, label: str, why: str) -> None:
    other = "simulator" if node.startswith("passive") else "passive_controller"
    run = subprocess.run(
        executables.command("container", ["--node", other, "--node", node]),
        env=executables.child_env({**os.environ, "ROS_DOMAIN_ID": "173"}),
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert run.returncode == 2, run.stdout + run.stderr
    errors = [line for line in run.stderr.splitlines() if line.startswith("container: error: ")]
    assert len(errors) == 1 and errors[0].startswith(f"container: error: --node {label}: "), run.stderr
    assert why in errors[0], run.stderr
    assert "Traceback" not in run.stderr


@pytest.mark.parametrize(
    ("flags", "composed"),
    [
        ([], True),
        (["--mode", "lockstep"], True),
        (["--mode", "realtime"], False),
        (["--no-compose"], False),
        (["--mode", "realtime", "--compose"], True),
    ],
)
def test_bringup_composes_lockstep_by_default(flags: list[str], composed: bool) -> None:
    from walker_analysis import bringup
    from walker_analysis.bringup_plan import CONTAINER, processes

    plan = bringup.make_plan(
        bringup.build_parser().parse_args(["--swap-at", "1", "--swap-phi", "0.02", *flags])
    )
    assert plan.compose is composed
    exes = [spec.exe for spec, _ in processes(plan, None)]
    if composed:
        assert exes == ["analysis", CONTAINER]  # the two controllers are inside the container
    else:
        assert exes == ["uvpdw_controller", "uvpdw_controller", "analysis", "simulator"]
