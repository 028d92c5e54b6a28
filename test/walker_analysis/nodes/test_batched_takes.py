"""BatchedTakes: raw subscriptions taken in batches, handed out in the order DDS received them."""

from __future__ import annotations

import time
from collections import deque
from typing import Any, cast

from rclpy.serialization import deserialize_message
from std_msgs.msg import String

from walker_analysis.nodes.batched_takes import BatchedTakes
from walker_sim.ros_contract import stream_qos


def test_messages_of_several_topics_come_out_in_reception_order(ros: Any) -> None:
    takes = BatchedTakes(ros.node)
    a, b = f"{ros.prefix}/a", f"{ros.prefix}/b"
    try:
        takes.add(a, String, stream_qos(100))
        takes.add(b, String, stream_qos(100))
        assert a in takes and len(takes) == 2
        pa = ros.node.create_publisher(String, a, stream_qos(100))
        pb = ros.node.create_publisher(String, b, stream_qos(100))
        end = time.monotonic() + 10.0
        while (pa.get_subscription_count() < 1 or pb.get_subscription_count() < 1) and time.monotonic() < end:
            time.sleep(0.02)
        sent = []
        for i in range(20):
            pub, topic = (pb, b) if i % 3 else (pa, a)
            pub.publish(String(data=f"{i}"))
            sent.append((topic, f"{i}"))
            time.sleep(0.001)  # distinct reception times
        got: list[tuple[str, str]] = []
        end = time.monotonic() + 10.0
        while len(got) < len(sent) and time.monotonic() < end:
            got += [(t, deserialize_message(d, String).data) for t, d in takes.take_all()]
            time.sleep(0.01)
        assert got == sent  # one batch or several: the order across topics is the sending order
        assert takes.take_all() == []
        takes.remove(a)
        assert a not in takes and len(takes) == 1
    finally:
        takes.close()


class _Backlog:
    """Stands in for the DDS reader histories and GidTaker: ``take_stamped(topic)`` hands out the
    queued (reception ns, bytes) of that topic, oldest first, and counts the takes."""

    def __init__(self, queues: dict[str, list[tuple[int, bytes]]]) -> None:
        self.queues = {topic: deque(q) for topic, q in queues.items()}
        self.taken = 0
        self.closed = False

    def take_stamped(self, handle: Any) -> tuple[int, bytes] | None:
        queue = self.queues[handle]
        if not queue:
            return None
        self.taken += 1
        return queue.popleft()

    def close(self) -> None:
        self.closed = True


def _fake_takes(backlog: _Backlog) -> BatchedTakes:
    """A BatchedTakes whose subscriptions are the backlog's topics (no rclpy subscription)."""
    takes = BatchedTakes(cast(Any, None))
    takes._taker.close()
    takes._taker = cast(Any, backlog)
    takes._subs = {topic: _Handle(topic) for topic in backlog.queues}
    return takes


class _Handle(str):
    def destroy_when_not_in_use(self) -> None:
        pass


def test_one_call_empties_a_full_reader_history_before_handing_anything_out() -> None:
    # A KEEP_ALL reader history holds 5000 samples (Fast DDS's default max_samples); a reliable
    # reader whose history is full refuses samples. Taking one message per message handed out
    # (a backlog kept in DDS, not in Python) made the recorder lose ~88,000 ticks per topic of
    # 180,000 after 4 s stalls (synthetic 12,000 msg/s, 2026-12-20) against 300-2,300 with the
    # whole history taken at once: the batch must stay whole.
    queues = {t: [(1 + i * 3 + k, f"{t}{i}".encode()) for i in range(5000)] for k, t in enumerate("abc")}
    backlog = _Backlog(queues)
    takes = _fake_takes(backlog)
    got = takes.take_all()
    assert backlog.taken == 15000 and not any(backlog.queues.values())
    expected = sorted((stamp, t, data) for t, q in queues.items() for stamp, data in q)
    assert got == [(t, data) for _, t, data in expected]
    assert takes.take_all() == []
    takes.close()
    assert backlog.closed


def test_a_repaired_sample_keeps_its_place_in_its_topic() -> None:
    """DDS hands a reliable topic's samples out in the publisher's order; one lost and repaired is
    received after the later ones it precedes. Each topic keeps DDS's order (a sort by reception
    time put joint states 3, 4 behind 5, 6: a replay's step came out wrong); topics are merged by
    reception time."""
    queues = {
        "joint_states": [(10, b"s1"), (20, b"s2"), (50, b"s3"), (51, b"s4"), (30, b"s5"), (40, b"s6")],
        "heel_strike": [(25, b"e2"), (45, b"e6")],
    }
    takes = _fake_takes(_Backlog(queues))
    got = takes.take_all()
    assert [d for t, d in got if t == "joint_states"] == [b"s1", b"s2", b"s3", b"s4", b"s5", b"s6"]
    assert [d for t, d in got if t == "heel_strike"] == [b"e2", b"e6"]
    assert got.index(("heel_strike", b"e2")) == 2  # after s2 (20), before s3
    takes.close()


