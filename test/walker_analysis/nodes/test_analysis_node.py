"""The analysis node publishes exactly what the offline functions compute on the same samples."""

from __future__ import annotations

import copy
import json
import math
import time
from typing import Any, NamedTuple

import numpy as np
import pytest

from walker_analysis.limit_cycle import find_limit_cycle
from walker_analysis.sampled_run import SampledRun, simulate_samples
from walker_analysis.steps import analyze_steps, running_quantities
from walker_control.laws import make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters

DOMAIN_ID = 57
PUBLISH_EVERY = 7


def _run(feet: Feet) -> SampledRun:
    model = WalkerModel(WalkerParameters(feet=feet, radius=0.0 if feet is Feet.FLAT else 0.5))
    law = make_law("ctr" if feet is Feet.FLAT else "uvpdw", model, phi=0.02, mu=2.5)
    lc = find_limit_cycle(model, law.torque_flagged)
    assert lc.fixed_point is not None
    return simulate_samples(model, law.torque_flagged, lc.fixed_point, 2.1)


@pytest.fixture
def ros(ros_domain: Any) -> Any:
    return ros_domain(DOMAIN_ID)


def _spin_until(executor: Any, cond: Any, timeout: float = 20.0) -> bool:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.01)
    return True


def _joint_state(s: Any, k: int) -> Any:
    """Sample k of the samples ``s`` as the simulator's JointState."""
    from sensor_msgs.msg import JointState

    msg = JointState()
    ns = round(float(s.t[k]) * 1e9)
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
    msg.name = ["stance_ankle", "hip"]
    msg.position = [float(s.theta1[k]), float(s.theta_h[k])]
    msg.velocity = [float(s.dtheta1[k]), float(s.dtheta_h[k])]
    msg.effort = [float(s.u1[k]), float(s.u2[k])]
    return msg


