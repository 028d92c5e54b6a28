"""Who may command the walker: the publisher gate (pure), rate-limited reports, and a lockstep run
attacked by strangers on the controller's effort_command topic (every applied effort is the law's).

ROS_DOMAIN_IDs 150..152.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from walker_sim.command_gate import (
    UNKNOWN_NAMESPACE,
    UNKNOWN_NODE,
    HeldUntilKnown,
    PublisherGate,
    ReportLimiter,
)
from walker_sim.laws import make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import WalkerParameters
from walker_sim.ros_contract import REJECT_REASONS, saturate

HERE = Path(__file__).resolve().parent
CTL = "uvpdw_controller"


# --- pure parts -----------------------------------------------------------------------------------
def test_gate_accepts_only_the_owner_and_asks_the_graph_only_for_new_gids() -> None:
    graph: list[tuple[str, bytes]] = [("/walker/ctl", b"A"), ("/walker/rogue", b"R")]
    gate = PublisherGate("/walker/ctl", lambda: list(graph), lookup_interval=0.1)
    assert gate.accept(b"A", 0.0) and gate.lookups == 1
    assert not gate.accept(b"R", 0.0) and gate.owner_of(b"R") == "/walker/rogue"
    for i in range(1000):  # a flood from a known stranger costs no graph query
        assert not gate.accept(b"R", 1.0 + i)
        assert gate.accept(b"A", 1.0 + i)
    assert gate.lookups == 1
    # A GID the graph does not know yet (or knows without its node) is refused, asked again later.
    graph.append((f"{UNKNOWN_NAMESPACE}/{UNKNOWN_NODE}", b"N"))
    assert not gate.accept(b"N", 2000.0) and gate.lookups == 2
    assert not gate.accept(b"N", 2000.05) and gate.lookups == 2  # within lookup_interval
    graph[-1] = ("/walker/ctl", b"N")  # the controller restarted: its new publisher is learnt
    assert gate.accept(b"N", 2000.2) and gate.lookups == 3
    assert gate.owned == {b"A", b"N"}


def test_gate_forgets_foreign_gids_beyond_its_bound() -> None:
    strangers = [(f"/x/n{i}", bytes([i % 256, i // 256])) for i in range(50)]
    gate = PublisherGate("/walker/ctl", lambda: strangers, lookup_interval=0.0, max_foreign=10)
    assert not gate.accept(b"zz", 0.0)
    assert len(gate.foreign) <= 10


def test_report_limiter_one_report_per_period_per_reason_with_counts() -> None:
    lim = ReportLimiter(1.0)
    assert lim.count("a", 0.0) == 1
    assert [lim.count("a", 0.1 * i) for i in range(1, 10)] == [None] * 9
    assert lim.count("b", 0.5) == 1  # another reason has its own budget
    assert lim.count("a", 1.0) == 11
    assert lim.counts == {"a": 11, "b": 1}
    assert lim.count("b", 1.2, 500) is None and lim.count("b", 1.5, 2) == 503  # a batch counts whole


def test_held_until_known_hands_on_early_messages_in_order_and_drops_strangers() -> None:
    """Messages of a GID the graph cannot place yet are held and handed on, before that GID's newer
    ones, once the graph says it is the owner's; a stranger's are dropped (and counted), and so are
    those of a GID the graph never places, after hold_s."""
    graph: list[tuple[str, bytes]] = []
    gate = PublisherGate("/w/analysis", lambda: list(graph), lookup_interval=0.0)
    held: HeldUntilKnown[str] = HeldUntilKnown(gate, hold_s=5.0, max_held=3)
    own, rogue, ghost = b"A" * 24, b"R" * 24, b"G" * 24
    assert held.wanted(own, 0.0) and held.offer(own, "s1", 0.0) == []  # not in the graph yet
    assert held.offer(own, "s2", 0.1) == [] and len(held) == 2
    assert held.wanted(ghost, 0.1) and held.offer(ghost, "g1", 0.1) == []
    assert not held.wanted(rogue, 0.2)  # full (3 held): not even deserialized
    assert held.dropped == [("", 1)]
    held.dropped.clear()
    assert held.recheck(0.3) == []  # the graph still knows nobody
    graph[:] = [("/w/analysis", own), ("/w/rogue", rogue)]
    assert held.recheck(0.4) == ["s1", "s2"] and len(held) == 1
    assert held.offer(own, "s3", 0.5) == ["s3"]
    assert held.wanted(own, 0.5)
    assert not held.wanted(rogue, 0.5) and held.dropped == [("/w/rogue", 1)]
    held.dropped.clear()
    # the owner's newer message after the GID is placed comes after the held ones
    late = b"L" * 24
    assert held.offer(late, "l1", 1.0) == []
    graph.append(("/w/analysis", late))
    gate.refresh(1.1)
    assert held.offer(late, "l2", 1.1) == ["l1", "l2"]
    assert held.recheck(5.05) == [] and len(held) == 1  # g1 is 4.95 s old
    assert held.recheck(5.2) == [] and len(held) == 0 and held.dropped == [("", 1)]
    # a held GID that turns out foreign is dropped with its owner named
    x = b"X" * 24
    held.offer(x, "x1", 6.0)
    held.offer(x, "x2", 6.0)
    graph.append(("/w/other", x))
    assert held.recheck(6.1) == [] and held.dropped[-1] == ("/w/other", 2) and len(held) == 0


def test_foreign_publisher_is_a_reject_reason() -> None:
    assert "foreign_publisher" in REJECT_REASONS


# --- the attacked lockstep run --------------------------------------------------------------------
def start_rogue(stack: Any, name: str, *args: str) -> subprocess.Popen[bytes]:
    """The stranger process (rogue_publisher.py), registered with the stack for its teardown."""
    log_path = f"/tmp/compass_walker_test_{stack.domain_id}_{name}.log"
    log = open(log_path, "wb")  # noqa: SIM115 - closed by stack.close()
    stack.logs[name] = (log, log_path)
    proc = subprocess.Popen(
        [
            sys.executable,
            str(HERE / "rogue_publisher.py"),
            *args,
            "--ros-args",
            "-r",
            f"__ns:={stack.namespace}",
        ],
        env=stack.env,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    stack.procs[name] = proc
    return proc


def law_torques(desc: dict[str, Any], states: list[tuple[Any, ...]]) -> list[tuple[float, float]]:
    """What the uvpdw law (the controller's defaults) commands for each recorded joint state,
    computed from the message exactly as the controller node does, then as the simulator applies it."""
    params = WalkerParameters.from_dict({k: desc[k] for k in WalkerParameters.__dataclass_fields__})
    law = make_law("uvpdw", WalkerModel(params), phi=0.01)
    out = []
    for _, pos, vel, _ in states:
        t1, d1 = pos[0], vel[0]
        u = law.torque(t1, t1 - pos[1], d1, d1 - vel[1])
        (_, u2), _ = saturate(u, desc["torque_limit"])
        out.append((0.0, u2))  # semicircular feet: no ankle actuator
    return out


def test_strangers_on_the_command_topic_cost_the_controller_no_tick(make_stack: Any) -> None:
    stack = make_stack(150)
    stack.record_states()
    model = stack.latched("model_description")
    topic = f"{CTL}/effort_command"
    flood_start = time.monotonic()
    start_rogue(stack, "rogue", topic, "--answer", "--flood", "3000")
    stack.start(CTL)
    stack.start(
        "simulator",
        params={
            "mode": "lockstep",
            "controller": CTL,
            "wait_for_nodes": [CTL, "rogue", "tester"],
            "duration": 2.0,
            "stats_period": 0.2,
        },
    )
    finished = stack.wait_event("finished", 60.0)
    assert stack.spin_until(lambda: len(stack.states) >= 1001 and bool(model), 10.0)
    desc = json.loads(model[0])
    states = sorted(stack.states)
    assert [s[0] for s in states] == [k * 2_000_000 for k in range(1001)], "a tick is missing"
    expected = law_torques(desc, states)
    off = [k for k in range(1, len(states)) if states[k][3] != expected[k - 1]]
    assert off == [], f"{len(off)} ticks off the law, first {off[:5]}: {[states[k][3] for k in off[:3]]}"
    assert finished["watchdog"] == 0 and finished["falls"] == 0
    rejected = finished["rejected"]
    # The strangers did reach the simulator (so the test tests something), and were refused as such.
    assert rejected["foreign_publisher"] > 100, rejected
    assert all(rejected[r] == 0 for r in REJECT_REASONS if r != "foreign_publisher"), rejected
    warnings = [e for e in stack.events("rejected") if e["reason"] == "foreign_publisher"]
    # At most one a second from the first: the flood lasts from before the start-up wait on.
    span = time.monotonic() - flood_start
    assert 1 <= len(warnings) <= span + 1.0, f"{len(warnings)} rejection reports in {span:.1f} s"
    log = stack.log_text("simulator")
    # The (rate-limited) warning names the stranger that was refused first: the rogue or the flooder.
    assert "foreign_publisher" in log
    assert any(f"published by /walker/{who} " in log + str(warnings) for who in ("rogue", "flooder"))
