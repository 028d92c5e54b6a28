"""A controller takes joint_states and model_description from the simulator only (parameter
``simulator``, by publisher GID), in its own process and composed with the simulator.

A stranger (stranger_states.py, node ``stranger``) publishes a plausible model_description of
another walker some 2,000 times a second and answers every state k with a plausible state stamped
k + 1 (it reaches the controller before the simulator's) and one stamped off the tick grid. Before
the gate the controller answered both (and rebuilt its law on the stranger's model): the simulator
applied a command computed from a fake state, and the off-grid answers were rejected as bad_stamp.
Now no command carries a stranger's stamp, every applied torque is the law on the simulator's
previous state, and the refusals are counted by sender, warned about and on the controller's
/diagnostics. (That the stranger's model descriptions cannot crowd out the simulator's, whatever
their rate: test_controller_nodes.py, deterministically.)

ROS_DOMAIN_IDs 184 (own process), 185 (composed).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from walker_sim.laws import make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import WalkerParameters
from walker_sim.ros_contract import WARN, latched_input_qos, saturate, stream_qos
from walker_sim.ros_gid_subscription import subscribe_from

STRANGER = Path(__file__).resolve().parent / "stranger_states.py"
CTL = "uvpdw_controller"
PERIOD_NS = 2_000_000


@pytest.mark.parametrize(("domain", "composed"), [(184, False), (185, True)], ids=["own_process", "composed"])
def test_a_strangers_states_and_model_do_not_move_the_walker(
    make_stack: Any, domain: int, composed: bool
) -> None:
    stack = make_stack(domain)
    # the simulator's states only (the stranger's are on joint_states too), by publisher GID
    states_seen: list[tuple[int, tuple[float, ...], tuple[float, ...], tuple[float, ...]]] = []

    def on_state(m: JointState) -> None:
        stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
        states_seen.append((stamp, tuple(m.position), tuple(m.velocity), tuple(m.effort)))

    simulator = f"{stack.namespace}/simulator"
    subscribe_from(stack.node, JointState, "joint_states", stream_qos(10000), simulator, on_state)
    commands: list[int] = []  # stamps of the controller's commands
    command_reader = stack.node.create_subscription(
        JointState,
        f"{CTL}/effort_command",
        lambda m: commands.append(m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec),
        stream_qos(10000),
    )
    diagnostics: list[Any] = []  # the controller's /diagnostics statuses

    def on_diagnostics(msg: DiagnosticArray) -> None:
        diagnostics.extend(s for s in msg.status if s.name == f"{stack.namespace}/{CTL}")

    stack.node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, stream_qos(100))
    model: list[str] = []  # the simulator's
    subscribe_from(
        stack.node,
        String,
        "model_description",
        latched_input_qos(),
        simulator,
        lambda m: model.append(m.data),
    )
    argv = [sys.executable, str(STRANGER), "--matches", "2", "--model-flood", "20"]
    argv += ["--ros-args", "-r", f"__ns:={stack.namespace}"]
    stack.start_process("stranger", argv)
    sim = {
        "mode": "lockstep",
        "controller": CTL,
        "duration": 4.0,
        # the stranger subscribes once it reaches the controller; commands_matched: below
        "wait_for_nodes": ["tester", "stranger", "commands_matched"],
        "stats_period": 0.5,
        "command_timeout": 5.0,
        # halted, not gone, at the end: this node hands on only what a publisher the graph placed sent,
        # and beside two CPU hogs a 1.7 s run had ended before this node's graph placed the simulator
        "hold_at_end": True,
    }
    if composed:
        stack.start_container([("simulator", "simulator", sim), (CTL, CTL, {"phi": 0.01})])
    else:
        stack.start(CTL, params={"phi": 0.01})
        stack.start("simulator", params=sim)
    # Tick 0 waits for node commands_matched, made once this node's reader of the commands matched
    # the controller's writer: the simulator sees that this node subscribes, not that DDS matched it
    # with the controller, and beside two CPU hogs that came after the run had ended now and then
    # (CI: no command at all; here a reader asking for the history got only the last 1000).
    assert stack.spin_until(lambda: command_reader.get_publisher_count() > 0, 30.0), "no controller"
    matched = Node("commands_matched", namespace=stack.namespace, context=stack.ctx)
    matched.create_subscription(String, "status", lambda m: None, stream_qos())
    assert stack.spin_until(lambda: bool(model), 30.0)
    finished = stack.wait_event("finished", 120.0)
    ticks = finished["ticks"]
    assert stack.spin_until(lambda: len(states_seen) >= ticks + 1, 10.0)
    states = sorted(states_seen)
    assert [s[0] for s in states] == [k * PERIOD_NS for k in range(ticks + 1)], "a tick is missing"
    # the stranger was there all along: it answered the simulator's states
    assert "stranger: subscribed" in stack.log_text("stranger")
    # No command answers a stranger's state (its off-grid stamps): none is rejected by the simulator,
    # which takes every command (an answer to an off-grid state is a bad_stamp there), and none of
    # those the tester got has such a stamp (it may miss some of a fast composed run's: the
    # simulator does not wait for its acknowledgements on the controller's volatile topic).
    assert sum(finished["rejected"].values()) == 0, finished["rejected"]
    last = (ticks - 1) * PERIOD_NS
    assert stack.spin_until(lambda: bool(commands) and max(commands) >= last, 10.0), len(commands)
    assert len(commands) > ticks // 2 and [c for c in commands if c % PERIOD_NS] == []
    assert finished["watchdog"] == 0 and finished["falls"] == 0
    # Every applied torque is the law (simulator's model) on the simulator's previous state.
    desc = json.loads(model[0])
    params = WalkerParameters.from_dict({k: desc[k] for k in WalkerParameters.__dataclass_fields__})
    law = make_law("uvpdw", WalkerModel(params), phi=0.01)
    off = []
    for k in range(1, len(states)):
        _, pos, vel, _ = states[k - 1]
        (_, u2), _ = saturate(
            law.torque(pos[0], pos[0] - pos[1], vel[0], vel[0] - vel[1]), desc["torque_limit"]
        )
        if states[k][3] != (0.0, u2):
            off.append(k)
    assert off == [], f"{len(off)} of {ticks} ticks off the law on the simulator's states, first {off[:5]}"
    # The refusals: counted by topic and sender, on /diagnostics (WARN while they happen), warned.
    stranger = f"{stack.namespace}/stranger"
    wanted = (f"joint_states from {stranger}", f"model_description from {stranger}")

    def reported() -> bool:
        for status in diagnostics:
            values = {kv.key: kv.value for kv in status.values}
            by_sender = json.loads(values.get("refused_by_sender", "{}"))
            if all(by_sender.get(key, 0) > 0 for key in wanted):
                return True
        return False

    assert stack.spin_until(reported, 10.0), [(d.message, d.values) for d in diagnostics[-2:]]
    flagged = [d for d in diagnostics if f"messages not from {simulator} refused" in d.message]
    assert flagged and all(d.level == WARN for d in flagged)
    values = {kv.key: kv.value for kv in flagged[-1].values}
    assert int(values["refused"]) > 0 and values["simulator"] == simulator
    log = stack.log_text("container" if composed else CTL)
    for topic in ("joint_states", "model_description"):
        line = f"refused {topic} from {stranger}, not {simulator}"
        assert line in log, log[-3000:]