class _GidBacklog(_Backlog):
    """A backlog whose messages carry their publisher's GID: (reception ns, bytes, GID)."""

    def __init__(self, queues: dict[str, list[tuple[int, bytes, bytes]]]) -> None:
        self.gid_queues = {topic: deque(q) for topic, q in queues.items()}
        super().__init__({topic: [] for topic in queues})

    def take_stamped_gid(self, handle: Any) -> tuple[int, bytes, bytes] | None:
        queue = self.gid_queues[handle]
        if not queue:
            return None
        self.taken += 1
        return queue.popleft()

    def push(self, topic: str, *items: tuple[int, bytes, bytes]) -> None:
        self.gid_queues[topic].extend(items)


def test_a_gated_topic_hands_on_only_its_owners_messages_in_reception_order() -> None:
    """Only the owner's messages (by publisher GID, as the graph places it) are handed on; a
    stranger's are refused and told (the node counts them by (topic, node): command_gate.Refusals);
    a GID the graph cannot place yet is held, then handed on in its reception order (a restarted
    owner: new GIDs) or refused (a stranger)."""
    from walker_sim.command_gate import (
        MAX_SENDERS,
        OTHER_SENDERS,
        UNPLACED,
        HeldUntilKnown,
        PublisherGate,
        Refusals,
    )

    owner, old, new, x, late = b"O" * 16, b"o" * 16, b"N" * 16, b"X" * 16, b"L" * 16
    graph = [("/ns/sim", owner), ("/ns/stranger", x)]
    backlog = _GidBacklog({"js": [], "plain": []})
    told: list[tuple[str, str, int]] = []
    takes = _fake_takes(backlog)
    refusals = Refusals("/ns/sim")

    def on_refused(topic: str, who: str, n: int) -> None:
        told.append((topic, who, n))
        refusals.add(topic, who, n, 0.0)

    takes.on_refused = on_refused
    takes._gates["js"] = HeldUntilKnown(PublisherGate("/ns/sim", lambda: list(graph), 0.0))
    backlog.push("js", (1, b"a", owner), (2, b"x1", x), (3, b"b", owner), (4, b"n1", new), (5, b"l1", late))
    backlog.queues["plain"].append((6, b"p"))  # an ungated topic: everything, as before
    assert takes.take_all() == [("js", b"a"), ("js", b"b"), ("plain", b"p")]
    assert refusals.counts == {("js", "/ns/stranger"): 1} and told == [("js", "/ns/stranger", 1)]
    # the graph learns the new GID (the owner restarted) and the late one (a stranger's)
    graph[:] = [("/ns/sim", new), ("/ns/stranger", x), ("/ns/late", late)]
    backlog.push("js", (7, b"n2", new), (8, b"x2", x), (9, b"l2", late), (10, b"a2", old))
    assert takes.take_all() == [("js", b"n1"), ("js", b"n2")]  # n1 held, handed on in its order
    assert refusals.counts == {("js", "/ns/stranger"): 2, ("js", "/ns/late"): 2}
    assert len(takes._gates["js"]) == 1  # the old GID: not placed (yet), held
    graph.clear()  # the graph never places it: dropped after hold_s, counted as unplaced
    takes._gates["js"].hold_s = 0.0
    assert takes.take_all() == []
    assert refusals.counts[("js", UNPLACED)] == 1 and len(takes._gates["js"]) == 0
    # a known stranger's flood costs no graph look-up (its GID is remembered)
    lookups = takes._gates["js"].gate.lookups
    backlog.push("js", *((20 + i, b"x", x) for i in range(1000)))
    assert takes.take_all() == [] and takes._gates["js"].gate.lookups == lookups
    assert refusals.counts[("js", "/ns/stranger")] == 1002
    # a flood of senders with random names: counted apart up to MAX_SENDERS, then together
    for i in range(MAX_SENDERS + 5):
        graph.append((f"/ns/n{i}", bytes([i]) * 16))
        backlog.push("js", (100 + i, b"f", bytes([i]) * 16))
    takes.take_all()
    assert len(refusals.counts) == MAX_SENDERS + 1
    assert refusals.counts[("js", OTHER_SENDERS)] > 0
    assert refusals.total == sum(refusals.counts.values()) == 1005 + MAX_SENDERS + 5
    takes.close()
