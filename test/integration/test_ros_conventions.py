"""The stack as ROS users expect it (issue 8): lossless lockstep under a frozen subscriber (also
a recorder frozen when bringup stops the stack), one-message swaps to an unnamed standby, a
restarted controller or simulator, /diagnostics, unique node names, the simulator's exit at `duration`, the
start-up report and stamps in rejections, the start-up wait for a recorder of the commands.

ROS_DOMAIN_IDs 61..68, 176 and 178, one per test; localhost discovery only.
"""

from __future__ import annotations

import io
import os
import signal
import time
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import ParameterType, ParameterValue
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from walker_analysis.bag.reader import BagReader
from walker_analysis.bringup_plan import NodeSpec
from walker_analysis.bringup_run import Child, _stop
from walker_sim.ros_contract import stream_qos

NS = "/walker"
DT_NS = 2_000_000  # 500 Hz


def _lockstep(stack: Any, duration: float, **sim: Any) -> None:
    params = {
        "mode": "lockstep",
        "controller": "uvpdw_controller",
        "duration": duration,
        "wait_for_nodes": ["tester"],
        "stats_period": 0.5,
        "command_timeout": 5.0,
        **sim,
    }
    stack.start("simulator", params=params)


def _walking(stack: Any, duration: float, **sim: Any) -> Any:
    """``stack`` with every joint state recorded, a uvpdw_controller and a lockstep simulator, some
    200 ticks into its run (counted, not timed: a fixed wall-clock wait let a fast run finish)."""
    stack.record_states()
    stack.start("uvpdw_controller")
    _lockstep(stack, duration, **sim)
    stack.wait_event("started", 60.0)
    assert stack.spin_until(lambda: len(stack.states) > 200, 30.0)
    return stack


def _kill_simulator(stack: Any) -> None:
    """End a run whose controller was killed: stopping, the simulator would wait FLUSH_TIMEOUT (8 s)
    for that controller's reader, matched until its DDS lease ends; the exit is not under test."""
    sim = stack.procs["simulator"]
    sim.kill()
    sim.wait()


def test_frozen_recorder_loses_no_tick(make_stack: Any, tmp_path: Path) -> None:
    """SIGSTOP the recorder for 4 s of a lockstep run: the bag still holds every tick of every
    per-tick topic (the simulator waits for its acknowledgements instead of overflowing queues)."""
    stack = make_stack(61)
    bag = tmp_path / "frozen"
    recorder = stack.start("recorder", params={"output": str(bag)})
    stack.start("uvpdw_controller")
    waits = {"wait_for_nodes": ["tester", "recorder", "uvpdw_controller"], "wait_for_recorders": ["recorder"]}
    _lockstep(stack, 6.0, **waits)
    stack.wait_event("started", 60.0)
    stack.frozen_for(recorder.pid, 4.0)
    finished = stack.finished_after_freeze(120.0)
    ticks = finished["tick"]
    assert ticks == 3000
    assert finished["ack_wait_total_s"] > 1.0  # frozen mid-run (3000 ticks take ~0.5 s unfrozen)
    # the simulator exits once the recorder has acknowledged its last ticks (flush_publishers);
    # stopped right after 'finished', the recorder missed the last 115-181 joint states
    assert stack.procs["simulator"].wait(timeout=30.0) == 0
    assert stack.stop("recorder", timeout=30.0) == 0
    expected = [k * DT_NS for k in range(ticks + 1)]
    with BagReader(bag) as reader:
        assert stack.bag_stamps(reader, f"{NS}/joint_states", JointState) == expected
        assert stack.bag_stamps(reader, f"{NS}/com_pose", PoseStamped) == expected
        assert stack.bag_stamps(reader, "/clock", Clock) == expected
        commands = stack.bag_stamps(reader, f"{NS}/uvpdw_controller/effort_command", JointState)
    assert commands[:ticks] == expected[:ticks]  # the answer to every tick that was run


