"""The simulator's start-up wait: tick 0 waits for ``wait_for_nodes``, the active controller and the
DDS matching of every per-tick topic (up to ``startup_timeout``), and says every 2 s what it waits for.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from walker_sim.ros_contract import TOPIC_CLOCK, TOPIC_COM_POSE, TOPIC_JOINT_STATES

if TYPE_CHECKING:
    from rclpy.node import Node

    from walker_sim.nodes.simulator_node import SimulatorNode

# With wait_for_nodes, tick 0 waits until the per-tick topics' subscriber sets stood still this long [s]:
# longer than the recorder's discovery period (0.5 s), so a topic it picks up a round later is in.
STARTUP_SETTLE = 0.75
STARTUP_REPORT_PERIOD = 2.0  # s: how often the start-up wait says what it waits for


class StartupWait:
    """Who ``node`` still waits for before tick 0 (``missing``, also shown on /diagnostics)."""

    def __init__(self, node: SimulatorNode) -> None:
        self.node = node
        self.missing: list[str] = []
        self._wall = time.perf_counter()
        self._graph: list[tuple[str, tuple[str, ...]]] = []
        self._graph_since = self._wall
        self._reported = self._wall

    def poll(self) -> bool:
        """Look again; True when tick 0 may run (everyone is there, or startup_timeout passed)."""
        node = self.node
        missing = self.missing = self._missing_peers()
        now = time.perf_counter()
        waited = now - self._wall
        if missing and waited < node.cfg.startup_timeout:
            if now - self._reported >= STARTUP_REPORT_PERIOD:
                self._reported = now
                node.log.info(f"waiting {waited:.0f} s for: {', '.join(missing)}")
            return False
        if missing:
            node.log.warning(f"starting without {', '.join(missing)} after {waited:.1f} s")
        return True

    def _missing_peers(self) -> list[str]:
        """Nodes of wait_for_nodes (and the active controller) not yet connected."""
        node = self.node
        subs = {
            full_name(i.node_namespace, i.node_name)
            for topic in ("joint_states", "heel_strike", "status")
            for i in node.get_subscriptions_info_by_topic(node.resolve_topic_name(topic))
        }
        missing = []
        for name in node.cfg.wait_for_nodes:
            if node.qualify(name) not in subs:
                missing.append(name)
        if node.active is not None:
            if node.qualify(node.active.name) not in subs:
                missing.append(node.active.name)
            elif node.port.publisher_count(node.active.sub) == 0:
                missing.append(f"{node.active.name} (effort_command)")
        # DDS-level matching must have caught up with the graph for reliable delivery, on every
        # per-tick topic: a recorder that matched joint_states but not yet com_pose would miss ticks.
        graph = []
        # status and heel_strike too: they are volatile, and a bringup whose reader is in the graph
        # but not matched yet lost the 'started' event (and, once, every event of a composed run,
        # which starts sooner: walker_control.nodes.container).
        for topic, pub in (
            ("joint_states", node.pub_js),
            ("com_pose", node.pub_pose),
            ("/clock", node.pub_clock),
            ("status", node.status.pub),
            ("heel_strike", node.topics.heel),
        ):
            infos = node.get_subscriptions_info_by_topic(node.resolve_topic_name(topic))
            graph.append((topic, tuple(sorted(full_name(i.node_namespace, i.node_name) for i in infos))))
            if pub.get_subscription_count() < len(infos):
                missing.append(f"({topic} matching)")
        # Every known controller's commands too: the recorder subscribes to a controller's topic
        # only once its own graph poll found it (the first 250 commands of a loaded run were lost;
        # a standby's first 2 in a composed run, which starts sooner).
        for src in node.sources.all():
            infos = node.get_subscriptions_info_by_topic(src.topic)
            names = tuple(sorted(full_name(i.node_namespace, i.node_name) for i in infos))
            graph.append((src.topic, names))
            # The commands are volatile: a recorder that subscribes after tick 0 never gets the
            # first ones (once all 1,500 of a run beside two CPU hogs). Wait for it on every
            # controller that publishes (a listed standby that never starts is not waited for).
            if node.port.publisher_count(src.sub):
                for name in node.cfg.wait_for_recorders:
                    if node.qualify(name) not in names:
                        missing.append(f"{name} ({src.name} effort_command)")
        # Subscribers that discover topics by polling the graph (the recorder) pick them up one
        # discovery round after another: start only once the subscriber sets stood still a while.
        now = time.perf_counter()
        if graph != self._graph:
            self._graph, self._graph_since = graph, now
        waits = node.cfg.wait_for_nodes or node.cfg.wait_for_recorders
        if waits and now - self._graph_since < STARTUP_SETTLE:
            missing.append("(subscriptions settling)")
        return missing


def tick_subscribers(node: Node) -> list[str]:
    """The nodes subscribed to a per-tick topic (joint_states, com_pose, /clock), sorted."""
    return sorted(
        {
            full_name(i.node_namespace, i.node_name)
            for topic in (TOPIC_JOINT_STATES, TOPIC_COM_POSE, TOPIC_CLOCK)
            for i in node.get_subscriptions_info_by_topic(node.resolve_topic_name(topic))
        }
    )


def full_name(ns: str, name: str) -> str:
    return f"{ns.rstrip('/')}/{name}"