@pytest.mark.parametrize("feet", [Feet.FLAT, Feet.SEMICIRCULAR])
def test_node_values_equal_offline_functions(ros: Any, feet: Feet) -> None:
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    from visualization_msgs.msg import MarkerArray

    from walker_analysis.nodes.analysis_node import SCALAR_NAMES, STEP_HISTORY, AnalysisNode, scalar_values
    from walker_sim.ros_contract import history_qos

    run = _run(feet)
    model = run.model
    node = AnalysisNode(context=ros, parameter_overrides=[Parameter("publish_every", value=PUBLISH_EVERY)])
    feeder = Node("simulator", context=ros)  # the node whose inputs the analysis node takes
    ex = SingleThreadedExecutor(context=ros)
    ex.add_node(node)
    ex.add_node(feeder)
    try:
        latched = QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
        )
        rel = QoSProfile(depth=2000, reliability=ReliabilityPolicy.RELIABLE)
        pub_model = feeder.create_publisher(String, "model_description", latched)
        pub_js = feeder.create_publisher(JointState, "joint_states", rel)
        pub_hs = feeder.create_publisher(String, "heel_strike", rel)
        got: dict[str, list[Any]] = {k: [] for k in ("fg", "f1", "f2", "scalars", "steps", "markers")}
        for key, topic, kind in (
            ("fg", "analysis/virtual_gravity", Vector3Stamped),
            ("f1", "analysis/virtual_gravity_ankle", Vector3Stamped),
            ("f2", "analysis/virtual_gravity_hip", Vector3Stamped),
            ("scalars", "analysis/scalars", JointState),
            ("steps", "analysis/steps", String),
        ):
            feeder.create_subscription(kind, topic, lambda m, k=key: got[k].append(m), rel)
        feeder.create_subscription(MarkerArray, "analysis/markers", lambda m: got["markers"].append(m), 10)
        assert _spin_until(ex, lambda: pub_js.get_subscription_count() > 0 and len(got) > 0)
        assert _spin_until(ex, lambda: all(p.get_subscription_count() for p in (pub_js, pub_hs, pub_model)))
        time.sleep(0.2)
        description = {**run.params.to_dict(), "rate": 500.0, "mode": "lockstep", "initial_state": [0.0] * 4}
        pub_model.publish(String(data=json.dumps(description)))  # with the simulator's extra settings
        assert _spin_until(ex, lambda: node.model is not None)
        # parameters are validated
        bad = node.set_parameters([Parameter("publish_every", value=0)])[0]
        assert not bad.successful and "publish_every" in bad.reason
        s = run.samples
        strikes = list(run.strike_times)
        number = 0  # the simulator's: heel strike k is "step": k
        for k in range(len(s)):
            pub_js.publish(_joint_state(s, k))
            assert _spin_until(ex, lambda k=k: node.samples == k + 1)  # lockstep: one sample at a time
            while strikes and strikes[0] <= s.t[k]:  # the simulator's event follows the tick's state
                number += 1
                event = {"event": "heel_strike", "time": strikes.pop(0), "step": number}
                pub_hs.publish(String(data=json.dumps(event)))
        n_pub = len(s) // PUBLISH_EVERY
        assert _spin_until(ex, lambda: len(got["scalars"]) == n_pub)
        # --- the offline functions on the same samples ---
        r = s.evaluate(model)
        run_q = running_quantities(model, s)
        stamps = np.round(s.t * 1e9).astype(np.int64)
        index = {int(v): i for i, v in enumerate(stamps)}
        for m in got["scalars"]:
            k = index[m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec]
            assert (k + 1) % PUBLISH_EVERY == 0
            assert list(m.name) == list(SCALAR_NAMES)
            expect = scalar_values(
                r,
                k,
                float(run_q.x_offset[k]),
                float(run_q.energy[k]),
                float(run_q.hip_work[k]),
                float(run_q.energy_restored[k]),
                float(run_q.virtual_ankle_work[k]),
            )
            np.testing.assert_array_equal(np.array(m.position), np.array(expect))  # NaN == NaN here
        published = [
            index[m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec] for m in got["scalars"]
        ]
        regular = [k for k in published if not r.singular[k]]
        assert 0 < len(regular) < len(published)  # some samples are singular: vectors skipped there
        assert _spin_until(ex, lambda: len(got["fg"]) == len(regular))
        for key, fx, fz in (("fg", r.f_g_x, r.f_g_z), ("f1", r.f_1_x, r.f_1_z), ("f2", r.f_2_x, r.f_2_z)):
            assert len(got[key]) == len(regular)
            for m, k in zip(got[key], regular, strict=True):
                assert m.header.frame_id == "world"
                assert (m.vector.x, m.vector.y, m.vector.z) == (float(fx[k]), 0.0, float(fz[k]))
                assert math.isfinite(m.vector.x)
        offline_steps = [x.record() for x in analyze_steps(model, s, run.strike_times)]
        assert len(offline_steps) >= 2
        # one numbering live and offline: step k ends with heel strike k, step 1 partial, shown
        assert [x["step"] for x in offline_steps] == list(range(1, len(offline_steps) + 1))
        assert [x["partial"] for x in offline_steps] == [True] + [False] * (len(offline_steps) - 1)
        assert [json.loads(m.data) for m in got["steps"]] == json.loads(json.dumps(offline_steps))
        # a subscriber matched only now (as a bringup or recorder whose discovery lagged) that asks
        # for transient_local still gets every step, in order
        late: list[Any] = []
        feeder.create_subscription(String, "analysis/steps", late.append, history_qos(STEP_HISTORY))
        assert _spin_until(ex, lambda: len(late) == len(offline_steps)), len(late)
        assert [m.data for m in late] == [m.data for m in got["steps"]]
        assert all(m["exact_times"] for m in offline_steps)  # the events arrived in time for the node
        assert got["markers"] and len(got["markers"][-1].markers) == 5
        assert got["markers"][-1].markers[0].header.frame_id == "world"
        com_x = run_q.x_offset + r.com_x
        assert (
            abs(np.max(np.array([p.x for p in got["markers"][-1].markers[2].points])) - np.max(com_x)) < 0.05
        )
    finally:
        ex.shutdown()
        node.destroy_node()
        feeder.destroy_node()


