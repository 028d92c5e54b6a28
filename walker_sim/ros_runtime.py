"""What every node's main() shares: ROS start-up, a stop request from SIGINT/SIGTERM, spinning.

Not physics: with ros_contract.py and nodes/, the only part of walker_sim that imports rclpy.

rclpy's default SIGINT handler shuts the context down under a running executor: a take() in
flight fails, and with a second executor thread the teardown raced the spinning thread (one
segfault in a bringup stop was seen that way). Here the signals only set a flag; the spin loops
poll it (every 0.1 s at most), stop their executors and join the background thread, and only
then does main() destroy its nodes and shut the context down.
"""

from __future__ import annotations

import difflib
import faulthandler
import importlib
import os
import signal
import threading
import time
from collections.abc import Callable, Sequence
from functools import wraps
from pathlib import Path
from types import FrameType, TracebackType
from typing import Any, TypeVar, cast

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.duration import Duration
from rclpy.exceptions import ParameterNotDeclaredException
from rclpy.executors import ExternalShutdownException
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import ok, try_shutdown

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
# Every thread's Python stack to stderr, the process running on: what bringup asks of a node that
# ignored SIGINT before it terminates it (walker_analysis.bringup_run), so that a hang at the end
# of a run leaves its evidence in the log (`kill -USR1 <pid>` by hand, too).
STACKS_SIGNAL = signal.SIGUSR1
POLL_PERIOD = 0.1  # s: how long a spin loop may take to notice a stop request
FLUSH_TIMEOUT = 8.0  # s: how long a stopping node waits for its reliable data to be acknowledged
# Set by a parent that starts nodes in sessions of their own (walker bringup): its pid. The node
# then stops (as on SIGTERM) when that parent dies, even by SIGKILL, instead of running on for good.
PARENT_VARIABLE = "WALKER_STOP_WITH_PARENT"
PR_SET_PDEATHSIG = 1  # linux/prctl.h


class RosArgumentsError(ValueError):
    """rcl refused the command line (a malformed --ros-args section)."""


WAKE_SLICE = 0.02  # s: how long StopRequest.wait may take to see a signal's request


class StopRequest:
    """Set by SIGINT/SIGTERM (or by code); spin and playback loops poll :attr:`requested`.

    The signal handler takes no lock. Python runs it in the main thread between two bytecodes,
    and that can be inside this object's own ``set()`` (spin's ``finally``), which holds the
    Event's non-reentrant lock: a handler that set the Event waited on that lock for good, and the
    node ignored every later SIGINT and SIGTERM (3 of 99 realtime bench runs, until bringup killed
    the simulator; its SIGUSR1 stacks showed Event.set inside Event.set). So the handler only
    stores a flag, and :meth:`wait` looks at it every WAKE_SLICE.
    """

    def __init__(self) -> None:
        self._event = threading.Event()
        self._signalled = False  # set by the handler: one attribute store, no lock

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        self._signalled = True

    def set(self) -> None:
        self._event.set()

    @property
    def requested(self) -> bool:
        return self._signalled or self._event.is_set()  # is_set() takes no lock

    def wait(self, timeout: float) -> bool:
        """Sleep up to ``timeout`` s, waking early on a stop request; True if one came."""
        deadline = time.monotonic() + timeout
        while not self.requested:
            left = deadline - time.monotonic()
            if left <= 0.0:
                return False
            self._event.wait(min(left, WAKE_SLICE))
        return True


FASTDDS_PROFILE = Path(__file__).resolve().parent / "data" / "fastdds_profile.xml"
PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


PUBLICATION_MODE = "RMW_FASTRTPS_PUBLICATION_MODE"


def use_fastdds_profile() -> None:
    """Load walker_sim/data/fastdds_profile.xml (5 ms heartbeats) unless the user chose a profile,
    and publish synchronously unless the user chose a mode (RMW_FASTRTPS_PUBLICATION_MODE).

    Synchronous: ``publish()`` hands the sample to the transport in the calling thread, not to
    rmw_fastrtps's asynchronous flow-controller thread (the default), which costs a thread
    wake-up per message; measured on the stack (bench/stack_bench.py): the controller's CPU per
    tick 370-400 -> 195-225 us, the simulator's 530-800 -> 355-410 us. The stack's messages are
    small (no fragmentation, which is what asynchronous mode is for).

    Must run before the process's first DDS participant exists (rclpy.init).
    """
    if not any(os.environ.get(v) for v in PROFILE_VARIABLES) and FASTDDS_PROFILE.is_file():
        os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(FASTDDS_PROFILE)
    os.environ.setdefault(PUBLICATION_MODE, "SYNCHRONOUS")


