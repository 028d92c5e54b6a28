"""Controller nodes as processes: one command per joint_states with its stamp and the law's torque,
dynamic gains validated, and a law the feet cannot use is a clear, non-zero exit.

The test node plays the simulator (a node named simulator: latched model_description, joint_states).
ROS_DOMAIN_IDs 21..23, 155 (input that is not the simulator's), 186 (the simulator parameter), 191, 192, 198
(a stranger's burst of model descriptions, of joint states).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from walker_control.laws import make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters
from walker_sim.ros_contract import latched_qos, stream_qos

REPO = Path(__file__).resolve().parents[3]
LAWS = ("passive", "vpdw", "ctr", "uvpdw")


class FakeSimulator:
    """A node named ``simulator`` in the stack's namespace: the only one a controller listens to."""

    def __init__(self, stack: Any, params: WalkerParameters, controller: str) -> None:
        self.stack = stack
        self.node = Node("simulator", namespace=stack.namespace, context=stack.ctx)
        stack.executor.add_node(self.node)
        self.model_pub = self.node.create_publisher(String, "model_description", latched_qos())
        desc = {**params.to_dict(), "rate": 500.0, "dt": 0.002, "mode": "lockstep", "torque_limit": 20.0}
        self.model_pub.publish(String(data=json.dumps(desc)))
        self.js_pub = self.node.create_publisher(JointState, "joint_states", stream_qos())
        self.commands: list[JointState] = []
        self.command_sub = self.node.create_subscription(
            JointState, f"{controller}/effort_command", self.commands.append, stream_qos(100)
        )

    def connected(self) -> bool:
        """Both ways: the controller's answers are volatile too (one sent before the match is gone)."""
        return (
            self.js_pub.get_subscription_count() > 0
            and self.model_pub.get_subscription_count() > 0
            and self.command_sub.get_publisher_count() > 0
        )

    def publish_state(self, k: int, t1: float, th: float, d1: float, dh: float) -> None:
        msg = JointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 2_000_000, 1_000_000_000)
        msg.name = ["stance_ankle", "hip"]
        msg.position = [t1, th]
        msg.velocity = [d1, dh]
        msg.effort = [0.0, 0.0]
        self.js_pub.publish(msg)


STATES = [(-0.30, -0.60, 1.12, 0.28), (-0.1, -0.1, 0.9, 0.5), (0.05, 0.3, 0.8, 0.9)]

# The laws' torques for states of STATES, worked out by hand from the paper (seed-paper.md), not
# by walker_sim.laws: Table I, M = m_H + 2 m = 20 kg, K0 = m_H l + m a + m l = 17.5 kg m,
# m b = 2.5 kg m, g = 9.81. A joint state is [theta1, theta_H] with theta_H = theta1 - theta2
# (docs/topics.md), so theta2 = theta1 - theta_H and theta2' = theta1' - theta_H'.
# X_g' (Eq. 34) = R theta1' (1 - cos theta1) + (K0 theta1' cos theta1 - m b theta2' cos theta2) / M.
HAND_TOL = 1e-8  # N m: the numbers below are rounded to 1e-9
# UVPDW (Eq. 23), semicircular feet R = 0.5, phi = 0.01: M g tan(phi) = 196.2 * 0.010000333 =
# 1.962065403; u_H = M g tan(phi) X_g' / theta_H'.
#  STATES[0]: theta2 = -0.30 + 0.60 = 0.30, theta2' = 1.12 - 0.28 = 0.84, cos 0.3 = 0.955336489:
#   X_g' = 0.5 * 1.12 * 0.044663511 + (17.5 * 1.12 - 2.5 * 0.84) * 0.955336489 / 20
#        = 0.025011566 + 0.835919428 = 0.860930994; u_H = 1.962065403 * 0.860930994 / 0.28
#  STATES[1]: theta2 = 0, theta2' = 0.4, cos 0.1 = 0.995004165:
#   X_g' = 0.45 * 0.004995835 + (15.75 * 0.995004165 - 1.0) / 20 = 0.735813906; / 0.5
#  STATES[2]: theta2 = -0.25, theta2' = -0.1, cos 0.05 = 0.998750260, cos 0.25 = 0.968912422:
#   X_g' = 0.4 * 0.001249740 + (14.0 * 0.998750260 + 0.25 * 0.968912422) / 20 = 0.711736483; / 0.9
HAND_UVPDW = (6.032867563, 2.887430015, 1.551637255)
# phi = 0.02: M g tan(phi) = 196.2 * 0.020002667 = 3.924523284; STATES[0]: * 0.860930994 / 0.28
HAND_UVPDW_PHI_002 = 12.066941900
# CTR (Eq. 12), flat feet (R = 0), phi = 0.02, mu = 8, STATES[1]: theta2 = 0, theta2' = 0.4;
#  X_g' = (17.5 * 0.9 * 0.995004165 - 2.5 * 0.4) / 20 = 0.733565780,
#  (mu + 1) theta1' - theta2' = 9 * 0.9 - 0.4 = 7.7; S u = [mu + 1, -1]^T M g tan(phi) X_g' / 7.7,
#  so u2 = 3.924523284 * 0.733565780 / 7.7 = 0.373882595 and u1 = mu u2 = 2.991060763.
HAND_CTR = (2.991060763, 0.373882595)
# Uniform virtual gravity (Eq. 8), flat feet, phi = 0.02, STATES[1]: S u = M g tan(phi) J_Xg^T with
#  M J_Xg = [K0 cos theta1, -m b cos theta2] = [17.412572892, -2.5], so S u = 3.924523284 / 20 *
#  [17.412572892, -2.5] = [3.416802387, -0.490565410]; S = [[1, 1], [0, -1]]: u2 = 0.490565410,
#  u1 = 3.416802387 - 0.490565410 = 2.926236977. (Its power theta'^T S u = M g tan(phi) X_g', Eq. 9.)
HAND_VPDW = (2.926236977, 0.490565410)


