"""analysis: the generalized virtual gravity and the per-step metrics of the running walker, live.

A thin node around the pure functions of :mod:`walker_analysis.virtual_gravity` and
:mod:`walker_analysis.steps` -- the ones ``walker analyze`` and ``walker figures`` call -- so the
numbers it publishes are those of the offline analysis of the same samples.

Subscriptions (relative names; bringup puts them in ``/walker``), taken raw every BATCH_S (2 ms) in
reception order (batched_takes.py), only from the node ``simulator`` names (publisher GIDs, as the
graph places them; walker_sim.command_gate): others' messages are refused, counted per (topic,
node), warned about at most once a second per topic and on /diagnostics. A message whose publisher
the graph cannot place yet is held until it can:
  model_description  std_msgs/String, reliable + transient_local, KEEP_ALL: the simulator's JSON with the
                     WalkerParameters.to_dict() fields (extra run settings are ignored).
                     Samples and events that arrive before it (topics race at start-up and on
                     replay) are kept, up to EARLY_LIMIT, and analysed once it is there.
  joint_states       sensor_msgs/JointState, reliable, KEEP_ALL: names [stance_ankle, hip],
                     position [theta1, theta_H], velocity [theta1', theta_H'], effort [u1, u2].
                     The simulator's layout is read at fixed offsets (walker_sim.wire), any
                     other shape is deserialized by rclpy.
  heel_strike        std_msgs/String JSON with the exact strike time ("time"/"t"/"stamp" [s]);
                     the simulator publishes it just after the joint state of the tick, so a
                     detected strike waits up to ``strike_wait`` samples for it.
  status             std_msgs/String JSON events of the simulator; only ``{"event": "reset",
                     "time": t}`` is read: the step numbering restarts at 1 (a partial step)
                     with the joint state stamped t. So it does where the joint states' time
                     goes back (a simulator restarted without a reset; ``restarts``).

Publications (every ``publish_every``-th joint state, stamped with its stamp; reliable,
transient_local, keep-last(OUTPUT_HISTORY) unless said otherwise):
  analysis/virtual_gravity        geometry_msgs/Vector3Stamped, frame world: f_g [N] (Eq. 4), x, z
  analysis/virtual_gravity_ankle  idem, f_1 [N] (Eq. 5)
  analysis/virtual_gravity_hip    idem, f_2 [N] (Eq. 5, Eq. 28)
      Vectors are NOT published at samples flagged singular (|Delta_g| small, see
      virtual_gravity.SINGULAR_RATIO): no huge numbers on the wire.
  analysis/scalars  sensor_msgs/JointState used as a named vector: ``name`` = SCALAR_NAMES,
                    ``position`` = the values (SI units, see SCALAR_NAMES), velocity/effort empty.
                    Entries that need f_g (pf_g_perp_norm, f1_f2_ratio near u2 = 0,
                    eq13_residual) are NaN at singular samples; ``singular`` is 1.0 there.
  analysis/steps    std_msgs/String JSON, one per step: the ``walker analyze`` record (step,
                    partial, t_start, period, step_length, speed, input_work, impact_loss,
                    specific_resistance, ...), published when the step ends. Step k ends with
                    heel strike k since the start or a reset; step 1 is published too, with
                    ``"partial": true`` (walker_analysis.steps). Reliable, transient_local,
                    keep-last(STEP_HISTORY): a transient_local subscriber matched late gets them.
  /diagnostics      diagnostic_msgs/DiagnosticArray at 1 Hz (wall clock): OK with the step
                    count and the last step's number, speed and specific resistance; WARN when
                    no joint state came for STALE_AFTER s (or none yet), while the
                    model_description is missing, or when messages not from the simulator were
                    refused since the last report (``refused``, ``refused_by_sender``);
                    ``missing_ticks``: joint states missing on the tick grid (also warned).
  analysis/markers  visualization_msgs/MarkerArray at most every ``marker_period`` s of sim time:
                    stick figure, CoM orbit and the f_g arrow at the CoM (Fig. 3), frame world.

Parameters (validated; a rejected value is refused with the reason):
  publish_every  int >= 1, default 10 (50 Hz at 500 Hz): one analysis per N joint states, so the
                 node costs one callback per tick plus a few messages per N ticks.
  marker_period  float >= 0 s of sim time, default 0.05 (20 Hz); 0 disables the markers.
  strike_wait    int >= 0, default 500 (steps.STRIKE_WAIT): samples a detected strike waits for its
                 heel_strike event before it is timed from the samples.
  force_scale    float > 0 m/N, default 0.02: arrow length per newton.
  orbit_length   int >= 2, default 400: CoM orbit points kept (one per analysed sample).
  simulator      string, default "simulator", read-only: the node whose inputs count, a name in
                 this node's namespace or fully qualified (/ns/name); "player" to analyse a replay.
  batch_scheduling  bool, default true, read-only: main() runs every thread of the process under
                 SCHED_BATCH (walker_sim.ros_runtime.batch_scheduling): off the lockstep critical
                 path, its wake-ups do not preempt the simulator or the controller.

Memory is bounded over any run length: the last STEP_HISTORY step records, the current step's
samples (StepTracker), EARLY_LIMIT early messages and orbit_length orbit points; the full
history is in the bag.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any, cast

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from geometry_msgs.msg import Point, Vector3Stamped
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from walker_analysis import virtual_gravity as vg
from walker_analysis.bag.ticks import TickCounter, valid_rate
from walker_analysis.disturbed import LiveLabels, parse_disturbance
from walker_analysis.live_ground import LiveGround, parse_strike_ground
from walker_analysis.nodes.analysis_markers import fill_markers, make_markers
from walker_analysis.nodes.analysis_parameters import (
    PARAMETERS,
    READ_ONLY,
    SCALAR_NAMES,
    scalar_values,
    validate_parameter,
)
from walker_analysis.nodes.batched_takes import BatchedTakes
from walker_analysis.samples import parse_heel_strike_step
from walker_analysis.steps import StepMetrics, StepTracker, parse_heel_strike, parse_reset
from walker_sim.command_gate import Refusals, ReportLimiter
from walker_sim.engine.warm import prime
from walker_sim.model import WalkerModel
from walker_sim.ros_contract import (
    JOINT_STATES_LAYOUT,
    OK,
    OUTPUT_HISTORY,
    STEPS_HISTORY,
    WARN,
    Diagnostics,
    ModelDescriptionError,
    history_qos,
    input_qos,
    latched_input_qos,
    parse_model_description,
    qualified,
    shorten,
)
from walker_sim.ros_runtime import (
    RosArgumentsError,
    RosSession,
    batch_scheduling,
    declare_batch_scheduling,
    explain_undeclared_parameters,
    spin,
)
from walker_sim.wire import JointStateLayout, Vector3StampedLayout

# Joint states and events kept while the model_description has not arrived (4 s at 500 Hz).
EARLY_LIMIT = 2000
# Largest |angle| (rad), |rate| (rad/s) or |torque| (N m) analysed: far beyond any walker state,
# it keeps the metrics' sums finite when someone publishes 1e308 on joint_states.
MAX_ABS_SAMPLE = 1e6
STEP_HISTORY = STEPS_HISTORY  # step records kept in memory (self.steps) and for late subscribers
STALE_AFTER = 2.0  # s (wall clock) without a joint state: /diagnostics WARN
BATCH_S = 0.002  # s: the per-tick inputs are taken this often (take_inputs)


class AnalysisNode(Node):
    """Subscribes to the simulator, publishes virtual gravity, scalars, step records and markers."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("analysis", **kwargs)
        self.log: Any = cast(Any, self).get_logger()  # rclpy's logger API is untyped
        prime()  # the compiled per-sample kernels loaded now, not at the first joint state
        for name, (default, text) in PARAMETERS.items():
            descriptor = ParameterDescriptor(description=text, read_only=name in READ_ONLY)
            self.declare_parameter(name, default, descriptor)
        for name in PARAMETERS:
            reason = validate_parameter(name, self.get_parameter(name).value)
            if reason is not None:
                raise ValueError(reason)
        self.batch_scheduling = declare_batch_scheduling(self)  # applied by main()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._refused = ReportLimiter(1.0)  # unusable inputs, warned at most once a second
        explain_undeclared_parameters(self)
        self._read_parameters()
        self.model: WalkerModel | None = None
        self.tracker: StepTracker | None = None
        self.samples = 0
        self.dropped = 0
        self.ticks = TickCounter()  # joint_states missing on the tick grid: warned, on /diagnostics
        # joint states and events (heel_strike, status) that came before the model, in arrival order
        self._early: deque[tuple[str, Any]] = deque(maxlen=EARLY_LIMIT)
        self.steps: deque[StepMetrics] = deque(maxlen=STEP_HISTORY)  # the latest steps only
        self.steps_total = 0
        self._last_sample_wall = -math.inf
        self.labels = LiveLabels()  # disturbances (issue 11): labels from heel_strike events
        self._count = 0
        self._next_marker = -math.inf
        # CoM orbit as the marker's own Points: one made per analysed sample, not per marker array
        self._orbit: deque[Point] = deque(maxlen=self.orbit_length)
        self.ground = LiveGround()  # the stance ground's z from the heel_strike events' ground_step
        # KEEP_ALL: a lagging analysis never drops a sample on its side (the simulator's publisher
        # keeps the last queue_depth ticks for it), as the recorder does, and a stranger's burst
        # cannot push the simulator's messages out before they are taken.
        gated = input_qos()
        # transient_local, as every per-tick topic of the stack: a recorder whose subscription is
        # matched after the first outputs (it finds topics by polling) gets them from the history
        out = history_qos(OUTPUT_HISTORY)
        # Inputs taken in batches every BATCH_S (batched_takes: no executor wake-up per message),
        # handled in reception order: a reset event before its state, a heel strike after its tick.
        # Only the simulator's count: anyone can publish plausible joint states or a reset event.
        self.simulator = qualified(str(self.get_parameter("simulator").value), self.get_namespace())
        self.refusals = Refusals(self.simulator)  # messages not from the simulator, not handed on
        self._inputs = BatchedTakes(self, self._on_refused)
        self._handlers: dict[str, Callable[[bytes], None]] = {
            "model_description": self._text_handler(self._on_model),
            "status": self._text_handler(self._on_status),
            "joint_states": self._on_joint_state_raw,
            "heel_strike": self._text_handler(self._on_heel_strike),
        }
        for topic in self._handlers:
            kind = JointState if topic == "joint_states" else String
            qos = latched_input_qos() if topic == "model_description" else gated
            self._inputs.add(topic, kind, qos, self.simulator)
        self.create_timer(BATCH_S, self.take_inputs, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.pub_fg = self.create_publisher(Vector3Stamped, "analysis/virtual_gravity", out)
        self.pub_f1 = self.create_publisher(Vector3Stamped, "analysis/virtual_gravity_ankle", out)
        self.pub_f2 = self.create_publisher(Vector3Stamped, "analysis/virtual_gravity_hip", out)
        self.pub_scalars = self.create_publisher(JointState, "analysis/scalars", out)
        self.pub_steps = self.create_publisher(String, "analysis/steps", history_qos(STEP_HISTORY))
        # OUTPUT_HISTORY like the other outputs: a stalled subscriber misses none of the ~36 marker
        # arrays in the at most 900 ticks the simulator's ack gate lets it fall behind
        self.pub_markers = self.create_publisher(MarkerArray, "analysis/markers", out)
        # Messages reused at every publication; the per-sample outputs as pre-serialized CDR
        # (walker_sim.wire): no rclpy message converted per publication (cProfile: ~65 us each).
        self._vec_layout = Vector3StampedLayout("world")
        self._scalars_layout = JointStateLayout(SCALAR_NAMES, len(SCALAR_NAMES), 0, 0)
        self._markers = make_markers()
        self._started_wall = time.monotonic()
        self.diagnostics = Diagnostics(self, self.diagnostic_report)

    # -- parameters ---------------------------------------------------------------------------
    def _read_parameters(self) -> None:
        self.publish_every = int(self.get_parameter("publish_every").value)
        self.marker_period = float(self.get_parameter("marker_period").value)
        self.strike_wait = int(self.get_parameter("strike_wait").value)
        self.force_scale = float(self.get_parameter("force_scale").value)
        self.orbit_length = int(self.get_parameter("orbit_length").value)

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        for p in parameters:
            reason = validate_parameter(p.name, p.value)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
        for p in parameters:
            if p.name == "publish_every":
                self.publish_every = int(p.value)
            elif p.name == "marker_period":
                self.marker_period = float(p.value)
            elif p.name == "strike_wait":
                self.strike_wait = int(p.value)
                if self.tracker is not None:
                    self.tracker.strike_wait = self.strike_wait
            elif p.name == "force_scale":
                self.force_scale = float(p.value)
            elif p.name == "orbit_length":
                self.orbit_length = int(p.value)
                self._orbit = deque(self._orbit, maxlen=self.orbit_length)
        return SetParametersResult(successful=True)

    # -- inputs -------------------------------------------------------------------------------
    def _on_model(self, msg: String) -> None:
        # Anyone can publish on model_description: only a complete description is a model.
        try:
            params, desc = parse_model_description(msg.data)
        except ModelDescriptionError as exc:
            n = self._refused.count("model", time.perf_counter())
            if n is not None:
                self.log.warning(f"model_description rejected: {shorten(str(exc), 200)} ({n} so far)")
            return
        rate = valid_rate(desc.get("rate"))
        if rate is not None:
            self.ticks.add_rate(rate)
        if self.model is not None and self.model.params == params:
            return
        self.model = WalkerModel(params)
        self.tracker = StepTracker(self.model, self.strike_wait)
        self._count = 0
        self._orbit.clear()
        self.ground.reset()
        self.log.info(f"model: {params.to_dict()}")
        early, self._early = list(self._early), deque(maxlen=EARLY_LIMIT)
        handlers = {"joint_states": self._on_joint_state, "heel_strike": self._on_heel_strike}
        for kind, item in early:
            handlers.get(kind, self._on_status)(item)

    def take_inputs(self) -> None:
        """Handle every joint state and event waiting, oldest reception first."""
        for topic, data in self._inputs.take_all():
            self._handlers[topic](data)

    def destroy_node(self) -> None:
        self._inputs.close()  # the node does not know these subscriptions
        super().destroy_node()  # type: ignore[no-untyped-call]

    def _text_handler(self, handle: Callable[[String], None]) -> Callable[[bytes], None]:
        """A std_msgs/String input as CDR bytes: deserialized by rclpy, then ``handle``."""

        def on_bytes(data: bytes) -> None:
            try:
                msg = deserialize_message(data, String)
            except Exception as exc:  # rclpy's RMWError: bytes that are no String
                self._drop("bytes", f"String bytes that do not deserialize ({shorten(str(exc), 120)})")
                return
            handle(msg)

        return on_bytes

    @property
    def refused_total(self) -> int:
        return self.refusals.total

    def _on_refused(self, topic: str, sender: str, n: int) -> None:
        """Messages not from the simulator: counted, warned about at most once a second per topic."""
        warning = self.refusals.add(topic, sender, n, time.perf_counter())
        if warning is not None:
            self.log.warning(warning)

    def _on_status(self, msg: String) -> None:
        if self.tracker is None:
            self._early.append(("status", msg))
            return
        t = parse_reset(msg.data)
        if t is not None:
            self.ground.reset()
            self._publish_steps(self.tracker.add_reset(t))

    def _publish_steps(self, steps: list[StepMetrics]) -> None:
        for step in steps:
            self.steps.append(step)
            self.steps_total += 1
            record = self.labels.label(step.record(), step.t_start + step.period)
            self.pub_steps.publish(String(data=json.dumps(record)))

    def _on_heel_strike(self, msg: String) -> None:
        if self.tracker is None:
            self._early.append(("heel_strike", msg))
            return
        t = parse_heel_strike(msg.data)
        if t is not None:
            self.tracker.add_heel_strike(t, parse_heel_strike_step(msg.data))  # the simulator's number
        marked = parse_disturbance(msg.data)
        if marked is not None:
            self.labels.marks.append(marked)
        ground = parse_strike_ground(msg.data)
        if ground is not None:
            self.ground.add_strike(*ground)

    def _on_joint_state_raw(self, data: bytes) -> None:
        """joint_states as CDR bytes: the simulator's layout at fixed offsets, else rclpy's."""
        parsed = JOINT_STATES_LAYOUT.parse(data) if self.tracker is not None else None
        if parsed is not None:
            self._last_sample_wall = time.monotonic()
            sec, nanosec, v = parsed
            self._sample(sec, nanosec, v)
            return
        try:
            msg = deserialize_message(data, JointState)
        except Exception as exc:  # rclpy's RMWError: bytes that are no JointState
            self._drop("bytes", f"joint_states bytes that do not deserialize ({shorten(str(exc), 120)})")
            return
        self._on_joint_state(msg)

    def _on_joint_state(self, msg: JointState) -> None:
        self._last_sample_wall = time.monotonic()
        if self.tracker is None or self.model is None:
            if len(self._early) == EARLY_LIMIT:
                self.dropped += 1
                if self.dropped in (1, 100, 10_000):
                    self.log.warning(f"{self.dropped} joint states before the model_description: dropped")
            self._early.append(("joint_states", msg))
            return
        p, v, e = msg.position, msg.velocity, msg.effort
        if len(p) != 2 or len(v) != 2 or len(e) != 2:
            self.dropped += 1
            return
        st = msg.header.stamp
        self._sample(int(st.sec), int(st.nanosec), (p[0], p[1], v[0], v[1], e[0], e[1]))

    def _sample(self, sec: int, nanosec: int, values: Sequence[float]) -> None:
        """Analyse one joint state: (theta1, theta_H, theta1', theta_H', u1, u2) stamped (sec, nanosec)."""
        tracker, model = self.tracker, self.model
        assert tracker is not None and model is not None
        t = float(sec) + float(nanosec) * 1e-9
        t1, th, d1, dh, u1, u2 = (float(x) for x in values)
        if not all(math.isfinite(x) and abs(x) <= MAX_ABS_SAMPLE for x in (t1, th, d1, dh, u1, u2)):
            self._drop("value", "a joint state with a non-finite or implausibly large value")
            return
        self.samples += 1
        lost = self.ticks.observe("joint_states", sec * 1_000_000_000 + nanosec)
        if lost and (n := self._refused.count("lost", time.perf_counter(), lost)) is not None:
            self.log.warning(f"{n} joint states missing on the tick grid ({lost} before t = {t:.3f} s)")
        try:
            restarts = tracker.restarts
            self._publish_steps(tracker.add_sample(t, t1, th, d1, dh, u1, u2))
            if tracker.restarts != restarts:
                self._on_restart(tracker.last_restart)
            self._count += 1
            if self._count >= self.publish_every:
                self._count = 0
                stamp = TimeMsg(sec=sec, nanosec=nanosec)
                self._publish(stamp, t, model, tracker, (t1, th, d1, dh, u1, u2))
        except (ArithmeticError, ValueError) as exc:
            # Samples no walker produces (a stranger's): start the step bookkeeping afresh.
            self.tracker = StepTracker(model, self.strike_wait)
            self._drop("math", f"a step the metrics cannot be computed for ({exc}); step tracking restarted")

    def _on_restart(self, times: tuple[float, float] | None) -> None:
        """The samples' time went back (StepTracker.add_sample): a new simulator run. What is kept
        by sim time (the ground's steps, disturbance labels, the orbit, the marker clock) goes."""
        self.ground.reset()
        self.labels.forget_times()
        self._orbit.clear()
        self._next_marker = -math.inf
        before, after = times or (math.nan, math.nan)
        self.log.warning(
            f"joint_states time went back from {before:.3f} s to {after:.3f} s: a new simulator run "
            "(restarted without a reset); its steps are numbered afresh"
        )

    def _drop(self, kind: str, what: str) -> None:
        """Count a joint state not analysed; warn at most once a second per kind, with the count."""
        self.dropped += 1
        n = self._refused.count(kind, time.perf_counter())
        if n is not None:
            self.log.warning(f"dropped {what} ({n} so far)")

    # -- outputs ------------------------------------------------------------------------------
    def kept_items(self) -> int:
        """Per-step and per-sample items held in memory: bounded, whatever the run's length."""
        tracker = self.tracker.kept_items() if self.tracker is not None else 0
        return len(self.steps) + len(self._early) + len(self._orbit) + tracker

    def diagnostic_report(self, now: float | None = None) -> tuple[bytes, str, dict[str, Any]]:
        """/diagnostics: (level, message, key values); see the module docstring. ``now``: the
        time.monotonic() to judge staleness at (the current one when None)."""
        last = self.steps[-1] if self.steps else None
        values: dict[str, Any] = {
            "steps": self.steps_total,
            "last_step": last.step if last else "-",
            "last_speed": last.speed if last else "-",
            "last_specific_resistance": last.specific_resistance if last else "-",
            "samples": self.samples,
            "dropped": self.dropped,
            "resets": self.tracker.resets if self.tracker is not None else 0,
            "restarts": self.tracker.restarts if self.tracker is not None else 0,
            "missing_ticks": self.ticks.missing().get("joint_states", 0),
            "simulator": self.simulator,
            **self.refusals.values(),
        }
        fresh = self.refusals.fresh()
        now = time.monotonic() if now is None else now
        idle = now - max(self._last_sample_wall, self._started_wall)
        if idle > STALE_AFTER:
            what = "since the last one" if self._last_sample_wall > -math.inf else "since start (none yet)"
            return WARN, f"no joint_states for {idle:.1f} s {what}", values
        if self.model is None:
            return WARN, "waiting for model_description", values
        if fresh:
            return WARN, f"{fresh} messages not from {self.simulator} refused in the last second", values
        if last is None:
            return OK, "analysing: no step yet", values
        return OK, f"{self.steps_total} steps, last v = {last.speed:.4g} m/s", values

    def _publish(
        self, stamp: TimeMsg, t: float, model: WalkerModel, tracker: StepTracker, s: Sequence[float]
    ) -> None:
        r = vg.evaluate(model, *(np.array([x]) for x in s))
        x_off, hip_work, restored, virtual = tracker.running(s[0])
        energy = tracker.energy((t, *s))
        singular = bool(r.singular[0])
        sec, nanosec = stamp.sec, stamp.nanosec
        if not singular:
            pack = self._vec_layout.pack
            self.pub_fg.publish(pack(sec, nanosec, float(r.f_g_x[0]), 0.0, float(r.f_g_z[0])))
            self.pub_f1.publish(pack(sec, nanosec, float(r.f_1_x[0]), 0.0, float(r.f_1_z[0])))
            self.pub_f2.publish(pack(sec, nanosec, float(r.f_2_x[0]), 0.0, float(r.f_2_z[0])))
        values = scalar_values(r, 0, x_off, energy, hip_work, restored, virtual)
        self.pub_scalars.publish(self._scalars_layout.pack(sec, nanosec, values))
        z_off = self.ground.z_at(t)
        com = (x_off + float(r.com_x[0]), z_off + float(r.com_z[0]))
        self._orbit.append(Point(x=com[0], y=0.0, z=com[1]))
        if self.marker_period > 0.0 and t >= self._next_marker:
            self._next_marker = t + self.marker_period
            f_g = None if singular else (float(r.f_g_x[0]), float(r.f_g_z[0]))
            ground = self.ground.polyline(com[0] - 2.0, com[0] + 2.0, t)
            offset = (x_off, z_off)
            markers = fill_markers(
                self._markers, stamp, model, s, offset, com, f_g, self._orbit, self.force_scale, ground
            )
            self.pub_markers.publish(markers)


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv if argv is None else argv)
    try:
        with RosSession(args) as stop:
            node: AnalysisNode | None = None
            try:
                try:
                    node = AnalysisNode()
                except (ValueError, InvalidParameterTypeException, InvalidParameterValueException) as exc:
                    print(f"analysis: error: {exc}", file=sys.stderr)
                    return 2
                if node.batch_scheduling:
                    batch_scheduling()
                spin(node, stop)
                return 0
            finally:
                if node is not None:
                    cast(Any, node).destroy_node()
    except RosArgumentsError as exc:
        print(f"analysis: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
