"""The shared controller node: one control law answering every joint_states with one command.

A law node is a wiring diagram:

* reads the simulator's latched ``model_description`` and rebuilds ``WalkerParameters.from_dict``
  + ``WalkerModel`` + the law (``walker_control.laws.make_law``), so the model cannot differ from
  the simulator's;
* subscribes ``joint_states`` and answers each message with one ``~/effort_command``
  (sensor_msgs/JointState, name + effort) stamped with the state's stamp;
* takes ``joint_states`` (both subscriptions) and ``model_description`` only from the node its
  read-only parameter ``simulator`` names (default "simulator", in the node's namespace), judged by
  publisher GID against the graph as the simulator judges commands (walker_sim.command_gate,
  walker_sim.ros_gid_subscription.held_from): anyone can publish a plausible state, and the
  simulator would apply the answer. Others' messages are refused, counted by (topic, sender),
  warned about at most once a second per topic and reported on /diagnostics. These subscriptions
  are served with their publisher GIDs by a raw wait set in their own thread
  (walker_sim.nodes.command_port), the simulator's when composed with it;
* ``phi``, ``mu`` and ``torque_limit`` are dynamic parameters, checked with the laws' own rule
  (walker_control.laws.check_gain: torque_limit in walker_sim.parameters.TORQUE_LIMIT's range, as
  every CLI and the simulator) and then by building the law with the new values (the law's
  ControlError is the rejection reason); at start-up a value out of range is one line, exit 2.

A law that cannot drive the simulator's feet (ctr or vpdw on semicircular feet) is a fatal
configuration error: it is logged as one clear line, nothing is published, and the process exits
with code 1.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any, ClassVar

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from walker_control.bootstrap import CHECK as BOOT_CHECK
from walker_control.bootstrap import Bootstrap
from walker_control.errors import ControlError
from walker_control.laws import DEFAULT_TORQUE_LIMIT, ControlLaw, check_gain, make_law
from walker_sim.command_gate import HeldUntilKnown, Refusals, ReportLimiter
from walker_sim.engine.warm import prime
from walker_sim.model import WalkerModel
from walker_sim.nodes.command_port import CommandPort
from walker_sim.parameters import TORQUE_LIMIT
from walker_sim.ros_contract import (
    ANKLE,
    COMMAND_SUFFIX,
    ERROR,
    HIP,
    JOINT_STATES_LAYOUT,
    OK,
    QUEUE_DEPTH,
    SIMULATOR_NODE,
    TOPIC_JOINT_STATES,
    TOPIC_MODEL,
    WARN,
    Diagnostics,
    ModelDescriptionError,
    history_qos,
    input_qos,
    latched_input_qos,
    lean_pub,
    parse_model_description,
    qualified,
    shorten,
    simulator_parameter_error,
)
from walker_sim.ros_gid_subscription import RECHECK_S, held_from
from walker_sim.ros_runtime import (
    RosArgumentsError,
    RosSession,
    explain_undeclared_parameters,
    help_requested,
    locked,
    spin,
)
from walker_sim.wire import JointStateLayout

EXIT_OK, EXIT_FATAL, EXIT_USAGE = 0, 1, 2
STALE_S = 2.0  # s without a joint state before /diagnostics warns
GRAPH_REFRESH = 0.05  # s: shortest interval between two graph look-ups of a topic's publishers
# the inputs taken from the simulator alone, as they are counted when refused
STATES, BOOTSTRAP, MODEL = "joint_states", "joint_states (bootstrap)", "model_description"


def _stamp_ns(msg: JointState) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


class ControllerNode(Node):
    """Base class: subclasses set ``law_name`` (passive | vpdw | ctr | uvpdw) and ``gains``."""

    law_name: ClassVar[str]
    gains: ClassVar[tuple[str, ...]] = ()  # which of phi, mu the law uses

    def __init__(self, node_name: str | None = None, *, state_port: Any = None, **kwargs: Any) -> None:
        """``state_port``: a :class:`walker_sim.nodes.command_port.CommandPort` of a simulator in
        this process (walker_control.nodes.container), whose thread then takes this node's
        simulator inputs; None (its own process): a port of its own does, in its own thread."""
        super().__init__(node_name or f"{self.law_name}_controller", **kwargs)
        prime()  # the compiled law loaded now, not at the first state it must answer
        self.log = self.get_logger()  # type: ignore[no-untyped-call]
        self.lock = threading.RLock()
        self.fatal: str | None = None
        self.model: WalkerModel | None = None
        self.law: ControlLaw | None = None
        self.description: dict[str, Any] | None = None
        self.answered = 0
        self.ignored = 0  # joint_states received before the model description
        self._ignored = ReportLimiter(1.0)  # unusable inputs, per kind
        defaults = {"phi": 0.01, "mu": 2.5, "torque_limit": DEFAULT_TORQUE_LIMIT}
        texts = {
            "phi": "virtual slope angle [rad]",
            "mu": "torque ratio u1 / u2 of the CTR formula",
            "torque_limit": f"law-side torque clip [N m], in {TORQUE_LIMIT.range_text()}",
        }
        for name in (*self.gains, "torque_limit"):
            try:
                self.declare_parameter(name, defaults[name], ParameterDescriptor(description=texts[name]))
            except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
                raise ControlError(f"{name}: wrong parameter type: expected a double ({exc})") from None
        self.values: dict[str, float] = {
            n: self.get_parameter(n).value for n in (*self.gains, "torque_limit")
        }
        self._check_gains(self.values)
        self.simulator = self._declare_simulator()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        explain_undeclared_parameters(self)

        # The command as pre-serialized CDR (walker_sim.wire): stamp and torques patched per tick.
        self._cmd_layout = JointStateLayout((ANKLE, HIP), 0, 0, 2)
        self._hip_index = 1
        self._pending: JointState | None = None
        # effort_command out (pre-serialized CDR), transient_local as the simulator's per-tick
        # topics: a recorder whose subscription this writer matches late (the graph knew it, so
        # tick 0 went ahead) still gets the first commands, from the history a reliable writer
        # keeps anyway (44 of 500 were lost once). Commit ca0dd3b had made them volatile after a
        # frozen recorder hung 1 in ~4 lockstep runs beside two CPU hogs: that was Fast DDS's
        # shared-memory race (fastdds_profile.xml); with the UDP profile the frozen-recorder tests
        # passed 12 of 12 runs beside two hogs (2026-12-22).
        self.pub = lean_pub(self, JointState, f"~/{COMMAND_SUFFIX}", history_qos(QUEUE_DEPTH))
        self._last_stamp = -1
        self._recent: deque[int] = deque(maxlen=8)  # stamps answered last
        self._boot: Bootstrap[JointState] = Bootstrap(time.monotonic())  # walker_control.bootstrap
        self._bootstrap_timer = self.create_timer(BOOT_CHECK, self._check_bootstrap)
        self.clipped = 0
        self._rx_wall = -math.inf
        self._diag_answered = self._diag_clipped = 0
        self._diag_wall = time.monotonic()
        self.refusals = Refusals(self.simulator)  # inputs not from the simulator, not handed on
        # The simulator's inputs as raw CDR with their publisher GIDs (rclpy's executors give no
        # GID), each held until the graph places its publisher (a restarted simulator: new GIDs).
        topics = {STATES: TOPIC_JOINT_STATES, BOOTSTRAP: TOPIC_JOINT_STATES, MODEL: TOPIC_MODEL}
        self._from_sim = {k: held_from(self, t, self.simulator, GRAPH_REFRESH) for k, t in topics.items()}
        self._handlers: dict[str, Callable[[bytes], None]] = {
            STATES: self._on_state_raw,
            BOOTSTRAP: self._on_bootstrap_raw,
            MODEL: self._on_model_raw,
        }
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(RECHECK_S, self._recheck_held, clock=steady)
        self.diagnostics = Diagnostics(self, self._diagnostics)
        # Composed (walker_control.nodes.container): the simulator's command thread takes this
        # node's joint_states too, so that one thread runs the tick, the law and the next tick.
        self._own_port = state_port is None
        self.port: CommandPort = (
            CommandPort(self, f"{self.get_name()}-inputs") if self._own_port else state_port
        )
        with self.lock:  # a composed port's thread serves these at once: after every attribute
            self.port.add(TOPIC_MODEL, String, latched_input_qos(), self._gated(MODEL), self)
            # keep-all, as every subscription that hands on one node's messages only: a stranger's
            # burst larger than a keep-last depth pushed the state to answer out before it was taken
            self.port.add(TOPIC_JOINT_STATES, JointState, input_qos(), self._gated(STATES), self)
            # A controller that (re)starts while a lockstep run waits for it needs the state already
            # published: a transient_local subscription gets it from the simulator's transient_local
            # writer's history, once (walker_control.bootstrap says which state it answers).
            self._bootstrap: Any = self.port.add(
                TOPIC_JOINT_STATES, JointState, latched_input_qos(), self._gated(BOOTSTRAP), self
            )
        if self._own_port:
            self.port.start()

    # --- parameters ---------------------------------------------------------------------------
    def _declare_simulator(self) -> str:
        """The read-only ``simulator`` parameter, checked, as a fully qualified node name."""
        text = "the node whose joint_states and model_description count (read-only): a node name in "
        text += "this node's namespace or fully qualified (/ns/name)"
        descriptor = ParameterDescriptor(description=text, read_only=True)
        try:
            value = self.declare_parameter("simulator", SIMULATOR_NODE, descriptor).value
        except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
            raise ControlError(
                f"simulator: wrong parameter type: expected a string, a node name ({exc})"
            ) from None
        why = simulator_parameter_error(value)
        if why is not None:
            raise ControlError(why)
        return qualified(value, self.get_namespace())

    def _check_gains(self, values: dict[str, float]) -> None:
        """Validate gains without a model (the model only adds the feet check)."""
        for name, v in values.items():
            if isinstance(v, bool) or not isinstance(v, float) or not math.isfinite(v):
                raise ControlError(f"{name}={v!r}: expected a finite double")
            check_gain(name, v)  # the laws' ranges; torque_limit's is walker_sim.parameters'

    def _build(self, values: dict[str, float]) -> ControlLaw:
        assert self.model is not None
        return make_law(
            self.law_name,
            self.model,
            phi=values.get("phi", 0.01),
            mu=values.get("mu", 2.5),
            torque_limit=values["torque_limit"],
        )

    @locked
    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        values = dict(self.values)
        for p in params:
            if p.name not in values:
                continue  # use_sim_time and friends: not ours to judge
            values[p.name] = p.value
        try:
            self._check_gains(values)
            law = self._build(values) if self.model is not None else None
        except ControlError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        changed = {k: v for k, v in values.items() if self.values.get(k) != v}
        self.values = values
        if law is not None:
            self.law = law
        if changed:
            self.log.info(f"{self.law_name}: {', '.join(f'{k}={v:g}' for k, v in changed.items())}")
        return SetParametersResult(successful=True)

    # --- callbacks ---------------------------------------------------------------------------
    @locked
    def _on_model(self, msg: String) -> None:
        # Anyone can publish on model_description: a message that is not a model description is
        # refused with a (rate-limited) warning and the current model stays.
        try:
            params, desc = parse_model_description(msg.data)
        except ModelDescriptionError as exc:
            self._warn("model", f"ignored a model_description that is not one: {shorten(str(exc), 200)}")
            return
        if desc == self.description:
            return
        self.description = desc
        self.model = WalkerModel(params)
        try:
            self.law = self._build(self.values)
        except ControlError as exc:
            self.law = None
            self._die(str(exc))
            return
        hip_only = not params.feet.has_ankle_actuator
        names = (HIP,) if hip_only else (ANKLE, HIP)
        self._cmd_layout = JointStateLayout(names, 0, 0, len(names))
        self._hip_index = len(names) - 1
        gains = ", ".join(f"{k}={v:g}" for k, v in self.values.items())
        self.log.info(f"{self.law_name} law on {params.feet.value} feet (R={params.radius:g} m): {gains}")
        pending, self._pending = self._pending, None
        if pending is not None:
            self._on_state(pending)

    def _warn(self, reason: str, message: str) -> None:
        """Count an ignored input; warn at most once a second per reason, with the count."""
        n = self._ignored.count(reason, time.perf_counter())
        if n is not None:
            self.log.warning(f"{message} ({n} so far)")

    def _gated(self, key: str) -> Callable[[bytes, bytes], None]:
        """The port's callback for input ``key``: the simulator's messages on to their handler."""
        held, handle = self._from_sim[key], self._handlers[key]

        def on_data(data: bytes, gid: bytes) -> None:
            with self.lock:
                held.take(gid, data, time.perf_counter(), handle)
                if held.dropped:
                    self._refused(key, held)

        return on_data

    @locked
    def _recheck_held(self) -> None:
        """Hand on what waited for the graph to place its publisher, refuse what it placed elsewhere."""
        now = time.perf_counter()
        for key, held in self._from_sim.items():
            if len(held):
                for each in held.recheck(now):
                    self._handlers[key](each)
            if held.dropped:
                self._refused(key, held)

    def _refused(self, key: str, held: HeldUntilKnown[bytes]) -> None:
        now = time.perf_counter()
        for who, n in held.pop_dropped():
            warning = self.refusals.add(key, who, n, now)
            if warning is not None:
                self.log.warning(warning)

    def _on_model_raw(self, data: bytes) -> None:
        try:
            msg = deserialize_message(data, String)
        except Exception as exc:  # rclpy's RMWError: bytes that are no String
            self._warn(
                "model", f"ignored model_description bytes that do not deserialize: {shorten(str(exc), 120)}"
            )
            return
        self._on_model(msg)

    def _on_bootstrap_raw(self, data: bytes) -> None:
        msg = self._deserialize(data)
        if msg is not None:
            self._on_bootstrap(msg)

    def _deserialize(self, data: bytes) -> JointState | None:
        """rclpy's deserialization of joint_states bytes; None (and a warning) if they are none."""
        try:
            return deserialize_message(data, JointState)
        except Exception as exc:  # rclpy's RMWError (a RuntimeError): bytes that are no JointState
            self._warn(
                "state", f"ignored joint_states bytes that do not deserialize: {shorten(str(exc), 120)}"
            )
            return None

    @locked
    def _on_bootstrap(self, msg: JointState) -> None:
        self._boot.offer(_stamp_ns(msg), msg, time.monotonic())

    @locked
    def _check_bootstrap(self) -> None:
        """Answer the bootstrap's newest state when due; drop its subscription when it goes."""
        answer, drop = self._boot.check(time.monotonic())
        if answer is not None and answer[0] > self._last_stamp:
            self._on_state(answer[1])
        if drop:
            if self._bootstrap is not None:
                self.port.remove(self._bootstrap)
                self._bootstrap = None
            self._from_sim.pop(BOOTSTRAP, None)
            self.destroy_timer(self._bootstrap_timer)

    @locked
    def _diagnostics(self) -> tuple[bytes, str, dict[str, Any]]:
        """/diagnostics: ERROR when the law cannot run, WARN when no state comes or torques clip."""
        now = time.monotonic()
        span = max(now - self._diag_wall, 1e-9)
        rate = (self.answered - self._diag_answered) / span
        clipped = self.clipped - self._diag_clipped
        self._diag_answered, self._diag_clipped, self._diag_wall = self.answered, self.clipped, now
        values: dict[str, Any] = {
            "law": self.law_name,
            **self.values,
            "commands_per_s": rate,
            "commands": self.answered,
            "clipped": self.clipped,
            "model": "received" if self.model is not None else "waiting for model_description",
            "simulator": self.simulator,
            **self.refusals.values(),
        }
        fresh = self.refusals.fresh()
        if self.fatal is not None:
            return ERROR, self.fatal, values
        if self.model is None:
            return WARN, "waiting for the simulator's model_description", values
        if now - self._rx_wall > STALE_S:
            return WARN, f"no joint_states for {min(now - self._rx_wall, 1e9):.1f} s", values
        if fresh:
            return WARN, f"{fresh} messages not from {self.simulator} refused in the last second", values
        if clipped:
            return WARN, f"{clipped} commands clipped at torque_limit in the last second", values
        return OK, f"{self.law_name}: {rate:.0f} commands/s", values

    def failed(self) -> bool:
        """The law cannot run, or this node's own input thread ended with an error."""
        return self.fatal is not None or (self._own_port and self.port.error is not None)

    def stop_inputs(self) -> None:
        """End this node's own input thread (composed, the simulator's port is the container's)."""
        if self._own_port:
            self.port.close()

    def destroy_node(self) -> None:
        self.stop_inputs()
        super().destroy_node()  # type: ignore[no-untyped-call]

    def _die(self, message: str) -> None:
        self.fatal = message
        self.log.error(f"{self.get_name()}: {message}")

    @locked
    def _on_state_raw(self, data: bytes) -> None:
        """joint_states as CDR bytes: the simulator's layout at fixed offsets, anything else via
        rclpy.serialization (a message that does not deserialize is ignored, with a warning)."""
        self._boot.live = True
        parsed = JOINT_STATES_LAYOUT.parse(data)
        if parsed is not None and self.law is not None:
            sec, nanosec, v = parsed
            self._answer(sec, nanosec, v[0], v[1], v[2], v[3])
            return
        try:
            msg = deserialize_message(data, JointState)
        except Exception as exc:  # rclpy raises a bare RuntimeError-like _rclpy error
            self._warn(
                "state", f"ignored joint_states bytes that do not deserialize: {shorten(str(exc), 120)}"
            )
            return
        self._on_state(msg)

    @locked
    def _on_state(self, msg: JointState) -> None:
        if self.law is None:
            # Before the model: keep the latest state and answer it once the law exists (in
            # lockstep the simulator is waiting for exactly that answer).
            self.ignored += 1
            self._pending = msg
            return
        pos, vel = msg.position, msg.velocity
        if len(pos) < 2 or len(vel) < 2:
            self._warn("state", f"ignored a joint_states with {len(pos)} positions, {len(vel)} velocities")
            return
        st = msg.header.stamp
        self._answer(int(st.sec), int(st.nanosec), pos[0], pos[1], vel[0], vel[1])

    def _answer(self, sec: int, nanosec: int, t1: float, th: float, d1: float, dh: float) -> None:
        """Publish the law's command for the state stamped (sec, nanosec), once per stamp."""
        law = self.law
        assert law is not None
        ns = sec * 1_000_000_000 + nanosec
        if ns in self._recent:
            return  # the same state from both subscriptions (bootstrap overlap): answered once
        t2, d2 = t1 - th, d1 - dh  # theta2 = theta1 - theta_H
        if not (math.isfinite(t1) and math.isfinite(t2) and math.isfinite(d1) and math.isfinite(d2)):
            self._warn("state", "ignored a joint_states with a non-finite position or velocity")
            return
        try:
            u1, u2, clipped = law.torque_flagged(t1, t2, d1, d2)
        except (ArithmeticError, ValueError) as exc:  # e.g. cos() of a huge angle
            self._warn("state", f"ignored a joint_states the law cannot evaluate: {exc}")
            return
        # Only a state that is answered counts as seen: a bad one must not shadow the real one.
        self._last_stamp = ns
        self._recent.append(ns)
        if clipped:
            self.clipped += 1
        effort = (u1, u2) if self._hip_index else (u2,)
        self.pub.publish(self._cmd_layout.pack(sec, nanosec, effort))
        self.answered += 1
        self._rx_wall = time.monotonic()


