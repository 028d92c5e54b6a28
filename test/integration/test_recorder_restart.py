"""A recorder killed mid-run and a second one started on the running stack (realtime: the
simulator waits for no recorder).

The first recorder is SIGKILLed: its bag is not finalized, and ``walker bag recover`` gets back a
gap-free prefix of the run from tick 0. The second recorder joins a simulator that started long
before it; it cannot tell a late start from a loss, so its first recorded tick k > 0 is reported
as "started at tick k", not as k missing ticks, and its bag's tick grid starts at k with no hole
(the recorder, `walker bag info` and the bag's own stamps agree). The simulator offers joint_states,
com_pose and /clock transient_local (keep-last QUEUE_DEPTH), and the controller its effort_command
(controller_node: a recorder matched late still gets the first commands), so a late recorder also
gets the history still held, possibly from tick 0. (Until 2026-12-25 this test took the commands
for volatile and required them to start past the kill; it passed only while the second recorder
started late enough for the history not to reach back that far.) Its steps, offline, carry the
simulator's numbers (walker_analysis.step_numbering).

ROS_DOMAIN_ID 94; localhost discovery only.
"""

from __future__ import annotations

import itertools
import re
import signal
from pathlib import Path
from typing import Any

from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from walker_analysis.bag.info import bag_info
from walker_analysis.bag.reader import BagReader
from walker_analysis.bag.recover import recover

NS = "/walker"
DT_NS = 2_000_000  # 500 Hz
TICK_TOPICS = {f"{NS}/joint_states": JointState, "/clock": Clock}
COMMANDS = f"{NS}/passive_controller/effort_command"  # transient_local too


def _stamp(msg: Any) -> int:
    st = msg.clock if isinstance(msg, Clock) else msg.header.stamp
    return int(st.sec) * 1_000_000_000 + int(st.nanosec)


def _stamps(bag: Path, topic: str, msg_type: Any) -> list[int]:
    with BagReader(bag) as reader:
        return [_stamp(deserialize_message(m.data, msg_type)) for m in reader.messages(topics=[topic])]


def test_a_recorder_restarted_mid_run_reports_where_it_started_not_a_loss(
    make_stack: Any, tmp_path: Path
) -> None:
    first_bag, second_bag = tmp_path / "first", tmp_path / "second"
    stack = make_stack(94)
    first = stack.start("recorder", params={"output": str(first_bag), "flush_period": 0.2}, log_level="info")
    stack.start("passive_controller")
    params = {
        "mode": "realtime",
        "controller": "passive_controller",
        "duration": 6.0,
        "wait_for_nodes": ["tester", "recorder", "passive_controller"],
        "stats_period": 0.2,
    }
    stack.start("simulator", params=params)
    stack.wait_event("started", 120.0)

    def tick() -> int:
        stats = stack.events("stats")
        return int(stats[-1]["tick"]) if stats else 0

    # well into the run (counted in ticks, not wall time: a loaded simulator may run late)
    assert stack.spin_until(lambda: tick() >= 500, 60.0)
    first.send_signal(signal.SIGKILL)
    first.wait(timeout=10)
    del stack.procs["recorder"]  # its death is the test's doing, not a failure of the stack
    stack.start("recorder", name="recorder_2", params={"output": str(second_bag)}, log_level="info")
    stack.wait_event("finished", 120.0)
    assert stack.stop("recorder_2", timeout=60.0) == 0
    assert first.returncode == -signal.SIGKILL
    # The simulator, at its duration, waited FLUSH_TIMEOUT for the killed recorder's readers
    # (matched until that participant's DDS lease ends, 20 s) and says so as it stops, naming
    # the topics; exit 0 all the same (the second recorder has every tick it was sent).
    assert stack.procs.pop("simulator").wait(timeout=60) == 0
    stopping = [line for line in stack.log_text("simulator").splitlines() if "stopping with data" in line]
    assert len(stopping) == 1 and "within 8 s on " in stopping[0], stack.log_text("simulator")[-2000:]
    assert "/walker/joint_states" in stopping[0] and "DDS lease" in stopping[0]
    # Its exit is not under test: stopped, the controller would wait the same for the killed
    # recorder's command reader.
    controller = stack.procs.pop("passive_controller")
    controller.kill()
    controller.wait()

    # The killed recorder's bag: what it flushed comes back, from tick 0, without a hole.
    assert not (first_bag / "metadata.yaml").exists()
    assert recover(first_bag).messages_recovered > 0
    for topic, msg_type in TICK_TOPICS.items():
        stamps = _stamps(first_bag, topic, msg_type)
        assert stamps[0] == 0 and len(stamps) > 100, topic
        assert stamps == [k * DT_NS for k in range(len(stamps))], topic

    # The second recorder started late: "started at tick k", nothing counted missing.
    text = stack.log_text("recorder_2")
    final = [line for line in text.splitlines() if "recorded " in line and " messages on " in line]
    assert len(final) == 1, text[-3000:]
    started = {
        topic: int(k)
        for k, topics in re.findall(r"started at tick (\d+) on ([^(]+)\(", final[0])
        for topic in topics.replace(",", " ").split()
    }
    assert "missing ticks" not in text and "before its first recorded tick" not in final[0], final[0]
    info = bag_info(second_bag)
    assert not info.problems
    firsts = {}
    for topic, msg_type in {**TICK_TOPICS, COMMANDS: JointState}.items():
        stamps = _stamps(second_bag, topic, msg_type)
        k = firsts[topic] = stamps[0] // DT_NS
        assert stamps[0] == k * DT_NS, topic
        # "started at tick k" exactly for the topics whose first recorded tick is not the first
        assert started.get(topic) == (k if k > 0 else None), (topic, k, final[0])
        holes = sum((b - a) // DT_NS - 1 for a, b in itertools.pairwise(stamps))
        assert info.missing_ticks.get(topic, 0) == holes, (topic, holes, info.missing_ticks)
        assert f"{topic} {holes}" in final[0] or holes == 0, (topic, holes, final[0])

    # Its steps, offline, carry the simulator's numbers (not 1, 2, ... from where it began): each
    # ends at the heel strike of its number as the live run's events (the tester's) say.
    from walker_analysis.run_bag import load_bag

    live = {int(e["step"]): float(e["time"]) for e in stack.strikes}
    steps = load_bag(second_bag).steps()
    assert steps and steps[0].partial and not any(s.partial for s in steps[1:])
    # (its first step is step 1 itself when the state history it got reaches back before heel
    # strike 1: a clean-clone run's did, from t = 0.22 s)
    assert [s.step for s in steps] == list(range(steps[0].step, steps[0].step + len(steps)))
    for s in steps:
        assert abs(s.t_start + s.period - live[s.step]) < 1e-9, (s.step, live)
