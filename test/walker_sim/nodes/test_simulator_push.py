"""The simulator node's disturbances (issue 11): the ``push`` topic (validated, applied at the
first tick whose stamp is at or after the message's, reported), the ``ground_step`` topic, the
terrain parameters. The test process plays the active controller (as in test_simulator_node).
ROS_DOMAIN_IDs 61..63."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from geometry_msgs.msg import Vector3Stamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from walker_sim.disturbances import validate_push
from walker_sim.hybrid import TickSimulator
from walker_sim.model import WalkerModel
from walker_sim.parameters import WalkerParameters
from walker_sim.ros_contract import stream_qos
from walker_sim.state import WalkerState

REPO = Path(__file__).resolve().parents[3]
P = 2_000_000  # ns per tick at 500 Hz


def test_validate_push() -> None:
    assert validate_push("world", 1.5, 0.0, -0.5, 5.0) == (1.5, -0.5)
    assert validate_push("", 1.5, 0.0, 0.0, 5.0) == (1.5, 0.0)
    assert "frame_id 'map'" in str(validate_push("map", 1.0, 0.0, 0.0, 5.0))
    assert "finite" in str(validate_push("world", math.nan, 0.0, 0.0, 5.0))
    assert "finite" in str(validate_push("world", 0.0, 0.0, math.inf, 5.0))
    assert "planar" in str(validate_push("world", 1.0, 0.2, 0.0, 5.0))
    assert "at most max_push = 5 N s" in str(validate_push("world", 4.0, 0.0, 4.0, 5.0))


def _push(stamp_ns: int, x: float, y: float = 0.0, z: float = 0.0, frame: str = "world") -> Vector3Stamped:
    msg = Vector3Stamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    msg.header.frame_id = frame
    msg.vector.x, msg.vector.y, msg.vector.z = x, y, z
    return msg


def _send(pub: Any, k: int) -> None:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * P, 1_000_000_000)
    msg.name = ["hip"]
    msg.effort = [0.0]
    pub.publish(msg)


def test_push_is_validated_applied_at_its_tick_and_reported(make_stack: Any) -> None:
    stack = make_stack(61)
    ctl = stack.node.create_publisher(JointState, "tester/effort_command", stream_qos(100))
    stack.record_states()
    model_msgs = stack.latched("model_description")
    pushes = stack.node.create_publisher(Vector3Stamped, "push", stream_qos(10))
    steps = stack.node.create_publisher(Float64, "ground_step", stream_qos(10))
    stack.start(
        "simulator",
        params={
            "mode": "lockstep",
            "controller": "tester",
            "wait_for_nodes": ["tester"],
            "command_timeout": 10.0,
            "max_push": 5.0,
        },
    )
    assert stack.spin_until(lambda: len(stack.states) >= 1 and bool(model_msgs), 60.0)  # its start
    desc = json.loads(model_msgs[0])
    assert desc["max_push"] == 5.0 and desc["terrain"] == {"kind": "level"}
    assert stack.spin_until(
        lambda: pushes.get_subscription_count() > 0 and steps.get_subscription_count() > 0, 10
    )
    # bad pushes: rejected with a reason, never queued
    for bad in (_push(0, math.nan), _push(0, 1.0, frame="map"), _push(0, 1.0, y=0.5), _push(0, 4.0, z=4.0)):
        pushes.publish(bad)
    # a push stamped between ticks 2 and 3: applied at tick 3 (the first stamp at or after it)
    pushes.publish(_push(2 * P + P // 2, 1.0, 0.0, -0.25))
    for bad in (math.nan, 0.7, -math.inf):
        steps.publish(Float64(data=bad))
    assert stack.spin_until(lambda: bool(stack.events("push_queued")), 10.0)
    assert stack.spin_until(lambda: len(stack.events("ground_step_rejected")) == 3, 10.0)
    rejected = [e["reason"] for e in stack.events("push_rejected")]
    assert len(rejected) == 4
    assert "finite" in rejected[0] and "'map'" in rejected[1] and "planar" in rejected[2]
    assert "at most max_push = 5 N s" in rejected[3]
    assert "0.5 l" in stack.events("ground_step_rejected")[1]["reason"]
    for k in range(6):
        _send(ctl, k)
        assert stack.spin_until(lambda k=k: len(stack.states) >= k + 2, 10.0)
    event = stack.wait_event("push", 5.0)
    assert event["tick"] == 3 and event["impulse"] == [1.0, -0.25]
    assert event["time"] == pytest.approx(3 * 0.002, abs=1e-15)
    # the run is the offline TickSimulator's, with the push applied at t_3 and nothing else
    params = WalkerParameters.from_dict({k: desc[k] for k in WalkerParameters.__dataclass_fields__})
    sim = TickSimulator(WalkerModel(params), WalkerState(*desc["initial_state"]))
    expect = []
    for k in range(6):
        if k == 3:
            res = sim.apply_push(1.0, -0.25)
            assert res.energy_change == event["energy_change"]
        sim.advance(desc["dt"], (0.0, 0.0))
        st = sim.state
        expect.append(((st.theta1, st.theta_h), (st.dtheta1, st.dtheta_h)))
    assert [(s[1], s[2]) for s in stack.states[1:7]] == expect


def _sim(args: list[str], domain: int) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env["PYTHONPATH"] = str(REPO)
    return subprocess.run(
        [sys.executable, "-m", "walker_sim.nodes.simulator_node", "--ros-args", *args],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["-p", "max_push:=-1.0"], "max_push=-1.0 is invalid: expected [0, 1000] N s"),
        (["-p", "terrain_sigma:=-0.1"], "expected a finite number in [0, 0.166667) m"),
        (["-p", "terrain_seed:=-4"], "terrain_seed=-4 is invalid"),
        (["-p", "terrain:=[0.01, 0.9]"], "ground step h=0.9 m"),
        (["-p", "terrain:=[0.01]", "-p", "terrain_sigma:=0.01"], "terrain and terrain_sigma are both set"),
        (["-p", "terrain_steps:=0"], "terrain_steps=0 is invalid"),
    ],
)
def test_invalid_disturbance_parameters_give_one_line_and_exit_2(args: list[str], expected: str) -> None:
    out = _sim(["-p", "initial_state:=[-0.3, 0.3, 1.1, 0.8]", *args], 62)
    assert out.returncode == 2, out.stderr
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("simulator: error: ") and expected in lines[0], out.stderr