def test_the_laws_give_the_torques_worked_out_by_hand_from_the_paper() -> None:
    """The laws in the paper's coordinates (theta1, theta2), against the numbers above."""
    semicircular, flat = (
        WalkerModel(WalkerParameters()),
        WalkerModel(WalkerParameters(feet=Feet.FLAT, radius=0.0)),
    )
    for st, hand in zip(STATES, HAND_UVPDW, strict=True):
        t1, th, d1, dh = st
        u = make_law("uvpdw", semicircular, phi=0.01).torque(t1, t1 - th, d1, d1 - dh)
        assert u == pytest.approx((0.0, hand), abs=HAND_TOL), st
    assert make_law("uvpdw", semicircular, phi=0.02).torque(-0.30, 0.30, 1.12, 0.84) == pytest.approx(
        (0.0, HAND_UVPDW_PHI_002), abs=HAND_TOL
    )
    assert make_law("ctr", flat, phi=0.02, mu=8.0).torque(-0.1, 0.0, 0.9, 0.4) == pytest.approx(
        HAND_CTR, abs=HAND_TOL
    )
    assert make_law("vpdw", flat, phi=0.02).torque(-0.1, 0.0, 0.9, 0.4) == pytest.approx(
        HAND_VPDW, abs=HAND_TOL
    )


def _expected(
    params: WalkerParameters, law: str, state: tuple[float, ...], **gains: float
) -> tuple[float, float]:
    t1, th, d1, dh = state
    return make_law(law, WalkerModel(params), **gains).torque(t1, t1 - th, d1, d1 - dh)


def _set(stack: Any, node: str, name: str, value: float) -> tuple[bool, str]:
    client = stack.node.create_client(SetParameters, f"{node}/set_parameters")
    assert client.wait_for_service(timeout_sec=10.0)
    req = SetParameters.Request()
    req.parameters = [
        ParameterMsg(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value))
    ]
    future = client.call_async(req)
    assert stack.spin_until(future.done, 10.0)
    res = future.result().results[0]
    return bool(res.successful), str(res.reason)


