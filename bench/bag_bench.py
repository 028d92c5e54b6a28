"""Bag benchmark (issue "Recording and replay").

Reports
* the recorder's sustained message rate without loss, and its CPU cost per message: the recorder
  (a subprocess, as a user starts it) records JointStates that another process publishes at a
  fixed rate for a few seconds on a reliable KEEP_LAST(100) publisher; lost = published -
  recorded; CPU from the recorder's rusage, minus an idle run of the same length; for both
  executors (``events``, the default, and ``single``);
* ``walker bag info`` on a generated ~100 MB bag, with its default chunk check and missing-tick
  count and with ``--no-check``: median of in-process ``bag_info()`` calls and of whole
  ``walker bag info`` processes (Python start-up and imports included);
* BagWriter and BagReader throughput on that bag.

Run: ``.venv/bin/python bench/bag_bench.py [--quick]``. Needs nothing but this repository.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rclpy.serialization import serialize_message  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from walker_analysis.bag.info import bag_info  # noqa: E402
from walker_analysis.bag.reader import BagReader  # noqa: E402
from walker_analysis.bag.writer import BagWriter  # noqa: E402

PUBLISHER = textwrap.dedent(
    """
    import sys, time
    import rclpy
    from rclpy.duration import Duration
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    topic, rate, seconds, depth = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), int(sys.argv[4])
    rclpy.init()
    node = Node("bench_publisher")
    qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(JointState, topic, qos)
    deadline = time.monotonic() + 30
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        time.sleep(0.01)
    total = int(rate * seconds)
    msg = JointState()
    msg.name = ["theta1", "theta2"]
    msg.velocity = [0.0, 0.0]
    msg.effort = [0.0, 0.0]
    payloads = []
    for k in range(total):
        msg.position = [float(k), 0.0]
        payloads.append(serialize_message(msg))
    sent = 0
    start = time.monotonic()
    while sent < total:
        due = min(total, int((time.monotonic() - start) * rate) + 1)
        while sent < due:
            pub.publish(payloads[sent])
            sent += 1
        time.sleep(0.0005)
    elapsed = time.monotonic() - start
    pub.wait_for_all_acked(Duration(seconds=15))
    print(sent, elapsed, flush=True)
    """
)


def _env(domain: int) -> dict[str, str]:
    return {
        **os.environ,
        "PYTHONPATH": str(ROOT),
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        "ROS_DOMAIN_ID": str(domain),
    }


def _wait_rusage(process: subprocess.Popen[bytes], timeout: float) -> tuple[int, float]:
    """Exit status and user+system CPU seconds of a child (os.wait4)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        pid, status, usage = os.wait4(process.pid, os.WNOHANG)
        if pid == process.pid:
            process.returncode = os.waitstatus_to_exitcode(status)
            return process.returncode, usage.ru_utime + usage.ru_stime
        time.sleep(0.01)
    process.kill()
    _pid, status, usage = os.wait4(process.pid, 0)
    process.returncode = os.waitstatus_to_exitcode(status)
    return process.returncode, usage.ru_utime + usage.ru_stime


def record_run(
    workdir: Path, executor: str, rate: float, seconds: float, domain: int, depth: int = 100
) -> dict[str, float]:
    """One recorder run at ``rate`` msg/s (0 = idle run) from a KEEP_LAST(depth) publisher."""
    topic = f"/bench_{executor}_{int(rate)}"
    bag = workdir / f"rec_{executor}_{int(rate)}"
    env = _env(domain)
    recorder = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "walker_analysis.nodes.recorder_node",
            "--ros-args",
            "-p",
            f"output:={bag}",
            "-p",
            f"topics:=['{topic}']",
            "-p",
            f"executor:={executor}",
            "-p",
            "discovery_period:=0.1",
        ],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    published = 0.0
    try:
        if rate > 0:
            done = subprocess.run(
                [sys.executable, "-c", PUBLISHER, topic, str(rate), str(seconds), str(depth)],
                env=env,
                capture_output=True,
                text=True,
                timeout=120,
                check=True,
            )
            published = float(done.stdout.split()[0])
            achieved = published / float(done.stdout.split()[1])
        else:
            time.sleep(seconds + 2.0)
            achieved = 0.0
        time.sleep(0.5)
        recorder.send_signal(signal.SIGINT)
        code, cpu = _wait_rusage(recorder, 30)
    finally:
        if recorder.poll() is None and recorder.returncode is None:
            recorder.kill()
            os.wait4(recorder.pid, 0)
    recorded = 0.0
    if (bag / "metadata.yaml").exists():
        with BagReader(bag) as reader:
            recorded = float(sum(t.count for t in reader.topics() if t.name == topic))
    shutil.rmtree(bag, ignore_errors=True)
    return {"published": published, "recorded": recorded, "cpu": cpu, "achieved": achieved, "code": code}


