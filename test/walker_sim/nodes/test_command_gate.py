"""Who may command the walker: the publisher gate (pure), rate-limited reports, and a lockstep run
attacked by strangers on the controller's effort_command topic (every applied effort is the law's).

ROS_DOMAIN_IDs 150..152.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from controller_stand_ins import controller_sources_on_a_replayed_clock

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


def test_rejections_are_reported_once_a_second_per_reason_on_the_simulators_clock(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """ControllerSources._reject's rate limit, on a replayed clock: a stranger's flood of 1024
    commands a second for 6 s is reported at its first command and then every 1.0 s, with the
    count so far; a malformed command in between has a budget of its own."""
    from walker_sim.nodes.controller_sources import Source

    t0 = 100.0
    sources, node, clock = controller_sources_on_a_replayed_clock(monkeypatch, t0)
    own, rogue = b"A" * 24, b"R" * 24
    graph = [(f"/walker/{CTL}", own), ("/walker/rogue", rogue)]
    src = Source(name=CTL, topic=f"{CTL}/effort_command", node=f"/walker/{CTL}")
    src.gate = PublisherGate(src.node, lambda: list(graph), lookup_interval=0.05)
    step = 2.0**-10  # s: exact in binary, so that 1024 steps are exactly 1 s
    for i in range(6 * 1024):
        clock.now = t0 + i * step
        sources.on_command(src, b"any bytes", rogue)
        if i == 512:  # half a second in: another reason, reported at once
            sources.on_command(src, b"no JointState", own)
    foreign = [e for e in node.events if e["reason"] == "foreign_publisher"]
    # reported at commands 0, 1024, ..., 5120: the running count is the command's number + 1
    assert [e["counts"]["foreign_publisher"] for e in foreign] == [1, 1025, 2049, 3073, 4097, 5121]
    assert all("published by /walker/rogue " in e["detail"] for e in foreign)
    assert [e["counts"]["malformed"] for e in node.events if e["reason"] == "malformed"] == [1]
    assert len(node.warnings) == len(node.events) == 7
    assert node.counters["foreign_publisher"] == 6 * 1024 and node.counters["malformed"] == 1
    # just under a second after the last report: still quiet; at the second: reported
    clock.now = t0 + 5 * 1024 * step + 1.0 - step
    sources.on_command(src, b"any bytes", rogue)
    assert len(node.events) == 7
    clock.now = t0 + 5 * 1024 * step + 1.0
    sources.on_command(src, b"any bytes", rogue)
    assert len(node.events) == 8 and node.events[-1]["counts"]["foreign_publisher"] == 6 * 1024 + 2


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


def test_law_torques_is_the_papers_uvpdw_worked_out_by_hand() -> None:
    """law_torques, the attacked run's reference, against Eq. (23) by hand (not walker_sim.laws).

    The defaults: Table I, semicircular feet R = 0.5, phi = 0.01, torque_limit 20 N m. M = 20 kg,
    K0 = m_H l + m a + m l = 17.5, m b = 2.5, M g tan(phi) = 196.2 * 0.010000333 = 1.962065403.
    A joint state [theta1, theta_H], [theta1', theta_H']: theta2 = theta1 - theta_H.

    * [-0.30, -0.60], [1.12, 0.28]: theta2 = 0.30, theta2' = 0.84, cos 0.3 = 0.955336489;
      X_g' (Eq. 34) = 0.5 * 1.12 * (1 - 0.955336489) + (17.5 * 1.12 - 2.5 * 0.84) * 0.955336489 / 20
      = 0.025011566 + 0.835919428 = 0.860930994; u_H = 1.962065403 * 0.860930994 / 0.28 = 6.032867563.
    * [0.20, 0.50], [0.60, 1.50]: theta2 = -0.30, theta2' = -0.90, cos 0.2 = 0.980066578;
      X_g' = 0.3 * 0.019933422 + (17.5 * 0.6 * 0.980066578 + 2.5 * 0.9 * 0.955336489) / 20
      = 0.005980027 + 0.622010308 = 0.627990335; u_H = 1.962065403 * 0.627990335 / 1.5 = 0.821438740.
    * [-0.30, -0.60], [1.12, 0.02]: theta2' = 1.10, X_g' = 0.025011566 + (19.6 - 2.75) * 0.955336489
      / 20 = 0.829882558; u_H = 1.962065403 * 0.829882558 / 0.02 = 81.4 > 20: clipped to +20.
    """
    desc = {**WalkerParameters().to_dict(), "torque_limit": 20.0}
    states = [
        (0, (-0.30, -0.60), (1.12, 0.28), (0.0, 0.0)),
        (2_000_000, (0.20, 0.50), (0.60, 1.50), (0.0, 0.0)),
        (4_000_000, (-0.30, -0.60), (1.12, 0.02), (0.0, 0.0)),
    ]
    got = law_torques(desc, states)
    hand = [(0.0, 6.032867563), (0.0, 0.821438740), (0.0, 20.0)]
    assert len(got) == len(hand)
    for u, h in zip(got, hand, strict=True):
        assert u == pytest.approx(h, abs=1e-8), (got, hand)  # the numbers above: rounded to 1e-9


def test_strangers_on_the_command_topic_cost_the_controller_no_tick(make_stack: Any) -> None:
    stack = make_stack(150)
    stack.record_states()
    model = stack.latched("model_description")
    topic = f"{CTL}/effort_command"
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
    # Reported from the first refusal on, each report with the count so far. How often: at most
    # once a second on the simulator's own clock, a rule checked on a replayed clock by
    # test_rejections_are_reported_once_a_second_per_reason_on_the_simulators_clock (not here
    # against this machine's wall clock).
    counted = [e["counts"]["foreign_publisher"] for e in warnings]
    assert counted and counted == sorted(set(counted)), counted
    assert len(warnings) < rejected["foreign_publisher"], "every refusal was reported"
    log = stack.log_text("simulator")
    # The first report is the first refusal (count 1). Read from the simulator's log: the status
    # event may precede the test's subscription matching (the flood starts before the run does, and
    # status is volatile), but the log has every report, and the events seen are among them.
    logged = [int(n) for n in re.findall(r"foreign_publisher: .* \((\d+) so far\)", log)]
    assert logged and logged[0] == 1 and logged == sorted(set(logged)), logged
    assert set(counted) <= set(logged), (counted, logged)
    # The (rate-limited) warning names the stranger that was refused first: the rogue or the flooder.
    assert "foreign_publisher" in log
    assert any(f"published by /walker/{who} " in log + str(warnings) for who in ("rogue", "flooder"))
