"""The stack beside two CPU hogs on this 2-core machine (the project's fault rules).

Lockstep: with both cores kept busy by other processes, the full stack (simulator, UVPDW
controller, analysis, recorder) still loses no tick of any per-tick topic and walks bit for bit
as it does on an idle machine. Realtime cannot wait for anyone: with the hogs running and the
recorder frozen until the simulator has published more ticks than its publishers' history holds
(queue_depth 200; counted from its stats, not by a wall-clock wait, since a loaded simulator may
tick slower than real time), ticks are lost, and every lost tick is counted, the same number by
the recorder (its final line) and by `walker bag info`, equal to the holes in the bag's tick grid.

ROS_DOMAIN_IDs 91..93; localhost discovery only.
"""

from __future__ import annotations

import itertools
import os
import re
import signal
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from geometry_msgs.msg import PoseStamped
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from walker_analysis.bag.info import bag_info
from walker_analysis.bag.reader import BagReader

NS = "/walker"
DT_NS = 2_000_000  # 500 Hz
DEPTH = 200  # the realtime test's queue_depth
STATE_TOPICS = {f"{NS}/joint_states": JointState, f"{NS}/com_pose": PoseStamped, "/clock": Clock}


@contextmanager
def two_cpu_hogs() -> Iterator[list[subprocess.Popen[bytes]]]:
    """Two busy loops, one per core of this machine, for as long as the block runs."""
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    try:
        yield hogs
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()


def _stamp(msg: Any) -> int:
    st = msg.clock if isinstance(msg, Clock) else msg.header.stamp
    return int(st.sec) * 1_000_000_000 + int(st.nanosec)


def _read(bag: Path, topic: str, msg_type: Any) -> list[Any]:
    with BagReader(bag) as reader:
        return [deserialize_message(m.data, msg_type) for m in reader.messages(topics=[topic])]


State = tuple[int, tuple[float, ...], tuple[float, ...], tuple[float, ...]]


def _states(msgs: list[JointState]) -> list[State]:
    return [(_stamp(m), tuple(m.position), tuple(m.velocity), tuple(m.effort)) for m in msgs]


def _lockstep_params(duration: float, wait_for: list[str]) -> dict[str, Any]:
    return {
        "mode": "lockstep",
        "controller": "uvpdw_controller",
        "duration": duration,
        "wait_for_nodes": wait_for,
        "stats_period": 0.5,
        "command_timeout": 10.0,
    }


def test_lockstep_beside_two_cpu_hogs_loses_no_tick_and_walks_bit_for_bit(
    make_stack: Any, tmp_path: Path
) -> None:
    duration = 3.0
    ticks = round(duration * 1e9 / DT_NS)
    # The reference: the same lockstep run on the idle machine, states taken by the test node.
    quiet = make_stack(91)
    quiet.record_states()
    quiet.start("uvpdw_controller")
    quiet.start("simulator", params=_lockstep_params(duration, ["tester", "uvpdw_controller"]))
    quiet.wait_event("finished", 120.0)
    assert quiet.spin_until(lambda: len(quiet.states) >= ticks + 1, 20.0)
    reference = list(quiet.states)
    quiet.close()
    assert [s[0] for s in reference] == [k * DT_NS for k in range(ticks + 1)]

    bag = tmp_path / "hogs"
    with two_cpu_hogs():
        stack = make_stack(92)
        stack.start("recorder", params={"output": str(bag)})
        stack.start("uvpdw_controller")
        stack.start("analysis")
        wait_for = ["tester", "recorder", "uvpdw_controller", "analysis"]
        params = {**_lockstep_params(duration, wait_for), "wait_for_recorders": ["recorder"]}
        stack.start("simulator", params=params)
        finished = stack.wait_event("finished", 300.0)
        assert finished["tick"] == ticks
        assert stack.stop("recorder", timeout=60.0) == 0
    expected = [k * DT_NS for k in range(ticks + 1)]
    for topic, msg_type in STATE_TOPICS.items():
        assert [_stamp(m) for m in _read(bag, topic, msg_type)] == expected, topic
    commands = [_stamp(m) for m in _read(bag, f"{NS}/uvpdw_controller/effort_command", JointState)]
    assert commands[:ticks] == expected[:ticks]  # the answer to every tick that was run
    # Load changes when things happen, never what happens: the same states, bit for bit.
    assert _states(_read(bag, f"{NS}/joint_states", JointState)) == reference
    info = bag_info(bag)
    assert not info.problems
    assert all(count == 0 for count in info.missing_ticks.values()), info.missing_ticks
    assert f"{NS}/joint_states" in info.missing_ticks  # the check ran on the per-tick topics


def _missing_in_grid(stamps: list[int]) -> int:
    """Holes in a 500 Hz tick grid between the first and the last stamp."""
    return sum((b - a) // DT_NS - 1 for a, b in itertools.pairwise(stamps))


def test_realtime_beside_two_cpu_hogs_counts_every_lost_tick(make_stack: Any, tmp_path: Path) -> None:
    bag = tmp_path / "realtime"
    with two_cpu_hogs():
        stack = make_stack(93)
        recorder = stack.start("recorder", params={"output": str(bag)}, log_level="info")
        stack.start("uvpdw_controller")
        params = {
            "mode": "realtime",
            "controller": "uvpdw_controller",
            "duration": 8.0,
            "wait_for_nodes": ["tester", "recorder", "uvpdw_controller"],
            "stats_period": 0.2,
            "queue_depth": DEPTH,
        }
        stack.start("simulator", params=params)
        stack.wait_event("started", 120.0)
        stack.spin_for(1.0)

        def tick() -> int:
            stats = stack.events("stats")
            return int(stats[-1]["tick"]) if stats else 0

        # Frozen until the simulator ran 3 histories past it: the oldest ticks must be dropped.
        os.kill(recorder.pid, signal.SIGSTOP)
        try:
            frozen_at = tick()
            assert stack.spin_until(lambda: tick() >= frozen_at + 3 * DEPTH, 120.0)
        finally:
            os.kill(recorder.pid, signal.SIGCONT)
        stack.wait_event("finished", 120.0)
        assert stack.stop("recorder", timeout=60.0) == 0
    text = stack.log_text("recorder")
    final = [line for line in text.splitlines() if "recorded " in line and " messages on " in line]
    assert len(final) == 1, text[-3000:]
    reported = {
        topic: int(count) for topic, count in re.findall(r"(/[\w/]+) (\d+)", final[0].split(";", 1)[1])
    }
    info = bag_info(bag)
    assert not info.problems
    per_tick = {**STATE_TOPICS, f"{NS}/uvpdw_controller/effort_command": JointState}
    for topic, msg_type in per_tick.items():
        holes = _missing_in_grid([_stamp(m) for m in _read(bag, topic, msg_type)])
        if topic in STATE_TOPICS:  # the simulator's, DEPTH deep (the commands: 1000)
            assert holes > 0, f"{topic}: a freeze of 3 histories lost nothing?"
        assert reported.get(topic, 0) == holes, (topic, holes, final[0])
        assert info.missing_ticks.get(topic, 0) == holes, (topic, holes, info.missing_ticks)
    # the recorder also said so while running, not only at the end
    assert "missing ticks (messages lost before the recorder)" in text