def recorder_benchmark(workdir: Path, rates: list[float], seconds: float) -> None:
    print(
        f"recorder: JointState (~116 B), {seconds:.0f} s per rate, from a reliable KEEP_LAST(depth) publisher"
    )
    domain = 80
    for executor, depth in (("events", 100), ("events", 1000), ("single", 1000)):
        idle = record_run(workdir, executor, 0.0, seconds, domain)
        best = 0.0
        for rate in rates:
            run = record_run(workdir, executor, rate, seconds, domain, depth)
            lost = int(run["published"] - run["recorded"])
            extra_cpu = max(0.0, run["cpu"] - idle["cpu"])
            per_msg = 1e6 * extra_cpu / run["recorded"] if run["recorded"] else float("nan")
            print(
                f"  {executor:6s} depth {depth:4d} target {rate:6.0f}/s achieved {run['achieved']:6.0f}/s: "
                f"published {int(run['published']):6d} lost {lost:5d}  recorder CPU {run['cpu']:.2f} s "
                f"(idle run {idle['cpu']:.2f} s) = {per_msg:.0f} us/msg",
                flush=True,
            )
            if lost == 0 and run["code"] == 0:
                best = max(best, run["achieved"])
            elif lost > 0:
                break
        print(f"  {executor} executor, publisher depth {depth}: highest rate without loss {best:.0f} msg/s")


def generate_bag(path: Path, target_bytes: int) -> tuple[int, float]:
    """A ~target_bytes bag of a walker-like topic mix stamped on a 1 kHz tick grid (with one /clock
    tick in 1000 lost, so the missing-tick count has work to do); returns (messages, write s)."""
    msg = JointState()
    msg.name = ["theta1", "theta2"]
    msg.velocity = [0.0, 0.0]
    msg.effort = [0.0, 0.0]
    msg.position = [0.1, 0.2]
    count = 0
    start = time.perf_counter()
    with BagWriter(path) as writer:
        topics = ["/joint_states", "/com_pose", "/effort_command", "/clock"]
        for topic in topics:
            writer.add_topic(topic, "sensor_msgs/msg/JointState")
        t0 = 1_700_000_000_000_000_000
        per_round = (len(serialize_message(msg)) + 31 + 16) * len(topics)  # + record header, index entry
        rounds = target_bytes // per_round
        for k in range(rounds):
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 1_000_000, 1_000_000_000)
            payload = serialize_message(msg)
            t = t0 + k * 1_000_000
            for topic in topics:
                if topic == "/clock" and k % 1000 == 999:
                    continue
                writer.write(topic, payload, t)
                count += 1
    return count, time.perf_counter() - start


def info_benchmark(workdir: Path, megabytes: int) -> None:
    bag = workdir / "big"
    count, write_s = generate_bag(bag, megabytes * 1024 * 1024)
    size = sum(p.stat().st_size for p in bag.iterdir())
    print(f"bag: {size / 2**20:.1f} MiB, {count} messages; BagWriter wrote {count / write_s:,.0f} msg/s")
    for check in (False, True):
        in_process = []
        for _ in range(9):
            start = time.perf_counter()
            info = bag_info(bag, check=check)
            in_process.append(time.perf_counter() - start)
        assert info.message_count == count and not info.problems
        if check:
            assert info.missing_ticks["/clock"] == count // 4 // 1000
        processes = []
        flags = [] if check else ["--no-check"]
        for _ in range(5):
            start = time.perf_counter()
            subprocess.run(
                [sys.executable, "-m", "walker_analysis.cli", "bag", "info", str(bag), *flags],
                env=_env(81),
                check=True,
                capture_output=True,
            )
            processes.append(time.perf_counter() - start)
        what = "with chunk check and missing ticks (default)" if check else "--no-check (summary only)"
        print(
            f"walker bag info {what}: in-process median {1e3 * statistics.median(in_process):.1f} ms "
            f"(of 9); whole process median {statistics.median(processes):.3f} s (of 5)"
        )
    start = time.perf_counter()
    with BagReader(bag) as reader:
        read = sum(1 for _ in reader.messages())
    read_s = time.perf_counter() - start
    print(f"BagReader.messages(): {read / read_s:,.0f} msg/s ({size / 2**20 / read_s:.0f} MiB/s)")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer rates, 20 MB bag")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bag_bench_") as tmp:
        workdir = Path(tmp)
        rates = [1000.0, 3000.0] if args.quick else [1000.0, 3000.0, 6000.0, 10000.0, 20000.0]
        recorder_benchmark(workdir, rates, 2.0 if args.quick else 3.0)
        info_benchmark(workdir, 20 if args.quick else 100)
    return 0


if __name__ == "__main__":
    sys.exit(main())
