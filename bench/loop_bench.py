"""Two-process JointState round trips: the responder's loop on rclpy's EventsExecutor (a raw
subscription, as the controllers answer joint_states) or on a raw wait set in its own thread (the
simulator's command port, walker_sim.nodes.command_port). The pinger is the same in both: a
command port that answers each reply with the next pre-serialized JointState. Both processes
load the project's Fast DDS profile and publish synchronously (walker_sim.ros_runtime).

Prints round trips per second (after 100 warm-up ones) and the responder's CPU per round trip,
rounds interleaved. Usage: python bench/loop_bench.py [--rounds 3] [--trips 6000]
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

WARMUP = 100
MODES = ("events", "waitset")


def pong(mode: str) -> None:
    import rclpy
    from rclpy.event_handler import SubscriptionEventCallbacks
    from rclpy.experimental.events_executor import EventsExecutor
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import JointState

    from walker_sim.nodes.command_port import CommandPort
    from walker_sim.ros_contract import lean_pub, stream_qos
    from walker_sim.ros_runtime import StopRequest, use_fastdds_profile

    use_fastdds_profile()
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop = StopRequest()  # its handler takes no lock (ros_runtime.StopRequest says why)
    signal.signal(signal.SIGTERM, stop)
    node: Any = rclpy.create_node("loop_bench_pong")
    pub = lean_pub(node, JointState, "pong", stream_qos())

    def answer(data: bytes, gid: bytes | None = None) -> None:
        pub.publish(data)

    if mode == "events":
        events = SubscriptionEventCallbacks(use_default_callbacks=False)
        node.create_subscription(JointState, "ping", answer, stream_qos(), raw=True, event_callbacks=events)
        executor = EventsExecutor(context=node.context)
        executor.add_node(node)
        while not stop.requested:
            executor.spin_once(timeout_sec=0.1)
        executor.shutdown()
    else:
        node.lock = threading.RLock()
        port = CommandPort(node)
        port.add("ping", JointState, stream_qos(), answer)
        port.start()
        while not stop.wait(1.0):
            pass
        port.close()
    node.destroy_node()
    rclpy.shutdown()


def ping(trips: int) -> float:
    import rclpy
    from sensor_msgs.msg import JointState

    from walker_sim.nodes.command_port import CommandPort
    from walker_sim.ros_contract import lean_pub, stream_qos
    from walker_sim.ros_runtime import use_fastdds_profile
    from walker_sim.wire import JointStateLayout

    layout = JointStateLayout(("a", "b"), 2, 2, 2)
    use_fastdds_profile()
    rclpy.init()
    node: Any = rclpy.create_node("loop_bench_ping")
    node.lock = threading.RLock()
    pub = lean_pub(node, JointState, "ping", stream_qos())
    count, start, done = [0], [0.0], threading.Event()

    def on_reply(data: bytes, gid: bytes) -> None:
        count[0] += 1
        if count[0] == WARMUP:
            start[0] = time.perf_counter()
        if count[0] >= trips + WARMUP:
            done.set()
            return
        pub.publish(layout.pack(0, count[0], (0.1,) * 6))

    port = CommandPort(node)
    handle = port.add("pong", JointState, stream_qos(), on_reply)
    port.start()
    deadline = time.monotonic() + 30.0

    def matched() -> bool:
        return pub.get_subscription_count() >= 1 and port.publisher_count(handle) >= 1

    while not matched() and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)
    pub.publish(layout.pack(0, 0, (0.1,) * 6))
    done.wait(120.0)
    rate = trips / (time.perf_counter() - start[0])
    port.close()
    return rate


def _cpu_s(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--trips", type=int, default=6000)
    p.add_argument("--role", choices=("pong", "ping"), help=argparse.SUPPRESS)
    p.add_argument("--mode", choices=MODES, default="events", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.role == "pong":
        pong(args.mode)
        return 0
    if args.role == "ping":
        print(f"{ping(args.trips):.1f}")
        return 0
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("ROS_DOMAIN_ID", "92")
    me = [sys.executable, str(Path(__file__).resolve())]
    rates: dict[str, list[float]] = {m: [] for m in MODES}
    cpu: dict[str, list[float]] = {m: [] for m in MODES}
    for _ in range(args.rounds):
        for mode in MODES:
            responder = subprocess.Popen([*me, "--role", "pong", "--mode", mode], env=env)
            try:
                time.sleep(1.0)
                cpu0 = _cpu_s(responder.pid)
                out = subprocess.run(
                    [*me, "--role", "ping", "--trips", str(args.trips)],
                    env=env,
                    capture_output=True,
                    text=True,
                    check=True,
                )
                used = _cpu_s(responder.pid) - cpu0  # includes the pinger's discovery wait (idle)
            finally:
                responder.terminate()
                responder.wait(timeout=20)
            rates[mode].append(float(out.stdout.split()[-1]))
            cpu[mode].append(used / (args.trips + WARMUP) * 1e6)
    one, five, _ = os.getloadavg()
    load = f"load average {one:.1f}, 5 min {five:.1f}"
    print(f"round trips, medians of {args.rounds} interleaved rounds ({load})")
    for mode in MODES:
        runs = ", ".join(f"{r:.0f}" for r in rates[mode])
        print(
            f"  responder on {mode:8s} {statistics.median(rates[mode]):7.0f}/s (runs {runs}); "
            f"its CPU {statistics.median(cpu[mode]):5.0f} us per round trip"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
