"""The simulator node: command validation, startup parameter errors, bad inputs rejected and counted
with the state unharmed, the watchdog, swaps refused, reset, runtime parameter validation.

The test process plays the active controller (node ``tester`` publishing ``tester/effort_command``)
against a real ``python -m walker_sim.nodes.simulator_node`` process (a real controller where said).
ROS_DOMAIN_IDs 11..15, 179 and 180, one per test.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from rcl_interfaces.msg import ParameterType, ParameterValue
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger

from walker_sim.hybrid import TickSimulator
from walker_sim.model import WalkerModel
from walker_sim.parameters import WalkerParameters
from walker_sim.ros_contract import saturate, stream_qos, validate_command
from walker_sim.state import WalkerState

REPO = Path(__file__).resolve().parents[2]
STIFF_ROBOT = ["-p", "mass_leg:=0.001", "-p", "b:=0.001", "-p", "torque_limit:=1000000.0"]


# --- pure parts -----------------------------------------------------------------------------------
def test_validate_command() -> None:
    assert validate_command(["hip"], [1.5], has_ankle=False) == (0.0, 1.5)
    assert validate_command(["stance_ankle", "hip"], [0.0, 1.5], has_ankle=False) == (0.0, 1.5)
    assert validate_command(["hip", "stance_ankle"], [1.5, 0.5], has_ankle=True) == (0.5, 1.5)
    assert validate_command(["stance_ankle", "hip"], [0.5, 1.5], has_ankle=False) == "ankle_torque"
    assert validate_command(["hip"], [math.nan], has_ankle=True) == "non_finite"
    assert validate_command(["hip"], [math.inf], has_ankle=True) == "non_finite"
    assert validate_command(["hip"], [1.0, 2.0], has_ankle=True) == "wrong_length"
    assert validate_command([], [], has_ankle=True) == "wrong_length"
    assert validate_command(["knee"], [1.0], has_ankle=True) == "unknown_joint"
    assert validate_command(["hip", "hip"], [1.0, 1.0], has_ankle=True) == "unknown_joint"
    assert saturate((30.0, -25.0), 20.0) == ((20.0, -20.0), True)
    assert saturate((3.0, -2.0), 20.0) == ((3.0, -2.0), False)


def test_impact_pre_state_recovers_the_pre_impact_velocities() -> None:
    from walker_sim.hybrid import StepRecord, simulate_step
    from walker_sim.impact import impact_pre_state
    from walker_sim.laws import make_law
    from walker_sim.limit_cycle import find_limit_cycle

    model = WalkerModel(WalkerParameters())
    law = make_law("uvpdw", model, phi=0.01)
    cycle = find_limit_cycle(model, law.torque_flagged)
    assert cycle.fixed_point is not None
    record = simulate_step(model, law.torque_flagged, cycle.fixed_point)
    assert isinstance(record, StepRecord)
    pre = impact_pre_state(model, record.impact)
    assert pre == pytest.approx(tuple(record.end), abs=1e-12)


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
        (["-p", "radius:=-0.1"], "radius=-0.1 is invalid"),
        (["-p", "radius:=1"], "expected a double"),
        (["-p", "mode:=fast"], "mode='fast' is invalid"),
        (["-p", "feet:=flat"], "0 for flat feet"),
        (["-p", "initial_state:=[0.1, 0.2]"], "expected 4"),
        (["-p", "initial_gait.law:=ctr"], "ankle actuator"),
        (["-p", "rate:=-5.0"], "rate=-5.0 is invalid"),
        (["-p", "torque_limit:=0.0"], "torque_limit=0.0 is invalid"),
        # a node name no node can have would be waited for until startup_timeout
        (["-p", "wait_for_recorders:=[recorder, 1recorder]"], "wait_for_recorders[1]='1recorder' is invalid"),
        (["-p", "wait_for_nodes:=['rec order']"], "wait_for_nodes[0]='rec order' is invalid"),
        (["-p", "wait_for_nodes:=['/walker//analysis']"], "expected a node name"),
        (["-p", "wait_for_recorders:=['r\u00e9corder']"], "only ASCII"),
        # no initial_state and a robot whose limit-cycle search cannot be integrated (its trial
        # steps underflow: 1e6 N m on a swing leg of m b^2 = 1e-9 kg m^2)
        (STIFF_ROBOT, "initial_gait: no limit cycle of uvpdw (phi=0.01, mu=2.5) on semicircular feet"),
        (STIFF_ROBOT, "(the search failed: step size underflow at t = 0.000000 s in a trial step"),
    ],
)
def test_invalid_startup_parameters_give_one_line_and_exit_2(args: list[str], expected: str) -> None:
    out = _sim(args, 11)
    assert out.returncode == 2, out.stderr
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, out.stderr
    assert lines[0].startswith("simulator: error: ") and expected in lines[0]
    assert "Traceback" not in out.stderr


# --- the tester as controller ---------------------------------------------------------------------
class FakeController:
    """The test node answering joint_states on tester/effort_command by hand."""

    def __init__(self, stack: Any) -> None:
        self.stack = stack
        self.pub = stack.node.create_publisher(JointState, "tester/effort_command", stream_qos(100))
        stack.record_states()

    def send(self, stamp_ns: int, names: list[str], efforts: list[float]) -> None:
        msg = JointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        msg.name = names
        msg.effort = efforts
        self.pub.publish(msg)

    def wait_tick(self, k: int, timeout: float = 60.0) -> tuple[Any, ...]:  # tick 0: a process start
        assert self.stack.spin_until(
            lambda: any(s[0] == k * 2_000_000 for s in self.stack.states), timeout
        ), f"no joint_states for tick {k}; have {[s[0] for s in self.stack.states][-5:]}"
        return next(s for s in self.stack.states if s[0] == k * 2_000_000)


def _start_sim(stack: Any, **params: Any) -> None:
    stack.start(
        "simulator",
        params={
            "mode": "lockstep",
            "controller": "tester",
            "wait_for_nodes": ["tester"],
            "stats_period": 0.2,
            **params,
        },
    )


def _latest_stats(stack: Any) -> dict[str, Any]:
    n = len(stack.events("stats"))
    assert stack.spin_until(lambda: len(stack.events("stats")) > n + 1, 10.0)
    stats: dict[str, Any] = stack.events("stats")[-1]
    return stats


def _stats_showing(stack: Any, counts: dict[str, int], timeout: float = 30.0) -> dict[str, Any]:
    """The first stats event whose rejection counts reach ``counts``: the simulator has read those
    commands (a wall-clock wait may end before a loaded simulator did)."""

    def reached() -> bool:
        stats = stack.events("stats")
        return bool(stats) and all(stats[-1]["rejected"].get(r, 0) >= n for r, n in counts.items())

    assert stack.spin_until(reached, timeout), (counts, stack.events("stats")[-1:])
    stats: dict[str, Any] = stack.events("stats")[-1]
    return stats


def test_bad_commands_are_rejected_counted_and_leave_the_state_unharmed(make_stack: Any) -> None:
    stack = make_stack(12)
    ctl = FakeController(stack)
    model_msgs = stack.latched("model_description")
    _start_sim(stack, command_timeout=10.0)
    s0 = ctl.wait_tick(0)
    assert stack.spin_until(lambda: bool(model_msgs), 10.0)
    desc = json.loads(model_msgs[0])
    P = 2_000_000
    # Tick 0: every kind of bad input; none may advance the simulator.
    ctl.send(0, ["hip"], [math.nan])
    ctl.send(0, ["hip"], [math.inf])
    ctl.send(0, ["hip"], [1.0, 2.0])
    ctl.send(0, ["knee"], [1.0])
    ctl.send(0, ["stance_ankle", "hip"], [0.7, 0.1])  # ankle torque on semicircular feet
    ctl.send(5 * P, ["hip"], [0.1])  # a tick that does not exist yet
    ctl.send(P // 2, ["hip"], [0.1])  # off the tick grid
    bad = {"non_finite": 2, "wrong_length": 1, "unknown_joint": 1, "ankle_torque": 1}
    _stats_showing(stack, {**bad, "future": 1, "bad_stamp": 1})  # all of them read
    assert len(stack.states) == 1, "a bad command advanced the simulator"
    # The valid answer for tick 0, then a flood of repeats for the same stamp (the reader's
    # keep-last queue may drop some of them: whatever arrives is rejected and counted).
    ctl.send(0, ["hip"], [0.25])
    s1 = ctl.wait_tick(1)
    for _ in range(30):
        ctl.send(0, ["hip"], [5.0])
    stack.spin_for(0.2)
    ctl.send(P, ["stance_ankle", "hip"], [0.0, -0.125])
    s2 = ctl.wait_tick(2)
    ctl.send(P, ["hip"], [3.0])  # tick 1 again: flood
    ctl.send(0, ["hip"], [3.0])  # older than accepted: stale
    _stats_showing(stack, {"flood": 2, "stale": 1})
    stats = _latest_stats(stack)  # and a little later: nothing else moved
    rejected = stats["rejected"]
    for reason in ("non_finite", "wrong_length", "unknown_joint", "ankle_torque", "future", "bad_stamp"):
        assert rejected[reason] >= 1, (reason, rejected)
    assert rejected["non_finite"] == 2
    assert rejected["flood"] >= 2 and rejected["stale"] >= 1
    assert stats["tick"] == 2 and len(stack.states) == 3
    # The state is exactly what the same two valid commands give offline.
    params = WalkerParameters.from_dict({k: desc[k] for k in WalkerParameters.__dataclass_fields__})
    sim = TickSimulator(WalkerModel(params), WalkerState(*desc["initial_state"]))
    expect = []
    for u in ((0.0, 0.25), (0.0, -0.125)):
        sim.advance(desc["dt"], u)
        st = sim.state
        expect.append(((st.theta1, st.theta_h), (st.dtheta1, st.dtheta_h), u))
    assert s0[1] == (desc["initial_state"][0], desc["initial_state"][0] - desc["initial_state"][1])
    assert (s1[1], s1[2], s1[3]) == expect[0]
    assert (s2[1], s2[2], s2[3]) == expect[1]
    assert stack.events("rejected"), "rejections are reported on status (rate-limited)"


def test_watchdog_zero_torque_then_recovers(make_stack: Any) -> None:
    stack = make_stack(13)
    ctl = FakeController(stack)
    _start_sim(stack, command_timeout=0.3)
    for k in range(5):
        ctl.wait_tick(k)
        ctl.send(k * 2_000_000, ["hip"], [0.5])
    ctl.wait_tick(5)
    # Silence: after command_timeout the simulator ticks on by itself with zero torque.
    event = stack.wait_event("watchdog", 5.0)
    assert event["controller"] == "tester"
    assert stack.spin_until(lambda: len(stack.states) > 20, 5.0)
    assert all(s[3] == (0.0, 0.0) for s in stack.states[7:20])
    # The controller answers the current tick again: the warning clears, lockstep resumes. Each
    # state is answered with a hip torque of its own, so that a tick run on the answer to its
    # state (lockstep) is told from a paced one (run on whatever command came last).
    P = 2_000_000
    sent: dict[int, float] = {}  # stamp -> the hip torque answered to that state

    def answer_the_latest() -> None:
        # as a controller does: answer each new state (under load, one answer may arrive after
        # the paced simulator moved on, and is rejected as stale; the next one lands)
        latest = stack.states[-1][0]
        if latest not in sent:
            sent[latest] = 0.5 + (latest // P % 1000) * 1e-4
            ctl.send(latest, ["hip"], [sent[latest]])

    def cleared() -> bool:
        answer_the_latest()
        return bool(stack.events("watchdog_cleared"))

    assert stack.spin_until(cleared, 20.0), "the watchdog did not clear"

    def in_lockstep() -> bool:
        efforts = {s[0]: s[3] for s in stack.states}
        if any(efforts.get(stamp + P) == (0.0, u) for stamp, u in sent.items()):
            return True
        answer_the_latest()
        return False

    assert stack.spin_until(in_lockstep, 20.0), "no tick ran on the answer to its own state"
    # Lockstep, not the watchdog's paced ticks: silent again, the controller trips the watchdog
    # again, at the first tick it did not answer (paced ticks would run on without it).
    assert stack.spin_until(lambda: len(stack.events("watchdog")) >= 2, 20.0), "no second watchdog"
    assert stack.events("watchdog")[1]["tick"] == max(sent) // P + 1, (stack.events("watchdog"), max(sent))


@pytest.mark.parametrize(("mode", "domain"), [("realtime", 179), ("lockstep", 180)])
def test_a_stopped_simulator_does_not_blame_its_controller(make_stack: Any, mode: str, domain: int) -> None:
    """SIGSTOP the simulator itself for 1.5 s (three command_timeouts) while a real controller
    answers it: once it runs again, the controller's answers wait unread in its queue. That stall
    is logged and counted (stats ``stalls``), and no watchdog fires: the walker keeps its torques."""
    stack = make_stack(domain)
    stack.start("uvpdw_controller")
    params = {"mode": mode, "controller": "uvpdw_controller", "duration": 600.0}
    params.update(wait_for_nodes=["tester", "uvpdw_controller"], command_timeout=0.5, stats_period=0.2)
    sim = stack.start("simulator", params=params)
    stack.wait_event("started", 60.0)
    assert stack.spin_until(lambda: _latest_stats(stack)["tick"] > 500, 60.0)
    assert stack.events("watchdog") == []
    stack.frozen_for(sim.pid, 1.5)
    assert stack.spin_until(lambda: stack.events("stats")[-1].get("stalls", 0) >= 1, 30.0), stack.events(
        "stats"
    )[-1]
    stats = stack.events("stats")[-1]
    stack.spin_for(1.0)
    assert stack.events("watchdog") == [], stack.events("watchdog")
    after = _latest_stats(stack)
    assert after["stalls"] == 1 and after["watchdog"] == 0 and after["tick"] > stats["tick"], after
    if mode == "realtime":
        assert after["overruns"] >= 1  # the ticks it missed were skipped, and counted


def _set_parameter(stack: Any, name: str, value: ParameterValue) -> tuple[bool, str]:
    return stack.set_parameter("simulator", name, value)  # type: ignore[no-any-return]


def test_a_numerical_failure_is_a_fall_that_keeps_the_state_and_reset_recovers(make_stack: Any) -> None:
    """A tick the engine cannot integrate (the active controller's 1e6 N m on a swing leg of
    m b^2 = 1e-9 kg m^2: the integrator meets its tolerance only with steps of ~1e-10 s, and gives
    up at its cap of 100,000 steps instead of grinding on for a minute with the node frozen) halts
    the run as a fall that says why; the node lives on, publishes no state of that tick, keeps the
    state it had, and reset starts again."""
    stack = make_stack(16)
    ctl = FakeController(stack)
    initial = [-0.14, 0.14, 1.0, 1.0]
    _start_sim(stack, mass_leg=0.001, b=0.001, torque_limit=1e6, initial_state=initial, command_timeout=10.0)
    s0 = ctl.wait_tick(0)
    ctl.send(0, ["hip"], [1e6])
    fall = stack.wait_event("fall", 30.0)
    cap = "numerical failure: more than 100000 integration steps in one integration at t = "
    assert fall["reason"].startswith(cap), fall
    assert "m b^2 = 1e-09 kg m^2" in fall["reason"], fall["reason"]
    assert fall["state"] == initial and fall["steps"] == 0
    stats = _latest_stats(stack)
    assert stats["tick"] == 0 and stats["falls"] == 1, stats
    ctl.send(0, ["hip"], [0.1])  # halted: nothing moves it until reset
    stack.spin_for(0.5)
    assert [s[0] for s in stack.states] == [0]
    client = stack.node.create_client(Trigger, "reset")
    assert client.wait_for_service(timeout_sec=10.0)
    future = client.call_async(Trigger.Request())
    assert stack.spin_until(future.done, 10.0) and future.result().success
    after = ctl.wait_tick(1)  # the initial state again, under a fresh stamp
    assert (after[1], after[2]) == (s0[1], s0[2])
    ctl.send(2_000_000, ["hip"], [0.0])
    ctl.wait_tick(2)  # and it ticks on a torque it can integrate


def test_select_unknown_refused_reset_and_runtime_parameters(make_stack: Any) -> None:
    stack = make_stack(14)
    ctl = FakeController(stack)
    active = stack.latched("active_controller")
    _start_sim(stack)
    for k in range(3):
        ctl.wait_tick(k)
        ctl.send(k * 2_000_000, ["hip"], [0.4])
    ctl.wait_tick(3)
    assert stack.spin_until(lambda: active == ["tester"], 5.0)
    # Selecting a controller nobody runs is refused, and nothing changes.
    select = stack.node.create_publisher(String, "select_controller", stream_qos(10))
    assert stack.spin_until(lambda: select.get_subscription_count() > 0, 30.0)  # volatile
    select.publish(String(data="nobody_controller"))
    refused = stack.wait_event("swap_refused", 10.0)
    assert refused["controller"] == "nobody_controller" and refused["active"] == "tester"
    stack.spin_for(0.2)
    assert active == ["tester"] and not stack.events("controller_swap")
    # reset restores the initial state under a fresh stamp.
    client = stack.node.create_client(Trigger, "reset")
    assert client.wait_for_service(timeout_sec=10.0)
    future = client.call_async(Trigger.Request())
    assert stack.spin_until(future.done, 10.0) and future.result().success
    after = ctl.wait_tick(4)
    assert after[1] == stack.states[0][1] and after[2] == stack.states[0][2]
    assert stack.wait_event("reset", 5.0)["tick"] == 4
    # Runtime parameters: validated with a reason; model parameters are fixed.
    ok, reason = _set_parameter(
        stack, "torque_limit", ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=-1.0)
    )
    assert not ok and "torque_limit=-1.0 is invalid" in reason
    ok, reason = _set_parameter(
        stack, "radius", ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=0.3)
    )
    assert not ok and "fixed at startup" in reason
    ok, reason = _set_parameter(
        stack, "command_timeout", ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=2.0)
    )
    assert ok, reason


def test_realtime_watchdog_applies_zero_torque(make_stack: Any) -> None:
    stack = make_stack(15)
    ctl = FakeController(stack)
    stack.start(
        "simulator",
        params={
            "mode": "realtime",
            "controller": "tester",
            "wait_for_nodes": ["tester"],
            "command_timeout": 0.3,
            "stats_period": 0.2,
        },
    )
    ctl.wait_tick(0)
    for k in range(1, 4):  # a few answers, then silence
        ctl.send(ctl.wait_tick(k)[0], ["hip"], [0.3])
    event = stack.wait_event("watchdog", 5.0)
    assert event["controller"] == "tester"
    n = len(stack.states)
    assert stack.spin_until(lambda: len(stack.states) > n + 50, 5.0)
    assert all(s[3] == (0.0, 0.0) for s in stack.states[n + 5 : n + 50])
    stats = _latest_stats(stack)
    assert stats["watchdog"] == 1 and stats["mode"] == "realtime"
