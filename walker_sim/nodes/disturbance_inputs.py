"""The simulator's disturbance topics (issue 11): ``push`` (an impulse at the hip, applied at the
first tick at or after its stamp) and ``ground_step`` (the ground beyond the next heel strike).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from geometry_msgs.msg import Vector3Stamped
from std_msgs.msg import Float64

from walker_sim.disturbances import check_step_height, validate_push
from walker_sim.ros_contract import stream_qos
from walker_sim.ros_runtime import locked

if TYPE_CHECKING:
    from walker_sim.nodes.simulator_node import SimulatorNode


class DisturbanceInputs:
    """The ``push`` and ``ground_step`` subscriptions of ``node``; ``pushes`` is the queue (sorted
    by stamp) of accepted pushes (stamp ns, P_x, P_z) that the tick loop applies."""

    def __init__(self, node: SimulatorNode) -> None:
        self.node = node
        self.lock = node.lock  # @locked callbacks share the node's lock
        self.pushes: list[tuple[int, float, float]] = []
        node.create_subscription(Vector3Stamped, "push", self.on_push, stream_qos(10))
        node.create_subscription(Float64, "ground_step", self.on_ground_step, stream_qos(10))

    @locked
    def on_push(self, msg: Vector3Stamped) -> None:
        """Validate, then queue for the first tick whose stamp is at or after the message's."""
        node = self.node
        v = msg.vector
        out = validate_push(msg.header.frame_id, v.x, v.y, v.z, node.cfg.max_push)
        if isinstance(out, str):
            node.log.warning(f"push rejected: {out}")
            node.event("push_rejected", reason=out)
            return
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        self.pushes.append((stamp, out[0], out[1]))
        self.pushes.sort(key=lambda p: p[0])
        node.status.emit(
            {"event": "push_queued", "stamp": stamp * 1e-9, "impulse": list(out), "tick": node.k}
        )

    def apply_due(self, stamp_ns: int) -> None:
        """Apply every queued push stamped at or before ``stamp_ns`` (the tick about to run)."""
        pushes = self.pushes
        while pushes and pushes[0][0] <= stamp_ns:
            self._apply(*pushes.pop(0))

    def _apply(self, stamp: int, px: float, pz: float) -> None:
        node = self.node
        res = node.sim.apply_push(px, pz)
        event = {
            "event": "push",
            "time": node.sim_time(),
            "tick": node.k,
            "stamp": stamp * 1e-9,
            "impulse": [px, pz],
            "energy_change": res.energy_change,
            "contact_impulse": list(res.contact_impulse),
            "step": node.sim.steps,
            "episode": node.episode,
        }
        node.step_log.mark_push(event)
        node.log.info(f"push ({px:g}, {pz:g}) N s at t={node.sim_time():.4f} s: {res.energy_change:+.4g} J")
        node.status.emit(event)

    @locked
    def on_ground_step(self, msg: Float64) -> None:
        """The ground beyond the next heel strike is msg.data lower (then stays there)."""
        node = self.node
        h = msg.data
        try:
            check_step_height(h, node.model.l)
        except ValueError as exc:
            node.status.emit({"event": "ground_step_rejected", "reason": str(exc), "tick": node.k})
            node.log.warning(f"ground_step rejected: {exc}")
            return
        node.sim.ground_steps[node.sim.steps] = h
        node.status.emit({"event": "ground_step", "height": h, "heel_strike": node.sim.steps, "tick": node.k})
