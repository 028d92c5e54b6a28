"""The simulator node (executable ``simulator``): parameters -> model -> tick loop -> topics.

A wiring diagram around :class:`walker_sim.hybrid.TickSimulator` (zero-order hold). Every topic,
parameter and QoS is documented in docs/topics.md. In short:

* publishes ``joint_states``, ``com_pose``, ``/clock`` every tick, ``heel_strike`` and ``status``
  (JSON events), latched ``model_description`` and ``active_controller``;
* subscribes ``select_controller`` and ``<controller>/effort_command`` of every known controller;
* serves ``reset`` (std_srvs/Trigger).

lockstep: tick k -> k+1 runs as soon as the active controller's command stamped k arrives, so a run
is a pure function of its parameters. realtime: a wall-clock pacer runs the ticks that are due and
counts the late ones. Commands are validated (``validate_command``) before they touch the state.

Run it as ``simulator --ros-args -p mode:=realtime ...``
(``python -m walker_sim.nodes.simulator_node`` works too).
"""

from __future__ import annotations

import array
import json
import math
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from geometry_msgs.msg import PoseStamped, Vector3Stamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock as RosClock
from rclpy.clock_type import ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String
from std_srvs.srv import Trigger

from walker_sim.command_gate import PublisherGate, ReportLimiter
from walker_sim.disturbances import check_step_height, validate_push
from walker_sim.engine.warm import prime
from walker_sim.hybrid import TickResult, TickSimulator, fall_reason
from walker_sim.model import WalkerModel
from walker_sim.nodes.ack_gate import ACK_EVERY, AckGate
from walker_sim.nodes.command_port import CommandPort
from walker_sim.nodes.simulator_params import HELP, declare_and_read
from walker_sim.parameters import Feet
from walker_sim.ring import Ring
from walker_sim.ros_contract import (
    COMMAND_SUFFIX,
    ERROR,
    JOINT_NAMES,
    JOINT_STATE_TYPE,
    OK,
    REJECT_REASONS,
    SIMULATOR_NODE,
    TOPIC_CLOCK,
    TOPIC_COM_POSE,
    TOPIC_HEEL_STRIKE,
    TOPIC_JOINT_STATES,
    TOPIC_STATUS,
    WARN,
    Diagnostics,
    controller_name_error,
    format_stamp,
    latched_qos,
    lean_pub,
    saturate,
    shorten,
    state_qos,
    stream_qos,
    validate_command,
)
from walker_sim.ros_gid_subscription import publisher_endpoints
from walker_sim.ros_runtime import (
    RosArgumentsError,
    RosSession,
    explain_undeclared_parameters,
    help_requested,
    locked,
    spin,
)
from walker_sim.sim_config import (
    DYNAMIC_PARAMS,
    ConfigError,
    check_dynamic,
)
from walker_sim.state import WalkerState
from walker_sim.step_log import StepLog

NODE_NAME = SIMULATOR_NODE
# With wait_for_nodes, tick 0 waits until the per-tick topics' subscriber sets stood still this long [s]:
# longer than the recorder's discovery period (0.5 s), so a topic it picks up a round later is in.
STARTUP_SETTLE = 0.75
STARTUP_REPORT_PERIOD = 2.0  # s: how often the start-up wait says what it waits for
DISCOVERY_PERIOD = 0.5  # s: graph scan for controllers publishing <name>/effort_command
GRAPH_REFRESH = 0.05  # s: shortest interval between two graph look-ups of a source's publishers
MAX_SOURCES = 64  # controllers tracked at most (each costs a subscription)


# --- the node ----------------------------------------------------------------------------------
@dataclass
class _Source:
    """A controller whose effort_command the simulator listens to."""

    name: str
    topic: str
    last_tick: int = -1  # stamp (as a tick index) of its last accepted command
    u: tuple[float, float] = (0.0, 0.0)
    rx_wall: float = -math.inf  # perf_counter of its last accepted command
    sub: Any = None
    node: str = ""  # fully qualified name of the controller node whose commands are applied
    gate: Any = None  # command_gate.PublisherGate: which publishers (GIDs) are the controller's


