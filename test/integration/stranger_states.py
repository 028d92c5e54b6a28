"""A stranger on a controller's inputs (run by test_controller_gate.py as a process, node ``stranger``).

``python stranger_states.py --matches N`` in the caller's ROS namespace (``--ros-args -r __ns:=/walker``):

* publishes a plausible ``model_description`` of another walker (R = 0.3 m), latched, and again
  every 0.1 s, and ``--model-flood N`` times more every 10 ms (N = 20: some 2,000 a second);
* once its ``joint_states`` publisher has N subscriptions (the controller's among them), it
  subscribes to the simulator's ``joint_states`` (by publisher GID) and answers each state k with
  two of its own: one stamped k + 1 (the tick the simulator will publish next, so it reaches the
  controller first) with the velocities changed, and one stamped 1 us after k (off the tick grid:
  a command with that stamp can only be an answer to it).

It answers the simulator's states only: its own k + 1 is on the tick grid, and answering it too
made every state start a chain of answers that never ended, a flood that grew with every tick
until it took a whole core (3,700 states a second after the run had ended, beside two CPU hogs)
and starved the test's reader of the controller's commands.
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
from walker_sim.ros_gid_subscription import subscribe_from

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
    parser.add_argument("--model-flood", type=int, default=0)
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

    def flood() -> None:
        for _ in range(args.model_flood):
            model.publish(fake_model)

    if args.model_flood:
        node.create_timer(0.01, flood)
    pub = node.create_publisher(JointState, "joint_states", stream_qos(1000))
    sent = [0]

    def on_state(msg: JointState) -> None:
        st = msg.header.stamp
        ns = st.sec * 1_000_000_000 + st.nanosec
        pos, vel = list(msg.position), list(msg.velocity)
        pub.publish(state(ns + PERIOD_NS, pos, [vel[0] + 0.3, vel[1] - 0.5]))
        pub.publish(state(ns + OFF_GRID_NS, pos, vel))
        sent[0] += 2

    end = time.monotonic() + args.seconds
    subscribed = False
    while rclpy.ok() and time.monotonic() < end:
        if not subscribed and pub.get_subscription_count() >= args.matches:
            simulator = f"{node.get_namespace().rstrip('/')}/simulator"
            states = subscribe_from(node, JointState, "joint_states", stream_qos(1000), simulator, on_state)
            subscribed = True
            print("stranger: subscribed", flush=True)
        executor.spin_once(timeout_sec=0.01)
    print(f"stranger: sent {sent[0]} joint states", flush=True)
    if subscribed:
        states.destroy()
    node.destroy_node()
    rclpy.try_shutdown()  # type: ignore[attr-defined]
    return 0


if __name__ == "__main__":
    sys.exit(main())
