"""A stranger on a controller's effort_command topic (run by test_command_gate.py as a process).

``python rogue_publisher.py TOPIC [--answer] [--flood HZ] [--seconds S]`` in the caller's ROS
namespace (``--ros-args -r __ns:=/walker``):

* ``--answer``: answers every joint_states with a well-formed command stamped with the state's
  stamp, hip torque 15 N m on even ticks and 1e300 N m (finite, clipped by the simulator) on odd;
* ``--flood HZ``: publishes invalid commands (NaN, wrong lengths, unknown joints, off-grid and
  future stamps) at about HZ messages per second, from a second node.
"""

from __future__ import annotations

import argparse
import math
import sys
import threading
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState

from walker_sim.ros_contract import stream_qos

PERIOD_NS = 2_000_000


def command(stamp_ns: int, names: list[str], efforts: list[float]) -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    msg.name = names
    msg.effort = efforts
    return msg


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("topic")
    parser.add_argument("--answer", action="store_true")
    parser.add_argument("--flood", type=float, default=0.0)
    parser.add_argument("--seconds", type=float, default=60.0)
    args, ros_args = parser.parse_known_args()
    rclpy.init(args=[sys.argv[0], *ros_args])
    node = Node("rogue")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    pub = node.create_publisher(JointState, args.topic, stream_qos(1000))
    last = [0]

    def on_state(msg: JointState) -> None:
        st = msg.header.stamp
        ns = st.sec * 1_000_000_000 + st.nanosec
        last[0] = ns
        if args.answer:
            hip = 15.0 if (ns // PERIOD_NS) % 2 == 0 else 1e300
            pub.publish(command(ns, ["hip"], [hip]))

    node.create_subscription(JointState, "joint_states", on_state, stream_qos(1000))
    stop = threading.Event()

    def flood() -> None:
        flooder = Node("flooder", context=node.context)
        fpub = flooder.create_publisher(JointState, args.topic, stream_qos(1000))
        bad = [
            lambda ns: command(ns, ["hip"], [math.nan]),
            lambda ns: command(ns, ["hip"], [1.0, 2.0]),
            lambda ns: command(ns, ["knee"], [1.0]),
            lambda ns: command(ns + PERIOD_NS // 2, ["hip"], [3.0]),
            lambda ns: command(ns + 50 * PERIOD_NS, ["hip"], [3.0]),
            lambda ns: command(ns, ["hip"], [math.inf]),
        ]
        burst = max(1, int(args.flood / 100))  # messages every 10 ms
        i = 0
        while not stop.is_set():
            t0 = time.monotonic()
            for _ in range(burst):
                fpub.publish(bad[i % len(bad)](last[0]))
                i += 1
            stop.wait(max(0.0, 0.01 - (time.monotonic() - t0)))
        flooder.destroy_node()

    thread = None
    if args.flood > 0.0:
        thread = threading.Thread(target=flood, daemon=True)
        thread.start()
    end = time.monotonic() + args.seconds
    try:
        while time.monotonic() < end and rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
    except KeyboardInterrupt:
        pass
    finally:
        stop.set()
        if thread is not None:
            thread.join(timeout=2.0)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
