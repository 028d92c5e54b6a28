"""Test helpers: start the stack's processes as a user would, and talk to them from a test node.

Every process is started with ``executables.command`` (``python -m <module> --ros-args ...`` from a
checkout, the installed script in an ament prefix), in its own session, with the test's
ROS_DOMAIN_ID and localhost-only discovery. ``Stack.close()`` (called by the fixtures in a
``finally``) SIGINTs, then kills, every child, whatever happened in the test.

Loaded by path (``load_stack_helpers``) from the test modules, because ``test`` is not a package.
"""

from __future__ import annotations

import json
import os
import shlex
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from walker_analysis import executables
from walker_sim.ros_contract import latched_qos, stream_qos

NAMESPACE = "/walker"
# s at one acknowledgement point after a frozen subscriber was resumed: the known hang (unfrozen,
# an acknowledgement point takes well under a second, a few seconds on a loaded machine)
FROZEN_HANG_S = 20.0
TESTER = "tester"


class Stack:
    """Child processes plus one in-process rclpy node (``tester``) in the stack's namespace."""

    def __init__(self, domain_id: int, namespace: str = NAMESPACE) -> None:
        assert 1 <= domain_id <= 200  # 150..170: the hardening tests
        self.domain_id = domain_id
        self.namespace = namespace
        self.env = executables.child_env(dict(os.environ))
        self.env["ROS_DOMAIN_ID"] = str(domain_id)
        self.env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        self.env.pop("ROS_STATIC_PEERS", None)
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self.logs: dict[str, Any] = {}
        self.ctx = Context()
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = Node(TESTER, namespace=namespace, context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.status: list[dict[str, Any]] = []
        self.strikes: list[dict[str, Any]] = []
        self.states: list[tuple[int, tuple[float, ...], tuple[float, ...], tuple[float, ...]]] = []
        self.node.create_subscription(String, "status", self._on_status, stream_qos(1000))
        self.node.create_subscription(String, "heel_strike", self._on_strike, stream_qos(1000))

    # --- processes ------------------------------------------------------------------------------
    def start(
        self,
        exe: str,
        name: str | None = None,
        params: dict[str, Any] | None = None,
        extra: list[str] | None = None,
        log_level: str = "warn",
    ) -> subprocess.Popen[bytes]:
        name = name or exe
        ros = [
            "--ros-args",
            "-r",
            f"__ns:={self.namespace}",
            "-r",
            f"__node:={name}",
            "--log-level",
            log_level,
        ]
        for k, v in (params or {}).items():
            ros += ["-p", f"{k}:={executables.ros_value(v)}"]
        ros += extra or []
        log_path = f"/tmp/compass_walker_test_{self.domain_id}_{name}.log"
        log = open(log_path, "wb")  # noqa: SIM115 - closed in close()
        self.logs[name] = (log, log_path)
        proc = subprocess.Popen(
            executables.command(exe, ros),
            env=self.env,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        self.procs[name] = proc
        return proc

    def start_process(self, name: str, argv: list[str]) -> subprocess.Popen[bytes]:
        """Any command as a child of the stack (its log, its teardown), e.g. a stranger's script."""
        log_path = f"/tmp/compass_walker_test_{self.domain_id}_{name}.log"
        log = open(log_path, "wb")  # noqa: SIM115 - closed in close()
        self.logs[name] = (log, log_path)
        proc = subprocess.Popen(
            argv, env=self.env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
        )
        self.procs[name] = proc
        return proc

    def start_container(self, nodes: list[tuple[str, str, dict[str, Any]]]) -> subprocess.Popen[bytes]:
        """The ``container`` executable (child ``container``) with (executable, node name, params) nodes."""
        argv: list[str] = []
        for exe, name, params in nodes:
            words = [exe, "--ros-args", "-r", f"__node:={name}"]
            for k, v in params.items():
                words += ["-p", f"{k}:={executables.ros_value(v)}"]
            argv += ["--node", shlex.join(words)]
        argv += ["--ros-args", "-r", f"__ns:={self.namespace}", "--log-level", "warn"]
        return self.start_process("container", executables.command("container", argv))

    def log_text(self, name: str) -> str:
        log, path = self.logs[name]
        log.flush()
        with open(path, encoding="utf-8", errors="replace") as f:
            return f.read()

    def stop(self, name: str, timeout: float = 10.0) -> int:
        proc = self.procs[name]
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        return proc.returncode

    def close(self) -> None:
        for name in list(self.procs):
            try:
                self.stop(name)
            except Exception:  # pragma: no cover - best effort cleanup
                self.procs[name].kill()
        for log, _ in self.logs.values():
            log.close()
        try:
            self.executor.shutdown()
            self.node.destroy_node()
        finally:
            rclpy.try_shutdown(context=self.ctx)

    # --- the tester node --------------------------------------------------------------------------
    def _on_status(self, msg: String) -> None:
        event = _json_object(msg.data)
        if event is not None:
            self.status.append(event)

    def _on_strike(self, msg: String) -> None:
        event = _json_object(msg.data)
        if event is not None:
            self.strikes.append(event)

    def record_states(self) -> None:
        """Collect every joint_states (stamp_ns, position, velocity, effort)."""

        def cb(msg: JointState) -> None:
            st = msg.header.stamp
            self.states.append(
                (
                    st.sec * 1_000_000_000 + st.nanosec,
                    tuple(msg.position),
                    tuple(msg.velocity),
                    tuple(msg.effort),
                )
            )

        self.node.create_subscription(JointState, "joint_states", cb, stream_qos(10000))

    def set_parameter(self, node: str, name: str, value: Any) -> tuple[bool, str]:
        """Set one parameter of a node through its set_parameters service: (successful, reason)."""
        from rcl_interfaces.msg import Parameter as ParameterMsg
        from rcl_interfaces.srv import SetParameters

        client = self.node.create_client(SetParameters, f"{node}/set_parameters")
        assert client.wait_for_service(timeout_sec=10.0)
        req = SetParameters.Request()
        req.parameters = [ParameterMsg(name=name, value=value)]
        future = client.call_async(req)
        assert self.spin_until(future.done, 10.0)
        result = future.result().results[0]
        return bool(result.successful), str(result.reason)

    def latched(self, topic: str) -> list[str]:
        out: list[str] = []
        self.node.create_subscription(String, topic, lambda m: out.append(m.data), latched_qos())
        return out

    def spin_until(self, pred: Callable[[], bool], timeout: float, what: str = "") -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if pred():
                return True
            self.executor.spin_once(timeout_sec=0.02)
            for name, proc in self.procs.items():
                if proc.poll() is not None and not pred():
                    code = proc.returncode
                    if code != 0:
                        raise AssertionError(
                            f"{name} died (exit code {code}):\n{self.log_text(name)[-3000:]}"
                        )
        return pred()

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.02)

    @staticmethod
    def bag_stamps(reader: Any, topic: str, msg_type: Any) -> list[int]:
        """The stamps [ns] of ``topic``'s messages in a bag (a Header's, or a Clock's clock)."""
        from rclpy.serialization import deserialize_message
        from rosgraph_msgs.msg import Clock

        out = []
        for m in reader.messages(topics=[topic]):
            msg = deserialize_message(m.data, msg_type)
            st = msg.clock if msg_type is Clock else msg.header.stamp
            out.append(st.sec * 1_000_000_000 + st.nanosec)
        return out

    def frozen_for(self, pid: int, seconds: float) -> None:
        """SIGSTOP process ``pid`` for ``seconds`` of spinning, then SIGCONT (also on failure)."""
        os.kill(pid, signal.SIGSTOP)
        try:
            self.spin_for(seconds)
        finally:
            os.kill(pid, signal.SIGCONT)

    def events(self, kind: str) -> list[dict[str, Any]]:
        return [e for e in self.status if e.get("event") == kind]

    def finished_after_freeze(self, timeout: float) -> dict[str, Any]:
        """The 'finished' event of a lockstep run after frozen_for() resumed a subscriber.

        In about 1 of 10 such runs Fast DDS 2.14's shared-memory transport never delivered to the
        resumed subscriber again, and the run stayed at one acknowledgement point for good (README,
        Known limits). The profile now keeps every participant off shared memory for receiving
        (walker_sim/data/fastdds_profile.xml: 0 of 52 hung, 4 of 54 before). That signature, held
        FROZEN_HANG_S at one point after the resume, fails at once, naming the tick (it used to
        be reported as an expected failure while the cause was unknown)."""

        def hung() -> bool:
            stats = self.events("stats")
            return bool(stats) and float(stats[-1].get("ack_waiting_s", 0.0)) > FROZEN_HANG_S

        self.spin_until(lambda: bool(self.events("finished")) or hung(), timeout)
        if not self.events("finished") and hung():
            last = self.events("stats")[-1]
            tails = {n: self.log_text(n).splitlines()[-8:] for n in self.logs}
            raise AssertionError(
                f"the acknowledgement hang after the resumed subscriber is back: held "
                f"{last['ack_waiting_s']:.0f} s at tick {last['tick']}; logs {tails}"
            )
        return self.wait_event("finished", 0.0)

    def wait_event(self, kind: str, timeout: float) -> dict[str, Any]:
        if not self.spin_until(lambda: bool(self.events(kind)), timeout):
            kinds = [e.get("event") for e in self.status]
            summary = {k: kinds.count(k) for k in dict.fromkeys(kinds)}
            others = [e for e in self.status if e.get("event") != "stats"]
            last = self.events("stats")[-1:]  # where the simulator was (tick, ack wait, rejections)
            tails = {n: self.log_text(n).splitlines()[-8:] for n in self.logs}
            raise AssertionError(
                f"no {kind!r} status event within {timeout} s; got {summary}, other events {others}, "
                f"last stats {last}, children's logs (last lines) {tails}"
            )
        return self.events(kind)[0]


REPO = Path(__file__).resolve().parents[2]


def record_bringup(bag: Path, domain: int, seconds: float = 6.0) -> Path:
    """A lockstep run of ``seconds`` of sim time recorded by ``walker bringup --record bag``."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env["PYTHONPATH"] = str(REPO)
    cmd = ["--duration", f"{seconds:g}", "--record", str(bag), "--quiet"]
    out = subprocess.run(
        [sys.executable, "-m", "walker_analysis.bringup", *cmd],
        env=env,
        capture_output=True,
        text=True,
        timeout=180,
        cwd=REPO,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    return bag


def _json_object(text: str) -> dict[str, Any] | None:
    """A JSON object, or None for anything else (the fuzz test publishes garbage on these topics)."""
    try:
        value = json.loads(text)
    except ValueError:
        return None
    return value if isinstance(value, dict) else None
