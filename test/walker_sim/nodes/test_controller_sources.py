"""walker_sim/nodes/controller_sources.py: the simulator's subscription of a controller's
effort_command keeps every command until the simulator's port takes it.

Anyone can publish on ``<controller>/effort_command``; the simulator hands on only the controller
node's own publisher's commands (by GID). A keep-last(queue_depth) history is shared by every
publisher, though: a stranger's burst of more than 1,000 after the controller's command, all in
the history before the port's next take (a simulator starved or stopped for a moment), pushed the
command out, and the lockstep tick waited for the watchdog. Deterministic here: the port's thread
is started only once the controller's command and the burst are acknowledged.

ROS_DOMAIN_ID 197; localhost discovery only.
"""

from __future__ import annotations

import threading
import time
from types import SimpleNamespace
from typing import Any

NS = "/walker"
BURST = 1200  # more than the 1,000 (queue_depth) a keep-last subscription held


def test_a_strangers_burst_does_not_push_the_controllers_command_out(ros_domain: Any) -> None:
    import rclpy
    from rclpy.duration import Duration
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from walker_sim.nodes.command_port import CommandPort
    from walker_sim.nodes.controller_sources import ControllerSources
    from walker_sim.ros_contract import QUEUE_DEPTH, history_qos

    ctx = ros_domain(197)

    class Host(Node):  # what ControllerSources uses of the simulator node
        def __init__(self) -> None:
            super().__init__("simulator", namespace=NS, context=ctx)
            self.lock = threading.RLock()
            self.port = CommandPort(self)  # started below: until then nothing is taken
            self.cfg = SimpleNamespace(queue_depth=QUEUE_DEPTH)

        def qualify(self, name: str) -> str:
            return name if name.startswith("/") else f"{NS}/{name}"

    host = Host()
    sources = ControllerSources(host)  # type: ignore[arg-type]
    taken: list[float] = []  # the hip effort of every command the port handed to the sources
    sources.on_command = lambda src, data, gid: taken.append(  # type: ignore[method-assign]
        rclpy.serialization.deserialize_message(data, JointState).effort[-1]
    )
    sources.add("uvpdw_controller")
    topic = "uvpdw_controller/effort_command"
    pubs = [  # each its own participant, as another process
        Node(name, namespace=NS, context=ros_domain(197)).create_publisher(
            JointState, topic, history_qos(QUEUE_DEPTH)
        )
        for name in ("uvpdw_controller", "stranger")
    ]
    try:
        deadline = time.monotonic() + 20.0
        while not all(p.get_subscription_count() for p in pubs):
            assert time.monotonic() < deadline, "no match"
            time.sleep(0.02)
        mine, theirs = pubs
        command = JointState(name=["hip"], effort=[1.25])
        mine.publish(command)
        fake = JointState(name=["hip"], effort=[-9.0])
        for _ in range(BURST):
            theirs.publish(fake)
        assert all(p.wait_for_all_acked(Duration(seconds=10)) for p in pubs)
        assert taken == []
        host.port.start()
        deadline = time.monotonic() + 20.0
        while len(taken) < BURST + 1:
            assert time.monotonic() < deadline, (len(taken), taken[:2])
            time.sleep(0.02)
        assert taken[0] == 1.25 and taken.count(-9.0) == BURST  # the command first, none lost
    finally:
        host.port.close()
        host.destroy_node()
