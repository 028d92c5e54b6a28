"""The simulator's per-tick topics: ``joint_states``, ``com_pose``, ``/clock`` and ``heel_strike``
(docs/topics.md).

The three per-tick messages go out as pre-serialized CDR (walker_sim.wire: a template with the
stamp and the values patched in), not as rclpy messages: no Python -> C conversion and
serialization per message. joint_states goes first: it is on the critical path (the controller
answers it); /clock and com_pose follow while the controller computes.
"""

from __future__ import annotations

import json
import time
from typing import Any

from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from walker_sim.model import WalkerModel
from walker_sim.ros_contract import (
    JOINT_STATES_LAYOUT,
    TOPIC_CLOCK,
    TOPIC_COM_POSE,
    TOPIC_HEEL_STRIKE,
    TOPIC_JOINT_STATES,
    lean_pub,
    state_qos,
)
from walker_sim.state import WalkerState
from walker_sim.wire import ClockLayout, PoseStampedLayout

POSE_LAYOUT = PoseStampedLayout("world")
CLOCK_LAYOUT = ClockLayout()
_IDENTITY = (0.0, 0.0, 0.0, 1.0)


class StateTopics:
    """The per-tick publishers of ``node`` (``js``, ``pose``, ``clock``; ``heel`` at heel strikes)."""

    def __init__(self, node: Node, model: WalkerModel, depth: int) -> None:
        self._model = model
        self._event = String()
        # One node on one EventsExecutor (ros_runtime.spin): no per-tick twin, one name in the graph.
        self.js: Any = lean_pub(node, JointState, TOPIC_JOINT_STATES, state_qos(depth))
        # transient_local like joint_states: a recorder that subscribes after tick 0 (it finds
        # topics by polling the graph) still gets every tick from the history (queue_depth deep)
        self.pose: Any = lean_pub(node, PoseStamped, TOPIC_COM_POSE, state_qos(depth))
        self.clock: Any = lean_pub(node, Clock, TOPIC_CLOCK, state_qos(depth))
        # heel_strike too: a late recorder's bag then holds the events of the strikes in the state
        # history it got, and numbers and times those steps as the simulator did (step_numbering)
        self.heel: Any = lean_pub(node, String, TOPIC_HEEL_STRIKE, state_qos(depth))

    def publish(
        self, stamp_ns: int, s: WalkerState, effort: tuple[float, float], x_offset: float, z_offset: float
    ) -> float:
        """Publish state ``s`` stamped ``stamp_ns``; the perf_counter at which joint_states went out."""
        sec, nsec = divmod(stamp_ns, 1_000_000_000)
        t1, d1 = s.theta1, s.dtheta1
        data = JOINT_STATES_LAYOUT.pack(sec, nsec, (t1, t1 - s.theta2, d1, d1 - s.dtheta2, *effort))
        t_published = time.perf_counter()
        self.js.publish(data)
        self.clock.publish(CLOCK_LAYOUT.pack(sec, nsec))
        x_g, z_g = self._model.com_position(t1, s.theta2)
        self.pose.publish(POSE_LAYOUT.pack(sec, nsec, (x_offset + x_g, 0.0, z_offset + z_g), _IDENTITY))
        return t_published

    def heel_strike(self, event: dict[str, Any]) -> None:
        self._event.data = json.dumps(event)
        self.heel.publish(self._event)