def controller_help(cls: type[ControllerNode]) -> str:
    gains = ", ".join(f"{g} (double)" for g in cls.gains) or "none"
    return (
        f"usage: {cls.law_name}_controller [-h] "
        "[--ros-args -r __ns:=/walker -r __node:=NAME -p NAME:=VALUE]\n\n"
        f"{(cls.__doc__ or '').strip()}\n\n"
        f"dynamic parameters: {gains}, torque_limit (double, N m, in {TORQUE_LIMIT.range_text()})\n"
        "read-only parameter: simulator (string, default simulator): the node whose inputs count\n"
        "subscribes joint_states and the latched model_description (the simulator's only); "
        "publishes ~/effort_command\n"
        "exit codes: 0 stopped normally, 1 law unusable for the simulator's model, 2 invalid parameters\n"
    )


def run_controller(cls: type[ControllerNode], argv: Sequence[str] | None = None) -> int:
    """The body of every controller's main(): build, spin until Ctrl-C or a fatal error."""
    args = list(sys.argv if argv is None else argv)
    if help_requested(args):
        print(controller_help(cls), end="")
        return EXIT_OK
    try:
        with RosSession(args) as stop:
            node: ControllerNode | None = None
            try:
                try:
                    node = cls()
                except ControlError as exc:
                    print(f"{cls.law_name}_controller: error: {exc}", file=sys.stderr)
                    return EXIT_USAGE
                spin(node, stop, until=lambda: node is not None and node.failed(), on_stop=node.stop_inputs)
                if node.port.error is not None:
                    print(
                        f"{cls.law_name}_controller: its input thread failed: {node.port.error!r}",
                        file=sys.stderr,
                    )
                return EXIT_FATAL if node.failed() else EXIT_OK
            finally:
                if node is not None:  # only after the executor stopped (ros_runtime)
                    node.destroy_node()
    except RosArgumentsError as exc:
        print(f"{cls.law_name}_controller: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
