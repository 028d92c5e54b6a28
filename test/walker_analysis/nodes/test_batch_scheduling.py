"""The recorder and the analysis node run every thread under SCHED_BATCH (parameter
``batch_scheduling``, default true; walker_sim.ros_runtime.batch_scheduling), and leave the policy
alone with ``batch_scheduling:=false``. The policy is read from the live processes' threads."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

pytestmark = pytest.mark.skipif(not hasattr(os, "SCHED_BATCH"), reason="Linux scheduling policies")

NODES = {
    "recorder": [sys.executable, "-m", "walker_analysis.nodes.recorder_node", "--ros-args"],
    "analysis": [sys.executable, "-m", "walker_analysis.nodes.analysis_node", "--ros-args"],
}


def _policies(pid: int) -> set[int]:
    policies = set()
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            policies.add(os.sched_getscheduler(int(tid)))
        except OSError:  # a thread that just ended
            continue
    return policies


def _threads(pid: int) -> int:
    return len(os.listdir(f"/proc/{pid}/task"))


def _start(ros: Any, node: str, tmp_path: Path, batch: bool) -> subprocess.Popen[str]:
    argv = [*NODES[node], "-r", f"__ns:={ros.prefix}", "-p", f"batch_scheduling:={str(batch).lower()}"]
    if node == "recorder":
        argv += ["-p", f"output:={tmp_path / 'bag'}"]
    return ros.start(argv)


def _wait_for_node(ros: Any, name: str) -> None:
    def there() -> bool:
        return any(n == name and ns == ros.prefix for n, ns in ros.node.get_node_names_and_namespaces())

    assert ros.spin_until(there, 30.0), f"{name} never appeared in the graph"


@pytest.mark.parametrize("node", sorted(NODES))
def test_off_the_critical_path_nodes_run_under_sched_batch(ros: Any, tmp_path: Path, node: str) -> None:
    process = _start(ros, node, tmp_path, batch=True)
    _wait_for_node(ros, node)
    # main() switches the threads right after the node is built: wait for it (no time limit
    # asserted; the graph already lists the node)
    deadline = time.monotonic() + 30.0
    while _policies(process.pid) != {os.SCHED_BATCH} and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _policies(process.pid) == {os.SCHED_BATCH}
    assert _threads(process.pid) >= 3  # Fast DDS's threads are among them, not just Python's
    process.send_signal(signal.SIGINT)
    assert process.wait(timeout=20) == 0


def test_batch_scheduling_false_leaves_the_policy_alone(ros: Any, tmp_path: Path) -> None:
    process = _start(ros, "recorder", tmp_path, batch=False)
    _wait_for_node(ros, "recorder")
    ros.spin_until(lambda: False, 0.5)  # main() has long passed the point where it would switch
    assert _policies(process.pid) == {os.SCHED_OTHER}
    process.send_signal(signal.SIGINT)
    assert process.wait(timeout=20) == 0


PROBE = """
import os, threading
from walker_sim.ros_runtime import batch_scheduling
done = threading.Event()
before = threading.Thread(target=done.wait)
before.start()
existing = len(os.listdir("/proc/self/task"))
n = batch_scheduling()
after = threading.Thread(target=done.wait)
after.start()
tids = [int(t) for t in os.listdir("/proc/self/task")]
print(n, existing, len(tids), sorted({os.sched_getscheduler(t) for t in tids}))
done.set()
"""


def test_batch_scheduling_switches_every_thread_and_new_threads_inherit_it() -> None:
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, check=True)
    switched, existing, threads, policies = out.stdout.split(maxsplit=3)
    assert int(switched) == int(existing) >= 2  # main, before (and numpy's, if any)
    assert int(threads) == int(existing) + 1  # after: created later, inherits the policy
    assert policies.strip() == str([os.SCHED_BATCH])