def test_uvpdw_answers_each_state_with_its_stamp_and_dynamic_phi(make_stack: Any) -> None:
    stack = make_stack(21)
    params = WalkerParameters()
    sim = FakeSimulator(stack, params, "uvpdw_controller")
    stack.start("uvpdw_controller", params={"phi": 0.01})
    assert stack.spin_until(sim.connected, 30.0)
    # A state that arrives before the model is answered once the model is there (the latest one).
    sim.publish_state(0, *STATES[0])
    assert stack.spin_until(lambda: len(sim.commands) == 1, 10.0)
    for k, st in enumerate(STATES[1:], start=1):
        sim.publish_state(k, *st)
    assert stack.spin_until(lambda: len(sim.commands) == len(STATES), 10.0)
    for k, (cmd, st) in enumerate(zip(sim.commands, STATES, strict=True)):
        assert cmd.header.stamp.sec * 1_000_000_000 + cmd.header.stamp.nanosec == k * 2_000_000
        assert list(cmd.name) == ["hip"]  # semicircular feet: hip only
        assert cmd.effort[0] == pytest.approx(HAND_UVPDW[k], abs=HAND_TOL), st  # by hand (above)
        assert cmd.effort[0] == _expected(params, "uvpdw", st, phi=0.01)[1]  # and bit for bit
    # phi is dynamic; invalid values are refused with the reason and change nothing.
    assert _set(stack, "uvpdw_controller", "phi", 0.02) == (True, "")
    ok, reason = _set(stack, "uvpdw_controller", "phi", 0.7)
    assert not ok and "phi=0.7" in reason
    sim.publish_state(10, *STATES[0])
    assert stack.spin_until(lambda: len(sim.commands) == len(STATES) + 1, 10.0)
    assert sim.commands[-1].effort[0] == pytest.approx(HAND_UVPDW_PHI_002, abs=HAND_TOL)
    assert sim.commands[-1].effort[0] == _expected(params, "uvpdw", STATES[0], phi=0.02)[1]

    def joint_states_subscriptions() -> int:
        infos = sim.node.get_subscriptions_info_by_topic("/walker/joint_states")
        return sum(i.node_name == "uvpdw_controller" for i in infos)

    # the bootstrap subscription is gone once the live one delivered (walker_control.bootstrap)
    assert stack.spin_until(lambda: joint_states_subscriptions() == 1, 15.0), joint_states_subscriptions()


def test_ctr_on_flat_feet_commands_both_joints_with_mu(make_stack: Any) -> None:
    stack = make_stack(22)
    params = WalkerParameters(feet=Feet.FLAT, radius=0.0)
    sim = FakeSimulator(stack, params, "ctr_controller")
    stack.start("ctr_controller", params={"phi": 0.02, "mu": 8.0})
    assert stack.spin_until(sim.connected, 30.0)
    sim.publish_state(0, *STATES[1])
    assert stack.spin_until(lambda: len(sim.commands) == 1, 10.0)
    cmd = sim.commands[0]
    assert list(cmd.name) == ["stance_ankle", "hip"]
    assert tuple(cmd.effort) == pytest.approx(HAND_CTR, abs=HAND_TOL)  # by hand (above)
    assert tuple(cmd.effort) == _expected(params, "ctr", STATES[1], phi=0.02, mu=8.0)
    ok, reason = _set(stack, "ctr_controller", "mu", -1.0)
    assert not ok and "mu=-1.0" in reason


def test_law_unusable_for_the_feet_exits_nonzero_and_publishes_nothing(make_stack: Any) -> None:
    stack = make_stack(23)
    sim = FakeSimulator(stack, WalkerParameters(feet=Feet.SEMICIRCULAR), "ctr_controller")
    proc = stack.start("ctr_controller")
    # states all along, so that "publishes nothing" is something it could have failed
    timer = stack.node.create_timer(0.05, lambda: sim.publish_state(0, *STATES[0]))
    assert stack.spin_until(lambda: proc.poll() is not None, 30.0) or proc.wait(timeout=10) is not None
    timer.cancel()
    assert proc.returncode == 1
    log = stack.log_text("ctr_controller")
    assert "needs an ankle actuator" in log and "Traceback" not in log
    stack.spin_for(0.2)
    assert sim.commands == []


@pytest.mark.parametrize("law", LAWS)
def test_help(law: str) -> None:
    out = subprocess.run(
        [sys.executable, "-m", f"walker_control.nodes.{law}_controller", "--help"],
        capture_output=True,
        text=True,
        timeout=60,
        env=dict(os.environ, PYTHONPATH=str(REPO)),
    )
    assert out.returncode == 0 and f"{law}_controller" in out.stdout


