"""The analysis node over long runs (issue 9) and its health (issue 8): a bounded memory, the
numbering restarted by a reset event, /diagnostics at 1 Hz with OK and WARN.

The node is driven by calling its callbacks (the bench's way): no traffic but /diagnostics.
ROS_DOMAIN_ID 163, localhost discovery.
"""

from __future__ import annotations

import json
import time
from typing import Any

import pytest

from walker_analysis.limit_cycle import find_limit_cycle
from walker_analysis.sampled_run import SampledRun, simulate_samples
from walker_analysis.steps import analyze_steps
from walker_control.laws import make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import WalkerParameters

DOMAIN_ID = 163


@pytest.fixture
def ros(ros_domain: Any) -> Any:
    return ros_domain(DOMAIN_ID)


def _run(seconds: float, rate: float) -> SampledRun:
    model = WalkerModel(WalkerParameters())
    law = make_law("uvpdw", model, phi=0.01)
    lc = find_limit_cycle(model, law.torque_flagged)
    assert lc.fixed_point is not None
    return simulate_samples(model, law.torque_flagged, lc.fixed_point, seconds, rate)


def _msg(run: SampledRun, k: int) -> Any:
    from sensor_msgs.msg import JointState

    s = run.samples
    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(round(float(s.t[k]) * 1e9), 1_000_000_000)
    m.name = ["stance_ankle", "hip"]
    m.position = [float(s.theta1[k]), float(s.theta_h[k])]
    m.velocity = [float(s.dtheta1[k]), float(s.dtheta_h[k])]
    m.effort = [float(s.u1[k]), float(s.u2[k])]
    return m


def _node(ctx: Any, run: SampledRun, **params: Any) -> Any:
    from rclpy.parameter import Parameter
    from std_msgs.msg import String

    from walker_analysis.nodes.analysis_node import AnalysisNode

    overrides = [Parameter(k, value=v) for k, v in params.items()]
    node = AnalysisNode(context=ctx, parameter_overrides=overrides)
    node.log.set_level(30)
    node._on_model(String(data=json.dumps(run.params.to_dict())))
    return node


def _feed(node: Any, run: SampledRun, resets: tuple[float, ...] = ()) -> None:
    from std_msgs.msg import String

    strikes, pending = list(run.strike_times), list(resets)
    for k in range(len(run.samples)):
        t = float(run.samples.t[k])
        while pending and pending[0] <= t:  # the simulator publishes the reset event first
            node._on_status(String(data=json.dumps({"event": "reset", "time": pending.pop(0)})))
        node._on_joint_state(_msg(run, k))
        while strikes and strikes[0] <= t:
            node._on_heel_strike(String(data=json.dumps({"event": "heel_strike", "time": strikes.pop(0)})))


def test_memory_stays_bounded_over_many_steps(ros: Any) -> None:
    from walker_analysis.nodes.analysis_node import STEP_HISTORY

    run = _run(140.0, rate=100.0)  # ~170 steps
    node = _node(ros, run, publish_every=1000, marker_period=0.0)
    try:
        _feed(node, run)
        assert node.steps_total > STEP_HISTORY + 50
        assert len(node.steps) == STEP_HISTORY
        assert node.steps[-1].step == node.steps_total  # the latest are kept
        longest = max(x.samples for x in node.steps) + 1
        # steps, orbit and the tracker's current step and event windows; nothing grows per step
        assert node.kept_items() <= STEP_HISTORY + node.orbit_length + longest + 2 * 64
        assert len(node._early) == 0
    finally:
        node.destroy_node()


def test_reset_event_restarts_the_numbering(ros: Any) -> None:
    run = _run(3.0, rate=500.0)
    # a synthetic reset: the same walk once more, stamped after the first (the state jumps back)
    import numpy as np

    from walker_analysis.samples import JointSamples

    s = run.samples
    t_reset = float(s.t[-1]) + 0.002
    cols = [np.concatenate([getattr(s, c), getattr(s, c)]) for c in ("t", *_COLS)]
    cols[0][len(s) :] += t_reset
    # the times the node reads from the stamps (sec + nanosec 1e-9), so both sides see the same t
    ns = np.round(cols[0] * 1e9).astype(np.int64)
    cols[0] = (ns // 1_000_000_000).astype(np.float64) + (ns % 1_000_000_000).astype(np.float64) * 1e-9
    t_reset = float(cols[0][len(s)])
    both = SampledRun(
        run.params, JointSamples(*cols), [*run.strike_times, *(t + t_reset for t in run.strike_times)]
    )
    node = _node(ros, both, publish_every=1000, marker_period=0.0)
    try:
        _feed(node, both, resets=(t_reset,))
        online = [x.record() for x in node.steps]
        offline = [x.record() for x in analyze_steps(both.model, both.samples, both.strike_times, [t_reset])]
        assert online == offline
        n = len(run.strike_times)
        assert [x["step"] for x in online] == [*range(1, n + 1), *range(1, n + 1)]
        assert [x["partial"] for x in online].count(True) == 2
    finally:
        node.destroy_node()


_COLS = ("theta1", "theta_h", "dtheta1", "dtheta_h", "u1", "u2")


def test_diagnostics_ok_and_warn_on_silence(ros: Any) -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from walker_sim.ros_contract import stream_qos

    run = _run(2.0, rate=500.0)
    node = _node(ros, run)
    listener = Node("diag_listener", context=ros)
    got: list[Any] = []
    listener.create_subscription(DiagnosticArray, "/diagnostics", got.append, stream_qos(10))
    ex = SingleThreadedExecutor(context=ros)
    ex.add_node(node)
    ex.add_node(listener)
    try:
        # Staleness is judged at a given monotonic time (``now``), counted from the start (none
        # yet) or from the last joint state; STALE_AFTER = 2 s.
        started = node._started_wall
        level, message, _ = node.diagnostic_report(now=started + 1.99)  # the model known: not stale yet
        assert level == DiagnosticStatus.OK and "no step yet" in message
        level, message, _ = node.diagnostic_report(now=started + 3.0)
        assert (level, message) == (DiagnosticStatus.WARN, "no joint_states for 3.0 s since start (none yet)")
        _feed(node, run)
        last = node._last_sample_wall
        level, message, values = node.diagnostic_report(now=last + 1.99)
        assert level == DiagnosticStatus.OK, message
        assert values["steps"] == len(run.strike_times) and values["last_step"] == len(run.strike_times)
        assert values["last_speed"] == node.steps[-1].speed
        deadline = time.monotonic() + 10.0
        while not got and time.monotonic() < deadline:  # published at 1 Hz by the node's timer
            ex.spin_once(timeout_sec=0.05)
        assert got, "no /diagnostics message in 10 s"
        status = got[-1].status[0]
        assert status.name.endswith("analysis") and status.hardware_id == "compass_walker"
        assert status.level == DiagnosticStatus.OK
        keys = {kv.key: kv.value for kv in status.values}
        assert int(keys["steps"]) == len(run.strike_times)
        assert float(keys["last_specific_resistance"]) == pytest.approx(
            node.steps[-1].specific_resistance, rel=1e-5
        )
        level, message, _ = node.diagnostic_report(now=last + 3.26)  # joint states stopped 3.26 s ago
        assert (level, message) == (DiagnosticStatus.WARN, "no joint_states for 3.3 s since the last one")
    finally:
        ex.shutdown()
        listener.destroy_node()
        node.destroy_node()
