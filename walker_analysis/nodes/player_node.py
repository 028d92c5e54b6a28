"""player: replay a rosbag2 (MCAP) bag's raw messages, like ``ros2 bag play``.

Parameters (read-only once started):
  bag                   bag directory or .mcap file (required)
  rate                  playback speed factor (default 1.0); 0 = as fast as the subscribers take
                        the messages (reliable KEEP_ALL publishers, flow-controlled by acks)
  topics                topics to play; empty = all
  start_offset          s into the bag to start from (default 0; at most 9.2e9)
  loop                  play again from the start when done, until SIGINT (default false)
  clock                 publish /clock from the bag's log times (default true; off when the bag's
                        own /clock is played)
  wait_for_subscribers  s to wait, before playing, for every topic to have a subscriber (default 5)

Messages are published as the recorded bytes (no deserialization); each publisher offers the
reliability and durability the recorded publishers offered (transient_local stays latched).
No reliable subscriber loses a message to a slow host or a stall: a KEEP_LAST publisher waits for
its subscribers' acknowledgements every half history (nodes/ack_points.py), so it never overwrites
a sample not yet acknowledged, and the player waits for the last acknowledgements before it exits.
Held there, a paced replay falls behind the bag's timing, then catches up: it says so (a warning,
``behind_s`` on /diagnostics), it does not drop messages to keep time.
Exits 0 when done (1 when the bag cannot be read: one line naming the file and, for a corrupt
chunk, its offset and topics; 2 on bad parameters); SIGINT/SIGTERM stop. What the bag layer
could work around (a garbage metadata.yaml) is logged as a warning. Split bags play as one.
/diagnostics (1 Hz, from the playing loop): state, published, topics, rate, dropped, behind_s
(most behind the bag's timing so far), ack_wait_s (s waiting for acknowledgements), ack_stalls;
WARN after a dropped message, while held at an acknowledgement point (naming the topic), after a
stalled one or more than LATE_WARN_S behind, ERROR when the bag turns out unreadable. The playing
loop runs in the main thread; an executor spins the node in a second one the whole time, so its
services (parameters, type description) answer while it plays, as ``ros2 param list /player``
expects.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, cast

from builtin_interfaces.msg import Time
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterUninitializedException,
)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from walker_analysis import param_rules
from walker_analysis.bag.errors import BagError, BagPathError
from walker_analysis.bag.qos import QosProfile
from walker_analysis.bag.reader import BagReader, TopicSummary
from walker_analysis.nodes.ack_points import AckPoints
from walker_sim.ros_contract import DIAGNOSTICS_PERIOD, ERROR, OK, WARN, Diagnostics
from walker_sim.ros_runtime import (
    RosArgumentsError,
    RosSession,
    StopRequest,
    explain_undeclared_parameters,
    flush_publishers,
    import_message_type,
    parameter_validator,
    warn_undeclared_overrides,
)

EXIT_OK = 0
EXIT_BAG_ERROR = 1
EXIT_BAD_PARAMETERS = 2
CLOCK_TOPIC = "/clock"
ACK_TIMEOUT_S = 10.0  # at the end: wait this long for the subscribers to acknowledge everything
# rate 0: give up a message when its subscribers take nothing for this long; an acknowledgement
# point held this long is given up too
STALL_TIMEOUT_S = 10.0
# a reliable KEEP_LAST publisher's history when the bag does not know the recorded depth (rosbag2
# records 'unknown', depth 0): the stack's own QUEUE_DEPTH (walker_sim.ros_contract)
REPLAY_DEPTH = 1000
LATE_WARN_S = 0.1  # a paced message published this much after its time is reported
SLEEP_SLICE_S = 0.05
SETTLE_S = 0.2  # after the subscribers matched, let the rest of discovery finish
RCLError: type[Exception] = cast(Any, rclpy_implementation).RCLError


@dataclass(frozen=True)
class PlayerSettings:
    bag: str
    rate: float
    topics: tuple[str, ...]
    start_offset: float
    loop: bool
    clock: bool
    wait_for_subscribers: float


MAX_START_OFFSET_S = 9.2e9  # s: int64 nanoseconds span ~292 years; beyond, start_ns overflows


def validate_parameter(name: str, value: Any) -> str | None:
    """The reason ``value`` is not acceptable for parameter ``name``, or None."""
    if name == "bag":
        if not isinstance(value, str) or not value.strip():
            return "bag must be the path of a bag directory or .mcap file (e.g. -p bag:=bags/run1)"
    elif name == "topics":
        return param_rules.topics_error(value)
    elif name in ("rate", "start_offset", "wait_for_subscribers"):
        number = param_rules.number(value)
        if number is None:
            return f"{name} must be a number"
        if number < 0.0 or number != number:
            hint = " (0 = as fast as the subscribers take them)" if name == "rate" else ""
            return f"{name} must be >= 0{hint}"
        if name == "start_offset" and number > MAX_START_OFFSET_S:
            return (
                f"start_offset must be in [0, {MAX_START_OFFSET_S:g}] s (a bag's log times are int64 "
                f"nanoseconds), got {number:g}"
            )
    elif name in ("loop", "clock") and not isinstance(value, bool):
        return f"{name} must be true or false"
    return None


def offered_qos(profiles: Sequence[QosProfile], as_fast_as_possible: bool) -> QoSProfile:
    """The publisher QoS replaying a topic recorded with ``profiles``.

    Latched (transient_local) topics keep their recorded depth so late joiners get the last
    message(s), as from the original publisher; REPLAY_DEPTH when unknown, as rosbag2 records it
    (the stack's latched streams, joint_states among them, keep as many; with depth 1 the player
    paced joint_states through a one-sample history, and a subscriber lagging by two samples lost
    one). Otherwise rate 0 uses reliable KEEP_ALL (publishing blocks while a subscriber is behind)
    and paced playback KEEP_LAST(REPLAY_DEPTH) or the recorded depth if larger. A reliable
    KEEP_LAST publisher is flow-controlled by acknowledgement points (ack_points).
    """
    reliable = as_fast_as_possible or not profiles or any(p.reliability != "best_effort" for p in profiles)
    latched = bool(profiles) and all(p.durability == "transient_local" for p in profiles)
    qos: Any = cast(Any, QoSProfile)
    durability = DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE
    reliability = ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT
    if as_fast_as_possible and not latched:
        return cast(
            QoSProfile, qos(history=HistoryPolicy.KEEP_ALL, reliability=reliability, durability=durability)
        )
    known = [p.depth for p in profiles if p.history == "keep_last" and p.depth > 0]
    depth = (max(known) if known else REPLAY_DEPTH) if latched else max([*known, REPLAY_DEPTH])
    return cast(
        QoSProfile,
        qos(
            history=HistoryPolicy.KEEP_LAST,
            depth=depth,
            reliability=reliability,
            durability=durability,
        ),
    )


def due_ns(log_time_ns: int, bag_start_ns: int, wall_start_ns: int, rate: float) -> int:
    """When (monotonic ns) a paced message logged at ``log_time_ns`` is due: its distance in the
    bag from the first one played (logged at ``bag_start_ns``, published at ``wall_start_ns``),
    divided by ``rate`` (> 0; rate 0 plays as fast as possible, unpaced)."""
    return wall_start_ns + int((log_time_ns - bag_start_ns) / rate)


class PlayerNode(Node):
    """Publishes a bag's messages with their recorded timing (scaled by ``rate``)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("player", **kwargs)
        self.log: Any = cast(Any, self).get_logger()  # rclpy's logger API is untyped
        self.add_on_set_parameters_callback(parameter_validator(validate_parameter))
        explain_undeclared_parameters(self)
        self.settings = self._declare_parameters()
        self.reader = BagReader(self.settings.bag, warn=False)
        for warning in self.reader.warnings:
            self.log.warning(warning)
        self.published = 0
        self.dropped = 0
        self.behind_s = 0.0  # the most a paced message was published after its time
        self._late_warned = -float("inf")  # monotonic time of the last 'behind' warning
        self.acks = AckPoints(STALL_TIMEOUT_S)
        self.state = "waiting for subscribers"
        self.error: BagError | None = None
        # Published from the playing loop (the executor thread only serves the node's services).
        self.diagnostics = Diagnostics(self, self.diagnostic_report)
        self._diagnostics_due = time.monotonic()
        self._players: dict[str, Publisher] = {}
        self._setup_publishers()
        played = {CLOCK_TOPIC} & set(self._players)
        self._clock_publisher: Publisher | None = None
        if self.settings.clock and not played:
            clock_qos = self._clock_qos()
            self._clock_publisher = self.create_publisher(Clock, CLOCK_TOPIC, clock_qos)
            self._track_acks(CLOCK_TOPIC, self._clock_publisher, clock_qos)
        self._last_clock_ns: int | None = None

    # -- parameters -----------------------------------------------------------------------------

    def _declare_parameters(self) -> PlayerSettings:
        fixed = ParameterDescriptor(read_only=True)
        number = ParameterDescriptor(read_only=True, dynamic_typing=True)
        self.declare_parameter("bag", "", fixed)
        self.declare_parameter("rate", 1.0, number)
        self.declare_parameter("topics", Parameter.Type.STRING_ARRAY, fixed)
        self.declare_parameter("start_offset", 0.0, number)
        self.declare_parameter("loop", False, fixed)
        self.declare_parameter("clock", True, fixed)
        self.declare_parameter("wait_for_subscribers", 5.0, number)
        bag = str(self.get_parameter("bag").value)
        reason = validate_parameter("bag", bag)
        if reason is not None:
            raise InvalidParameterValueException("bag", bag, reason)
        try:
            topics = tuple(self.get_parameter("topics").value or ())
        except ParameterUninitializedException:
            topics = ()
        return PlayerSettings(
            bag=bag,
            rate=float(self.get_parameter("rate").value),
            topics=tuple(t if t.startswith("/") else "/" + t for t in topics),
            start_offset=float(self.get_parameter("start_offset").value),
            loop=bool(self.get_parameter("loop").value),
            clock=bool(self.get_parameter("clock").value),
            wait_for_subscribers=float(self.get_parameter("wait_for_subscribers").value),
        )

    # -- publishers -----------------------------------------------------------------------------
    @property
    def as_fast_as_possible(self) -> bool:
        return self.settings.rate == 0.0

    def _clock_qos(self) -> QoSProfile:
        if self.as_fast_as_possible:
            return offered_qos([], True)
        qos: Any = QoSProfile
        return cast(QoSProfile, qos(depth=REPLAY_DEPTH, reliability=ReliabilityPolicy.RELIABLE))

    def _setup_publishers(self) -> None:
        available = {topic.name: topic for topic in self.reader.topics()}
        wanted = self.settings.topics or tuple(available)
        for name in wanted:
            topic: TopicSummary | None = available.get(name)
            if topic is None:
                self.log.warning(f"{name} is not in {self.settings.bag}; skipped")
                continue
            try:
                message_type = import_message_type(topic.type)
            except (ImportError, AttributeError, ValueError):
                self.log.warning(f"not playing {name}: type {topic.type!r} is not installed")
                continue
            qos = offered_qos(topic.qos, self.as_fast_as_possible)
            self._players[name] = self.create_publisher(message_type, name, qos)
            self._track_acks(name, self._players[name], qos)

    def _track_acks(self, topic: str, publisher: Publisher, qos: QoSProfile) -> None:
        """Reliable publishers are waited for at the end; KEEP_LAST ones at points, too."""
        if qos.reliability == ReliabilityPolicy.RELIABLE:
            keep_last = qos.history == HistoryPolicy.KEEP_LAST
            self.acks.add(topic, publisher, qos.depth if keep_last else None)

    @property
    def topics(self) -> list[str]:
        return list(self._players)

    # -- health ---------------------------------------------------------------------------------
    def diagnostic_report(self) -> tuple[bytes, str, dict[str, object]]:
        values: dict[str, object] = {
            "bag": self.settings.bag,
            "state": self.state,
            "published": self.published,
            "dropped": self.dropped,
            "topics": len(self._players),
            "rate": self.settings.rate,
            "behind_s": round(self.behind_s, 4),
            "ack_wait_s": round(self.acks.waited_s, 4),
            "ack_stalls": self.acks.stalls,
        }
        if self.error is not None:
            return ERROR, f"cannot read the bag: {self.error}", values
        if self.dropped:
            return WARN, f"{self.state}; dropped {self.dropped} messages (subscribers stalled)", values
        if self.acks.holding is not None and (held := time.monotonic() - self.acks.holding[1]) > LATE_WARN_S:
            topic = self.acks.holding[0]
            return WARN, f"{self.state}; held {held:.1f} s: a subscriber of {topic} is behind", values
        if self.acks.stalls:
            return WARN, f"{self.state}; {self.acks.stalls} acknowledgement points given up", values
        if self.behind_s > LATE_WARN_S:
            return WARN, f"{self.state}; up to {self.behind_s:.2f} s behind the bag's timing", values
        return OK, f"{self.state}; published {self.published} messages", values

    def _tick_diagnostics(self, force: bool = False) -> None:
        now = time.monotonic()
        if force or now >= self._diagnostics_due:
            self._diagnostics_due = now + DIAGNOSTICS_PERIOD
            self.diagnostics.publish()

    # -- playback -------------------------------------------------------------------------------
    def wait_for_subscribers(self, stop: StopRequest) -> bool:
        """Wait until every publisher has a subscriber (at most ``wait_for_subscribers`` s)."""
        deadline = time.monotonic() + self.settings.wait_for_subscribers
        while not stop.requested:
            unmatched = [n for n, p in self._players.items() if p.get_subscription_count() == 0]
            if not unmatched:
                time.sleep(SETTLE_S)
                return True
            self._tick_diagnostics()
            if time.monotonic() >= deadline:
                if self.settings.wait_for_subscribers > 0.0:
                    self.log.info(f"playing without subscribers on {', '.join(unmatched)}")
                return False
            time.sleep(0.01)
        return False

    def _sleep_until(self, deadline_ns: int, stop: StopRequest) -> None:
        while not stop.requested:
            remaining = (deadline_ns - time.monotonic_ns()) / 1e9
            if remaining <= 0.0:
                return
            self._tick_diagnostics()
            time.sleep(min(remaining, SLEEP_SLICE_S))

    def _ack_point(self, topic: str, stop: StopRequest) -> None:
        """Before a publication on ``topic``: at an acknowledgement point, wait for the acks."""
        acked = self.acks.before_publish(topic, lambda: stop.requested, self._tick_diagnostics)
        if not acked and not stop.requested:
            self.log.warning(
                f"the subscribers of {topic} did not acknowledge everything within "
                f"{STALL_TIMEOUT_S} s: going on (one that stays behind loses messages)"
            )

    def _publish(self, topic: str, publisher: Publisher, data: bytes, stop: StopRequest) -> None:
        """Publish ``data``; a full KEEP_ALL history (rate 0, subscriber behind) blocks and retries."""
        self._ack_point(topic, stop)
        deadline: float | None = None
        while True:
            try:
                publisher.publish(data)
                break
            except RCLError:
                # Each failed attempt already blocked for the writer's max_blocking_time.
                now = time.monotonic()
                deadline = deadline if deadline is not None else now + STALL_TIMEOUT_S
                if stop.requested or now >= deadline:
                    self.log.warning(
                        f"dropped a message on {topic}: its subscribers took none for {STALL_TIMEOUT_S} s"
                    )
                    self.dropped += 1
                    return
        self.published += 1

    def _wait_acked(self, stop: StopRequest) -> None:
        """Before exit: every reliable subscriber acknowledged everything (or ACK_TIMEOUT_S passed):
        a subscriber that is behind would lose what it has not received once the writer is gone."""
        left = self.acks.wait_all(ACK_TIMEOUT_S, lambda: stop.requested, self._tick_diagnostics)
        if left and not stop.requested:
            self.log.warning(
                f"exiting with messages on {', '.join(left)} not acknowledged by every subscriber "
                f"after {ACK_TIMEOUT_S} s: they may miss the last ones"
            )

    def _note_lateness(self, due_ns: int) -> None:
        """A paced message published ``now - due`` late: kept as behind_s, warned once a second."""
        late = (time.monotonic_ns() - due_ns) / 1e9
        self.behind_s = max(self.behind_s, late)
        now = time.monotonic()
        if late > LATE_WARN_S and now - self._late_warned >= DIAGNOSTICS_PERIOD:
            self._late_warned = now
            self.log.warning(
                f"{late:.2f} s behind the bag's timing (held {self.acks.waited_s:.2f} s in all at "
                f"acknowledgement points, waiting for subscribers); catching up"
            )

    def _publish_clock(self, log_time_ns: int, stop: StopRequest) -> None:
        if self._clock_publisher is None or log_time_ns == self._last_clock_ns:
            return
        self._last_clock_ns = log_time_ns
        self._ack_point(CLOCK_TOPIC, stop)
        sec, nanosec = divmod(log_time_ns, 1_000_000_000)
        self._clock_publisher.publish(Clock(clock=Time(sec=sec, nanosec=nanosec)))

    def play_once(self, stop: StopRequest) -> None:
        """Publish every selected message from ``start_offset`` on, paced by ``rate``."""
        start = self.reader.start_ns + int(self.settings.start_offset * 1e9)
        wall_start: int | None = None
        bag_start = 0
        for message in self.reader.messages(topics=self.topics, start_ns=start):
            if stop.requested:
                return
            due: int | None = None
            if not self.as_fast_as_possible:
                if wall_start is None:
                    wall_start, bag_start = time.monotonic_ns(), message.log_time_ns
                due = due_ns(message.log_time_ns, bag_start, wall_start, self.settings.rate)
                self._sleep_until(due, stop)
                if stop.requested:
                    return
            self._publish_clock(message.log_time_ns, stop)
            self._publish(message.topic, self._players[message.topic], message.data, stop)
            if due is not None:
                self._note_lateness(due)
            self._tick_diagnostics()

    def play(self, stop: StopRequest) -> None:
        """Wait for subscribers, play (again and again with ``loop``), wait for the last acks."""
        self.wait_for_subscribers(stop)
        self.state = "playing"
        try:
            while not stop.requested:
                self.play_once(stop)
                if not self.settings.loop:
                    break
                self._last_clock_ns = None
        except BagError as error:
            self.error = error
            self._tick_diagnostics(force=True)
            raise
        self.state = "done"
        self._tick_diagnostics(force=True)
        self._wait_acked(stop)
        self._tick_diagnostics(force=True)  # with the final ack wait
        flush_publishers([self], timeout=1.0)  # the last /diagnostics too
        behind = f", at most {self.behind_s:.2f} s behind its timing" if self.behind_s > LATE_WARN_S else ""
        self.log.info(
            f"played {self.published} messages from {self.settings.bag}{behind} "
            f"({self.acks.points} acknowledgement points, {self.acks.waited_s:.3f} s waiting)"
        )

    def close(self) -> None:
        self.reader.close()


