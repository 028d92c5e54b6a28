"""recorder: record topics byte for byte into a rosbag2 (MCAP) bag, like ``ros2 bag record``.

Parameters (all read-only once started):
  output            bag directory to create (required; an existing one is refused, exit 1)
  topics            topics to record; empty = every topic discovered, also ones appearing later
                    (except /rosout and /parameter_events unless listed)
  discovery_period  s between graph polls for new topics/publishers (default 0.5)
  flush_period      s between forced chunk flushes, bounding what a crash can lose (default 1.0;
                    0 = only when a chunk is full)
  chunk_size        MCAP chunk size in bytes (default 1 MiB)
  max_bag_size      split the bag into a new ``<output>_<n>.mcap`` before a file reaches this many
                    bytes (default 0 = no split; else >= 4096), as ``ros2 bag record --max-bag-size``
  max_bag_duration  split the bag when a file spans this many seconds of log time (default 0 = no
                    split), as ``ros2 bag record --max-bag-duration``
  fsync             fsync every chunk (default false)
  executor          ``events`` (rclpy's C++ EventsExecutor; default) or ``single``
                    (SingleThreadedExecutor): the timers' and services' executor
  batch_scheduling  every thread under SCHED_BATCH (default true): the recorder's wake-ups do not
                    preempt the lockstep critical path (walker_sim.ros_runtime.batch_scheduling)

Subscriptions are raw (no deserialization; taken every BATCH_S = 2 ms, in the order DDS received
them, by walker_analysis.nodes.batched_takes, not one executor wake-up per message; the executor
runs the timers and services), with QoS adapted to the publishers as rosbag2 does:
reliable when every publisher is reliable, transient_local when every publisher is (so latched
topics such as the model description are recorded), KEEP_ALL history so no tick is dropped. Log
times come from the node's clock (``use_sim_time`` is honoured); the MCAP publish time equals the
log time, as in rosbag2's MCAP storage (the EventsExecutor cannot deliver message info).
SIGINT/SIGTERM finish the file and metadata.yaml, exit 0. Disk full: an error line, what was
written is kept (``walker bag recover`` indexes it), exit 1.

Missing ticks: the stamps of every stamped topic (a Header or Time first: joint_states, com_pose,
/clock, effort_command, the analysis outputs) are read from the raw bytes; on a topic whose
stamps follow the tick grid (step ``1 / rate``, ``rate`` from the latched model_description, or
inferred) a hole of ``n`` ticks is counted (walker_analysis.bag.ticks, the same rule as
``walker bag info``). The ticks lost before a topic's first recorded one are counted too when the
recorder saw the run start (it took the simulator's ``started`` status event, or a ``stats`` one
from before the start) while it was already subscribed to that topic; a first recorded tick
``k > 0`` that the recorder cannot tell lost (it came to a running simulator, or subscribed after
the start: the publisher may be new) is reported as "started at tick k" instead (the reasons are
in walker_analysis.bag.ticks). New holes are warned about at most once a second, the totals are in
the final line and on /diagnostics (1 Hz: messages, bytes, files, missing ticks and the first
recorded tick per topic; WARN once a tick went missing, ERROR after a write failure).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, cast

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterUninitializedException,
)
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.topic_endpoint_info import TopicEndpointInfo

from walker_analysis.bag.errors import BagError, BagWriteError, MessageDefinitionError
from walker_analysis.bag.qos import (
    DURABILITY_NAMES,
    HISTORY_NAMES,
    LIVELINESS_NAMES,
    RELIABILITY_NAMES,
    QosProfile,
)
from walker_analysis.bag.ticks import (
    TickCounter,
    is_model_description,
    is_simulator_status,
    is_stamped,
    json_object,
    rate_from_description,
    run_start,
    stamp_ns,
)
from walker_analysis.bag.writer import DEFAULT_CHUNK_SIZE, BagWriter
from walker_analysis.nodes.batched_takes import BatchedTakes
from walker_analysis.recorder_params import EXECUTORS, validate_parameter
from walker_sim.ros_contract import ERROR, OK, WARN, Diagnostics
from walker_sim.ros_runtime import (
    RosArgumentsError,
    RosSession,
    batch_scheduling,
    declare_batch_scheduling,
    explain_undeclared_parameters,
    import_message_type,
    parameter_validator,
    warn_undeclared_overrides,
)

EXIT_OK = 0
EXIT_BAG_ERROR = 1
EXIT_BAD_PARAMETERS = 2
DEFAULT_EXCLUDED = frozenset({"/rosout", "/parameter_events"})
DRAIN_TIMEOUT_S = 2.0
LOSS_WARNING_PERIOD_S = 1.0
BATCH_S = 0.002  # s: the longest a message waits before the recorder takes it (spin_batched)


@dataclass(frozen=True)
class RecorderSettings:
    output: str
    topics: tuple[str, ...]
    discovery_period: float
    flush_period: float
    chunk_size: int
    fsync: bool
    executor: str
    max_bag_size: int = 0
    max_bag_duration: float = 0.0


def normalize_topic(name: str) -> str:
    return name if name.startswith("/") else "/" + name


def qos_from_rclpy(profile: QoSProfile) -> QosProfile:
    """A publisher's offered rclpy profile as the bag layer's QosProfile."""

    def name(value: Any, names: tuple[str, ...]) -> str:
        index = int(value)
        return names[index] if 0 <= index < len(names) else "unknown"

    return QosProfile(
        history=name(profile.history, HISTORY_NAMES),
        depth=int(profile.depth),
        reliability=name(profile.reliability, RELIABILITY_NAMES),
        durability=name(profile.durability, DURABILITY_NAMES),
        deadline_ns=int(profile.deadline.nanoseconds),
        lifespan_ns=int(profile.lifespan.nanoseconds),
        liveliness=name(profile.liveliness, LIVELINESS_NAMES),
        liveliness_lease_duration_ns=int(profile.liveliness_lease_duration.nanoseconds),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def request_qos(publishers: Sequence[TopicEndpointInfo]) -> QoSProfile:
    """The subscription QoS that matches every publisher (rosbag2's rule) and drops nothing."""
    reliable = all(p.qos_profile.reliability == ReliabilityPolicy.RELIABLE for p in publishers)
    latched = all(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publishers)
    profile: QoSProfile = cast(Any, QoSProfile)(
        history=HistoryPolicy.KEEP_ALL,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )
    return profile


class RecorderNode(Node):
    """Subscribes (raw) to the selected topics and appends every message to a BagWriter."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("recorder", **kwargs)
        self.log: Any = cast(Any, self).get_logger()  # rclpy's logger API is untyped
        self.add_on_set_parameters_callback(parameter_validator(validate_parameter))
        explain_undeclared_parameters(self)
        self.settings = self._declare_parameters()
        self.writer = BagWriter(
            self.settings.output,
            chunk_size=self.settings.chunk_size,
            fsync=self.settings.fsync,
            max_bag_size=self.settings.max_bag_size,
            max_bag_duration=self.settings.max_bag_duration,
        )
        self.failure: BagWriteError | None = None
        self.received = 0
        self.ticks = TickCounter()
        self._stamped: set[str] = set()
        self._descriptions: set[str] = set()
        self._statuses: set[str] = set()  # the simulator's status events: where its run starts
        self._unreported: dict[str, int] = {}
        self._flushed_at = 0
        self._recorded = BatchedTakes(self)  # raw subscriptions, taken in batches (take_all)
        # The node clock's rcl handle: Clock.now() as an int without building an rclpy Time per
        # message (1.5 against 4.3 us; the same clock, so use_sim_time is honoured all the same).
        self._clock_handle = self.get_clock().handle
        self._skipped: set[str] = set()
        self._wanted = {normalize_topic(t) for t in self.settings.topics}
        self._discover()
        # Wall-clock (steady) timers: with use_sim_time the ROS clock may stand still.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(self.settings.discovery_period, self._discover, clock=steady)
        if self.settings.flush_period > 0.0:
            self.create_timer(self.settings.flush_period, self._flush, clock=steady)
        self.create_timer(LOSS_WARNING_PERIOD_S, self._warn_loss, clock=steady)
        self.diagnostics = Diagnostics(self, self.diagnostic_report)
        what = ", ".join(sorted(self._wanted)) if self._wanted else "every topic"
        self.log.info(f"recording {what} into {self.writer.directory}")

    # -- parameters -----------------------------------------------------------------------------

    def _declare_parameters(self) -> RecorderSettings:
        fixed = ParameterDescriptor(read_only=True)
        number = ParameterDescriptor(read_only=True, dynamic_typing=True)
        self.declare_parameter("output", "", fixed)
        self.declare_parameter("topics", Parameter.Type.STRING_ARRAY, fixed)
        self.declare_parameter("discovery_period", 0.5, number)
        self.declare_parameter("flush_period", 1.0, number)
        self.declare_parameter("chunk_size", DEFAULT_CHUNK_SIZE, fixed)
        self.declare_parameter("max_bag_size", 0, fixed)
        self.declare_parameter("max_bag_duration", 0.0, number)
        self.declare_parameter("fsync", False, fixed)
        self.declare_parameter("executor", EXECUTORS[0], fixed)
        self.batch_scheduling = declare_batch_scheduling(self)
        output = str(self.get_parameter("output").value)
        reason = validate_parameter("output", output)
        if reason is not None:
            raise InvalidParameterValueException("output", output, reason)
        try:
            topics = tuple(self.get_parameter("topics").value or ())
        except ParameterUninitializedException:
            topics = ()
        return RecorderSettings(
            output=output,
            topics=topics,
            discovery_period=float(self.get_parameter("discovery_period").value),
            flush_period=float(self.get_parameter("flush_period").value),
            chunk_size=int(self.get_parameter("chunk_size").value),
            fsync=bool(self.get_parameter("fsync").value),
            executor=str(self.get_parameter("executor").value),
            max_bag_size=int(self.get_parameter("max_bag_size").value),
            max_bag_duration=float(self.get_parameter("max_bag_duration").value),
        )

    # -- discovery ------------------------------------------------------------------------------
    def _discover(self) -> None:
        if self.failure is not None:
            return
        for topic, types in self.get_topic_names_and_types():
            if topic in self._recorded or topic in self._skipped:
                continue
            if self._wanted and topic not in self._wanted:
                continue
            if not self._wanted and topic in DEFAULT_EXCLUDED:
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # only subscribers so far: wait for a publisher to know its QoS
            self._subscribe(topic, types, publishers)

    def _subscribe(self, topic: str, types: list[str], publishers: list[TopicEndpointInfo]) -> None:
        type_name = types[0]
        if len(types) > 1:
            self.log.warning(f"{topic} has several types {types}; recording {type_name}")
        try:
            message_type = import_message_type(type_name)
        except (ImportError, AttributeError, ValueError):
            self.log.warning(f"not recording {topic}: type {type_name} is not installed")
            self._skipped.add(topic)
            return
        offered = [qos_from_rclpy(p.qos_profile) for p in publishers if p.topic_type == type_name]
        type_hash = str(publishers[0].topic_type_hash)
        options: dict[str, Any] = {"type_description_hash": "" if type_hash == "INVALID" else type_hash}
        try:
            try:
                self.writer.add_topic(topic, type_name, offered, **options)
            except MessageDefinitionError as error:
                self.log.warning(f"{topic}: {error}; recording it without message definition")
                self.writer.add_topic(topic, type_name, offered, message_definition="", **options)
        except BagWriteError as error:
            self._fail(error)
            return
        if is_stamped(type_name, self.writer.message_definition(topic)):
            self._stamped.add(topic)
        if is_model_description(topic, type_name):
            self._descriptions.add(topic)
        if is_simulator_status(topic, type_name):
            self._statuses.add(topic)
        self._recorded.add(topic, message_type, request_qos(publishers))
        self.log.info(f"subscribed to {topic} [{type_name}]")

    # -- recording ------------------------------------------------------------------------------
    def take_all(self) -> int:
        """Write every message waiting on the subscriptions (in reception order); how many."""
        if self.failure is not None:
            return 0
        batch = self._recorded.take_all()
        for topic, data in batch:
            self._on_message(topic, data)
        return len(batch)

    def _on_message(self, topic: str, data: bytes) -> None:
        if self.failure is not None:
            return
        try:
            with self._clock_handle:
                now = self._clock_handle.get_now().nanoseconds
            self.writer.write(topic, data, now)
        except BagWriteError as error:
            self._fail(error)
            return
        self.received += 1
        if topic in self._stamped:
            stamp = stamp_ns(data)
            if stamp is not None and (found := self.ticks.observe(topic, stamp)):
                self._unreported[topic] = self._unreported.get(topic, 0) + found
        elif topic in self._descriptions:
            rate = rate_from_description(data)
            if rate is not None:
                self.ticks.add_rate(rate)
        elif topic in self._statuses:
            start = run_start(json_object(data))
            if start is not None:
                # The stamped topics subscribed by now were recorded when the run started (it
                # has not, or just has: the event and the first ticks may come in either order).
                self.ticks.saw_start(start, self._stamped)

    # -- loss and health ------------------------------------------------------------------------
    def _warn_loss(self) -> None:
        """At most once a second: the ticks found missing since the last warning, per topic."""
        leading = self.ticks.new_leading_missing()
        if not self._unreported and not leading:
            return
        first = self.ticks.first_ticks()
        new = ", ".join(
            [f"{topic} {count}" for topic, count in sorted(self._unreported.items())]
            + [
                f"{topic} {count} before its first recorded tick {first[topic]}"
                for topic, count in sorted(leading.items())
            ]
        )
        total = ", ".join(
            f"{topic} {count}" for topic, count in sorted(self.ticks.missing().items()) if count
        )
        self._unreported = {}
        self.log.warning(f"missing ticks (messages lost before the recorder): {new}; so far: {total}")

    def missing_summary(self) -> str:
        return self.ticks.summary()

    def diagnostic_report(self) -> tuple[bytes, str, dict[str, object]]:
        """Level, message and key values for /diagnostics."""
        missing = self.ticks.missing()
        values: dict[str, object] = {
            "output": str(self.writer.directory),
            "messages": self.received,
            "bytes": self.writer.bytes_written,
            "files": len(self.writer.file_paths),
            "topics": len(self._recorded),
        }
        values.update({f"missing_ticks {topic}": count for topic, count in sorted(missing.items())})
        values.update(
            {f"first_tick {topic}": tick for topic, tick in sorted(self.ticks.first_ticks().items())}
        )
        if self.failure is not None:
            return ERROR, f"write failed: {self.failure}", values
        lost = sum(missing.values())
        if lost:
            return WARN, f"{lost} ticks missing ({self.missing_summary()})", values
        return OK, f"recording {len(self._recorded)} topics; {self.missing_summary()}", values

    def _flush(self) -> None:
        if self.failure is None and self.received != self._flushed_at:
            self._flushed_at = self.received
            try:
                self.writer.flush()
            except BagWriteError as error:
                self._fail(error)

    def _fail(self, error: BagWriteError) -> None:
        if self.failure is None:
            self.failure = error
            self.log.error(str(error))
            self._recorded.close()

    def close_subscriptions(self) -> None:
        """Release the raw subscriptions (before destroy_node: the node does not know them)."""
        self._recorded.close()

    def finish(self) -> int:
        """Close the bag; returns the exit status."""
        if self.failure is not None:
            self.writer.close()
            return EXIT_BAG_ERROR
        try:
            metadata = self.writer.close()
        except BagError as error:
            self.log.error(str(error))
            return EXIT_BAG_ERROR
        count = metadata.message_count if metadata is not None else self.received
        topics = len(metadata.topics_with_message_count) if metadata is not None else 0
        files = len(metadata.relative_file_paths) if metadata is not None else 1
        self.log.info(
            f"recorded {count} messages on {topics} topics into {self.writer.directory} "
            f"({files} file{'s' if files != 1 else ''}); {self.missing_summary()}"
        )
        return EXIT_OK


def make_executor(kind: str) -> Executor:
    """The executor named by the ``executor`` parameter."""
    if kind == "events":
        return EventsExecutor()
    return SingleThreadedExecutor()


def spin_batched(executor: Executor, node: RecorderNode, batch: float = BATCH_S) -> int:
    """Run the executor's due events (timers, services) for up to ``batch`` s, then write every
    message that arrived meanwhile (BatchedTakes); how many."""
    executor.spin_once(timeout_sec=batch)
    return node.take_all()


def _drain(executor: Executor, node: RecorderNode) -> None:
    """Take what is still queued after the stop request, until nothing more arrives."""
    deadline = time.monotonic() + DRAIN_TIMEOUT_S
    idle_rounds = 0
    while time.monotonic() < deadline and idle_rounds < 3 and node.failure is None:
        idle_rounds = idle_rounds + 1 if spin_batched(executor, node, 0.02) == 0 else 0


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv if argv is None else argv)
    try:
        with RosSession(args) as stop:
            node: RecorderNode | None = None
            executor: Executor | None = None
            try:
                try:
                    node = RecorderNode()
                except (InvalidParameterValueException, InvalidParameterTypeException) as error:
                    print(f"recorder: error: {error}", file=sys.stderr)
                    return EXIT_BAD_PARAMETERS
                except BagError as error:
                    print(f"recorder: error: {error}", file=sys.stderr)
                    return EXIT_BAG_ERROR
                warn_undeclared_overrides(node)
                if node.batch_scheduling:
                    batch_scheduling()
                executor = make_executor(node.settings.executor)
                executor.add_node(node)
                while not stop.requested and node.failure is None:
                    spin_batched(executor, node)
                _drain(executor, node)
                return node.finish()
            finally:
                if executor is not None:
                    executor.shutdown()
                if node is not None:
                    node.close_subscriptions()
                    cast(Any, node).destroy_node()
    except RosArgumentsError as exc:
        print(f"recorder: error: {exc}", file=sys.stderr)
        return EXIT_BAD_PARAMETERS


if __name__ == "__main__":
    sys.exit(main())
