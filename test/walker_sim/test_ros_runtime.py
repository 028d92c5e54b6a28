"""walker_sim.ros_runtime: StopRequest's signal handler, stop_with_parent (a node started by
bringup stops when bringup dies), and the warning for parameter overrides no parameter takes
(ROS_DOMAIN_ID 195).

The stop_with_parent cases run in a child process: the parent-death signal is per process, and
pytest's own must stay unset."""

from __future__ import annotations

import gc
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace

import pytest

from walker_sim import ros_runtime
from walker_sim.ros_runtime import WAKE_SLICE, StopRequest

REPO = Path(__file__).resolve().parents[2]


def test_the_stop_handler_takes_no_lock_so_a_signal_inside_set_cannot_deadlock() -> None:
    """Python runs a signal handler in the main thread between two bytecodes, which can be inside
    StopRequest.set() holding the Event's non-reentrant lock (spin's finally). The handler then
    must not take that lock: the old one did, and the node ignored SIGINT and SIGTERM for good."""
    stop = StopRequest()
    returned = threading.Event()

    def signal_lands_inside_set() -> None:
        with stop._event._cond:  # type: ignore[attr-defined]  # what Event.set() holds (CPython)
            stop(signal.SIGINT, None)
        returned.set()

    threading.Thread(target=signal_lands_inside_set, daemon=True).start()  # left blocked on failure
    assert returned.wait(10), "the SIGINT handler blocked on the lock its own thread holds"
    assert stop.requested
    assert stop.wait(0.0) and stop.wait(5.0)


class _ReplayedClock:
    """ros_runtime's time.monotonic, moved only by the Event waits of the StopRequest under test."""

    def __init__(self) -> None:
        self.now = 0.0
        self.slices: list[float] = []  # the timeout of each Event.wait, in order
        self.on_slice: Callable[[int], None] = lambda n: None  # called after the n-th slice

    def monotonic(self) -> float:
        return self.now

    def wait(self, timeout: float | None = None) -> bool:  # threading.Event.wait, timing out
        assert timeout is not None and timeout > 0.0
        self.slices.append(timeout)
        self.now += timeout
        self.on_slice(len(self.slices))
        return False


def _replayed(monkeypatch: pytest.MonkeyPatch, stop: StopRequest) -> _ReplayedClock:
    clock = _ReplayedClock()
    monkeypatch.setattr(ros_runtime, "time", SimpleNamespace(monotonic=clock.monotonic))
    monkeypatch.setattr(stop._event, "wait", clock.wait)
    return clock


def test_wait_times_out_after_its_timeout_in_slices_of_wake_slice(monkeypatch: pytest.MonkeyPatch) -> None:
    stop = StopRequest()
    clock = _replayed(monkeypatch, stop)
    assert stop.wait(0.1) is False
    # 0.1 s in slices of at most WAKE_SLICE (0.02 s): five of them, the whole timeout and no more
    assert clock.now == pytest.approx(0.1, abs=1e-9)
    assert len(clock.slices) == 5 and all(s <= WAKE_SLICE + 1e-12 for s in clock.slices), clock.slices