class ServiceThread:
    """Spins the player's node in a daemon thread so its services answer while the main thread
    plays (the node has no subscriptions: the executor serves parameter and type requests)."""

    def __init__(self, node: Node) -> None:
        self._executor = SingleThreadedExecutor(context=node.context)
        self._executor.add_node(node)
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._run, name="player-services", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            while not self._done.is_set() and self._executor.context.ok():
                self._executor.spin_once(timeout_sec=0.1)
        except (ExternalShutdownException, RCLError):  # the context went down under us
            pass

    def close(self) -> None:
        self._done.set()
        self._thread.join(timeout=2.0)
        self._executor.shutdown(timeout_sec=1.0)


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv if argv is None else argv)
    try:
        with RosSession(args) as stop:
            node: PlayerNode | None = None
            services: ServiceThread | None = None
            try:
                try:
                    node = PlayerNode()
                except (InvalidParameterValueException, InvalidParameterTypeException) as error:
                    print(f"player: error: {error}", file=sys.stderr)
                    return EXIT_BAD_PARAMETERS
                except BagPathError as error:  # empty, a FIFO or a device: the parameter is wrong
                    print(f"player: error: parameter bag refused: {error}", file=sys.stderr)
                    return EXIT_BAD_PARAMETERS
                except BagError as error:
                    print(f"player: error: {error}", file=sys.stderr)
                    return EXIT_BAG_ERROR
                warn_undeclared_overrides(node)
                services = ServiceThread(node)
                try:
                    node.play(stop)
                except BagError as error:
                    print(f"player: error: {error}", file=sys.stderr)
                    return EXIT_BAG_ERROR
                return EXIT_OK
            finally:
                if services is not None:
                    services.close()
                if node is not None:
                    node.close()
                    cast(Any, node).destroy_node()
    except RosArgumentsError as exc:
        print(f"player: error: {exc}", file=sys.stderr)
        return EXIT_BAD_PARAMETERS


if __name__ == "__main__":
    sys.exit(main())
