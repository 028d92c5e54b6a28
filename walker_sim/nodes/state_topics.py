"""The simulator's per-tick topics: ``joint_states``, ``com_pose``, ``/clock`` and ``heel_strike``,
published from preallocated messages that are reused every tick (docs/topics.md).
"""

from __future__ import annotations

import array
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
    JOINT_NAMES,
    TOPIC_CLOCK,
    TOPIC_COM_POSE,
    TOPIC_HEEL_STRIKE,
    TOPIC_JOINT_STATES,
    lean_pub,
    state_qos,
    stream_qos,
)
from walker_sim.state import WalkerState


class StateTopics:
    """The per-tick publishers of ``node`` (``js``, ``pose``, ``clock``; ``heel`` at heel strikes)."""

    def __init__(self, node: Node, model: WalkerModel, depth: int) -> None:
        self._model = model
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
        # One node on one EventsExecutor (ros_runtime.spin): no per-tick twin, one name in the graph.
        self.js: Any = lean_pub(node, JointState, TOPIC_JOINT_STATES, state_qos(depth))
        self.pose: Any = lean_pub(node, PoseStamped, TOPIC_COM_POSE, stream_qos(depth))
        self.clock: Any = lean_pub(node, Clock, TOPIC_CLOCK, stream_qos(depth))
        self.heel: Any = lean_pub(node, String, TOPIC_HEEL_STRIKE, stream_qos(depth))

    def publish(
        self, stamp_ns: int, s: WalkerState, effort: tuple[float, float], x_offset: float, z_offset: float
    ) -> float:
        """Publish state ``s`` stamped ``stamp_ns``; the perf_counter at which joint_states went out."""
        sec, nsec = divmod(stamp_ns, 1_000_000_000)
        st = self._js_stamp
        st.sec = sec
        st.nanosec = nsec
        pos, vel, eff = self._js_pos, self._js_vel, self._js_eff
        pos[0] = s.theta1
        pos[1] = s.theta1 - s.theta2
        vel[0] = s.dtheta1
        vel[1] = s.dtheta1 - s.dtheta2
        eff[0], eff[1] = effort
        t_published = time.perf_counter()
        self.js.publish(self._js)
        c = self._clock_stamp
        c.sec = sec
        c.nanosec = nsec
        self.clock.publish(self._clock_msg)
        x_g, z_g = self._model.com_position(s.theta1, s.theta2)
        p = self._pose_stamp
        p.sec = sec
        p.nanosec = nsec
        pp = self._pose_pos
        pp.x = x_offset + x_g
        pp.z = z_offset + z_g
        self.pose.publish(self._pose)
        return t_published

    def heel_strike(self, event: dict[str, Any]) -> None:
        self._event.data = json.dumps(event)
        self.heel.publish(self._event)