def test_markers_stand_on_the_stepped_ground(ros: Any) -> None:
    """A heel_strike event with ground_step h lowers the stick figure, the CoM orbit and the ground
    line by h from that strike on, with a riser between the old and the new stance origin (they
    were drawn on z = 0 whatever the terrain)."""
    from std_msgs.msg import String

    from walker_analysis.nodes.analysis_node import AnalysisNode

    h = 0.03125
    run = _run(Feet.FLAT)
    s, model = run.samples, run.model
    x_off = running_quantities(model, s).x_offset
    node = AnalysisNode(context=ros)
    try:
        sent: list[Any] = []
        # copies: the node refills one MarkerArray at every publication
        node.pub_markers.publish = lambda m: sent.append(copy.deepcopy(m))  # type: ignore[method-assign]
        description = {**run.params.to_dict(), "rate": 500.0, "mode": "lockstep", "initial_state": [0.0] * 4}
        node._on_model(String(data=json.dumps(description)))
        assert node.model is not None
        strikes = list(run.strike_times)
        first = strikes[0]
        before: list[Any] = []
        for k in range(len(s)):
            node._on_joint_state(_joint_state(s, k))
            while strikes and strikes[0] <= s.t[k]:
                ts = strikes.pop(0)
                if ts == first:
                    before = list(sent)
                j = min(int(np.searchsorted(s.t, ts, side="right")), len(s) - 1)
                number = run.strike_times.index(ts) + 1  # the simulator's: heel strike k is "step": k
                event = {"event": "heel_strike", "time": ts, "step": number, "x_offset": float(x_off[j])}
                event["ground_step"] = h if ts == first else 0.0
                node._on_heel_strike(String(data=json.dumps(event)))
        assert before and len(sent) > len(before)
        # the stance foot (point feet: the end of the first leg segment) on the ground of its step
        for arr, z in ((before[-1], 0.0), (sent[-1], -h)):
            legs, _, orbit, _, ground = arr.markers
            assert abs(legs.points[1].z - z) < 1e-12
            stamp = legs.header.stamp.sec + legs.header.stamp.nanosec * 1e-9
            k = int(np.argmin(np.abs(s.t - stamp)))  # the sample this array shows
            assert abs(orbit.points[-1].z - (z + float(s.evaluate(model).com_z[k]))) < 1e-12
            zs = {round(p.z, 12) for p in ground.points}
            assert zs == ({0.0} if z == 0.0 else {0.0, -h})
        pts = [(p.x, p.z) for p in sent[-1].markers[4].points]
        risers = [(a, b) for a, b in zip(pts[::2], pts[1::2], strict=True) if a[0] == b[0] and a[1] != b[1]]
        assert len(risers) == 1 and risers[0][0][1] == 0.0 and risers[0][1][1] == -h
        x0 = float(x_off[int(np.searchsorted(s.t, first, side="right")) - 1])
        x1 = float(x_off[int(np.searchsorted(s.t, first, side="right"))])
        assert risers[0][0][0] == pytest.approx(0.5 * (x0 + x1))
    finally:
        node.destroy_node()


def test_deeply_nested_json_from_a_stranger_is_refused(ros: Any) -> None:
    """'[' * 100000 on model_description, heel_strike or status made json.loads raise
    RecursionError inside the node's callback, which ended the node; now each is refused."""
    from std_msgs.msg import String

    from walker_analysis.nodes.analysis_node import AnalysisNode
    from walker_sim.ros_contract import ModelDescriptionError, parse_model_description

    deep = String(data="[" * 100_000)
    with pytest.raises(ModelDescriptionError, match="not JSON"):
        parse_model_description(deep.data)
    node = AnalysisNode(context=ros)
    try:
        node._on_model(deep)
        assert node.model is None
        run = _run(Feet.FLAT)
        description = {**run.params.to_dict(), "rate": 500.0, "mode": "lockstep", "initial_state": [0.0] * 4}
        node._on_model(String(data=json.dumps(description)))
        assert node.model is not None
        node._on_heel_strike(deep)
        node._on_status(deep)
        node._on_status(String(data='{"event": "reset", "time": ' + "9" * 400 + "}"))
        node._on_joint_state(_joint_state(run.samples, 0))
        assert node.samples == 1 and node.ground.risers == []
    finally:
        node.destroy_node()