class RosSession:
    """``with RosSession(argv) as stop:`` -- rclpy.init without rclpy's signal handlers,
    SIGINT/SIGTERM -> ``stop``, STACKS_SIGNAL -> every thread's stack on stderr, and the previous
    handlers and a context shutdown on exit."""

    def __init__(self, args: Sequence[str]) -> None:
        self.args = list(args)
        self.stop = StopRequest()
        self._previous: dict[int, Any] = {}

    def __enter__(self) -> StopRequest:
        use_fastdds_profile()
        try:
            rclpy.init(args=self.args, signal_handler_options=SignalHandlerOptions.NO)
        except Exception as exc:  # rcl's own message names the bad argument
            raise RosArgumentsError(f"invalid ROS arguments: {exc}") from None
        self._previous = {sig: signal.signal(sig, self.stop) for sig in STOP_SIGNALS}
        faulthandler.register(STACKS_SIGNAL, all_threads=True)
        stop_with_parent(self.stop)
        return self.stop

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        faulthandler.unregister(STACKS_SIGNAL)
        try_shutdown()


def stop_with_parent(stop: StopRequest, environ: dict[str, str] | None = None) -> int | None:
    """When PARENT_VARIABLE names this process's parent: SIGTERM (a stop request) when it dies.

    The kernel's parent-death signal (prctl PR_SET_PDEATHSIG), set after the SIGTERM handler, so
    the node stops in order (the recorder closes its bag). A parent that died before the call is
    seen by the pid check (we were re-parented): stop at once. The variable is taken out of the
    environment, so the node's own children do not inherit it. Returns the parent's pid, or None
    when the variable is unset, malformed (ignored: it is ours, not a user's), or not on Linux.
    """
    env = os.environ if environ is None else environ
    text = env.pop(PARENT_VARIABLE, None)
    if text is None or not text.strip().isdigit():
        return None
    parent = int(text)
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) != 0:
            return None
    except (OSError, AttributeError):  # no prctl: not Linux
        return None
    if os.getppid() != parent:
        stop.set()
    return parent


def parameter_validator(
    validate: Callable[[str, Any], str | None],
) -> Callable[[list[Parameter]], SetParametersResult]:
    """An on-set-parameters callback from ``validate(name, value) -> reason or None``: the first
    rejected parameter refuses the whole set, with its reason."""

    def on_set(parameters: list[Parameter]) -> SetParametersResult:
        for parameter in parameters:
            reason = validate(parameter.name, parameter.value)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    return on_set


class UndeclaredParameterError(ParameterNotDeclaredException):
    """Setting a parameter the node never declared: names it and lists the declared ones.

    (rclpy's own exception says "Invalid access to undeclared parameter(s): []": it builds its
    list from a generator that its any() check has already consumed.)
    """

    def __init__(self, node_name: str, undeclared: Sequence[str], declared: Sequence[str]) -> None:
        names = ", ".join(repr(n) for n in undeclared)
        Exception.__init__(
            self,
            f"{node_name} has no parameter {names} (it cannot be declared at runtime); "
            f"declared parameters: {', '.join(sorted(declared))}",
        )
        self.undeclared = list(undeclared)


def explain_undeclared_parameters(node: Node) -> None:
    """Make set_parameters on an undeclared name fail with :class:`UndeclaredParameterError`.

    A pre-set callback runs before rclpy's own undeclared check; the parameter services turn a
    ParameterNotDeclaredException into the result's reason, so a client sees the message.
    """

    def pre_set(parameters: list[Parameter]) -> list[Parameter]:
        undeclared = [p.name for p in parameters if not node.has_parameter(p.name)]
        if undeclared:
            declared = node.list_parameters([], 0).names
            raise UndeclaredParameterError(node.get_fully_qualified_name(), undeclared, declared)
        return parameters

    node.add_pre_set_parameters_callback(pre_set)


def import_message_type(type_name: str) -> Any:
    """``pkg/msg/Type`` -> the generated Python class (ImportError/AttributeError when absent)."""
    package, namespace, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.{namespace}"), name)


def undeclared_overrides(node: Node) -> list[str]:
    """The parameter overrides given to ``node`` (``-p``, ``--params-file``) that name none of its
    parameters, sorted: rclpy ignores them without a word (a typo such as ``-p rat:=250`` leaves
    the default in force)."""
    overrides: dict[str, Any] = getattr(node, "_parameter_overrides", {})  # rclpy keeps no public view
    return sorted(name for name in overrides if not node.has_parameter(name))


def warn_undeclared_overrides(node: Node) -> list[str]:
    """Log one warning per :func:`undeclared_overrides` entry (with the closest parameter name, if
    one is close); the names. For each node's main once the node has declared its parameters."""
    names = undeclared_overrides(node)
    declared = list(node.list_parameters([], 0).names) if names else []
    for name in names:
        close = difflib.get_close_matches(name, declared, n=1)
        hint = (
            f"; did you mean {close[0]!r}?" if close else f"; its parameters: {', '.join(sorted(declared))}"
        )
        node.get_logger().warning(  # type: ignore[no-untyped-call]
            f"parameter {name!r} (from -p or a params file) is not a parameter of this node: ignored{hint}"
        )
    return names


