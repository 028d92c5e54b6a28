"""BatchedTakes: raw subscriptions taken in batches, handed out in the order DDS received them."""

from __future__ import annotations

import time
from typing import Any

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