def test_joint_states_missing_on_the_tick_grid_are_counted_and_warned(ros: Any) -> None:
    """A hole in the joint states (lost on the way, as in a replay on a loaded host that merged two
    steps into one) is counted on /diagnostics and warned about, not silent."""
    from std_msgs.msg import String

    from walker_analysis.nodes.analysis_node import AnalysisNode

    run = _run(Feet.FLAT)
    node = AnalysisNode(context=ros)
    warnings: list[str] = []
    node.log = type("Log", (), {"warning": warnings.append, "info": lambda self, m: None})()
    try:
        description = {**run.params.to_dict(), "rate": 500.0, "mode": "lockstep", "initial_state": [0.0] * 4}
        node._on_model(String(data=json.dumps(description)))
        for k in [*range(0, 40), *range(45, 80)]:  # ticks 40..44 never arrive
            node._on_joint_state(_joint_state(run.samples, k))
        assert node.diagnostic_report()[2]["missing_ticks"] == 5
        assert any("5 joint states missing on the tick grid" in w and "t = 0.090 s" in w for w in warnings)
    finally:
        node.destroy_node()


@pytest.mark.parametrize("rate", [-500.0, 0.0, 1e9, float("nan"), "500", True, None, 100.0])
def test_only_a_valid_description_rate_sets_the_tick_grid(ros: Any, rate: Any) -> None:
    """bag.ticks.valid_rate, as the recorder and `walker bag info` apply it: a negative, zero, huge,
    nan, text or boolean rate is ignored (the grid is then read off the stamps, as without a
    description); a valid rate the stamps do not follow (100 Hz against 500 Hz ticks) is obeyed:
    the topic is then not per-tick and no hole is reported. The model is taken either way."""
    from std_msgs.msg import String

    from walker_analysis.nodes.analysis_node import AnalysisNode

    run = _run(Feet.FLAT)
    node = AnalysisNode(context=ros)
    warnings: list[str] = []
    node.log = type("Log", (), {"warning": warnings.append, "info": lambda self, m: None})()
    try:
        description = {**run.params.to_dict(), "rate": rate, "mode": "lockstep", "initial_state": [0.0] * 4}
        node._on_model(String(data=json.dumps(description)))
        assert node.model is not None
        for k in [*range(0, 40), *range(45, 80)]:  # ticks 40..44 never arrive
            node._on_joint_state(_joint_state(run.samples, k))
        assert node.samples == 75
        valid = rate == 100.0
        assert node.ticks.rates == ([100.0] if valid else [])
        assert node.diagnostic_report()[2]["missing_ticks"] == (0 if valid else 5)
    finally:
        node.destroy_node()


# --- only the simulator's inputs count (ROS_DOMAIN_ID 183) -----------------------------------------
GATE_DOMAIN = 183
NS = "/walker"
OUTPUTS = (
    ("analysis/virtual_gravity", "Vector3Stamped"),
    ("analysis/virtual_gravity_ankle", "Vector3Stamped"),
    ("analysis/virtual_gravity_hip", "Vector3Stamped"),
    ("analysis/scalars", "JointState"),
    ("analysis/steps", "String"),
    ("analysis/markers", "MarkerArray"),
)