def test_recorder_frozen_when_bringup_stops_the_stack_keeps_every_tick(
    make_stack: Any, tmp_path: Path
) -> None:
    """Bringup's stop (bringup_run._stop) with the recorder frozen (SIGSTOP) at that moment: it
    is continued (SIGCONT), takes the ticks it missed and closes its bag, and every node exits 0.
    Before, the frozen recorder took no signal and was killed after the timeout, its bag unclosed."""
    stack = make_stack(178)
    stack.record_states()
    bag = tmp_path / "frozen_at_stop"
    stack.start("recorder", params={"output": str(bag)})
    stack.start("uvpdw_controller")
    waits = {"wait_for_nodes": ["tester", "recorder", "uvpdw_controller"], "wait_for_recorders": ["recorder"]}
    _lockstep(stack, 600.0, **waits)
    stack.wait_event("started", 60.0)
    assert stack.spin_until(lambda: len(stack.states) > 500, 60.0)
    os.kill(stack.procs["recorder"].pid, signal.SIGSTOP)
    stack.spin_for(1.0)  # the simulator runs on to its next acknowledgement point and waits there
    names = ("simulator", "uvpdw_controller", "recorder")
    children = [Child(NodeSpec(n, n), stack.procs.pop(n)) for n in names]
    try:
        out = io.StringIO()
        _stop(children, out, timeout=30.0)
    finally:
        for c in children:
            if c.proc.poll() is None:
                c.proc.kill()
                c.proc.wait()
    said = out.getvalue()
    assert "bringup: recorder is stopped (SIGSTOP): continuing it (SIGCONT)" in said, said
    assert "ignored SIGINT" not in said, said
    assert [c.proc.returncode for c in children] == [0, 0, 0], said
    stack.spin_for(1.0)  # the states still queued for the tester
    last = stack.states[-1][0]
    expected = list(range(0, last + 1, DT_NS))
    with BagReader(bag) as reader:  # closed: a killed recorder leaves no footer (BagError here)
        assert stack.bag_stamps(reader, f"{NS}/joint_states", JointState) == expected
        assert stack.bag_stamps(reader, f"{NS}/com_pose", PoseStamped) == expected
        assert stack.bag_stamps(reader, "/clock", Clock) == expected


def test_one_message_swaps_to_a_standby_nobody_named(make_stack: Any) -> None:
    stack = make_stack(62)
    pub = stack.node.create_publisher(String, "select_controller", stream_qos(10))
    stack.start("uvpdw_controller")
    # Long enough to outlast the standby's start under load (a 30 s run, ~5 s of wall time in
    # lockstep, once finished in CI before the swap was sent); the teardown stops it.
    _lockstep(stack, 600.0)
    stack.wait_event("started", 60.0)
    stack.start("uvpdw_controller", name="standby", params={"phi": 0.02})
    answers: list[int] = []
    stack.node.create_subscription(
        JointState, "standby/effort_command", lambda m: answers.append(m.header.stamp.nanosec), stream_qos()
    )
    assert stack.spin_until(lambda: bool(answers), 60.0)  # the standby is up and answering states

    def simulator_listens() -> bool:  # its graph scan (every 0.5 s) found the standby
        infos = stack.node.get_subscriptions_info_by_topic(f"{NS}/standby/effort_command")
        return any(i.node_name == "simulator" for i in infos)

    assert stack.spin_until(simulator_listens, 60.0), "the simulator never subscribed to the standby"
    assert stack.spin_until(lambda: pub.get_subscription_count() > 0, 30.0)
    # Its subscription matches the standby's publisher as the graph shows it (discovery on both
    # sides); the standby answers every state, so a command reaches it soon after.
    stack.spin_for(0.5)
    pub.publish(String(data="standby"))
    swap = stack.wait_event("controller_swap", 10.0)
    assert swap["to"] == "standby"
    assert not stack.events("swap_refused")


def test_restarted_controller_gets_the_state_it_must_answer(make_stack: Any) -> None:
    """With the watchdog off (command_timeout 0) a lockstep run used to hang for good when its
    controller was restarted: the state it waited on had been published before it subscribed."""
    stack = _walking(make_stack(63), 20.0, command_timeout=0.0)
    controller = stack.procs.pop("uvpdw_controller")  # killed on purpose: spin_until must not mind
    controller.kill()
    controller.wait()

    def stalled() -> bool:  # two stats (0.5 s apart) at one tick, and this test has every state
        stats = stack.events("stats")
        return len(stats) >= 2 and stats[-1]["tick"] == stats[-2]["tick"] == len(stack.states) - 1

    n_stats = len(stack.events("stats"))
    assert stack.spin_until(lambda: len(stack.events("stats")) > n_stats and stalled(), 30.0)
    stalled_at = len(stack.states)
    n_stats = len(stack.events("stats"))
    assert stack.spin_until(lambda: len(stack.events("stats")) > n_stats, 10.0)
    assert stalled() and len(stack.states) == stalled_at < 10_000  # waits for its controller
    stack.start("uvpdw_controller")
    # Resumed under the restarted controller: that is the claim; the test stops the run then. (Run
    # on to its end, it would also wait about 20 s at its next acknowledgement point: the killed
    # controller's reader stays matched, unacknowledging, until its DDS participant lease ends.)
    assert stack.spin_until(lambda: len(stack.states) > stalled_at + 100, 90.0)
    stack.stop("uvpdw_controller")  # first, while the simulator still acknowledges its commands
    _kill_simulator(stack)
    assert not stack.events("watchdog")
    assert not stack.events("fall")
    assert not stack.events("finished")