def test_controller_survives_garbage_model_descriptions_and_states(make_stack: Any) -> None:
    stack = make_stack(155)
    params = WalkerParameters()
    sim = FakeSimulator(stack, params, "uvpdw_controller")
    stack.start("uvpdw_controller", params={"phi": 0.01})
    assert stack.spin_until(sim.connected, 30.0)
    sim.publish_state(0, *STATES[0])
    assert stack.spin_until(lambda: len(sim.commands) == 1, 10.0)
    # Not model descriptions (the previous code exited with code 1 on the first).
    for text in ("not json", "[1, 2]", "{}", '{"radius": 1e999}', '{"radius": ' + "9" * 400 + "}"):
        sim.model_pub.publish(String(data=text))
    # States the law cannot use: cos(inf) raised in the previous code and killed the node.
    for k, state in enumerate(
        [(math.inf, 0.1, 1.0, 0.5), (0.1, math.nan, 1.0, 0.5), (1e308, -1e308, 1e308, 1e308)], start=1
    ):
        sim.publish_state(k, *state)

    def both_ignored() -> bool:  # the node has read garbage of both kinds (it warns on each kind)
        log = stack.log_text("uvpdw_controller")
        return "ignored a model_description that is not one" in log and "non-finite" in log

    assert stack.spin_until(both_ignored, 30.0), stack.log_text("uvpdw_controller")
    assert stack.procs["uvpdw_controller"].poll() is None, stack.log_text("uvpdw_controller")
    # Still the simulator's model, still answering.
    sim.publish_state(10, *STATES[1])
    assert stack.spin_until(lambda: any(c.header.stamp.nanosec == 20_000_000 for c in sim.commands), 10.0)
    cmd = next(c for c in sim.commands if c.header.stamp.nanosec == 20_000_000)
    assert cmd.effort[0] == _expected(params, "uvpdw", STATES[1], phi=0.01)[1]
    assert all(math.isfinite(e) for c in sim.commands for e in c.effort)
    log = stack.log_text("uvpdw_controller")
    assert "ignored a model_description that is not one" in log and "Traceback" not in log
    assert "non-finite" in log


BAD_SIMULATORS = (
    ("bad name!", "alphanumerics"),
    ("", "empty"),
    ("1simulator", "number"),
    ("/walker/", "empty"),
    ("/1ns/simulator", "namespace"),
)


def test_the_simulator_parameter_is_checked_and_read_only(ros_domain: Any) -> None:
    """``simulator`` names the only node whose joint_states and model_description count, as the
    analysis node's does: checked with rcl's name rules, resolved in the node's namespace, read-only."""
    from rclpy.parameter import Parameter

    from walker_control.errors import ControlError
    from walker_control.nodes.uvpdw_controller import UVPDWController

    ctx = ros_domain(186)
    for bad, why in BAD_SIMULATORS:
        with pytest.raises(ControlError, match="simulator=") as caught:
            UVPDWController(context=ctx, parameter_overrides=[Parameter("simulator", value=bad)])
        assert why in str(caught.value) and "expected a node name" in str(caught.value), str(caught.value)
    for value, resolved in (
        (None, "/walker/simulator"),
        ("player", "/walker/player"),
        ("/elsewhere/simulator", "/elsewhere/simulator"),
    ):
        overrides = [] if value is None else [Parameter("simulator", value=value)]
        node = UVPDWController(context=ctx, namespace="/walker", parameter_overrides=overrides)
        try:
            assert node.simulator == resolved
            assert all(held.gate.owner == resolved for held in node._from_sim.values())
            result = node.set_parameters([Parameter("simulator", value="other")])[0]
            assert not result.successful and "read-only" in result.reason
            assert node.simulator == resolved
        finally:
            node.destroy_node()


def _peers(ros_domain: Any, domain: int, *names: str) -> list[Node]:
    """A node per name in /walker, each its own participant (as another process); shut down after."""
    return [Node(name, namespace="/walker", context=ros_domain(domain)) for name in names]


