"""What the simulator says about itself: JSON ``status`` events, ``stats``, /diagnostics and the
latched ``model_description``.

:class:`SimulatorStatus` belongs to one :class:`~walker_sim.nodes.simulator_node.SimulatorNode`
(composition): it owns the ``status`` publisher, the periodic ``stats`` event and the /diagnostics
report (docs/topics.md lists their fields).
"""

from __future__ import annotations

import json
import time
from typing import TYPE_CHECKING, Any

from std_msgs.msg import String

from walker_sim.ring import Ring
from walker_sim.ros_contract import (
    ERROR,
    JOINT_NAMES,
    OK,
    TOPIC_STATUS,
    WARN,
    Diagnostics,
    lean_pub,
    stream_qos,
)
from walker_sim.ros_runtime import locked
from walker_sim.sim_config import SimConfig

if TYPE_CHECKING:
    from walker_sim.nodes.simulator_node import SimulatorNode


class SimulatorStatus:
    """The ``status`` topic, the ``stats`` timer and the /diagnostics report of ``node``."""

    def __init__(self, node: SimulatorNode, depth: int) -> None:
        self.node = node
        self.lock = node.lock  # @locked callbacks share the node's lock
        self._event = String()
        self.pub = lean_pub(node, String, TOPIC_STATUS, stream_qos(depth))
        self.stats_wall = 0.0
        self._stats_ticks = 0
        self._diag_ticks, self._diag_wall, self._diag_rejected = 0, time.perf_counter(), 0
        self._stats_timer: Any = None
        self.diagnostics: Diagnostics | None = None

    def start_timers(self, stats_period: float) -> None:
        """The ``stats`` timer and the /diagnostics publisher (once the node is wired up)."""
        self.restart_stats(stats_period)
        self._diag_ticks, self._diag_wall, self._diag_rejected = 0, time.perf_counter(), 0
        self.diagnostics = Diagnostics(self.node, self.report)

    def restart_stats(self, period: float) -> None:
        if self._stats_timer is not None:
            self.node.destroy_timer(self._stats_timer)
        self._stats_timer = self.node.create_timer(period, self.publish_stats)

    def emit(self, event: dict[str, Any]) -> None:
        self._event.data = json.dumps(event)
        self.pub.publish(self._event)

    def stats_dict(self) -> dict[str, Any]:
        def ms(ring: Ring) -> dict[str, float] | None:
            p = ring.percentiles((0.5, 0.99, 1.0))
            return None if p is None else {"p50": p[0] * 1e3, "p99": p[1] * 1e3, "max": p[2] * 1e3}

        node = self.node
        sim = node.sim
        s = sim.state
        return {
            "event": "stats",
            "mode": node.cfg.mode,
            "tick": node.k,
            "time": node.sim_time(),
            "started": node.started,
            "halted": node.halted,
            "active_controller": node.active.name if node.active else "",
            "steps": sim.steps,
            "com_x": sim.x_offset + node.model.com_position(s.theta1, s.theta2)[0],
            "rejected": dict(node.counters),
            "lateness_ms": ms(node.lateness),
            "command_latency_ms": ms(node.latency),
            # lockstep flow control (walker_sim.nodes.ack_gate): time spent at acknowledgement points
            "ack_blocked_s": node.ack_gate.blocked,
            "ack_wait_total_s": node.ack_gate.waited,
            "ack_waiting_s": node.ack_gate.waiting_for(),  # > 0: held at an acknowledgement point now
            "ack_resumed": node.ack_gate.resumed,  # points passed unacknowledged (ack_gate.RESUME_AFTER)
            **node.stats,
        }

    @locked
    def publish_stats(self) -> None:
        now = time.perf_counter()
        info = self.stats_dict()
        span = now - self.stats_wall
        ticks = self.node.stats["ticks"]
        info["ticks_per_s"] = (ticks - self._stats_ticks) / span if span > 0 else None
        self.stats_wall, self._stats_ticks = now, ticks
        self.emit(info)

    @locked
    def report(self) -> tuple[bytes, str, dict[str, Any]]:
        """/diagnostics: ERROR on a fall, WARN on a watchdog, stale commands, rejections or a wait."""
        node = self.node
        cfg = node.cfg
        now = time.perf_counter()
        span = now - self._diag_wall
        ticks = node.stats["ticks"]
        rate = (ticks - self._diag_ticks) / span if span > 0 else 0.0
        rejected = sum(node.counters.values())
        fresh_rejects = rejected - self._diag_rejected
        self._diag_ticks, self._diag_wall, self._diag_rejected = ticks, now, rejected
        lateness = node.lateness.percentiles((0.99,))
        active = node.active.name if node.active else ""
        values: dict[str, Any] = {
            "mode": cfg.mode,
            "tick": node.k,
            "sim_time_s": node.sim_time(),
            "tick_rate_hz": rate,
            "real_time_factor": rate / cfg.rate,
            "active_controller": active or "(none)",
            "controllers_known": len(node.sources),
            "steps": node.sim.steps,
            "rejected": rejected,
            "rejected_by_reason": {k: v for k, v in node.counters.items() if v},
            "watchdog_events": node.stats["watchdog"],
            "watchdog_active": node.watchdog_active,
            "lateness_p99_ms": None if lateness is None else lateness[0] * 1e3,
            "late_ticks": node.stats["late_ticks"],
            "ack_waits": node.ack_gate.waits,
            "ack_wait_total_s": node.ack_gate.waited,
            "falls": node.stats["falls"],
        }
        waited = node.ack_gate.waiting_for()
        silent = now - node.t_published
        t = node.sim_time()
        if node.fall_reason is not None:
            return ERROR, f"fell at t={t:.3f} s: {node.fall_reason} (call reset)", values
        if node.finished:
            return OK, f"finished at t={t:.3f} s", values
        if not node.started:
            return WARN, f"waiting to start for: {', '.join(node.startup.missing) or '(nothing)'}", values
        if node.watchdog_active:
            return WARN, f"watchdog: no command from {active}: applying zero torque", values
        if waited >= 1.0:
            return WARN, f"lockstep waits {waited:.1f} s for a reliable subscriber to acknowledge", values
        if cfg.mode == "lockstep" and node.active is not None and silent >= 1.0:
            return WARN, f"no command from {active} for tick {node.k} for {silent:.1f} s", values
        if fresh_rejects:
            return WARN, f"{fresh_rejects} commands rejected in the last second", values
        return OK, f"{cfg.mode} at {rate:.0f} ticks/s ({rate / cfg.rate:.2f}x real time)", values


def model_description(cfg: SimConfig, dt: float) -> dict[str, Any]:
    """The latched ``model_description`` (JSON): the model, the tick and the initial state."""
    return {
        **cfg.params.to_dict(),
        "rate": cfg.rate,
        "dt": dt,
        "mode": cfg.mode,
        "torque_limit": cfg.torque_limit,
        "initial_state": list(cfg.initial_state),
        "initial_state_source": cfg.initial_state_source,
        "joint_names": list(JOINT_NAMES),
        "terrain": cfg.terrain.describe() if cfg.terrain is not None else {"kind": "level"},
        "max_push": cfg.max_push,
    }