def test_a_restarted_simulator_is_driven_by_the_running_controller(make_stack: Any) -> None:
    """The simulator SIGKILLed mid-run and started again (a new DDS participant: new publisher
    GIDs) while its controller runs on: the controller, which takes states from its simulator only
    (by GID), must answer the new one's states from its tick 0, or the lockstep run would wait at
    tick 0 and its watchdog fire."""
    stack = _walking(make_stack(68), 0.0, command_timeout=2.0)
    _kill_simulator(stack)
    first_run = len(stack.states)
    n_started = len(stack.events("started"))
    stack.procs.pop("simulator")
    _lockstep(stack, 0.0, command_timeout=2.0)
    assert stack.spin_until(lambda: len(stack.events("started")) > n_started, 60.0)

    # the second run, from its own tick 0 (stamps start again at 0 in sim time)
    def second_run() -> list[Any]:  # from the new simulator's tick 0 (after the old one's last)
        zeros = [i for i, s in enumerate(stack.states) if s[0] == 0]
        return stack.states[zeros[-1] :] if len(zeros) >= 2 else []

    assert stack.spin_until(lambda: len(second_run()) > 200, 60.0)
    second = second_run()
    stamps = [s[0] for s in second]
    assert stamps == [k * DT_NS for k in range(len(stamps))]  # every tick, in order
    assert first_run > 200 and stack.states[0][0] == 0
    # driven by the controller: the hip torque is UVPDW's, not the watchdog's zero
    assert any(abs(s[3][1]) > 0.0 for s in second[1:])
    assert not stack.events("watchdog")
    # the exits are not under test: a stopped controller would wait FLUSH_TIMEOUT for the killed
    # simulator's reader (matched until its DDS lease ends)
    for name in ("simulator", "uvpdw_controller"):
        proc = stack.procs.pop(name)
        proc.kill()
        proc.wait()


def _diagnostics(stack: Any) -> list[tuple[str, int, str]]:
    seen: list[tuple[str, int, str]] = []

    def on_diag(msg: DiagnosticArray) -> None:
        seen.extend(
            (s.name, s.level[0] if isinstance(s.level, bytes) else s.level, s.message) for s in msg.status
        )

    stack.node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, stream_qos(100))
    return seen


def test_diagnostics_ok_then_warn_on_the_watchdog_then_error_on_the_fall(make_stack: Any) -> None:
    stack = make_stack(64)
    seen = _diagnostics(stack)
    stack.start("uvpdw_controller")
    _lockstep(stack, 0.0, command_timeout=0.3, max_step_time=1.5)
    stack.wait_event("started", 60.0)
    sim, ctl = f"{NS}/simulator", f"{NS}/uvpdw_controller"
    assert stack.spin_until(lambda: any(n == sim and lv == 0 for n, lv, _ in seen), 10.0), seen
    assert stack.spin_until(lambda: any(n == ctl and lv == 0 for n, lv, _ in seen), 10.0), seen
    controller = stack.procs.pop("uvpdw_controller")
    controller.kill()  # zero torque on level ground: the walker stops, falls
    controller.wait()
    assert stack.spin_until(lambda: any(n == sim and lv == 1 and "watchdog" in m for n, lv, m in seen), 15.0)
    # Rolling feet rock to a stand: make the fall certain (hip below 0.999 l at once).
    high = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=0.999)
    assert stack.set_parameter("simulator", "fall_height", high)[0]
    stack.wait_event("fall", 30.0)
    assert stack.spin_until(lambda: any(n == sim and lv == 2 and "fell" in m for n, lv, m in seen), 10.0)
    _kill_simulator(stack)


def test_no_two_nodes_share_a_name(make_stack: Any) -> None:
    stack = make_stack(65)
    stack.start("uvpdw_controller")
    stack.start("uvpdw_controller", name="other")
    _lockstep(stack, 0.0)
    stack.wait_event("started", 60.0)
    wanted = (f"{NS}/simulator", f"{NS}/uvpdw_controller", f"{NS}/other", f"{NS}/tester")

    def graph() -> list[str]:
        return [f"{ns.rstrip('/')}/{n}" for n, ns in stack.node.get_node_names_and_namespaces()]

    assert stack.spin_until(lambda: all(w in graph() for w in wanted), 30.0), graph()
    stack.spin_for(1.0)  # a twin, if there were one, would be discovered with its original
    names = graph()
    for expected in (f"{NS}/simulator", f"{NS}/uvpdw_controller", f"{NS}/other", f"{NS}/tester"):
        assert names.count(expected) == 1, names


