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
