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

This file holds the node and its tick loop; its collaborators (composition) are beside it:
:mod:`~walker_sim.nodes.controller_sources` (sources, discovery, ``select_controller``, command
checks), :mod:`~walker_sim.nodes.simulator_status` (``status``, ``stats``, /diagnostics,
``model_description``), :mod:`~walker_sim.nodes.state_topics` (the per-tick publishers),
:mod:`~walker_sim.nodes.startup_wait` and :mod:`~walker_sim.nodes.disturbance_inputs`.

Run it as ``simulator --ros-args -p mode:=realtime ...``
(``python -m walker_sim.nodes.simulator_node`` works too).
"""

from __future__ import annotations

import json
import math
import sys
import threading
import time
from collections.abc import Sequence
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock as RosClock
from rclpy.clock_type import ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String
from std_srvs.srv import Trigger

from walker_sim.engine.warm import prime
from walker_sim.hybrid import TickResult, TickSimulator, fall_reason
from walker_sim.model import WalkerModel
from walker_sim.nodes.ack_gate import AckGate, ack_every
from walker_sim.nodes.command_port import CommandPort
from walker_sim.nodes.controller_sources import DISCOVERY_PERIOD, ControllerSources, Source
from walker_sim.nodes.disturbance_inputs import DisturbanceInputs
from walker_sim.nodes.simulator_params import HELP, declare_and_read
from walker_sim.nodes.simulator_status import SimulatorStatus, model_description
from walker_sim.nodes.startup_wait import StartupWait, tick_subscribers
from walker_sim.nodes.state_topics import StateTopics
from walker_sim.pacing import StallWatch, TickSchedule, timer_phase
from walker_sim.parameters import Feet
from walker_sim.ring import Ring
from walker_sim.ros_contract import REJECT_REASONS, SIMULATOR_NODE, latched_qos, saturate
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
            "held_ticks": 0,  # realtime: ticks run on an older command than the answer to their state
            "held_ticks_2": 0,  # of them, on one two or more ticks older
            "overruns": 0,
            "stalls": 0,  # the simulator itself did not run for half a command_timeout (_note_alive)
            "watchdog": 0,
            "saturated_ticks": 0,
            "swaps": 0,
            "swaps_refused": 0,
            "resets": 0,
            "falls": 0,
        }
        self._ack_warned_at = -math.inf
        self.latency = Ring()
        self.lateness = Ring()
        self.t_published = 0.0  # perf_counter when joint_states(k) went out
        self.watchdog_active = False
        self.degraded = False  # lockstep: the active controller timed out; paced zero-torque ticks
        # realtime and degraded lockstep pacing (walker_sim.pacing); at most 0.1 s caught up
        self.schedule = TickSchedule(self.period_s, int(0.1 * self.cfg.rate))
        self._start_wall = 0.0
        self.stall = StallWatch()  # the watchdogs count from its `resumed`
        self.startup = StartupWait(self)
        self._anchor_pending = False
        self.step_log = StepLog(self.model)
        self._reset_step_bookkeeping()

        self.topics = StateTopics(self, self.model, cfg.queue_depth)
        self.pub_js, self.pub_pose, self.pub_clock = self.topics.js, self.topics.pose, self.topics.clock
        self.status = SimulatorStatus(self, cfg.queue_depth)
        # Lockstep never runs more than ack_every ticks ahead of its slowest reliable subscriber.
        self.ack_gate = AckGate(
            (self.pub_js, self.pub_pose, self.pub_clock), every=ack_every(cfg.queue_depth)
        )
        self.pub_model = self.create_publisher(String, "model_description", latched_qos())
        self.pub_active = self.create_publisher(String, "active_controller", latched_qos())
        self.create_service(Trigger, "reset", self._on_reset)
        self.disturbances = DisturbanceInputs(self)  # push, ground_step

        self.port = CommandPort(self)  # effort_command subscriptions: own thread, publisher GIDs
        self.sources = ControllerSources(self)  # select_controller, effort_command checks
        self.active: Source | None = None
        self.swap_tick = 0
        for name in [*cfg.controllers, cfg.controller]:
            if name and name not in self.sources:
                self.sources.add(name)
        if cfg.controller:
            self.active = self.sources[cfg.controller]

        self.add_on_set_parameters_callback(self._on_set_parameters)
        explain_undeclared_parameters(self)
        self._publish_model()
        self.publish_active()
        self._startup_timer = self.create_timer(0.05, self._startup_check)
        self._pacer: Any = None
        self._watchdog_timer: Any = None
        self.exit_requested = False
        self.fall_reason: str | None = None
        self._discovery_timer = self.create_timer(DISCOVERY_PERIOD, self.sources.discover)
        self.status.start_timers(cfg.stats_period)  # stats events and /diagnostics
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
                self.status.restart_stats(p.value)
            if p.name == "duration" and self.finished and (p.value == 0.0 or p.value > self.sim_time()):
                self.finished = False
                self.halted = False
                self._reanchor()
        return SetParametersResult(successful=True)

    # --- ticking ------------------------------------------------------------------------------
    def sim_time(self) -> float:
        return self.k * self.dt

    def lockstep_step(self, src: Source) -> None:
        if self.degraded:
            self.degraded = False
        if not self.ack_gate.ready(self.k):
            # A reliable subscriber is behind: poll (in the command thread) until it has
            # acknowledged every tick sent.
            self.port.poll(self._ack_poll)
            return
        self._tick(src.u)

    @locked
    def _ack_poll(self) -> None:
        waited = self.ack_gate.waiting_for()
        resumed = self.ack_gate.resumed
        if not self.ack_gate.ready(self.k):
            if waited >= 1.0 and time.perf_counter() - self._ack_warned_at >= 2.0:
                self._ack_warned_at = time.perf_counter()
                self.log.warning(
                    f"lockstep waits at tick {self.k} ({waited:.1f} s) for reliable subscribers to "
                    f"acknowledge {', '.join(self.ack_gate.unacknowledged()) or '(all acknowledged now)'}: "
                    f"{', '.join(tick_subscribers(self)) or '(none listed)'}"
                )
            return
        if self.ack_gate.resumed != resumed:
            self.log.warning(
                f"lockstep passes tick {self.k} unacknowledged after {waited:.1f} s (by "
                f"{', '.join(self.ack_gate.unacknowledged()) or 'none now'}); the next acknowledgement "
                f"point, {self.ack_gate.every} ticks on, waits for them (the queues hold both)"
            )
        self.port.poll(None)
        self.t_published = time.perf_counter()  # the controller is not late: the watchdog restarts
        src = self.active
        if src is not None and src.last_tick == self.k and self.started and not self.halted:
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
        if self.disturbances.pushes:
            self.disturbances.apply_due(k * self.period_ns)
        state_before = sim.state
        try:
            res = sim.advance(self.dt, u)
        except ArithmeticError as exc:  # IntegrationError; any other numerical failure alike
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
        sim = self.sim
        self.t_published = self.topics.publish(
            self.k * self.period_ns, sim.state, self.u_applied, sim.x_offset, sim.z_offset
        )

    def _reset_step_bookkeeping(self) -> None:
        self.step_log.restart(self.sim_time(), self.sim.x_offset, self.sim.state)

    def _on_heel_strikes(self, res: TickResult, t0: float, x_before: float) -> None:
        active = self.active.name if self.active else ""
        extra = {"episode": self.episode, "tick": self.k, "controller": active}
        for event in self.step_log.tick(res, t0, self.dt, x_before, self.sim.steps, extra):
            self.topics.heel_strike(event)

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
        self.event("fall", reason=reason, state=list(state), steps=self.sim.steps, episode=self.episode)

    def _finish(self) -> None:
        self.halted = True
        self.finished = True
        wall = time.perf_counter() - self._start_wall
        info = self.status.stats_dict()
        info.update(
            {"event": "finished", "wall_time": wall, "rtf": self.sim_time() / wall if wall > 0 else None}
        )
        self.log.info(
            f"finished: {self.sim_time():.3f} s of sim time in {wall:.3f} s wall "
            f"({info['rtf']:.2f}x real time)"
        )
        self.status.emit(info)
        if not self.cfg.hold_at_end:
            self.exit_requested = True  # main() flushes every publisher, then exits 0

    # --- startup, pacing, watchdog ------------------------------------------------------------
    @locked
    def _startup_check(self) -> None:
        if self.started or not self.startup.poll():
            return
        self._startup_timer.cancel()  # type: ignore[no-untyped-call]
        self.destroy_timer(self._startup_timer)
        self._start()

    def qualify(self, name: str) -> str:
        if name.startswith("/"):
            return name
        ns = self.get_namespace().rstrip("/")
        return f"{ns}/{name}"

    def _start(self) -> None:
        self.started = True
        now = time.perf_counter()
        self._start_wall = self.status.stats_wall = self.stall.alive = now
        self._reanchor()
        cfg = self.cfg
        self.log.info(
            f"started: {cfg.mode} at {cfg.rate:g} Hz, {cfg.params.feet.value} feet R={cfg.params.radius:g}, "
            f"initial state from {cfg.initial_state_source}, active controller {cfg.controller or '(none)'}"
        )
        self.event("started", mode=cfg.mode, rate=cfg.rate)
        self._publish_state()
        if cfg.mode == "realtime":
            # A steady-clock timer (CLOCK_MONOTONIC, like perf_counter); the pacer anchors the tick
            # schedule on the timer's phase at its first call (walker_sim.pacing).
            self._pacer = self.create_timer(
                self.period_s, self._pace, clock=RosClock(clock_type=ClockType.STEADY_TIME)
            )
        else:
            self._watchdog_timer = self.create_timer(0.02, self._lockstep_watchdog)

    def _reanchor(self) -> None:
        """The schedule from now (degraded lockstep); realtime takes the pacer's phase at its next call."""
        self.schedule.anchor(time.perf_counter(), self.k)
        self._anchor_pending = True

    def _pacer_phase(self, now: float) -> float:
        """The nominal time of the pacer's call running at ``now`` (walker_sim.pacing.timer_phase)."""
        until = self._pacer.time_until_next_call() if self._pacer is not None else None
        return timer_phase(now, None if until is None else until * 1e-9, self.period_s)

    @locked
    def _pace(self) -> None:
        """Realtime: run every tick that is due by the wall clock (catching up at most 0.1 s)."""
        now = time.perf_counter()
        self._note_alive(now)
        if not self.started or self.halted:
            return
        if self._anchor_pending:
            self._anchor_pending = False
            self.schedule.anchor(self._pacer_phase(now), self.k)
        due = self.schedule.due(now)
        if self.schedule.overrun(due, self.k):
            self.stats["overruns"] += 1
            self.schedule.anchor(self._pacer_phase(now), self.k)
            due = self.k + 1
        while self.k < due and not self.halted:
            lateness = time.perf_counter() - self.schedule.deadline(self.k)
            self.lateness.add(max(0.0, lateness))
            if lateness > 0.5 * self.period_s:
                self.stats["late_ticks"] += 1
            self._tick(self._realtime_command())

    def _realtime_command(self) -> tuple[float, float]:
        src = self.active
        timeout = self.cfg.command_timeout
        if src is None or self.watchdog_active:  # zero torque until the controller answers again
            return (0.0, 0.0)
        since = max(src.rx_wall, self._start_wall, self.stall.resumed)
        if timeout > 0.0 and time.perf_counter() - since > timeout:
            self._watchdog_fire(src)
            return (0.0, 0.0)
        if src.last_tick < self.k:  # the answer to state k is not in yet: the older one is held
            self.stats["held_ticks"] += 1
            if src.last_tick < self.k - 1:
                self.stats["held_ticks_2"] += 1
        return src.u

    @locked
    def _lockstep_watchdog(self) -> None:
        now = time.perf_counter()
        self._note_alive(now)
        if not self.started or self.halted or self.active is None or self.ack_gate.waiting:
            return
        timeout = self.cfg.command_timeout
        if not self.degraded:
            since = max(self.t_published, self.active.rx_wall, self.stall.resumed)
            if timeout > 0.0 and now - since > timeout:
                self._watchdog_fire(self.active)
                self.degraded = True
                self.schedule.anchor(now, self.k)
            return
        # Degraded: ticks paced by the wall clock (zero torque while the watchdog is active, the
        # latest command once the controller answers again) until it answers the current tick.
        due = self.schedule.due(now, early=0.0)
        while self.k < due and self.degraded and not self.halted:
            self._tick((0.0, 0.0) if self.watchdog_active else self.active.u)

    def _note_alive(self, now: float) -> None:
        """A stall of the simulator itself (walker_sim.pacing.StallWatch) is logged and counted."""
        if gap := self.stall.beat(now, 0.5 * self.cfg.command_timeout if self.started else 0.0):
            self.stats["stalls"] += 1
            self.log.warning(
                f"the simulator did not run for {gap:.3f} s (stopped or starved) at tick {self.k}: "
                "the watchdog counts the controller's silence from now"
            )

    def _watchdog_fire(self, src: Source) -> None:
        self.watchdog_active = True
        self.stats["watchdog"] += 1
        self.log.warning(
            f"watchdog: no command from {src.name} for {self.cfg.command_timeout:g} s: applying zero torque"
        )
        self.event("watchdog", controller=src.name)

    def watchdog_clear(self) -> None:
        self.watchdog_active = False
        name = self.active.name if self.active else ""
        self.log.info(f"watchdog cleared: {name} is answering again")
        self.event("watchdog_cleared", controller=name)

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
        self._reanchor()
        self.log.info(f"reset to the initial state at t={self.sim_time():.4f} s")
        self.event("reset", state=list(self.cfg.initial_state), episode=self.episode)
        if self.started:
            self._publish_state()
        response.success = True
        response.message = f"reset to {list(self.cfg.initial_state)} at tick {self.k}"
        return response

    def event(self, kind: str, **fields: Any) -> None:
        """A ``status`` event stamped with the tick and sim time it happened at."""
        self.status.emit({"event": kind, "tick": self.k, "time": self.sim_time(), **fields})

    def _publish_model(self) -> None:
        self.pub_model.publish(String(data=json.dumps(model_description(self.cfg, self.dt))))

    def publish_active(self) -> None:
        self.pub_active.publish(String(data=self.active.name if self.active else ""))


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