class _Log:
    """The node's logger, keeping the warnings it gives."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.warnings: list[str] = []

    def warning(self, text: str) -> None:
        self.warnings.append(text)
        self.inner.warning(text)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


class _Publisher:
    """A node of its own participant (another process, as the graph sees it) that publishes what
    the simulator publishes: ``name`` is the node's name in NS."""

    def __init__(self, name: str) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.node import Node
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String

        from walker_sim.ros_contract import latched_qos, stream_qos

        self.context = Context()
        rclpy.init(context=self.context, domain_id=GATE_DOMAIN)
        self.node = Node(name, namespace=NS, context=self.context)
        self.pubs = {
            "model_description": self.node.create_publisher(String, "model_description", latched_qos()),
            "joint_states": self.node.create_publisher(JointState, "joint_states", stream_qos(2000)),
            "heel_strike": self.node.create_publisher(String, "heel_strike", stream_qos(2000)),
            "status": self.node.create_publisher(String, "status", stream_qos(2000)),
        }
        self.sent: dict[str, int] = {}

    def send(self, topic: str, msg: Any) -> None:
        self.pubs[topic].publish(msg)
        self.sent[topic] = self.sent.get(topic, 0) + 1

    def matched(self) -> bool:
        return all(p.get_subscription_count() >= 1 for p in self.pubs.values())

    def close(self) -> None:
        import rclpy

        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _refused(node: Any, topic: str, sender: str = f"{NS}/stranger") -> int:
    return int(node.refusals.counts.get((topic, sender), 0))


class _Analysed(NamedTuple):
    outputs: dict[str, list[str]]  # topic -> the repr of each message (every field, NaN too)
    node: Any
    sent: dict[str, int]  # topic -> how many messages the stranger published on it
    diagnostics: list[Any]  # the node's DiagnosticStatus on /diagnostics during the run