def test_wait_wakes_within_a_slice_of_a_signal_that_only_sets_the_flag(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    stop = StopRequest()
    clock = _replayed(monkeypatch, stop)
    # The handler's flag alone (no Event.set) lands during the third slice of a 30 s wait.
    clock.on_slice = lambda n: stop(signal.SIGTERM, None) if n == 3 else None
    assert stop.wait(30.0) is True
    assert len(clock.slices) == 3, f"woke {len(clock.slices)} slices in, not at the first after the signal"
    assert clock.now == pytest.approx(3 * WAKE_SLICE, abs=1e-9)
    assert stop.wait(0.0) and len(clock.slices) == 3  # already requested: no wait at all


def test_a_sigint_inside_a_finalizer_is_a_stop_request_not_a_lost_keyboard_interrupt() -> None:
    """bringup's loop runs rclpy's Future.__del__ under the garbage collector: a KeyboardInterrupt
    raised in a finalizer is printed as "Exception ignored" and lost, and bringup ran on for good.
    With StopRequest as the handler the SIGINT is a flag wherever it lands."""
    stop = StopRequest()
    previous = signal.signal(signal.SIGINT, stop)
    try:

        class Finalized:
            cycle: object = None

            def __del__(self) -> None:
                signal.raise_signal(signal.SIGINT)

        garbage = Finalized()
        garbage.cycle = garbage  # only the collector frees it
        del garbage
        gc.collect()
        assert stop.requested
    finally:
        signal.signal(signal.SIGINT, previous)


# A main thread that calls stop.set() over and over (as spin's finally does once) while SIGINTs
# arrive every millisecond: with a handler that takes the Event's lock, one of them lands inside
# set() and the process hangs; it must finish its loop and exit. The loop ends on a count of
# handled signals, not on a clock: each pass sees whether the handler ran since the last one
# (its flag, cleared again), and it stops once HANDLED passes have seen one.
HANDLED = 1000
SET_UNDER_SIGNALS = f"""
import signal
from walker_sim.ros_runtime import StopRequest
stop = StopRequest()
signal.signal(signal.SIGINT, stop)
print("ready", flush=True)
calls = handled = 0
while handled < {HANDLED}:
    stop.set()
    calls += 1
    if stop._signalled:
        handled += 1
        stop._signalled = False
signal.signal(signal.SIGINT, signal.SIG_IGN)  # the signals still coming must not end the exit
print("done", handled, calls, flush=True)
"""


def test_sigints_landing_while_the_main_thread_sets_the_stop_request_do_not_hang_it() -> None:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen(
        [sys.executable, "-c", SET_UNDER_SIGNALS], env=env, stdout=subprocess.PIPE, text=True
    )
    assert proc.stdout is not None
    try:
        assert proc.stdout.readline() == "ready\n"
        sent, deadline = 0, time.monotonic() + 30.0
        while proc.poll() is None and time.monotonic() < deadline:
            proc.send_signal(signal.SIGINT)
            sent += 1
            time.sleep(0.001)
        assert proc.poll() is not None, f"the process hung after {sent} SIGINTs (handler deadlock)"
        out = proc.stdout.read()
        assert proc.returncode == 0 and out.startswith("done"), (proc.returncode, out)
        handled, calls = (int(n) for n in out.split()[1:3])
        # the signals did arrive during the loop: HANDLED of them, each between two set() calls
        assert handled == HANDLED and calls >= HANDLED and sent >= HANDLED, (out, sent)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


PROBE = """
import ctypes, json, os, sys
from walker_sim.ros_runtime import PARENT_VARIABLE, StopRequest, stop_with_parent
stop = StopRequest()
got = stop_with_parent(stop)
sig = ctypes.c_int(-1)
ctypes.CDLL(None).prctl(2, ctypes.byref(sig), 0, 0, 0)  # PR_GET_PDEATHSIG
print(json.dumps({"parent": got, "stop": stop.requested, "pdeathsig": sig.value,
                  "left": PARENT_VARIABLE in os.environ}))
"""


def _probe(value: str | None) -> dict[str, object]:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    env.pop("WALKER_STOP_WITH_PARENT", None)
    if value is not None:
        env["WALKER_STOP_WITH_PARENT"] = value
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    result: dict[str, object] = json.loads(out.stdout)
    return result


def test_the_named_parent_arms_sigterm_and_the_variable_is_not_inherited() -> None:
    got = _probe(str(os.getpid()))  # the probe's parent is this process
    assert got == {"parent": os.getpid(), "stop": False, "pdeathsig": int(signal.SIGTERM), "left": False}


def test_a_parent_that_is_already_gone_stops_the_node_at_once() -> None:
    # the probe's parent is this process, not pid 1: as if bringup had died before the node armed
    got = _probe("1")
    assert got["stop"] is True and got["parent"] == 1


def test_unset_or_malformed_changes_nothing() -> None:
    for value in (None, "", "bringup", "-5", "12x"):
        got = _probe(value)
        assert got == {"parent": None, "stop": False, "pdeathsig": 0, "left": False}, value


def test_a_sigkilled_parent_stops_its_node(tmp_path: Path) -> None:
    """A middle process starts a node-like child (a loop on the stop request, as the nodes'), then
    is SIGKILLed: the child's stop request is set by the parent-death SIGTERM, and it says so."""
    said = tmp_path / "said"
    child = (
        "import signal, sys\n"
        "from walker_sim.ros_runtime import StopRequest, stop_with_parent\n"
        "stop = StopRequest(); signal.signal(signal.SIGTERM, stop)\n"
        "armed = stop_with_parent(stop) is not None\n"
        f"open({str(said)!r}, 'w').write(f'armed={{armed}} ')\n"
        f"open({str(said)!r}, 'a').write('stopped' if stop.wait(60) else 'ran on')\n"
    )
    middle = (
        "import os, subprocess, sys, time\n"
        "env = dict(os.environ, WALKER_STOP_WITH_PARENT=str(os.getpid()))\n"
        f"p = subprocess.Popen([sys.executable, '-c', {child!r}], env=env, start_new_session=True)\n"
        "print(p.pid, flush=True)\n"
        "time.sleep(120)\n"
    )
    env = dict(os.environ, PYTHONPATH=str(REPO))
    mid = subprocess.Popen([sys.executable, "-c", middle], env=env, stdout=subprocess.PIPE, text=True)
    assert mid.stdout is not None
    pid = int(mid.stdout.readline())
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not said.is_file():  # past stop_with_parent
            time.sleep(0.05)
        mid.kill()
        mid.wait()
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and _alive(pid):
            time.sleep(0.05)
        assert not _alive(pid), "the node outlived its SIGKILLed parent"
        assert said.read_text() == "armed=True stopped"
    finally:
        if _alive(pid):
            os.kill(pid, signal.SIGKILL)


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_undeclared_overrides_are_the_ones_rclpy_would_ignore(ros_domain: Callable[[int], object]) -> None:
    # rclpy keeps a node's overrides in a private attribute: this pins that it still does
    from rclpy.node import Node

    ctx = ros_domain(195)
    params = REPO / "config" / "walker.yaml"  # per-node sections: none of them is for 'probe'
    node = Node(
        "probe",
        context=ctx,
        cli_args=["--ros-args", "-p", "rat:=250.0", "-p", "rate:=500.0", "--params-file", str(params)],
    )
    try:
        node.declare_parameter("rate", 1.0)
        assert ros_runtime.undeclared_overrides(node) == ["rat"]
        warned: list[str] = []
        node.get_logger().warning = warned.append  # type: ignore[method-assign]
        assert ros_runtime.warn_undeclared_overrides(node) == ["rat"]
        assert warned == [
            "parameter 'rat' (from -p or a params file) is not a parameter of this node: ignored; "
            "did you mean 'rate'?"
        ]
    finally:
        node.destroy_node()  # type: ignore[no-untyped-call]


def test_a_node_started_with_a_misspelt_parameter_says_so() -> None:
    # as a user starts it: `walker run analysis` with a typo and a gain the analysis node has not
    env = dict(
        os.environ, PYTHONPATH=str(REPO), ROS_DOMAIN_ID="195", ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"
    )
    args = ["--ros-args", "-r", "__ns:=/probe", "-p", "publish_evry:=2", "-p", "phi:=0.1"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "walker_analysis.cli", "run", "analysis", *args],
        env=env,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stderr is not None
    lines: list[str] = []
    try:
        while len([line for line in lines if "is not a parameter of this node" in line]) < 2:
            line = proc.stderr.readline()
            assert line, "".join(lines)  # the node ended before it warned
            lines.append(line)
    finally:
        proc.send_signal(signal.SIGINT)
        rest = proc.communicate(timeout=30)[1]
    warned = [line for line in lines if "is not a parameter of this node" in line]
    assert (
        "parameter 'phi' (from -p or a params file) is not a parameter of this node: ignored; its "
        in warned[0]
    )
    assert (
        warned[1]
        .rstrip()
        .endswith(
            "parameter 'publish_evry' (from -p or a params file) is not a parameter of this node: ignored; "
            "did you mean 'publish_every'?"
        )
    )
    assert proc.returncode == 0, "".join(lines) + rest
