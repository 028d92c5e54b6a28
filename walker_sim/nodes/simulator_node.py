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
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock as RosClock
from rclpy.clock_type import ClockType
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterUninitializedException,
)
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String
from std_srvs.srv import Trigger

from walker_sim.disturbances import check_step_height, validate_push
from walker_sim.errors import ParameterError, StateError
from walker_sim.hybrid import SimulationLimits, TickResult, TickSimulator, fall_reason
from walker_sim.model import WalkerModel
from walker_sim.parameters import SPECS, Feet, WalkerParameters
from walker_sim.ring import Ring
from walker_sim.ros_contract import (
    JOINT_NAMES,
    QUEUE_DEPTH,
    REJECT_REASONS,
    SIMULATOR_NODE,
    controller_name_error,
    latched_qos,
    lean_pub,
    lean_sub,
    saturate,
    shorten,
    stream_qos,
    validate_command,
)
from walker_sim.ros_runtime import (
    RosArgumentsError,
    RosSession,
    help_requested,
    lean_node,
    locked,
    spin_split,
)
from walker_sim.sim_config import (
    DYNAMIC_PARAMS,
    MODEL_PARAMS,
    MODES,
    ConfigError,
    SimConfig,
    check_dynamic,
    check_range,
    read_terrain,
    type_error_text,
)
from walker_sim.state import WalkerState
from walker_sim.step_log import StepLog

NODE_NAME = SIMULATOR_NODE
# With wait_for_nodes, tick 0 waits until the per-tick topics' subscriber sets stood still this long [s]:
# longer than the recorder's discovery period (0.5 s), so a topic it picks up a round later is in.
STARTUP_SETTLE = 0.75


def default_initial_state(
    params: WalkerParameters, law: str, phi: float, mu: float, limit: float
) -> WalkerState:
    """The post-impact state of the gait's limit cycle (raises ConfigError when there is none)."""
    from walker_analysis.limit_cycle import find_limit_cycle
    from walker_control.errors import ControlError
    from walker_control.laws import make_law

    model = WalkerModel(params)
    try:
        control = make_law(law, model, phi=phi, mu=mu, torque_limit=limit)
    except ControlError as exc:
        raise ConfigError(f"initial_gait: {exc}") from None
    cycle = find_limit_cycle(model, control.torque_flagged)
    if not cycle.converged or cycle.fixed_point is None:
        raise ConfigError(
            f"initial_gait: no limit cycle of {law} (phi={phi:g}, mu={mu:g}) on {params.feet.value} feet "
            f"({cycle.reason}); set initial_state explicitly"
        )
    return cycle.fixed_point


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