def _analyse(ctx: Any, run: SampledRun, stranger: bool) -> _Analysed:
    """The analysis node over ``run``, fed in lockstep by a node 'simulator' in NS; with
    ``stranger``, a node 'stranger' publishes plausible joint states, a heel strike, a reset and
    model descriptions beside it, and the simulator restarts (new GIDs) half-way."""
    import geometry_msgs.msg
    import sensor_msgs.msg
    import std_msgs.msg
    import visualization_msgs.msg
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from std_msgs.msg import String

    from walker_analysis.nodes.analysis_node import AnalysisNode
    from walker_sim.ros_contract import stream_qos

    node = AnalysisNode(
        context=ctx, namespace=NS, parameter_overrides=[Parameter("publish_every", value=PUBLISH_EVERY)]
    )
    node.log = _Log(node.log)
    listener = Node("listener", namespace=NS, context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    ex.add_node(listener)
    got: dict[str, list[str]] = {topic: [] for topic, _ in OUTPUTS}
    modules = (geometry_msgs.msg, sensor_msgs.msg, std_msgs.msg, visualization_msgs.msg)
    subs = []
    for topic, type_name in OUTPUTS:
        kind = next(getattr(m, type_name) for m in modules if hasattr(m, type_name))
        subs.append(
            listener.create_subscription(
                kind, topic, lambda m, t=topic: got[t].append(repr(m)), stream_qos(5000)
            )
        )
    diagnostics: list[Any] = []
    listener.create_subscription(
        DiagnosticArray,
        "/diagnostics",
        lambda m: diagnostics.extend(x for x in m.status if x.name == f"{NS}/analysis"),
        stream_qos(100),
    )
    sim = _Publisher("simulator")
    other = _Publisher("stranger") if stranger else None
    s, strikes = run.samples, list(run.strike_times)
    description = {**run.params.to_dict(), "rate": 500.0, "mode": "lockstep", "initial_state": [0.0] * 4}
    fake_model = String(data=json.dumps({**description, "mass_hip": 20.0, "radius": 0.3}))
    try:
        assert _spin_until(ex, lambda: sim.matched() and all(x.get_publisher_count() for x in subs))
        if other is not None:
            assert _spin_until(ex, other.matched)
            # a stranger's latched description first: it never becomes the model
            other.send("model_description", fake_model)
            assert _spin_until(ex, lambda: node.model is not None or _refused(node, "model_description"))
            assert node.model is None, "a stranger's model_description became the model"
        sim.send("model_description", String(data=json.dumps(description)))
        assert _spin_until(ex, lambda: node.model is not None)
        assert node.model.params == run.params
        n = len(s)
        restart = next(k for k in range(n // 2, n) if not any(s.t[k - 1] < t <= s.t[k] for t in strikes))
        for k in range(n):
            sim.send("joint_states", _joint_state(s, k))
            assert _spin_until(ex, lambda k=k: node.samples >= k + 1)  # lockstep: one sample at a time
            while strikes and strikes[0] <= s.t[k]:  # the simulator's event follows the tick's state
                number = run.strike_times.index(strikes[0]) + 1  # heel strike k is "step": k
                event = {"event": "heel_strike", "time": strikes.pop(0), "step": number}
                sim.send("heel_strike", String(data=json.dumps(event)))
            if other is None:
                continue
            t = float(s.t[k])
            if k % 25 == 3:  # a plausible state between two ticks
                fake = _joint_state(s, k)
                fake.header.stamp.nanosec = (fake.header.stamp.nanosec + 1_000_000) % 1_000_000_000
                fake.position = [fake.position[0] + 0.05, fake.position[1] - 0.1]
                other.send("joint_states", fake)
            if k == n // 3:
                other.send("heel_strike", String(data=json.dumps({"event": "heel_strike", "time": t})))
            if k == restart + 20:
                other.send("status", String(data=json.dumps({"event": "reset", "time": t})))
            if k == 2 * n // 3:
                other.send("model_description", fake_model)
            if k == restart:  # the simulator restarts: a new participant, new GIDs, the same model
                sim.close()
                sim = _Publisher("simulator")
                assert _spin_until(ex, sim.matched)
                sim.send("model_description", String(data=json.dumps(description)))
        assert _spin_until(ex, lambda: len(got["analysis/scalars"]) >= n // PUBLISH_EVERY)
        sent = other.sent if other is not None else {}
        # every stranger's message reached the node (and was refused)
        reached = _spin_until(ex, lambda: all(_refused(node, t) == c for t, c in sent.items()))
        assert reached, (node.refusals.counts, sent)
        ex.spin_once(timeout_sec=0.05)
        return _Analysed(got, node, sent, diagnostics)
    finally:
        ex.shutdown()
        listener.destroy_node()
        node.destroy_node()
        sim.close()
        if other is not None:
            other.close()


@pytest.fixture
def gate_ros(ros_domain: Any) -> Any:
    return ros_domain(GATE_DOMAIN)


def test_a_strangers_inputs_leave_every_output_as_the_simulator_alone_gives(gate_ros: Any) -> None:
    """Anyone can publish on joint_states, heel_strike, status and model_description: a node
    'stranger' beside the simulator (plausible joint states between the ticks, a heel strike mid
    step, a reset event, another walker's model_description before and during the run) changed
    the virtual gravity, the steps and their specific resistance. Now only the simulator's
    messages count (by publisher GID); the stranger's are refused, counted per (topic, node),
    warned about and on /diagnostics; a restarted simulator (new GIDs) is accepted again."""
    from walker_sim.ros_contract import OK, WARN

    run = _run(Feet.SEMICIRCULAR)
    alone = _analyse(gate_ros, run, stranger=False)
    beside = _analyse(gate_ros, run, stranger=True)
    node, sent = beside.node, beside.sent
    for topic, _ in OUTPUTS:
        assert len(beside.outputs[topic]) == len(alone.outputs[topic]), topic
        assert beside.outputs[topic] == alone.outputs[topic], topic  # every field, to the last bit
    assert len(alone.outputs["analysis/steps"]) >= 2
    assert node.samples == alone.node.samples == len(run.samples)
    assert node.model.params == run.params
    assert alone.node.refused_total == 0  # nothing of the real simulator refused, ever
    # counted per (topic, publishing node), warned about, on /diagnostics
    stranger = f"{NS}/stranger"
    assert set(sent) == {"joint_states", "heel_strike", "status", "model_description"}
    assert node.refusals.counts == {(t, stranger): c for t, c in sent.items()}
    assert node.refused_total == sum(sent.values())
    for topic in sent:
        warned = [w for w in node.log.warnings if w.startswith(f"refused {topic} from {stranger},")]
        assert warned and "not /walker/simulator" in warned[0] and "so far" in warned[0], node.log.warnings
    # the 1 Hz /diagnostics during the run: WARN after a second with refusals, the counts so far
    flagged = [d for d in beside.diagnostics if "messages not from /walker/simulator refused" in d.message]
    assert flagged and all(d.level == WARN for d in flagged), beside.diagnostics
    keys = {kv.key: kv.value for kv in flagged[-1].values}
    assert int(keys["refused"]) > 0 and f"from {stranger}" in keys["refused_by_sender"]
    assert alone.diagnostics and not any("refused" in d.message for d in alone.diagnostics)
    node._last_sample_wall = time.monotonic()  # not stale: the report is about the refusals
    _, _, values = node.diagnostic_report()
    assert values["refused"] == sum(sent.values()) and values["simulator"] == "/walker/simulator"
    assert values["refused_by_sender"] == {f"{t} from {stranger}": c for t, c in sent.items()}
    assert node.diagnostic_report()[0] == OK  # nothing refused since the last report


def _acked(*publishers: Any) -> bool:
    """Every sample of every publisher acknowledged by every reader (in the readers' histories)."""
    from rclpy.duration import Duration

    return all(p.wait_for_all_acked(Duration(seconds=10)) for p in publishers)


def test_a_strangers_burst_of_model_descriptions_does_not_crowd_out_the_simulators(gate_ros: Any) -> None:
    """The node keeps every model_description until it takes them (latched_input_qos: keep-all).

    The simulator's description and then 5 of a stranger's reach the node's history before the
    node takes anything. A keep-last(1) subscription keeps one sample for all publishers: only
    the stranger's last, refused, and the node never had a model (a stranger publishing fast
    enough does that at any time). Deterministic: the node is not spun until both are acked.
    """
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String

    from walker_analysis.nodes.analysis_node import AnalysisNode

    params = WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5)
    description = {**params.to_dict(), "rate": 500.0, "mode": "lockstep", "initial_state": [0.0] * 4}
    fake = String(data=json.dumps({**description, "mass_hip": 20.0, "radius": 0.3}))
    node = AnalysisNode(context=gate_ros, namespace=NS)
    sim, other = _Publisher("simulator"), _Publisher("stranger")
    ex = SingleThreadedExecutor(context=gate_ros)
    try:
        deadline = time.monotonic() + 20.0
        pubs = [sim.pubs["model_description"], other.pubs["model_description"]]
        while not all(p.get_subscription_count() for p in pubs):  # DDS matching: no spin needed
            assert time.monotonic() < deadline, "no match"
            time.sleep(0.02)
        sim.send("model_description", String(data=json.dumps(description)))
        for _ in range(5):
            other.send("model_description", fake)
        assert _acked(*pubs)
        assert node.model is None  # nothing taken yet
        ex.add_node(node)
        assert _spin_until(ex, lambda: node.model is not None and _refused(node, "model_description") == 5)
        assert node.model.params == params
    finally:
        ex.shutdown()
        sim.close()
        other.close()
        node.destroy_node()


def test_the_simulator_parameter_is_checked_and_read_only(gate_ros: Any) -> None:
    from rclpy.parameter import Parameter

    from walker_analysis.nodes.analysis_node import AnalysisNode

    for bad, why in (
        ("bad name!", "alphanumerics"),
        ("", "empty"),
        ("1simulator", "number"),
        ("/walker/", "empty"),
        ("/1ns/simulator", "namespace"),
    ):
        with pytest.raises(ValueError, match="simulator=") as caught:
            AnalysisNode(context=gate_ros, parameter_overrides=[Parameter("simulator", value=bad)])
        assert why in str(caught.value) and "expected a node name" in str(caught.value), str(caught.value)
    for value, resolved in (("player", "/walker/player"), ("/elsewhere/simulator", "/elsewhere/simulator")):
        node = AnalysisNode(
            context=gate_ros, namespace=NS, parameter_overrides=[Parameter("simulator", value=value)]
        )
        try:
            assert node.simulator == resolved
            assert all(node._inputs.owner(t) == resolved for t in node._handlers)
            result = node.set_parameters([Parameter("simulator", value="other")])[0]
            assert not result.successful and "read-only" in result.reason
            assert node.simulator == resolved
        finally:
            node.destroy_node()