def _publish_model(sim: Node, params: WalkerParameters) -> Any:
    """Node ``sim`` publishes the simulator's latched model_description of ``params``."""
    desc = {**params.to_dict(), "rate": 500.0, "dt": 0.002, "mode": "lockstep", "torque_limit": 20.0}
    model = sim.create_publisher(String, "model_description", latched_qos())
    model.publish(String(data=json.dumps(desc)))
    return model


class _Answers:
    """The controller ``ctl`` spun, and the commands node ``sim`` gets from it."""

    def __init__(self, ctl: Any, sim: Node) -> None:
        from rclpy.executors import SingleThreadedExecutor

        self.ctl = ctl
        self.commands: list[JointState] = []
        sim.create_subscription(
            JointState, "uvpdw_controller/effort_command", self.commands.append, stream_qos(100)
        )
        self.executors = [
            SingleThreadedExecutor(context=ctl.context),
            SingleThreadedExecutor(context=sim.context),
        ]
        self.executors[0].add_node(ctl)
        self.executors[1].add_node(sim)

    def stamps(self) -> list[int]:
        return [c.header.stamp.sec * 1_000_000_000 + c.header.stamp.nanosec for c in self.commands]

    def spin_until(self, cond: Any, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while not cond():
            assert time.monotonic() < deadline, (self.stamps() or "no answer", self.ctl.refusals.counts)
            for ex in self.executors:
                ex.spin_once(timeout_sec=0.01)

    def spin_until_answered(self, timeout: float = 20.0) -> list[JointState]:
        self.spin_until(lambda: bool(self.commands), timeout)
        return self.commands

    def close(self) -> None:
        for ex in self.executors:
            ex.shutdown()
        self.ctl.destroy_node()


def _state(k: int, values: tuple[float, ...]) -> JointState:
    """The simulator's joint state of tick k (2 ms ticks)."""
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 2_000_000, 1_000_000_000)
    msg.name = ["stance_ankle", "hip"]
    msg.position, msg.velocity, msg.effort = list(values[:2]), list(values[2:]), [0.0, 0.0]
    return msg


def test_a_strangers_burst_of_model_descriptions_does_not_crowd_out_the_simulators(ros_domain: Any) -> None:
    """The controller keeps every model_description until it takes them (latched_input_qos).

    The simulator's description, then 5 of a stranger's, reach the controller's history before it
    takes anything (its port's thread is started only once all are acknowledged). A keep-last(1)
    subscription kept only the stranger's last, refused, and the controller never had a model:
    with a stranger publishing ~16,000 a second the watchdog of every such run took over.
    """
    from rclpy.duration import Duration
    from rclpy.executors import SingleThreadedExecutor

    from walker_control.nodes.uvpdw_controller import UVPDWController
    from walker_sim.nodes.command_port import CommandPort

    ctx = ros_domain(191)
    publishers = []
    params = WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5)
    desc = {**params.to_dict(), "rate": 500.0, "dt": 0.002, "mode": "lockstep", "torque_limit": 20.0}
    host = Node("host", namespace="/walker", context=ctx)
    port = CommandPort(host)  # started below: until then nothing is taken
    ctl = UVPDWController(context=ctx, namespace="/walker", state_port=port)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(ctl)
    try:
        for node in _peers(ros_domain, 191, "simulator", "stranger"):
            publishers.append(node.create_publisher(String, "model_description", latched_qos()))
        deadline = time.monotonic() + 20.0
        while not all(p.get_subscription_count() for p in publishers):
            assert time.monotonic() < deadline, "no match"
            time.sleep(0.02)
        sim, stranger = publishers
        sim.publish(String(data=json.dumps(desc)))
        for _ in range(5):
            stranger.publish(String(data=json.dumps({**desc, "radius": 0.3, "mass_hip": 20.0})))
        assert all(p.wait_for_all_acked(Duration(seconds=10)) for p in publishers)
        assert ctl.model is None
        port.start()
        deadline = time.monotonic() + 20.0
        refused = ("model_description", "/walker/stranger")
        while ctl.model is None or ctl.refusals.counts.get(refused, 0) < 5:
            assert time.monotonic() < deadline, (ctl.model, ctl.refusals.counts)
            ex.spin_once(timeout_sec=0.02)  # the graph places the GIDs (held until it does)
        assert ctl.model.params == params and ctl.refusals.counts[refused] == 5
    finally:
        port.close()
        ex.shutdown()
        ctl.destroy_node()


