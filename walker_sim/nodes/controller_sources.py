"""The simulator's controllers: effort_command sources, graph discovery, swaps and command checks.

:class:`ControllerSources` belongs to one :class:`~walker_sim.nodes.simulator_node.SimulatorNode`
(composition, not a mixin): it subscribes ``<name>/effort_command`` of every known controller
(named in ``controllers``/``controller`` or discovered in the graph), serves ``select_controller``,
and validates every command (publisher GID gate, names and efforts, stamp grid, stale, flood,
future) before it reaches the tick loop. Refusals and rejections are counted and warned about at
most once a second per kind.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from sensor_msgs.msg import JointState
from std_msgs.msg import String

from walker_sim.command_gate import PublisherGate, ReportLimiter
from walker_sim.ros_contract import (
    COMMAND_SUFFIX,
    JOINT_STATE_TYPE,
    controller_name_error,
    format_stamp,
    input_qos,
    parse_command,
    shorten,
    stream_qos,
    validate_command,
)
from walker_sim.ros_gid_subscription import publisher_endpoints
from walker_sim.ros_runtime import locked

if TYPE_CHECKING:
    from walker_sim.nodes.simulator_node import SimulatorNode

DISCOVERY_PERIOD = 0.5  # s: graph scan for controllers publishing <name>/effort_command
GRAPH_REFRESH = 0.05  # s: shortest interval between two graph look-ups of a source's publishers
MAX_SOURCES = 64  # controllers tracked at most (each costs a subscription)


@dataclass
class Source:
    """A controller whose effort_command the simulator listens to."""

    name: str
    topic: str
    last_tick: int = -1  # stamp (as a tick index) of its last accepted command
    u: tuple[float, float] = (0.0, 0.0)
    rx_wall: float = -math.inf  # perf_counter of its last accepted command
    sub: Any = None
    node: str = ""  # fully qualified name of the controller node whose commands are applied
    gate: Any = None  # command_gate.PublisherGate: which publishers (GIDs) are the controller's


class ControllerSources:
    """The controllers ``node`` listens to; the active one is ``node.active``."""

    def __init__(self, node: SimulatorNode) -> None:
        self.node = node
        self.lock = node.lock  # @locked callbacks share the node's lock
        self.by_name: dict[str, Source] = {}
        self._warned_at: dict[str, float] = {}
        self._refusals = ReportLimiter(1.0)  # swap refusals: warned at most once a second per kind
        node.create_subscription(String, "select_controller", self.on_select, stream_qos(10))

    def __len__(self) -> int:
        return len(self.by_name)

    def __contains__(self, name: object) -> bool:
        return name in self.by_name

    def __getitem__(self, name: str) -> Source:
        return self.by_name[name]

    def all(self) -> list[Source]:
        return list(self.by_name.values())

    def add(self, name: str) -> Source:
        node = self.node
        topic = f"{name}/{COMMAND_SUFFIX}"
        src = Source(name=name, topic=topic, node=node.qualify(name))
        resolved = node.resolve_topic_name(topic)
        src.gate = PublisherGate(src.node, lambda: publisher_endpoints(node, resolved), GRAPH_REFRESH)

        def on_command(data: bytes, gid: bytes) -> None:
            self.on_command(src, data, gid)

        # keep-all (input_qos): anyone may publish here, and a stranger's burst larger than a
        # keep-last depth pushed the controller's command out before the port took it
        src.sub = node.port.add(topic, JointState, input_qos(), on_command)
        self.by_name[name] = src
        return src

    def _is_own(self, src: Source, gid: bytes) -> bool:
        """Does ``gid`` belong to a publisher of the controller node itself (not a stranger)?

        A new or restarted publisher of the controller: the graph may know it already. The gate
        looks it up at most every GRAPH_REFRESH s and remembers strangers' GIDs, so a stranger's
        flood does not cost a graph query each (walker_sim.command_gate).
        """
        return bool(src.gate.accept(gid, time.perf_counter()))

    def discover(self) -> None:
        """Track every node that publishes ``<name>/effort_command`` in this namespace, so one
        select_controller message swaps to any live standby (no need to name it in advance)."""
        node = self.node
        ns = node.get_namespace().rstrip("/") + "/"
        for topic, types in node.get_topic_names_and_types():
            if len(self.by_name) >= MAX_SOURCES:
                return
            if not topic.startswith(ns) or not topic.endswith(f"/{COMMAND_SUFFIX}"):
                continue
            name = topic[len(ns) : -len(COMMAND_SUFFIX) - 1]
            if not name or "/" in name or name in self.by_name or JOINT_STATE_TYPE not in types:
                continue
            if controller_name_error(name, node.get_namespace()) is None:
                self.add(name)
                node.log.info(f"discovered controller {name} (publishes {topic})")

    @locked
    def on_select(self, msg: String) -> None:
        node = self.node
        name = msg.data.strip()
        if node.active is not None and name == node.active.name:
            return
        src = self.by_name.get(name)
        if src is None:
            why = controller_name_error(name, node.get_namespace())
            if why is not None:
                self._refuse(name, "invalid_name", f"invalid controller name: {why}")
                return
            if node.count_publishers(node.resolve_topic_name(f"{name}/effort_command")) == 0:
                self._refuse(
                    name, "unknown_controller", "unknown controller: no node publishes its effort_command"
                )
                return
            if len(self.by_name) >= MAX_SOURCES:
                self._refuse(name, "too_many_controllers", f"already listening to {MAX_SOURCES} controllers")
                return
            self.add(name)
            self._refuse(
                name,
                "silent_controller",
                "silent controller: just discovered, no command received yet (retry)",
            )
            return
        silent_for = time.perf_counter() - src.rx_wall
        # Silent = no command for the watchdog's timeout (wall time). A standby controller may lag
        # the lockstep sim by many ticks (it is not waited for); that is not silence.
        limit = max(node.cfg.command_timeout if node.cfg.command_timeout > 0.0 else 1.0, 0.25)
        if silent_for > limit or src.last_tick < 0:
            self._refuse(
                name, "silent_controller", f"silent controller: no command for {min(silent_for, 1e9):.3g} s"
            )
            return
        old = node.active.name if node.active else ""
        node.active = src
        node.swap_tick = node.k
        node.stats["swaps"] += 1
        node.publish_active()
        node.log.info(f"controller swap {old or '(none)'} -> {name} at t={node.sim_time():.4f} s")
        node.event("controller_swap", **{"from": old, "to": name})
        if node.started and not node.halted and node.cfg.mode == "lockstep" and src.last_tick == node.k:
            node.lockstep_step(src)

    def _refuse(self, name: str, kind: str, why: str) -> None:
        """Count a refused swap; warn and emit swap_refused at most once a second per kind."""
        node = self.node
        node.stats["swaps_refused"] += 1
        n = self._refusals.count(kind, time.perf_counter())
        if n is None:
            return
        node.log.warning(f"select_controller {shorten(name)!r} refused: {why} ({n} {kind} so far)")
        node.status.emit(
            {
                "event": "swap_refused",
                "controller": shorten(name),
                "reason": why,
                "kind": kind,
                "counts": dict(self._refusals.counts),
                "active": node.active.name if node.active else "",
                "tick": node.k,
            }
        )

    # --- commands ---------------------------------------------------------------------------
    @locked
    def on_command(self, src: Source, data: bytes, gid: bytes) -> None:
        node = self.node
        if not self._is_own(src, gid):
            sender = src.gate.owner_of(gid) or "a node the graph does not know (yet)"
            self._reject(
                "foreign_publisher", src, f"published by {shorten(sender)} ({gid.hex()}), not {src.node}"
            )
            return
        parsed = parse_command(data)
        if parsed is None:
            self._reject("malformed", src, f"{len(data)} bytes that are no sensor_msgs/JointState")
            return
        ns, names, efforts = parsed
        out = validate_command(names, efforts, node.has_ankle)
        if type(out) is str:
            self._reject(out, src)
            return
        period_ns = node.period_ns
        tick, rem = divmod(ns, period_ns)
        if rem:
            self._reject("bad_stamp", src, _stamp_detail(ns, tick * period_ns))
            return
        k = node.k
        if tick > k:
            self._reject("future", src, _stamp_detail(ns, k * period_ns))
            return
        if tick == src.last_tick:
            self._reject("flood", src)
            return
        active = src is node.active
        if active and tick < node.swap_tick:
            return  # a just-selected controller's answer to a tick before the swap: not its turn yet
        if tick < src.last_tick or (
            active
            and tick < k
            and ((node.cfg.mode == "lockstep" and not node.degraded) or tick < k - self._stale_window())
        ):
            # Only the active controller's late answers are stale: a standby controller answering
            # the previous tick is just alive (it keeps itself selectable).
            self._reject("stale", src, _stamp_detail(ns, k * period_ns))
            return
        now = time.perf_counter()
        src.last_tick = tick
        src.u = out  # type: ignore[assignment]
        src.rx_wall = now
        if active:
            if tick == k:
                node.latency.add(now - node.t_published)
            if node.watchdog_active:
                node.watchdog_clear()
            if node.cfg.mode == "lockstep" and tick == k and node.started and not node.halted:
                node.lockstep_step(src)

    def _stale_window(self) -> int:
        """Oldest accepted stamp, in ticks behind: stale_ticks in realtime; while a lockstep run is
        degraded (watchdog) the paced ticks run ahead of a recovering controller, allow 0.1 s."""
        cfg = self.node.cfg
        if self.node.degraded:
            return max(cfg.stale_ticks, int(0.1 * cfg.rate))
        return cfg.stale_ticks

    def _reject(self, reason: str, src: Source, detail: str = "") -> None:
        counters = self.node.counters
        counters[reason] += 1
        now = time.perf_counter()
        if now - self._warned_at.get(reason, -math.inf) >= 1.0:
            self._warned_at[reason] = now
            why = f"{reason}: {detail}" if detail else reason
            self.node.log.warning(f"rejected command from {src.name}: {why} ({counters[reason]} so far)")
            event = {"event": "rejected", "reason": reason, "controller": src.name, "counts": counters}
            if detail:
                event["detail"] = detail
            self.node.status.emit(event)


def _stamp_detail(received_ns: int, expected_ns: int) -> str:
    return f"stamp {format_stamp(received_ns)} received, {format_stamp(expected_ns)} expected"