class SimulatorNode(Node):
    """The tick loop. Construct, then spin; raises ConfigError for invalid startup parameters."""

    def __init__(self, node_name: str = NODE_NAME, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.log = self.get_logger()  # type: ignore[no-untyped-call]
        self.lock = threading.RLock()
        self.cfg = self._declare_and_read()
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
        # Per-tick traffic lives on the lean twin node (spun in the main thread, see spin_split);
        # parameters, services, latched topics and slow timers on this node (background thread).
        self.io = lean_node(self)
        io = self.io
        self.pub_js = lean_pub(io, JointState, "joint_states", stream_qos(depth))
        self.pub_pose = lean_pub(io, PoseStamped, "com_pose", stream_qos(depth))
        self.pub_clock = lean_pub(io, Clock, "/clock", stream_qos(depth))
        self.pub_heel = lean_pub(io, String, "heel_strike", stream_qos(100))
        self.pub_status = lean_pub(io, String, "status", stream_qos(100))
        self.pub_model = self.create_publisher(String, "model_description", latched_qos())
        self.pub_active = self.create_publisher(String, "active_controller", latched_qos())
        self.create_subscription(String, "select_controller", self._on_select, stream_qos(10))
        self.create_service(Trigger, "reset", self._on_reset)
        self.create_subscription(Vector3Stamped, "push", self._on_push, stream_qos(10))
        self.create_subscription(Float64, "ground_step", self._on_ground_step, stream_qos(10))

        self.sources: dict[str, _Source] = {}
        self.active: _Source | None = None
        self._swap_tick = 0
        for name in [*cfg.controllers, cfg.controller]:
            if name and name not in self.sources:
                self._add_source(name)
        if cfg.controller:
            self.active = self.sources[cfg.controller]

        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._publish_model()
        self._publish_active()
        self._startup_timer = self.create_timer(0.05, self._startup_check)
        self._pacer: Any = None
        self._watchdog_timer: Any = None
        self._stats_timer = self.create_timer(cfg.stats_period, self._publish_stats)

    # --- parameters --------------------------------------------------------------------------
    def _declare_and_read(self) -> SimConfig:
        def desc(text: str) -> ParameterDescriptor:
            return ParameterDescriptor(description=text)

        typed: list[tuple[str, Any, str]] = [
            ("feet", "semicircular", "flat | semicircular | virtual_flat"),
        ]
        typed += [
            (n, float(SPECS[n].default), f"{SPECS[n].description} [{SPECS[n].unit}]")
            for n in MODEL_PARAMS[1:]
        ]
        typed += [
            ("rate", 500.0, "tick rate [Hz]"),
            ("mode", "lockstep", "lockstep | realtime"),
            ("controller", "", "node name of the initially active controller ('' = none)"),
            ("command_timeout", 0.5, "watchdog: zero torque after this long without a command [s, wall]"),
            ("torque_limit", 20.0, "saturation of every applied torque [N m]"),
            ("stale_ticks", 2, "realtime: oldest accepted command stamp, in ticks behind the current one"),
            ("fall_height", SimulationLimits.fall_height, "fall when the hip drops below fall_height * l"),
            ("max_leg_angle", SimulationLimits.max_leg_angle, "fall when |theta1| exceeds this [rad]"),
            ("max_step_time", 3.0, "fall when no heel strike for this long [s, sim]"),
            ("duration", 0.0, "stop ticking at this sim time and report 'finished' (0 = never) [s]"),
            ("startup_timeout", 30.0, "start anyway after waiting this long for wait_for_nodes [s]"),
            ("queue_depth", QUEUE_DEPTH, "history depth of the reliable state topics"),
            ("stats_period", 1.0, "period of the 'stats' status event [s, wall]"),
            ("initial_gait.law", "uvpdw", "gait whose limit cycle is the default initial_state"),
            ("initial_gait.phi", 0.01, "virtual slope of initial_gait.law [rad]"),
            ("initial_gait.mu", 2.5, "torque ratio of initial_gait.law (ctr)"),
            ("max_push", 50.0, "largest accepted push impulse |P| on the push topic [N s]"),
            ("terrain_sigma", 0.0, "random ground steps ~ N(0, sigma^2) at the heel strikes [m] (0 = none)"),
            ("terrain_seed", 0, "seed of the random terrain"),
            ("terrain_steps", 10000, "number of random ground steps (heel strikes 0..N-1)"),
        ]
        for name, default, text in typed:
            try:
                self.declare_parameter(name, default, desc(text))
            except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
                raise ConfigError(type_error_text(name, default, exc)) from None
        for name, ptype, text in (
            (
                "initial_state",
                Parameter.Type.DOUBLE_ARRAY,
                "[theta1, theta2, dtheta1, dtheta2] (default: limit cycle)",
            ),
            ("controllers", Parameter.Type.STRING_ARRAY, "node names of swappable controllers"),
            ("wait_for_nodes", Parameter.Type.STRING_ARRAY, "nodes to discover before the first tick"),
            ("terrain", Parameter.Type.DOUBLE_ARRAY, "ground step h at heel strike i [m] (h > 0 down)"),
        ):
            try:
                self.declare_parameter(name, ptype, desc(text))
            except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
                raise ConfigError(type_error_text(name, [], exc)) from None

        def get(name: str) -> Any:
            return self.get_parameter(name).value

        def get_list(name: str) -> list[Any]:
            try:
                return list(self.get_parameter(name).value)
            except ParameterUninitializedException:
                return []

        try:
            feet = Feet.parse(str(get("feet")))
            params = WalkerParameters(feet=feet, **{n: get(n) for n in MODEL_PARAMS[1:]})
        except ParameterError as exc:
            raise ConfigError(str(exc)) from None
        rate = get("rate")
        check_range("rate", rate, 0.0, 10_000.0, "Hz", low_open=True)
        mode = get("mode")
        if mode not in MODES:
            raise ConfigError(f"mode={mode!r} is invalid: expected one of {', '.join(MODES)}")
        for name in DYNAMIC_PARAMS:
            check_dynamic(name, get(name))
        check_range("startup_timeout", get("startup_timeout"), 0.0, 3600.0, "s")
        depth = get("queue_depth")
        if not 1 <= depth <= 100_000:
            raise ConfigError(f"queue_depth={depth!r} is invalid: expected an integer in [1, 100000]")
        gait = {"law": get("initial_gait.law"), "phi": get("initial_gait.phi"), "mu": get("initial_gait.mu")}
        raw_state = get_list("initial_state")
        if raw_state:
            try:
                initial = WalkerState.from_sequence(raw_state, "initial_state")
            except StateError as exc:
                raise ConfigError(str(exc)) from None
            source = "parameter"
        else:
            initial = default_initial_state(params, gait["law"], gait["phi"], gait["mu"], get("torque_limit"))
            source = f"limit cycle of {gait['law']} (phi={gait['phi']:g}, mu={gait['mu']:g})"
        names = [str(get("controller")).strip(), *(str(s).strip() for s in get_list("controllers"))]
        for n in names:
            why = controller_name_error(n, self.get_namespace()) if n else None
            if why is not None:
                raise ConfigError(
                    f"controller name {shorten(n)!r} is invalid ({why}): expected a ROS node name "
                    "(ASCII letters, digits and '_', not starting with a digit)"
                )
        terrain = read_terrain(
            get_list("terrain"), get("terrain_sigma"), get("terrain_seed"), get("terrain_steps"), params.l
        )
        return SimConfig(
            params=params,
            rate=rate,
            mode=mode,
            initial_state=initial,
            initial_state_source=source,
            controller=names[0],
            controllers=[n for n in names[1:] if n],
            command_timeout=get("command_timeout"),
            torque_limit=get("torque_limit"),
            stale_ticks=get("stale_ticks"),
            fall_height=get("fall_height"),
            max_leg_angle=get("max_leg_angle"),
            max_step_time=get("max_step_time"),
            duration=get("duration"),
            wait_for_nodes=[str(s).strip() for s in get_list("wait_for_nodes") if str(s).strip()],
            startup_timeout=get("startup_timeout"),
            queue_depth=depth,
            stats_period=get("stats_period"),
            gait=gait,
            max_push=get("max_push"),
            terrain=terrain,
        )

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
        topic = f"{name}/effort_command"
        src = _Source(name=name, topic=topic)

        def on_command(msg: JointState) -> None:
            self._on_command(src, msg)

        src.sub = lean_sub(self.io, JointState, topic, on_command, stream_qos(self.cfg.queue_depth))
        self.sources[name] = src
        return src

    @locked
    def _on_select(self, msg: String) -> None:
        name = msg.data.strip()
        if self.active is not None and name == self.active.name:
            return
        src = self.sources.get(name)
        if src is None:
            why = controller_name_error(name, self.get_namespace())
            if why is not None:
                self._refuse(name, f"invalid controller name: {why}")
                return
            if self.count_publishers(self.resolve_topic_name(f"{name}/effort_command")) == 0:
                self._refuse(name, "unknown controller: no node publishes its effort_command")
                return
            self._add_source(name)
            self._refuse(name, "silent controller: just discovered, no command received yet (retry)")
            return
        silent_for = time.perf_counter() - src.rx_wall
        # Silent = no command for the watchdog's timeout (wall time). A standby controller may lag
        # the lockstep sim by many ticks (it is not waited for); that is not silence.
        limit = max(self.cfg.command_timeout if self.cfg.command_timeout > 0.0 else 1.0, 0.25)
        if silent_for > limit or src.last_tick < 0:
            self._refuse(name, f"silent controller: no command for {min(silent_for, 1e9):.3g} s")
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

    def _refuse(self, name: str, why: str) -> None:
        self.stats["swaps_refused"] += 1
        self.log.warning(f"select_controller {shorten(name)!r} refused: {why}")
        self._emit(
            {
                "event": "swap_refused",
                "controller": shorten(name),
                "reason": why,
                "active": self.active.name if self.active else "",
                "tick": self.k,
            }
        )

    # --- commands ---------------------------------------------------------------------------
    @locked
    def _on_command(self, src: _Source, msg: JointState) -> None:
        out = validate_command(msg.name, msg.effort, self.has_ankle)
        if type(out) is str:
            self._reject(out, src)
            return
        st = msg.header.stamp
        ns = st.sec * 1_000_000_000 + st.nanosec
        tick, rem = divmod(ns, self.period_ns)
        if rem:
            self._reject("bad_stamp", src)
            return
        k = self.k
        if tick > k:
            self._reject("future", src)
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
            self._reject("stale", src)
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

    def _reject(self, reason: str, src: _Source) -> None:
        self.counters[reason] += 1
        now = time.perf_counter()
        if now - self._warned_at.get(reason, -math.inf) >= 1.0:
            self._warned_at[reason] = now
            self.log.warning(f"rejected command from {src.name}: {reason} ({self.counters[reason]} so far)")
            self._emit(
                {"event": "rejected", "reason": reason, "controller": src.name, "counts": self.counters}
            )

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
        self._tick(src.u)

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

    # --- startup, pacing, watchdog ------------------------------------------------------------
    @locked
    def _startup_check(self) -> None:
        if self.started:
            return
        missing = self._missing_peers()
        waited = time.perf_counter() - self._startup_wall
        if missing and waited < self.cfg.startup_timeout:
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
            elif self.active.sub.get_publisher_count() == 0:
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
            self._pacer = self.io.create_timer(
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
        if not self.started or self.halted or self.active is None:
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


HELP = f"""usage: simulator [-h] [--ros-args -p NAME:=VALUE ... --params-file FILE -r __ns:=/walker]

The compass_walker simulator node (see docs/topics.md for topics and QoS).

parameters (all declared and typed):
  model     : feet (flat|semicircular|virtual_flat), {", ".join(MODEL_PARAMS[1:])}
  ticking   : rate [Hz]=500.0, mode (lockstep|realtime)=lockstep, duration [s sim]=0.0 (no limit)
  initial   : initial_state [theta1, theta2, dtheta1, dtheta2] (default: limit cycle of
              initial_gait.law=uvpdw with initial_gait.phi=0.01, initial_gait.mu=2.5)
  control   : controller (active node name), controllers (swappable names), torque_limit=20.0,
              command_timeout [s]=0.5, stale_ticks=2
  falls     : fall_height [l]=0.5, max_leg_angle [rad]=1.2, max_step_time [s]=3.0
  startup   : wait_for_nodes (names), startup_timeout [s]=30.0, queue_depth=1000, stats_period [s]=1.0
  disturb   : max_push [N s]=50.0 (push topic), terrain [m per heel strike] or terrain_sigma [m]=0.0,
              terrain_seed=0, terrain_steps=10000 (ground_step topic: the next heel strike)
runtime-settable: {", ".join(DYNAMIC_PARAMS)}
exit codes: 0 stopped normally, 2 invalid parameters or arguments
"""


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
                spin_split(node, node.io, stop)
                return 0
            finally:
                if node is not None:  # only after both executors stopped (ros_runtime)
                    node.io.destroy_node()  # type: ignore[no-untyped-call]
                    node.destroy_node()  # type: ignore[no-untyped-call]
    except RosArgumentsError as exc:
        print(f"simulator: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