def test_a_strangers_states_do_not_crowd_out_the_state_a_restarted_controller_answers(
    ros_domain: Any,
) -> None:
    """A controller (re)started while a lockstep run waits gets the simulator's latest state from
    its transient_local history (the bootstrap subscription) and answers it, even when a stranger
    published joint states after it: they reach the same history before the controller takes
    anything (its port's thread starts once all are acknowledged). A keep-last(1) history kept only
    the stranger's last, refused, and the controller answered nothing: the run waited for the
    watchdog.
    """
    from rclpy.duration import Duration

    from walker_control.nodes.uvpdw_controller import UVPDWController
    from walker_sim.nodes.command_port import CommandPort
    from walker_sim.ros_contract import QUEUE_DEPTH, history_qos

    ctx = ros_domain(192)
    params = WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5)
    sim, stranger = _peers(ros_domain, 192, "simulator", "stranger")
    model = _publish_model(sim, params)
    states = sim.create_publisher(JointState, "joint_states", history_qos(QUEUE_DEPTH))  # as the simulator's
    # transient_local, as the simulator's: a volatile writer does not match the bootstrap subscription
    fakes = stranger.create_publisher(JointState, "joint_states", history_qos(10))
    for k in range(10):  # the run so far, before the controller (re)starts; it waits on tick 9
        states.publish(_state(k, STATES[k % len(STATES)]))
    host = Node("host", namespace="/walker", context=ctx)
    port = CommandPort(host)  # started below: until then nothing is taken
    answers = _Answers(UVPDWController(context=ctx, namespace="/walker", state_port=port), sim)
    try:
        deadline = time.monotonic() + 20.0
        while not (states.get_subscription_count() >= 2 and fakes.get_subscription_count() >= 2):
            assert time.monotonic() < deadline, "no match"
            time.sleep(0.02)
        for k in range(10, 15):  # plausible states of the next ticks, after the simulator's
            fakes.publish(_state(k, STATES[0]))
        assert all(p.wait_for_all_acked(Duration(seconds=10)) for p in (model, states, fakes))
        port.start()
        answer = answers.spin_until_answered()[0]
        assert answer.header.stamp.nanosec == 9 * 2_000_000 and answer.header.stamp.sec == 0
        t1, th, d1, dh = STATES[9 % len(STATES)]
        expected = make_law("uvpdw", WalkerModel(params)).torque(t1, t1 - th, d1, d1 - dh)
        assert answer.effort[-1] == pytest.approx(expected[1], abs=1e-12)
    finally:
        port.close()
        answers.close()