def flush_publishers(nodes: Sequence[Node], timeout: float = FLUSH_TIMEOUT) -> list[str]:
    """Wait (bounded) until every reliable publisher of ``nodes`` has all its data acknowledged;
    the topics whose data was not all acknowledged within ``timeout`` s (empty: all was).

    A process that exits with samples still unacknowledged takes them with it: a recorder that
    lags a few hundred ticks behind a fast lockstep run would lose the end of the run.
    """
    deadline = time.monotonic() + timeout
    unacked: list[str] = []
    for node in nodes:
        for publisher in node.publishers:
            # at least 1 ns once the deadline has passed: a check, never rmw's "wait forever"
            remaining = max(1, int((deadline - time.monotonic()) * 1e9))
            if not publisher.wait_for_all_acked(Duration(nanoseconds=remaining)):
                unacked.append(publisher.topic_name)
    return unacked


def unacknowledged_text(topics: Sequence[str], timeout: float = FLUSH_TIMEOUT) -> str:
    """The warning of a node that stops with data some reader has not acknowledged."""
    names = ", ".join(sorted(set(topics)))
    return (
        f"stopping with data not acknowledged by every reader within {timeout:g} s on {names}: "
        "a reader that lags may miss the end of it; a reader whose process was killed stays "
        "matched, never acknowledging, until its DDS lease ends (Fast DDS: 20 s)"
    )


BATCH_SCHEDULING = "batch_scheduling"
BATCH_SCHEDULING_TEXT = (
    "run every thread of this process under SCHED_BATCH (read-only; default true): its wake-ups "
    "do not preempt the lockstep critical path (simulator and controller); same CPU share"
)


def declare_batch_scheduling(node: Node) -> bool:
    """Declare the read-only ``batch_scheduling`` parameter (bool, default true) of a node that is
    not on the lockstep critical path (analysis, recorder); its value. main() applies it
    (:func:`batch_scheduling`) once the node exists, so a node built in a test process leaves that
    process alone."""
    descriptor = ParameterDescriptor(description=BATCH_SCHEDULING_TEXT, read_only=True)
    return bool(node.declare_parameter(BATCH_SCHEDULING, True, descriptor).value)


def batch_scheduling() -> int:
    """Put every thread of this process (Fast DDS's receive and event threads too) under Linux's
    SCHED_BATCH policy; how many threads were switched (0 where the policy does not exist).

    SCHED_BATCH keeps a thread's nice level and CPU share (a node beside CPU hogs gets as much CPU
    as before) but its wake-ups do not preempt a running thread: a subscriber that only has to keep
    up (the recorder, the analysis node) no longer interrupts the simulator or the controller each
    time a message reaches it, and takes what arrived when its turn comes. No privilege is needed.
    Threads created later inherit the policy of the thread that creates them.
    """
    policy = getattr(os, "SCHED_BATCH", None)
    if policy is None:
        return 0
    switched = 0
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        tids = [0]
    for tid in tids:
        try:
            os.sched_setscheduler(tid, policy, os.sched_param(0))
            switched += 1
        except OSError:  # a thread that just ended
            continue
    return switched


F = TypeVar("F", bound=Callable[..., Any])


def locked(method: F) -> F:
    """Run a callback under the node's lock (``self.lock``): a service or timer callback that a
    second thread may call (tests drive nodes from their own executors) sees a consistent state."""

    @wraps(method)
    def wrapper(self: Any, *args: Any, **kwargs: Any) -> Any:
        with self.lock:
            return method(self, *args, **kwargs)

    return cast(F, wrapper)


def help_requested(argv: Sequence[str]) -> bool:
    """-h/--help before any --ros-args (ROS arguments are never help requests)."""
    for arg in argv[1:]:
        if arg == "--ros-args":
            return False
        if arg in ("-h", "--help"):
            return True
    return False


def spin(
    node: Node,
    stop: StopRequest,
    until: Callable[[], bool] | None = None,
    on_stop: Callable[[], None] | None = None,
    others: Sequence[Node] = (),
) -> None:
    """Spin ``node`` (and ``others``, the nodes composed into its process) in this thread with
    rclpy's EventsExecutor until a stop request or until(); then run ``on_stop`` (a node's own
    threads end there) and wait for their published data to be acknowledged (flush_publishers).

    The EventsExecutor reacts to each event instead of rebuilding a wait set of every entity at
    each wake-up (parameter services and QoS event handlers made that cost a few hundred us per
    tick with the default executor): one node per process, one thread, no per-tick twin node.
    """
    executor = EventsExecutor(context=node.context)
    for each in (node, *others):
        warn_undeclared_overrides(each)
        executor.add_node(each)
    try:
        while ok(context=node.context) and not stop.requested and not (until is not None and until()):
            executor.spin_once(timeout_sec=POLL_PERIOD)
    except ExternalShutdownException:
        pass
    finally:
        stop.set()
        executor.shutdown()
        if on_stop is not None:
            on_stop()
    if ok(context=node.context):
        unacked = flush_publishers([node, *others])
        if unacked:  # reported, never silent: what a lagging reader had not taken is gone now
            node.get_logger().warning(unacknowledged_text(unacked))  # type: ignore[no-untyped-call]
