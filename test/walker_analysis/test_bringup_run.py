"""walker_analysis.bringup_run._stop: a node that ignores SIGINT leaves its threads' stacks in the
log (walker_sim.ros_runtime.STACKS_SIGNAL) before bringup terminates it."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

from walker_analysis.bringup_plan import NodeSpec
from walker_analysis.bringup_run import Child, _stop

REPO = Path(__file__).resolve().parents[2]

# A node stuck at its end: SIGINT has no effect (as on the hung runs), SIGTERM ends the loop.
STUCK = """
import signal, sys, time
from walker_sim.ros_runtime import RosSession
with RosSession(sys.argv) as stop:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    print("ready", flush=True)
    def stuck_in_shutdown():
        while not stop.requested:
            time.sleep(0.01)
    stuck_in_shutdown()
"""


def test_a_node_that_ignores_sigint_dumps_its_stacks_then_is_terminated(tmp_path: Path) -> None:
    env = dict(os.environ, PYTHONPATH=str(REPO), ROS_DOMAIN_ID="201")
    err = tmp_path / "stderr"
    with open(err, "wb") as stderr:
        argv = [sys.executable, "-c", STUCK]
        proc = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=stderr, start_new_session=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline() == b"ready\n"
        out = io.StringIO()
        _stop([Child(NodeSpec("simulator", "simulator"), proc)], out, timeout=1.0)
        said = out.getvalue()
        assert "simulator ignored SIGINT for 1 s: its threads' stacks are on stderr (SIGUSR1)" in said, said
        dump = err.read_text()
        assert "Current thread" in dump and "stuck_in_shutdown" in dump, dump
        assert proc.returncode == 0  # SIGTERM sufficed: no SIGKILL
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
