"""A stranger on a controller's inputs (run by test_controller_gate.py as a process, node ``stranger``).

``python stranger_states.py --matches N`` in the caller's ROS namespace (``--ros-args -r __ns:=/walker``):

* publishes a plausible ``model_description`` of another walker (R = 0.3 m), latched, and again
  every 0.1 s;
* once its ``joint_states`` publisher has N subscriptions (the controller's among them), it
  subscribes ``joint_states`` itself and answers each state k with two of its own: one stamped
  k + 1 (the tick the simulator will publish next, so it reaches the controller first) with the
  velocities changed, and one stamped 1 us after k (off the tick grid: a command with that stamp
  can only be an answer to it).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from walker_sim.parameters import WalkerParameters
from walker_sim.ros_contract import latched_qos, stream_qos

PERIOD_NS = 2_000_000
OFF_GRID_NS = 1_000  # the stranger's own stamps: 1 us after a tick


def state(stamp_ns: int, position: list[float], velocity: list[float]) -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    msg.name = ["stance_ankle", "hip"]
    msg.position = position
    msg.velocity = velocity
    msg.effort = [0.0, 0.0]
    return msg


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--matches", type=int, default=2)
    parser.add_argument("--seconds", type=float, default=120.0)
    args, ros_args = parser.parse_known_args()
    rclpy.init(args=[sys.argv[0], *ros_args])
    node = Node("stranger")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    model = node.create_publisher(String, "model_description", latched_qos())
    desc = {**WalkerParameters(radius=0.3).to_dict(), "rate": 500.0, "dt": 0.002, "mode": "lockstep"}
    fake_model = String(data=json.dumps(desc))
    model.publish(fake_model)
    node.create_timer(0.1, lambda: model.publish(fake_model))
    pub = node.create_publisher(JointState, "joint_states", stream_qos(1000))
    sent = [0]

    def on_state(msg: JointState) -> None:
        st = msg.header.stamp
        ns = st.sec * 1_000_000_000 + st.nanosec
        if ns % PERIOD_NS:
            return  # its own (or another stranger's)
        pos, vel = list(msg.position), list(msg.velocity)
        pub.publish(state(ns + PERIOD_NS, pos, [vel[0] + 0.3, vel[1] - 0.5]))
        pub.publish(state(ns + OFF_GRID_NS, pos, vel))
        sent[0] += 2

    end = time.monotonic() + args.seconds
    subscribed = False
    while rclpy.ok() and time.monotonic() < end:
        if not subscribed and pub.get_subscription_count() >= args.matches:
            node.create_subscription(JointState, "joint_states", on_state, stream_qos(1000))
            subscribed = True
            print("stranger: subscribed", flush=True)
        executor.spin_once(timeout_sec=0.01)
    print(f"stranger: sent {sent[0]} joint states", flush=True)
    node.destroy_node()
    rclpy.try_shutdown()  # type: ignore[attr-defined]
    return 0


if __name__ == "__main__":
    sys.exit(main())
