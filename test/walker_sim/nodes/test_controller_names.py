"""Controller names from anyone: select_controller names that rcl cannot resolve (225+ characters,
non-ASCII letters) are refused with one warning and the simulator keeps ticking; the same names as
start-up parameters give one line on stderr and exit 2. Refusals are rate-limited per reason.

ROS_DOMAIN_IDs 151..152.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from controller_stand_ins import controller_sources_on_a_replayed_clock
from std_msgs.msg import String

from walker_sim.ros_contract import stream_qos

REPO = Path(__file__).resolve().parents[3]
LONG = "c" * 225
UNICODE = "ünïcødé_控制器"


@pytest.mark.parametrize(
    "arg",
    [
        f"controller:={LONG}",
        f"controller:={UNICODE}",
        f"controllers:=[{LONG}]",
        f"controllers:=[ok_controller, {UNICODE}]",
    ],
)
def test_bad_controller_names_at_startup_give_one_line_and_exit_2(arg: str) -> None:
    env = dict(os.environ, ROS_DOMAIN_ID="151", ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env["PYTHONPATH"] = str(REPO)
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "walker_sim.nodes.simulator_node",
            "--ros-args",
            "-r",
            "__ns:=/walker",
            "-p",
            arg,
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert out.returncode == 2, out.stderr
    assert len(lines) == 1 and "Traceback" not in out.stderr, out.stderr
    assert lines[0].startswith("simulator: error: controller name ") and "invalid" in lines[0]
    assert len(lines[0]) < 300, "the name is shortened in the message"


def test_swap_refusals_are_reported_once_a_second_per_kind_on_the_simulators_clock(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """ControllerSources._refuse's rate limit on a replayed clock (no ROS graph): every refusal
    is counted; one of a kind is reported (warning and swap_refused) at its first, then not
    before a second has passed since the last report, with the count so far; another kind has
    its own budget."""
    t0 = 100.0
    sources, node, clock = controller_sources_on_a_replayed_clock(monkeypatch, t0)
    events, warnings = node.events, node.warnings

    def select(name: str, at: float) -> None:
        clock.now = at
        sources.on_select(String(data=name))

    step = 2.0**-6  # s: exact in binary
    select(LONG, t0)
    for i in range(1, 31):  # a burst over the next 0.47 s
        select(LONG, t0 + i * step)
    select("nobody_here", t0 + 32 * step)  # another kind (unknown_controller): reported at once
    select(UNICODE, t0 + 1.0 - step)  # invalid_name again, just under a second on: counted only
    assert [(e["kind"], e["counts"]) for e in events] == [
        ("invalid_name", {"invalid_name": 1}),
        ("unknown_controller", {"invalid_name": 31, "unknown_controller": 1}),
    ]
    select(UNICODE, t0 + 1.0)  # a second after the last invalid_name report: reported
    assert len(events) == 3 and events[-1]["controller"] == UNICODE and "ASCII" in events[-1]["reason"]
    assert events[-1]["counts"] == {"invalid_name": 33, "unknown_controller": 1}
    assert node.stats["swaps_refused"] == 34 and len(warnings) == 3
    assert "(33 invalid_name so far)" in warnings[-1]


def _refusal_warnings(stack: Any) -> list[str]:
    return [line for line in stack.log_text("simulator").splitlines() if "select_controller" in line]


def test_unresolvable_names_on_select_controller_are_refused_and_the_simulator_keeps_ticking(
    make_stack: Any,
) -> None:
    stack = make_stack(152)
    stack.record_states()
    stack.start("uvpdw_controller")
    stack.start(
        "simulator",
        params={"mode": "lockstep", "controller": "uvpdw_controller", "wait_for_nodes": ["uvpdw_controller"]},
    )
    assert stack.spin_until(lambda: len(stack.states) > 50, 30.0)
    select = stack.node.create_publisher(String, "select_controller", stream_qos(100))
    assert stack.spin_until(lambda: select.get_subscription_count() > 0, 10.0)
    select.publish(String(data=LONG))
    first = stack.wait_event("swap_refused", 10.0)
    assert first["kind"] == "invalid_name" and first["active"] == "uvpdw_controller"
    assert first["controller"].endswith("(225 characters)")
    # A burst of the same: counted, but reported at most once a second (the rule, on a replayed
    # clock: test_swap_refusals_are_reported_once_a_second_per_kind_on_the_simulators_clock).
    for _ in range(30):
        select.publish(String(data=LONG))
    # Then the non-ASCII name, one every 100 ticks until it is refused and reported (a second or
    # more after the first report), with the count so far. Counted, not timed.
    sent, base = 0, len(stack.states)

    def unicode_reported() -> bool:
        nonlocal sent
        if any(e["controller"] == UNICODE for e in stack.events("swap_refused")):
            return True
        if len(stack.states) >= base + 100 * sent:
            select.publish(String(data=UNICODE))
            sent += 1
        return False

    assert stack.spin_until(unicode_reported, 60.0), (sent, stack.events("swap_refused"))
    events = stack.events("swap_refused")
    last = next(e for e in events if e["controller"] == UNICODE)
    assert "ASCII" in last["reason"]
    reported = events[: events.index(last) + 1]
    # (select_controller is a 10-deep queue: part of the burst may be dropped before it is read)
    assert 3 <= last["counts"]["invalid_name"] <= 1 + 30 + sent, (last, sent)
    # rate-limited: fewer reports than refusals (the burst took no report of its own each)
    assert len(reported) < last["counts"]["invalid_name"], (reported, last)
    # Alive and ticking, still under its controller.
    n = len(stack.states)
    assert stack.spin_until(lambda: len(stack.states) > n + 100, 20.0)
    assert stack.procs["simulator"].poll() is None
    warnings = _refusal_warnings(stack)
    assert len(warnings) == len(events), warnings
    assert "Traceback" not in stack.log_text("simulator")
