"""walker_analysis.bringup_run._stop: a node that ignores SIGINT leaves its threads' stacks in the
log (walker_sim.ros_runtime.STACKS_SIGNAL), and with WALKER_NATIVE_STACKS its native stacks (gdb)
in a file, before bringup terminates it."""

from __future__ import annotations

import io
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from walker_analysis import bringup_run
from walker_analysis.bringup_plan import NodeSpec
from walker_analysis.bringup_run import NATIVE_STACKS_VARIABLE, Child, _stop, native_stacks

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


# A node that stops at once on SIGINT, as every node of the stack does.
OBEDIENT = """
import sys
from walker_sim.ros_runtime import RosSession
with RosSession(sys.argv) as stop:
    print("ready", flush=True)
    while not stop.wait(1.0):
        pass
"""


def _stuck(tmp_path: Path, domain: str, source: str = STUCK) -> tuple[subprocess.Popen[bytes], Path]:
    """The STUCK node (or ``source``) started and ready, and the file its stderr goes to."""
    env = dict(os.environ, PYTHONPATH=str(REPO), ROS_DOMAIN_ID=domain)
    err = tmp_path / "stderr"
    with open(err, "wb") as stderr:
        argv = [sys.executable, "-c", source]
        proc = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=stderr, start_new_session=True)
    if proc.stdout is None or proc.stdout.readline() != b"ready\n":
        proc.kill()
        proc.wait()
        raise AssertionError(f"the stuck node did not start: {err.read_text()}")
    return proc, err


@pytest.mark.parametrize(("native", "domain"), [(None, "201"), ("", "203"), ("0", "204")])
def test_a_node_that_ignores_sigint_dumps_its_stacks_then_is_terminated(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, native: str | None, domain: str
) -> None:
    # unset, "" and "0" all mean no gdb: native_stacks must not even be called
    if native is None:
        monkeypatch.delenv(NATIVE_STACKS_VARIABLE, raising=False)
    else:
        monkeypatch.setenv(NATIVE_STACKS_VARIABLE, native)
    called: list[Child] = []
    monkeypatch.setattr(bringup_run, "native_stacks", lambda c, gdb=None: called.append(c) or "called")
    proc, err = _stuck(tmp_path, domain)
    try:
        out = io.StringIO()
        _stop([Child(NodeSpec("simulator", "simulator"), proc)], out, timeout=1.0)
        said = out.getvalue()
        assert "simulator ignored SIGINT for 1 s: its threads' stacks are on stderr (SIGUSR1)" in said, said
        assert "gdb" not in said and not called, said  # native stacks only when asked for
        dump = err.read_text()
        assert "Current thread" in dump and "stuck_in_shutdown" in dump, dump
        assert proc.returncode == 0  # SIGTERM sufficed: no SIGKILL
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.skipif(shutil.which("gdb") is None, reason="gdb is not installed")
def test_with_native_stacks_asked_for_gdb_writes_every_threads_native_stack(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv(NATIVE_STACKS_VARIABLE, "1")
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    proc, _ = _stuck(tmp_path, "202")
    try:
        out = io.StringIO()
        _stop([Child(NodeSpec("simulator", "simulator"), proc)], out, timeout=1.0)
        said = out.getvalue()
        if "could not attach (ptrace: Operation not permitted" in said:
            pytest.skip("ptrace is not permitted here (Yama ptrace_scope, or no CAP_SYS_PTRACE)")
        found = re.search(r"simulator: native stacks \(gdb\): (\S+)", said)
        assert found, said
        dump = Path(found.group(1)).read_text()
        assert Path(found.group(1)).parent == tmp_path
        # every thread (the node's main thread and Fast DDS's), each with its frames
        assert len(re.findall(r"^Thread \d+ ", dump, re.M)) >= 2, dump[:2000]
        assert re.search(r"^#0 ", dump, re.M), dump[:2000]
        assert proc.returncode == 0  # the process ran on after gdb detached; SIGTERM ended it
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_native_stacks_without_gdb_or_when_gdb_fails_says_so(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    gdb = shutil.which("gdb")
    child = Child(NodeSpec("recorder", "recorder"), subprocess.Popen(["sleep", "30"]))
    try:
        with monkeypatch.context() as no_gdb:
            no_gdb.setattr(shutil, "which", lambda name: None)
            expected = f"no native stacks: gdb is not on PATH ({NATIVE_STACKS_VARIABLE} is set)"
            assert native_stacks(child) == expected
        said = native_stacks(child, gdb="/bin/false")
        assert said.startswith("gdb exited with code 1; its output: "), said
        assert Path(said.rsplit(" ", 1)[1]).is_file()
    finally:
        child.proc.kill()
        child.proc.wait()
    if gdb is not None:  # gdb exits 0 when it cannot attach: that is said all the same
        said = native_stacks(child, gdb=gdb)  # the child is gone: "ptrace: No such process."
        assert said.startswith("gdb could not attach (ptrace: No such process.); its output: "), said


def test_a_frozen_node_is_continued_and_stops_cleanly(tmp_path: Path) -> None:
    """A node frozen (SIGSTOP) when the stack stops takes no SIGINT: it is continued first and
    exits by itself (code 0), instead of being killed after the timeout with its data unflushed."""
    proc, _ = _stuck(tmp_path, "205", OBEDIENT)
    try:
        os.kill(proc.pid, signal.SIGSTOP)
        deadline = time.monotonic() + 10.0
        while not bringup_run.is_stopped(proc.pid):  # the stop is asynchronous
            assert time.monotonic() < deadline, "SIGSTOP did not stop the node"
            time.sleep(0.01)
        out = io.StringIO()
        _stop([Child(NodeSpec("recorder", "recorder"), proc)], out, timeout=5.0)
        said = out.getvalue()
        assert "bringup: recorder is stopped (SIGSTOP): continuing it (SIGCONT)" in said, said
        assert "ignored SIGINT" not in said, said
        assert proc.returncode == 0, said
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_is_stopped_reads_the_process_state() -> None:
    sleeper = subprocess.Popen(["sleep", "30"])
    try:
        assert not bringup_run.is_stopped(sleeper.pid)
        os.kill(sleeper.pid, signal.SIGSTOP)
        deadline = time.monotonic() + 10.0
        while not bringup_run.is_stopped(sleeper.pid):
            assert time.monotonic() < deadline
            time.sleep(0.01)
        os.kill(sleeper.pid, signal.SIGCONT)
        while bringup_run.is_stopped(sleeper.pid):
            assert time.monotonic() < deadline
            time.sleep(0.01)
    finally:
        sleeper.kill()
        sleeper.wait()
    assert not bringup_run.is_stopped(sleeper.pid)  # reaped: no /proc entry


def test_a_dead_recorder_is_followed_by_where_its_bag_is_and_how_to_recover_it() -> None:
    sleeper = subprocess.Popen(["sleep", "0"])
    sleeper.wait()
    out = io.StringIO()
    bringup_run._bag_hint(Child(NodeSpec("recorder", "recorder", {"output": "/data/run 1"}), sleeper), out)
    said = out.getvalue()
    assert "its bag /data/run 1 may be unclosed" in said, said
    assert "`walker bag recover '/data/run 1'`" in said and "`walker bag info '/data/run 1'`" in said
    out = io.StringIO()
    bringup_run._bag_hint(Child(NodeSpec("simulator", "simulator", {"output": "x"}), sleeper), out)
    bringup_run._bag_hint(Child(NodeSpec("recorder", "recorder"), sleeper), out)
    assert out.getvalue() == ""