class SimulatorNode(Node):
    """The tick loop. Construct, then spin; raises ConfigError for invalid startup parameters."""

    def __init__(self, node_name: str = NODE_NAME, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        prime()  # the compiled tick loaded now, not at the first tick
        self.log = self.get_logger()  # type: ignore[no-untyped-call]
        self.lock = threading.RLock()
        self.cfg = declare_and_read(self)
        cfg = self.cfg
        self.model = WalkerModel(cfg.params)
        self.has_ankle = cfg.params.feet.has_ankle_actuator
        self.sim = TickSimulator(self.model, cfg.initial_state)
        self.sim.terrain = cfg.terrain
        self._pushes: list[tuple[int, float, float]] = []  # accepted pushes: (stamp ns, P_x, P_z)
        self.period_ns = round(1e9 / cfg.rate)
        self.dt = self.period_ns * 1e-9
        self.period_s = self.dt
        self.k = 0  # index of the last published state
        self.started = False
        self.halted = False  # after a fall or at the end of `duration`
        self.finished = False
        self.episode = 0
        self.u_applied = (0.0, 0.0)
        self.counters: dict[str, int] = dict.fromkeys(REJECT_REASONS, 0)
        self.stats: dict[str, int] = {
            "ticks": 0,
            "late_ticks": 0,
            "overruns": 0,
            "watchdog": 0,
            "saturated_ticks": 0,
            "swaps": 0,
            "swaps_refused": 0,
            "resets": 0,
            "falls": 0,
        }
        self._warned_at: dict[str, float] = {}
        self._refusals = ReportLimiter(1.0)  # swap refusals: warned at most once a second per kind
        self.latency = Ring()
        self.lateness = Ring()
        self.t_published = 0.0  # perf_counter when joint_states(k) went out
        self.watchdog_active = False
        self.degraded = False  # lockstep: the active controller timed out; paced zero-torque ticks
        self._anchor_wall = 0.0
        self._anchor_k = 0
        self._start_wall = 0.0
        self._stats_wall = 0.0
        self._stats_ticks = 0
        self._startup_wall = time.perf_counter()
        self._startup_graph: list[tuple[str, tuple[str, ...]]] = []
        self._startup_graph_since = self._startup_wall
        self._anchor_pending = False
        self.step_log = StepLog(self.model)
        self._reset_step_bookkeeping()

        # Preallocated messages, reused every tick.
        self._js = JointState()
        self._js.name = list(JOINT_NAMES)
        # The setters may copy (they do unless field checks are on): keep the message's own arrays.
        self._js.position = array.array("d", [0.0, 0.0])
        self._js.velocity = array.array("d", [0.0, 0.0])
        self._js.effort = array.array("d", [0.0, 0.0])
        self._js_pos, self._js_vel, self._js_eff = self._js.position, self._js.velocity, self._js.effort
        self._js_stamp = self._js.header.stamp
        self._pose = PoseStamped()
        self._pose.header.frame_id = "world"
        self._pose.pose.orientation.w = 1.0
        self._pose_stamp = self._pose.header.stamp
        self._pose_pos = self._pose.pose.position
        self._clock_msg = Clock()
        self._clock_stamp = self._clock_msg.clock
        self._event = String()

        depth = cfg.queue_depth
        # One node on one EventsExecutor (ros_runtime.spin): no per-tick twin, one name in the graph.
        self.pub_js = lean_pub(self, JointState, TOPIC_JOINT_STATES, state_qos(depth))
        self.pub_pose = lean_pub(self, PoseStamped, TOPIC_COM_POSE, stream_qos(depth))
        self.pub_clock = lean_pub(self, Clock, TOPIC_CLOCK, stream_qos(depth))
        self.pub_heel = lean_pub(self, String, TOPIC_HEEL_STRIKE, stream_qos(depth))
        self.pub_status = lean_pub(self, String, TOPIC_STATUS, stream_qos(depth))
        # Lockstep never runs more than ack_every ticks ahead of its slowest reliable subscriber.
        self.ack_gate = AckGate((self.pub_js, self.pub_pose, self.pub_clock), every=ACK_EVERY)
        self.pub_model = self.create_publisher(String, "model_description", latched_qos())
        self.pub_active = self.create_publisher(String, "active_controller", latched_qos())
        self.create_subscription(String, "select_controller", self._on_select, stream_qos(10))
        self.create_service(Trigger, "reset", self._on_reset)
        self.create_subscription(Vector3Stamped, "push", self._on_push, stream_qos(10))
        self.create_subscription(Float64, "ground_step", self._on_ground_step, stream_qos(10))

        self.port = CommandPort(self)  # effort_command subscriptions: own thread, publisher GIDs
        self.sources: dict[str, _Source] = {}
        self.active: _Source | None = None
        self._swap_tick = 0
        for name in [*cfg.controllers, cfg.controller]:
            if name and name not in self.sources:
                self._add_source(name)
        if cfg.controller:
            self.active = self.sources[cfg.controller]

        self.add_on_set_parameters_callback(self._on_set_parameters)
        explain_undeclared_parameters(self)
        self._publish_model()
        self._publish_active()
        self._startup_timer = self.create_timer(0.05, self._startup_check)
        self._pacer: Any = None
        self._watchdog_timer: Any = None
        self._stats_timer = self.create_timer(cfg.stats_period, self._publish_stats)
        self._ack_timer: Any = None
        self.exit_requested = False
        self.fall_reason: str | None = None
        self._missing: list[str] = []  # duration reached (not hold_at_end): main() flushes and exits
        self._startup_reported = self._startup_wall
        self._diag_ticks, self._diag_wall, self._diag_rejected = 0, time.perf_counter(), 0
        self._discovery_timer = self.create_timer(DISCOVERY_PERIOD, self._discover_controllers)
        self.diagnostics = Diagnostics(self, self._diagnostics)
        self.port.start()

    def should_exit(self) -> bool:
        """main()'s loop condition: duration reached (not hold_at_end), or the command thread died."""
        return self.exit_requested or self.port.error is not None

    # --- parameters --------------------------------------------------------------------------
    @locked
    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for p in params:
            if p.name not in DYNAMIC_PARAMS:
                return SetParametersResult(
                    successful=False,
                    reason=f"{p.name} is fixed at startup (restart the simulator to change it); "
                    f"settable at runtime: {', '.join(DYNAMIC_PARAMS)}",
                )
            try:
                check_dynamic(p.name, p.value)
            except ConfigError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        for p in params:
            setattr(self.cfg, p.name, p.value)
            if p.name == "stats_period":
                self.destroy_timer(self._stats_timer)
                self._stats_timer = self.create_timer(p.value, self._publish_stats)
            if p.name == "duration" and self.finished and (p.value == 0.0 or p.value > self.sim_time()):
                self.finished = False
                self.halted = False
                self._anchor_wall, self._anchor_k = time.perf_counter(), self.k
        return SetParametersResult(successful=True)

    # --- sources and swapping ----------------------------------------------------------------
    def _add_source(self, name: str) -> _Source:
        topic = f"{name}/{COMMAND_SUFFIX}"
        src = _Source(name=name, topic=topic, node=self._qualify(name))
        resolved = self.resolve_topic_name(topic)
        src.gate = PublisherGate(src.node, lambda: publisher_endpoints(self, resolved), GRAPH_REFRESH)

        def on_command(msg: JointState, gid: bytes) -> None:
            self._on_command(src, msg, gid)

        src.sub = self.port.add(topic, JointState, stream_qos(self.cfg.queue_depth), on_command)
        self.sources[name] = src
        return src

    def _is_own(self, src: _Source, gid: bytes) -> bool:
        """Does ``gid`` belong to a publisher of the controller node itself (not a stranger)?

        A new or restarted publisher of the controller: the graph may know it already. The gate
        looks it up at most every GRAPH_REFRESH s and remembers strangers' GIDs, so a stranger's
        flood does not cost a graph query each (walker_sim.command_gate).
        """
        return bool(src.gate.accept(gid, time.perf_counter()))

    def _discover_controllers(self) -> None:
        """Track every node that publishes ``<name>/effort_command`` in this namespace, so one
        select_controller message swaps to any live standby (no need to name it in advance)."""
        ns = self.get_namespace().rstrip("/") + "/"
        for topic, types in self.get_topic_names_and_types():
            if len(self.sources) >= MAX_SOURCES:
                return
            if not topic.startswith(ns) or not topic.endswith(f"/{COMMAND_SUFFIX}"):
                continue
            name = topic[len(ns) : -len(COMMAND_SUFFIX) - 1]
            if not name or "/" in name or name in self.sources or JOINT_STATE_TYPE not in types:
                continue
            if controller_name_error(name, self.get_namespace()) is None:
                self._add_source(name)
                self.log.info(f"discovered controller {name} (publishes {topic})")

    @locked
    def _on_select(self, msg: String) -> None:
        name = msg.data.strip()
        if self.active is not None and name == self.active.name:
            return
        src = self.sources.get(name)
        if src is None:
            why = controller_name_error(name, self.get_namespace())
            if why is not None:
                self._refuse(name, "invalid_name", f"invalid controller name: {why}")
                return
            if self.count_publishers(self.resolve_topic_name(f"{name}/effort_command")) == 0:
                self._refuse(
                    name, "unknown_controller", "unknown controller: no node publishes its effort_command"
                )
                return
            if len(self.sources) >= MAX_SOURCES:
                self._refuse(name, "too_many_controllers", f"already listening to {MAX_SOURCES} controllers")
                return
            self._add_source(name)
            self._refuse(
                name,
                "silent_controller",
                "silent controller: just discovered, no command received yet (retry)",
            )
            return
        silent_for = time.perf_counter() - src.rx_wall
        # Silent = no command for the watchdog's timeout (wall time). A standby controller may lag
        # the lockstep sim by many ticks (it is not waited for); that is not silence.
        limit = max(self.cfg.command_timeout if self.cfg.command_timeout > 0.0 else 1.0, 0.25)
        if silent_for > limit or src.last_tick < 0:
            self._refuse(
                name, "silent_controller", f"silent controller: no command for {min(silent_for, 1e9):.3g} s"
            )
            return
        old = self.active.name if self.active else ""
        self.active = src
        self._swap_tick = self.k
        self.stats["swaps"] += 1
        self._publish_active()
        self.log.info(f"controller swap {old or '(none)'} -> {name} at t={self.sim_time():.4f} s")
        self._emit(
            {"event": "controller_swap", "from": old, "to": name, "tick": self.k, "time": self.sim_time()}
        )
        if self.started and not self.halted and self.cfg.mode == "lockstep" and src.last_tick == self.k:
            self._lockstep_step(src)

    def _refuse(self, name: str, kind: str, why: str) -> None:
        """Count a refused swap; warn and emit swap_refused at most once a second per kind."""
        self.stats["swaps_refused"] += 1
        n = self._refusals.count(kind, time.perf_counter())
        if n is None:
            return
        self.log.warning(f"select_controller {shorten(name)!r} refused: {why} ({n} {kind} so far)")
        self._emit(
            {
                "event": "swap_refused",
                "controller": shorten(name),
                "reason": why,
                "kind": kind,
                "counts": dict(self._refusals.counts),
                "active": self.active.name if self.active else "",
                "tick": self.k,
            }
        )

    # --- commands ---------------------------------------------------------------------------
    @locked
    def _on_command(self, src: _Source, msg: JointState, gid: bytes) -> None:
        if not self._is_own(src, gid):
            sender = src.gate.owner_of(gid) or "a node the graph does not know (yet)"
            self._reject(
                "foreign_publisher", src, f"published by {shorten(sender)} ({gid.hex()}), not {src.node}"
            )
            return
        out = validate_command(msg.name, msg.effort, self.has_ankle)
        if type(out) is str:
            self._reject(out, src)
            return
        st = msg.header.stamp
        ns = st.sec * 1_000_000_000 + st.nanosec
        tick, rem = divmod(ns, self.period_ns)
        if rem:
            self._reject("bad_stamp", src, self._stamp_detail(ns, tick * self.period_ns))
            return
        k = self.k
        if tick > k:
            self._reject("future", src, self._stamp_detail(ns, k * self.period_ns))
            return
        if tick == src.last_tick:
            self._reject("flood", src)
            return
        if src is self.active and tick < self._swap_tick:
            return  # a just-selected controller's answer to a tick before the swap: not its turn yet
        if tick < src.last_tick or (
            src is self.active
            and tick < k
            and ((self.cfg.mode == "lockstep" and not self.degraded) or tick < k - self._stale_window())
        ):
            # Only the active controller's late answers are stale: a standby controller answering
            # the previous tick is just alive (it keeps itself selectable).
            self._reject("stale", src, self._stamp_detail(ns, k * self.period_ns))
            return
        now = time.perf_counter()
        src.last_tick = tick
        src.u = out  # type: ignore[assignment]
        src.rx_wall = now
        if src is self.active:
            if tick == k:
                self.latency.add(now - self.t_published)
            if self.watchdog_active:
                self._watchdog_clear()
            if self.cfg.mode == "lockstep" and tick == k and self.started and not self.halted:
                self._lockstep_step(src)

    def _stale_window(self) -> int:
        """Oldest accepted stamp, in ticks behind: stale_ticks in realtime; while a lockstep run is
        degraded (watchdog) the paced ticks run ahead of a recovering controller, allow 0.1 s."""
        if self.degraded:
            return max(self.cfg.stale_ticks, int(0.1 * self.cfg.rate))
        return self.cfg.stale_ticks

    def _stamp_detail(self, received_ns: int, expected_ns: int) -> str:
        return f"stamp {format_stamp(received_ns)} received, {format_stamp(expected_ns)} expected"

    def _reject(self, reason: str, src: _Source, detail: str = "") -> None:
        self.counters[reason] += 1
        now = time.perf_counter()
        if now - self._warned_at.get(reason, -math.inf) >= 1.0:
            self._warned_at[reason] = now
            why = f"{reason}: {detail}" if detail else reason
            self.log.warning(f"rejected command from {src.name}: {why} ({self.counters[reason]} so far)")
            event = {"event": "rejected", "reason": reason, "controller": src.name, "counts": self.counters}
            if detail:
                event["detail"] = detail
            self._emit(event)

    # --- disturbances (issue 11) -------------------------------------------------------------
    @locked
    def _on_push(self, msg: Vector3Stamped) -> None:
        """Validate, then queue for the first tick whose stamp is at or after the message's."""
        v = msg.vector
        out = validate_push(msg.header.frame_id, v.x, v.y, v.z, self.cfg.max_push)
        if isinstance(out, str):
            self.log.warning(f"push rejected: {out}")
            self._emit({"event": "push_rejected", "reason": out, "tick": self.k, "time": self.sim_time()})
            return
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        self._pushes.append((stamp, out[0], out[1]))
        self._pushes.sort(key=lambda p: p[0])
        self._emit({"event": "push_queued", "stamp": stamp * 1e-9, "impulse": list(out), "tick": self.k})

    def _apply_push(self, stamp: int, px: float, pz: float) -> None:
        res = self.sim.apply_push(px, pz)
        event = {
            "event": "push",
            "time": self.sim_time(),
            "tick": self.k,
            "stamp": stamp * 1e-9,
            "impulse": [px, pz],
            "energy_change": res.energy_change,
            "contact_impulse": list(res.contact_impulse),
            "step": self.sim.steps,
            "episode": self.episode,
        }
        self.step_log.mark_push(event)
        self.log.info(f"push ({px:g}, {pz:g}) N s at t={self.sim_time():.4f} s: {res.energy_change:+.4g} J")
        self._emit(event)

    @locked
    def _on_ground_step(self, msg: Float64) -> None:
        """The ground beyond the next heel strike is msg.data lower (then stays there)."""
        h = msg.data
        try:
            check_step_height(h, self.model.l)
        except ValueError as exc:
            self._emit({"event": "ground_step_rejected", "reason": str(exc), "tick": self.k})
            self.log.warning(f"ground_step rejected: {exc}")
            return
        self.sim.ground_steps[self.sim.steps] = h
        self._emit({"event": "ground_step", "height": h, "heel_strike": self.sim.steps, "tick": self.k})

    # --- ticking ------------------------------------------------------------------------------
    def sim_time(self) -> float:
        return self.k * self.dt

    def _lockstep_step(self, src: _Source) -> None:
        if self.degraded:
            self.degraded = False
        if not self.ack_gate.ready(self.k):
            # A reliable subscriber is behind: poll until it has acknowledged every tick sent.
            if self._ack_timer is None:
                self._ack_timer = self.create_timer(0.002, self._ack_poll)
            return
        self._tick(src.u)

    @locked
    def _ack_poll(self) -> None:
        waited = self.ack_gate.waiting_for()
        if not self.ack_gate.ready(self.k):
            if waited >= 1.0 and time.perf_counter() - self._warned_at.get("ack", -math.inf) >= 2.0:
                self._warned_at["ack"] = time.perf_counter()
                self.log.warning(
                    f"lockstep waits at tick {self.k} ({waited:.1f} s) for reliable subscribers to "
                    f"acknowledge: {', '.join(self._tick_subscribers()) or '(none listed)'}"
                )
            return
        if self._ack_timer is not None:
            self.destroy_timer(self._ack_timer)
            self._ack_timer = None
        self.t_published = time.perf_counter()  # the controller is not late: the watchdog restarts
        src = self.active
        if src is not None and src.last_tick == self.k and self.started and not self.halted:
            self._tick(src.u)

    def _tick_subscribers(self) -> list[str]:
        return sorted(
            {
                _full_name(i.node_namespace, i.node_name)
                for topic in (TOPIC_JOINT_STATES, TOPIC_COM_POSE, TOPIC_CLOCK)
                for i in self.get_subscriptions_info_by_topic(self.resolve_topic_name(topic))
            }
        )

    def _tick(self, u: tuple[float, float]) -> None:
        """Integrate [t_k, t_k+1] with u held, then publish state k+1 (and heel strikes)."""
        u, sat = saturate(u, self.cfg.torque_limit)
        if sat:
            self.stats["saturated_ticks"] += 1
        sim = self.sim
        k = self.k
        t0 = k * self.dt
        sim.time = t0
        x_before = sim.x_offset
        while self._pushes and self._pushes[0][0] <= k * self.period_ns:
            self._apply_push(*self._pushes.pop(0))
        state_before = sim.state
        try:
            res = sim.advance(self.dt, u)
        except FloatingPointError as exc:
            self._fall(f"numerical failure: {exc}", state_before)
            return
        self.k = k + 1
        self.stats["ticks"] += 1
        if self.model.feet is Feet.VIRTUAL_FLAT:
            self.u_applied = (self.model.virtual_ankle_torque(sim.state.theta1), u[1])
        elif self.has_ankle:
            self.u_applied = u
        else:
            self.u_applied = (0.0, u[1])
        self._publish_state()
        if res.heel_strikes:
            self._on_heel_strikes(res, t0, x_before)
        else:
            self.step_log.tick(res, t0, self.dt, x_before, self.sim.steps, {})
        self._check_fall()
        if (
            self.cfg.duration > 0.0
            and self.sim_time() >= self.cfg.duration - 0.5 * self.dt
            and not self.halted
        ):
            self._finish()

    def _publish_state(self) -> None:
        ns = self.k * self.period_ns
        sec, nsec = divmod(ns, 1_000_000_000)
        s = self.sim.state
        js = self._js
        st = self._js_stamp
        st.sec = sec
        st.nanosec = nsec
        pos, vel, eff = self._js_pos, self._js_vel, self._js_eff
        pos[0] = s.theta1
        pos[1] = s.theta1 - s.theta2
        vel[0] = s.dtheta1
        vel[1] = s.dtheta1 - s.dtheta2
        eff[0], eff[1] = self.u_applied
        self.t_published = time.perf_counter()
        self.pub_js.publish(js)
        c = self._clock_stamp
        c.sec = sec
        c.nanosec = nsec
        self.pub_clock.publish(self._clock_msg)
        x_g, z_g = self.model.com_position(s.theta1, s.theta2)
        p = self._pose_stamp
        p.sec = sec
        p.nanosec = nsec
        pp = self._pose_pos
        pp.x = self.sim.x_offset + x_g
        pp.z = self.sim.z_offset + z_g
        self.pub_pose.publish(self._pose)

    def _reset_step_bookkeeping(self) -> None:
        self.step_log.restart(self.sim_time(), self.sim.x_offset, self.sim.state)

    def _on_heel_strikes(self, res: TickResult, t0: float, x_before: float) -> None:
        active = self.active.name if self.active else ""
        extra = {"episode": self.episode, "tick": self.k, "controller": active}
        for event in self.step_log.tick(res, t0, self.dt, x_before, self.sim.steps, extra):
            self._event.data = json.dumps(event)
            self.pub_heel.publish(self._event)

    def _check_fall(self) -> None:
        s = self.sim.state
        reason = fall_reason(self.model, s.theta1, self.cfg.fall_height, self.cfg.max_leg_angle)
        reason = reason or self.sim.tripped
        if reason is not None:
            self._fall(reason, s)
        elif self.sim_time() - self.step_log.last_strike_t > self.cfg.max_step_time:
            self._fall(f"no heel strike for {self.cfg.max_step_time:g} s", s)

    def _fall(self, reason: str, state: WalkerState) -> None:
        self.halted = True
        self.fall_reason = reason
        self.stats["falls"] += 1
        self.log.error(f"FALL at t={self.sim_time():.4f} s: {reason}; call reset to restart")
        self._emit(
            {
                "event": "fall",
                "reason": reason,
                "time": self.sim_time(),
                "tick": self.k,
                "state": list(state),
                "steps": self.sim.steps,
                "episode": self.episode,
            }
        )

    def _finish(self) -> None:
        self.halted = True
        self.finished = True
        wall = time.perf_counter() - self._start_wall
        info = self._stats_dict()
        info.update(
            {"event": "finished", "wall_time": wall, "rtf": self.sim_time() / wall if wall > 0 else None}
        )
        self.log.info(
            f"finished: {self.sim_time():.3f} s of sim time in {wall:.3f} s wall "
            f"({info['rtf']:.2f}x real time)"
        )
        self._emit(info)
        if not self.cfg.hold_at_end:
            self.exit_requested = True  # main() flushes every publisher, then exits 0

    # --- startup, pacing, watchdog ------------------------------------------------------------
    @locked
    def _startup_check(self) -> None:
        if self.started:
            return
        missing = self._missing = self._missing_peers()
        now = time.perf_counter()
        waited = now - self._startup_wall
        if missing and waited < self.cfg.startup_timeout:
            if now - self._startup_reported >= STARTUP_REPORT_PERIOD:
                self._startup_reported = now
                self.log.info(f"waiting {waited:.0f} s for: {', '.join(missing)}")
            return
        if missing:
            self.log.warning(f"starting without {', '.join(missing)} after {waited:.1f} s")
        self._startup_timer.cancel()  # type: ignore[no-untyped-call]
        self.destroy_timer(self._startup_timer)
        self._start()

    def _missing_peers(self) -> list[str]:
        """Nodes of wait_for_nodes (and the active controller) not yet connected."""
        subs = {
            _full_name(i.node_namespace, i.node_name)
            for topic in ("joint_states", "heel_strike", "status")
            for i in self.get_subscriptions_info_by_topic(self.resolve_topic_name(topic))
        }
        missing = []
        for name in self.cfg.wait_for_nodes:
            if self._qualify(name) not in subs:
                missing.append(name)
        if self.active is not None:
            if self._qualify(self.active.name) not in subs:
                missing.append(self.active.name)
            elif self.port.publisher_count(self.active.sub) == 0:
                missing.append(f"{self.active.name} (effort_command)")
        # DDS-level matching must have caught up with the graph for reliable delivery, on every
        # per-tick topic: a recorder that matched joint_states but not yet com_pose would miss ticks.
        graph = []
        for topic, pub in (
            ("joint_states", self.pub_js),
            ("com_pose", self.pub_pose),
            ("/clock", self.pub_clock),
        ):
            infos = self.get_subscriptions_info_by_topic(self.resolve_topic_name(topic))
            graph.append((topic, tuple(sorted(_full_name(i.node_namespace, i.node_name) for i in infos))))
            if pub.get_subscription_count() < len(infos):
                missing.append(f"({topic} matching)")
        # Subscribers that discover topics by polling the graph (the recorder) pick them up one
        # discovery round after another: start only once the subscriber sets stood still a while.
        now = time.perf_counter()
        if graph != self._startup_graph:
            self._startup_graph, self._startup_graph_since = graph, now
        if self.cfg.wait_for_nodes and now - self._startup_graph_since < STARTUP_SETTLE:
            missing.append("(subscriptions settling)")
        return missing

    def _qualify(self, name: str) -> str:
        if name.startswith("/"):
            return name
        ns = self.get_namespace().rstrip("/")
        return f"{ns}/{name}"

    def _start(self) -> None:
        self.started = True
        now = time.perf_counter()
        self._start_wall = self._stats_wall = now
        self._anchor_wall, self._anchor_k = now, self.k
        cfg = self.cfg
        self.log.info(
            f"started: {cfg.mode} at {cfg.rate:g} Hz, {cfg.params.feet.value} feet R={cfg.params.radius:g}, "
            f"initial state from {cfg.initial_state_source}, active controller {cfg.controller or '(none)'}"
        )
        self._emit(
            {"event": "started", "mode": cfg.mode, "rate": cfg.rate, "tick": self.k, "time": self.sim_time()}
        )
        self._publish_state()
        if cfg.mode == "realtime":
            # A steady-clock timer (CLOCK_MONOTONIC, like perf_counter); the pacer anchors the tick
            # schedule on its first call, so the timer's phase and the schedule agree.
            self._anchor_pending = True
            self._pacer = self.create_timer(
                self.period_s, self._pace, clock=RosClock(clock_type=ClockType.STEADY_TIME)
            )
        else:
            self._watchdog_timer = self.create_timer(0.02, self._lockstep_watchdog)

    @locked
    def _pace(self) -> None:
        """Realtime: run every tick that is due by the wall clock (catching up at most 0.1 s)."""
        if not self.started or self.halted:
            return
        now = time.perf_counter()
        if self._anchor_pending:
            self._anchor_pending = False
            self._anchor_wall, self._anchor_k = now, self.k
        # A wake-up a little early (timer jitter) still counts for the tick that is due then.
        due = self._anchor_k + int((now - self._anchor_wall) / self.period_s + 0.1)
        if due - self.k > max(1, int(0.1 * self.cfg.rate)):
            self.stats["overruns"] += 1
            self._anchor_wall, self._anchor_k = now, self.k
            due = self.k + 1
        while self.k < due and not self.halted:
            lateness = time.perf_counter() - (
                self._anchor_wall + (self.k + 1 - self._anchor_k) * self.period_s
            )
            self.lateness.add(max(0.0, lateness))
            if lateness > 0.5 * self.period_s:
                self.stats["late_ticks"] += 1
            self._tick(self._realtime_command())

    def _realtime_command(self) -> tuple[float, float]:
        src = self.active
        timeout = self.cfg.command_timeout
        if src is None:
            return (0.0, 0.0)
        if timeout > 0.0 and time.perf_counter() - max(src.rx_wall, self._start_wall) > timeout:
            if not self.watchdog_active:
                self._watchdog_fire(src)
            return (0.0, 0.0)
        return src.u

    @locked
    def _lockstep_watchdog(self) -> None:
        if not self.started or self.halted or self.active is None or self._ack_timer is not None:
            return
        timeout = self.cfg.command_timeout
        now = time.perf_counter()
        if not self.degraded:
            if timeout > 0.0 and now - max(self.t_published, self.active.rx_wall) > timeout:
                self._watchdog_fire(self.active)
                self.degraded = True
                self._anchor_wall, self._anchor_k = now, self.k
            return
        # Degraded: ticks paced by the wall clock (zero torque while the watchdog is active, the
        # latest command once the controller answers again) until it answers the current tick.
        due = self._anchor_k + int((now - self._anchor_wall) / self.period_s)
        while self.k < due and self.degraded and not self.halted:
            self._tick((0.0, 0.0) if self.watchdog_active else self.active.u)

    def _watchdog_fire(self, src: _Source) -> None:
        self.watchdog_active = True
        self.stats["watchdog"] += 1
        self.log.warning(
            f"watchdog: no command from {src.name} for {self.cfg.command_timeout:g} s: applying zero torque"
        )
        self._emit({"event": "watchdog", "controller": src.name, "tick": self.k, "time": self.sim_time()})

    def _watchdog_clear(self) -> None:
        self.watchdog_active = False
        name = self.active.name if self.active else ""
        self.log.info(f"watchdog cleared: {name} is answering again")
        self._emit({"event": "watchdog_cleared", "controller": name, "tick": self.k, "time": self.sim_time()})

    # --- reset, events, latched topics --------------------------------------------------------
    @locked
    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.k += 1  # a fresh stamp: stamps stay unique and increasing across a reset
        self.sim.reset(self.cfg.initial_state)
        self.sim.time = self.sim_time()
        self.u_applied = (0.0, 0.0)
        self.halted = self.finished and self.cfg.duration > 0.0 and self.sim_time() >= self.cfg.duration
        self.finished = self.halted
        self.degraded = False
        self.fall_reason = None
        self.episode += 1
        self.stats["resets"] += 1
        self._reset_step_bookkeeping()
        self._anchor_wall, self._anchor_k = time.perf_counter(), self.k
        self.log.info(f"reset to the initial state at t={self.sim_time():.4f} s")
        self._emit(
            {
                "event": "reset",
                "tick": self.k,
                "time": self.sim_time(),
                "state": list(self.cfg.initial_state),
                "episode": self.episode,
            }
        )
        if self.started:
            self._publish_state()
        response.success = True
        response.message = f"reset to {list(self.cfg.initial_state)} at tick {self.k}"
        return response

    def _emit(self, event: dict[str, Any]) -> None:
        self._event.data = json.dumps(event)
        self.pub_status.publish(self._event)

    def _stats_dict(self) -> dict[str, Any]:
        def ms(ring: Ring) -> dict[str, float] | None:
            p = ring.percentiles((0.5, 0.99, 1.0))
            return None if p is None else {"p50": p[0] * 1e3, "p99": p[1] * 1e3, "max": p[2] * 1e3}

        s = self.sim.state
        return {
            "event": "stats",
            "mode": self.cfg.mode,
            "tick": self.k,
            "time": self.sim_time(),
            "started": self.started,
            "halted": self.halted,
            "active_controller": self.active.name if self.active else "",
            "steps": self.sim.steps,
            "com_x": self.sim.x_offset + self.model.com_position(s.theta1, s.theta2)[0],
            "rejected": dict(self.counters),
            "lateness_ms": ms(self.lateness),
            "command_latency_ms": ms(self.latency),
            **self.stats,
        }

    @locked
    def _publish_stats(self) -> None:
        now = time.perf_counter()
        info = self._stats_dict()
        span = now - self._stats_wall
        info["ticks_per_s"] = (self.stats["ticks"] - self._stats_ticks) / span if span > 0 else None
        self._stats_wall, self._stats_ticks = now, self.stats["ticks"]
        self._emit(info)

    @locked
    def _diagnostics(self) -> tuple[bytes, str, dict[str, Any]]:
        """/diagnostics: ERROR on a fall, WARN on a watchdog, stale commands, rejections or a wait."""
        now = time.perf_counter()
        span = now - self._diag_wall
        ticks = self.stats["ticks"]
        rate = (ticks - self._diag_ticks) / span if span > 0 else 0.0
        rejected = sum(self.counters.values())
        fresh_rejects = rejected - self._diag_rejected
        self._diag_ticks, self._diag_wall, self._diag_rejected = ticks, now, rejected
        lateness = self.lateness.percentiles((0.99,))
        active = self.active.name if self.active else ""
        values: dict[str, Any] = {
            "mode": self.cfg.mode,
            "tick": self.k,
            "sim_time_s": self.sim_time(),
            "tick_rate_hz": rate,
            "real_time_factor": rate / self.cfg.rate,
            "active_controller": active or "(none)",
            "controllers_known": len(self.sources),
            "steps": self.sim.steps,
            "rejected": rejected,
            "rejected_by_reason": {k: v for k, v in self.counters.items() if v},
            "watchdog_events": self.stats["watchdog"],
            "watchdog_active": self.watchdog_active,
            "lateness_p99_ms": None if lateness is None else lateness[0] * 1e3,
            "late_ticks": self.stats["late_ticks"],
            "ack_waits": self.ack_gate.waits,
            "ack_wait_total_s": self.ack_gate.waited,
            "falls": self.stats["falls"],
        }
        waited = self.ack_gate.waiting_for()
        silent = now - self.t_published
        if self.fall_reason is not None:
            return ERROR, f"fell at t={self.sim_time():.3f} s: {self.fall_reason} (call reset)", values
        if self.finished:
            return OK, f"finished at t={self.sim_time():.3f} s", values
        if not self.started:
            return WARN, f"waiting to start for: {', '.join(self._missing) or '(nothing)'}", values
        if self.watchdog_active:
            return WARN, f"watchdog: no command from {active}: applying zero torque", values
        if waited >= 1.0:
            return WARN, f"lockstep waits {waited:.1f} s for a reliable subscriber to acknowledge", values
        if self.cfg.mode == "lockstep" and self.active is not None and silent >= 1.0:
            return WARN, f"no command from {active} for tick {self.k} for {silent:.1f} s", values
        if fresh_rejects:
            return WARN, f"{fresh_rejects} commands rejected in the last second", values
        return OK, f"{self.cfg.mode} at {rate:.0f} ticks/s ({rate / self.cfg.rate:.2f}x real time)", values

    def model_description(self) -> dict[str, Any]:
        cfg = self.cfg
        return {
            **cfg.params.to_dict(),
            "rate": cfg.rate,
            "dt": self.dt,
            "mode": cfg.mode,
            "torque_limit": cfg.torque_limit,
            "initial_state": list(cfg.initial_state),
            "initial_state_source": cfg.initial_state_source,
            "joint_names": list(JOINT_NAMES),
            "terrain": cfg.terrain.describe() if cfg.terrain is not None else {"kind": "level"},
            "max_push": cfg.max_push,
        }

    def _publish_model(self) -> None:
        self.pub_model.publish(String(data=json.dumps(self.model_description())))

    def _publish_active(self) -> None:
        self.pub_active.publish(String(data=self.active.name if self.active else ""))


def _full_name(ns: str, name: str) -> str:
    return f"{ns.rstrip('/')}/{name}"


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv if argv is None else argv)
    if help_requested(args):
        print(HELP, end="")
        return 0
    try:
        with RosSession(args) as stop:
            node: SimulatorNode | None = None
            try:
                try:
                    node = SimulatorNode()
                except ConfigError as exc:
                    print(f"simulator: error: {exc}", file=sys.stderr)
                    return 2
                spin(node, stop, until=node.should_exit, on_stop=node.port.close)
                if node.port.error is not None:
                    raise node.port.error
                return 0
            finally:
                if node is not None:  # only after the executor stopped (ros_runtime)
                    node.port.close()
                    node.destroy_node()  # type: ignore[no-untyped-call]
    except RosArgumentsError as exc:
        print(f"simulator: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