def test_simulator_exits_zero_at_duration_unless_held(make_stack: Any) -> None:
    stack = make_stack(66)
    stack.start("uvpdw_controller")
    _lockstep(stack, 1.0)
    stack.wait_event("finished", 60.0)
    t_finished = time.monotonic()
    assert stack.procs["simulator"].wait(timeout=30.0) == 0
    exit_s = time.monotonic() - t_finished  # how long an exit after 'finished' takes here
    stack.status.clear()
    _lockstep(stack, 1.0, hold_at_end=True)
    stack.wait_event("finished", 60.0)
    t_finished = time.monotonic()
    n = len(stack.status)

    def halted_stats() -> bool:  # stats published after 'finished', saying it is halted
        return any(e.get("event") == "stats" and e["halted"] for e in stack.status[n:])

    # Alive well past the time the first one took to exit (a loaded machine slows both).
    hold = max(1.5, 2.0 * exit_s)
    assert stack.spin_until(lambda: time.monotonic() - t_finished > hold and halted_stats(), hold + 30.0)
    assert stack.procs["simulator"].poll() is None  # still there, halted
    assert stack.stop("simulator") == 0


def test_start_up_wait_is_reported_and_rejections_show_the_stamps(make_stack: Any) -> None:
    stack = make_stack(67)
    stack.start(
        "simulator",
        params={"controller": "tester", "wait_for_nodes": ["ghost", "tester"], "startup_timeout": 4.5},
        log_level="info",
    )
    pub = stack.node.create_publisher(JointState, "tester/effort_command", stream_qos())
    stack.wait_event("started", 60.0)
    log = stack.log_text("simulator")
    assert "waiting" in log and "ghost" in log, log
    cmd = JointState()
    cmd.name, cmd.effort = ["hip"], [0.1]
    cmd.header.stamp.nanosec = 1_234_567  # not on the 2 ms grid
    assert stack.spin_until(lambda: pub.get_subscription_count() > 0, 10.0)

    def bad_stamps() -> list[dict[str, Any]]:
        return [e for e in stack.events("rejected") if e["reason"] == "bad_stamp"]

    # Sent again until rejected for its stamp: until the simulator's graph places this publisher's
    # GID, a command is refused as foreign_publisher (reports: once a second per reason).
    deadline = time.monotonic() + 30.0
    while not bad_stamps() and time.monotonic() < deadline:
        pub.publish(cmd)
        stack.spin_until(lambda: bool(bad_stamps()), 1.1)
    assert bad_stamps(), [e for e in stack.status if e.get("event") != "stats"]
    event = bad_stamps()[0]
    assert "0.001234567 received" in event["detail"] and "0.000000000 expected" in event["detail"]


def test_tick_0_waits_for_a_recorder_of_the_commands(make_stack: Any) -> None:
    """wait_for_recorders: tick 0 waits until the named node subscribes to the active controller's
    (volatile) effort_command, so it gets the answer to every tick (a recorder that subscribed late
    once got none of a run's 1,500 commands)."""
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    stack = make_stack(176)
    stack.start("uvpdw_controller")
    duration = 1.0
    params = {
        "controller": "uvpdw_controller",
        "duration": duration,
        "wait_for_nodes": ["tester"],
        "wait_for_recorders": ["late_recorder"],
        "startup_timeout": 120.0,
    }
    stack.start("simulator", params=params, log_level="info")
    waiting = "late_recorder (uvpdw_controller effort_command)"
    assert stack.spin_until(lambda: waiting in stack.log_text("simulator"), 60.0), stack.log_text("simulator")
    assert not stack.events("started")  # the controller and the tester are there: it waits for the recorder
    recorder = Node("late_recorder", namespace=NS, context=stack.ctx)
    stamps: list[int] = []
    # as the recorder subscribes (the publishers' durability): a match that comes late on the
    # controller's side still delivers the first commands from the writer's history
    keep_all = QoSProfile(
        history=HistoryPolicy.KEEP_ALL,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    recorder.create_subscription(
        JointState,
        f"{NS}/uvpdw_controller/effort_command",
        lambda m: stamps.append(m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec),
        keep_all,
    )
    stack.executor.add_node(recorder)
    try:
        finished = stack.wait_event("finished", 120.0)
        ticks = round(duration * 1e9 / DT_NS)
        assert finished["tick"] == ticks
        got = stack.spin_until(lambda: len(stamps) >= ticks, 20.0)
        missing = sorted(set(range(ticks)) - {round(s / DT_NS) for s in stamps})
        assert got, f"{len(stamps)} of {ticks} commands; missing ticks {missing[:10]}...{missing[-10:]}"
        assert stamps[:ticks] == [k * DT_NS for k in range(ticks)]  # from the answer to tick 0 on
    finally:
        stack.executor.remove_node(recorder)
        recorder.destroy_node()