def test_a_restarted_controller_answers_the_newest_of_a_slow_1000_state_history(
    ros_domain: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The bootstrap subscription answers the newest state of the simulator's whole history (1,000
    states, QUEUE_DEPTH) even when taking them takes longer than it ever did here (0.4 ms a state,
    0.4 s for the burst: a loaded host). Its end was once a fixed 0.15 s after the first message:
    it answered a state some 600 ticks old, dropped the subscription, and a lockstep run waited on
    tick 999 for good. Once the live subscription delivers a state, the bootstrap one is dropped
    (the simulator's writer then matches one subscription of this controller's)."""
    from rclpy.duration import Duration

    from walker_control.nodes.uvpdw_controller import UVPDWController
    from walker_sim.nodes.command_port import CommandPort
    from walker_sim.ros_contract import QUEUE_DEPTH, history_qos

    original = UVPDWController._on_bootstrap_raw

    def slow(self: Any, data: bytes) -> None:
        time.sleep(0.0004)
        original(self, data)

    monkeypatch.setattr(UVPDWController, "_on_bootstrap_raw", slow)
    ctx = ros_domain(200)
    params = WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5)
    (sim,) = _peers(ros_domain, 200, "simulator")
    model = _publish_model(sim, params)
    states = sim.create_publisher(JointState, "joint_states", history_qos(QUEUE_DEPTH))  # as the simulator's
    for k in range(QUEUE_DEPTH):  # the run so far; it waits on tick 999
        states.publish(_state(k, STATES[k % len(STATES)]))
    host = Node("host", namespace="/walker", context=ctx)
    port = CommandPort(host)  # started below, once the whole history is in the controller's reader
    answers = _Answers(UVPDWController(context=ctx, namespace="/walker", state_port=port), sim)
    last = (QUEUE_DEPTH - 1) * 2_000_000
    stamps, spin_until = answers.stamps, answers.spin_until
    try:
        spin_until(lambda: states.get_subscription_count() >= 2, 20.0)  # live + bootstrap
        assert model.wait_for_all_acked(Duration(seconds=10))
        assert states.wait_for_all_acked(Duration(seconds=10))
        port.start()
        spin_until(lambda: last in stamps(), 20.0)
        # an older answer only if the takes stalled for 0.1 s (then the newest follows); in order
        assert stamps() == sorted(set(stamps())), stamps()
        states.publish(_state(QUEUE_DEPTH, STATES[0]))  # the simulator's next tick: the live path
        spin_until(lambda: stamps()[-1] == last + 2_000_000 and states.get_subscription_count() == 1, 10.0)
        assert stamps().count(last + 2_000_000) == 1  # answered once, though both readers had it
    finally:
        port.close()
        answers.close()


def test_a_strangers_burst_of_states_does_not_push_out_the_state_to_answer(ros_domain: Any) -> None:
    """The controller's joint_states subscription keeps every state until it takes them
    (input_qos): while the controller is busy (here: the test holds its lock, so its port's thread
    waits in a callback), the simulator's state and a stranger's 1,200 after it reach the history.
    A keep-last(1000) history kept only the stranger's, all refused, and the tick the simulator
    waited on was never answered."""
    from rclpy.duration import Duration

    from walker_control.nodes.uvpdw_controller import UVPDWController

    ctx = ros_domain(198)
    params = WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5)
    sim, stranger = _peers(ros_domain, 198, "simulator", "stranger")
    _publish_model(sim, params)
    states = sim.create_publisher(JointState, "joint_states", stream_qos())  # volatile: no bootstrap
    fakes = stranger.create_publisher(JointState, "joint_states", stream_qos(2000))
    ctl = UVPDWController(context=ctx, namespace="/walker")
    answers = _Answers(ctl, sim)
    try:
        deadline = time.monotonic() + 20.0
        while ctl.model is None or not (states.get_subscription_count() and fakes.get_subscription_count()):
            assert time.monotonic() < deadline, "no model or no match"
            answers.executors[0].spin_once(timeout_sec=0.02)
        with ctl.lock:  # the controller busy: its port's thread waits in the first callback
            fakes.publish(_state(1, STATES[0]))
            time.sleep(0.2)
            states.publish(_state(7, STATES[1]))
            for k in range(1200):
                fakes.publish(_state(8 + k, STATES[0]))
            assert all(p.wait_for_all_acked(Duration(seconds=10)) for p in (states, fakes))
        commands = answers.spin_until_answered()
        assert [(c.header.stamp.sec, c.header.stamp.nanosec) for c in commands] == [(0, 7 * 2_000_000)]
    finally:
        answers.close()


@pytest.mark.parametrize("container", [False, True], ids=["own_process", "container"])
def test_a_bad_simulator_parameter_is_a_usage_error(container: bool) -> None:
    """One line naming the value, what is wrong and what is right; exit code 2, as every usage error."""
    ros = ["--ros-args", "-p", "simulator:=1simulator"]
    if container:
        argv = ["-m", "walker_control.nodes.container", "--node", " ".join(["uvpdw_controller", *ros])]
        prog = "container"
    else:
        argv = ["-m", "walker_control.nodes.uvpdw_controller", *ros]
        prog = "uvpdw_controller"
    env = dict(
        os.environ, PYTHONPATH=str(REPO), ROS_DOMAIN_ID="186", ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"
    )
    out = subprocess.run([sys.executable, *argv], capture_output=True, text=True, timeout=60, env=env)
    assert out.returncode == 2, out.stderr
    which = "--node uvpdw_controller: " if container else ""  # the container names the node
    expected = "expected a node name (simulator, /walker/simulator): "
    line = f"{prog}: error: {which}simulator='1simulator': {expected}"
    assert line in out.stderr and "number" in out.stderr and "Traceback" not in out.stderr, out.stderr
