"""The whole stack as separate processes: pacing, lockstep gait and determinism, controller swaps,
and `walker bringup` end to end.

ROS_DOMAIN_IDs 31..38, 190 and 193, one per test; localhost discovery only. Processes are started as a user
starts them (``python -m walker_sim.nodes.simulator_node --ros-args ...`` from a checkout) and always
stopped by the ``make_stack`` fixture.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from walker_analysis.limit_cycle import find_limit_cycle
from walker_control.laws import make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters
from walker_sim.ros_contract import stream_qos

REPO = Path(__file__).resolve().parents[2]


def _cycle_speed(params: WalkerParameters, law: str, **gains: float) -> float:
    model = WalkerModel(params)
    cycle = find_limit_cycle(model, make_law(law, model, **gains).torque_flagged)
    assert cycle.converged and cycle.step is not None
    return cycle.step.speed


def _all_strikes(stack: Any, finished: dict[str, Any]) -> None:
    """Every heel_strike event of the run: they come on their own topic, and may arrive after the
    'finished' status event (the simulator counts its steps in it)."""
    n = finished["steps"]
    assert stack.spin_until(lambda: len(stack.strikes) >= n, 30.0), (len(stack.strikes), n)


def _selector(stack: Any) -> Any:
    """The select_controller publisher, made before the simulator starts (matched by then)."""
    return stack.node.create_publisher(String, "select_controller", stream_qos(10))


def _lockstep(stack: Any, duration: float, controller: str = "uvpdw_controller", **sim: Any) -> None:
    params = {
        "mode": "lockstep",
        "controller": controller,
        "duration": duration,
        "wait_for_nodes": ["tester"],
        "stats_period": 0.5,
        "command_timeout": 5.0,  # a loaded 2-core machine may stall a process for a while
        **sim,
    }
    stack.start("simulator", params=params)


# Realtime runs with at most this share of ticks run on a command two or more ticks old are held to
# the limit cycle's speed to 3 %. At load 8-12 (helpers' test loops beside the suite) 16-39 % of the
# ticks were, and the speed came out -2.7 to +5.7 % off (SR 0.0171-0.0225): another closed loop.
HELD_FOR_THE_CYCLE = 0.1


def test_realtime_counts_the_ticks_run_on_an_older_command(make_stack: Any) -> None:
    """held_ticks: a controller (the test) that answers only the even states leaves every odd tick
    to run on the previous answer, and the simulator counts each of them (held_ticks_2: those on
    an answer two or more ticks old, fewer)."""
    stack = make_stack(190)
    pub = stack.node.create_publisher(JointState, "tester/effort_command", stream_qos())

    def answer(msg: JointState) -> None:
        k = (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec) // 2_000_000
        if k % 2 == 0:
            cmd = JointState()
            cmd.header.stamp = msg.header.stamp
            cmd.name, cmd.effort = ["hip"], [0.0]
            pub.publish(cmd)

    stack.node.create_subscription(JointState, "joint_states", answer, stream_qos(1000))
    params = {"mode": "realtime", "controller": "tester", "wait_for_nodes": ["tester"], "duration": 1.0}
    stack.start("simulator", params=params)
    finished = stack.wait_event("finished", 60.0)
    assert finished["ticks"] == 500
    # The odd states are never answered, so the 250 ticks from them are held whatever the timing;
    # the exact counts, on a replayed clock: test/walker_sim/nodes/test_simulator_pacing.py.
    assert finished["ticks"] // 2 <= finished["held_ticks"] <= finished["ticks"], finished
    assert 0 <= finished["held_ticks_2"] <= finished["held_ticks"], finished


def test_realtime_publishes_every_tick_and_reports_its_pacing(make_stack: Any) -> None:
    """Realtime mode end to end: every tick of the grid published, none lost, and the stats carry
    its pacing figures. No wall-clock bound (the machine is shared and noisy): when a tick counts
    late, and its exact lateness, are checked on a replayed clock in
    test/walker_sim/nodes/test_simulator_pacing.py; here only what holds by definition."""
    stack = make_stack(31)
    stamps: list[int] = []  # ns
    stack.node.create_subscription(
        JointState,
        "joint_states",
        lambda msg: stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec),
        stream_qos(10000),
    )
    stack.start("uvpdw_controller")
    stack.start(
        "simulator",
        params={"mode": "realtime", "controller": "uvpdw_controller", "wait_for_nodes": ["tester"]},
    )
    stack.wait_event("started", 30.0)

    def stats_after_1500_ticks() -> list[dict[str, Any]]:
        return [e for e in stack.events("stats") if e["ticks"] >= 1500]

    assert stack.spin_until(lambda: len(stamps) >= 1500 and bool(stats_after_1500_ticks()), 60.0)
    assert stamps == [k * 2_000_000 for k in range(len(stamps))]  # the tick grid, none lost
    stats = stats_after_1500_ticks()[0]
    assert isinstance(stats["ticks"], int), stats
    assert isinstance(stats["late_ticks"], int) and 0 <= stats["late_ticks"] <= stats["ticks"], stats
    # Percentiles (p50, p99, max) of durations: lateness is max(0, now - deadline), the command
    # latency a perf_counter difference, from a command's receipt back to its state's publication.
    for key in ("lateness_ms", "command_latency_ms"):
        p = stats[key]
        assert isinstance(p, dict) and set(p) == {"p50", "p99", "max"}, (key, stats)
        assert all(isinstance(v, float) for v in p.values()), (key, p)
        assert 0.0 <= p["p50"] <= p["p99"] <= p["max"], (key, p)
    assert not stack.events("fall")


def test_lockstep_uvpdw_walks_at_the_limit_cycle_speed(make_stack: Any) -> None:
    expected = _cycle_speed(WalkerParameters(), "uvpdw", phi=0.01)
    stack = make_stack(32)
    stack.start("uvpdw_controller", params={"phi": 0.01})
    _lockstep(stack, 8.0)
    _all_strikes(stack, stack.wait_event("finished", 90.0))
    steps = [s for s in stack.strikes if not s["first_step"]]
    assert len(steps) >= 7
    speed = (steps[-1]["com_x"] - steps[0]["com_x"]) / (steps[-1]["time"] - steps[0]["time"])
    assert speed == pytest.approx(expected, rel=0.005)
    for s in steps:
        assert s["specific_resistance"] == pytest.approx(0.01, rel=0.01)  # tan(phi), Eq. 27
    assert not stack.events("fall")
    finished = stack.events("finished")[0]
    assert finished["ticks"] == 4000 and finished["tick"] == 4000
    assert sum(finished["rejected"].values()) == 0


def _run_once(make_stack: Any, domain: int) -> list[Any]:
    stack = make_stack(domain)
    stack.record_states()
    stack.start("uvpdw_controller")
    _lockstep(stack, 2.0)
    stack.wait_event("finished", 60.0)
    assert stack.spin_until(lambda: len(stack.states) >= 1001, 30.0), len(stack.states)
    stack.close()
    return list(stack.states)


def test_lockstep_runs_are_bit_identical(make_stack: Any) -> None:
    first = _run_once(make_stack, 33)
    second = _run_once(make_stack, 34)
    assert len(first) == 1001  # ticks 0..1000, none lost
    assert [s[0] for s in first] == [k * 2_000_000 for k in range(1001)]
    assert first == second  # stamps, positions, velocities, efforts: bit for bit


def _select_at(stack: Any, pub: Any, name: str, t_select: float) -> None:
    assert stack.spin_until(lambda: pub.get_subscription_count() > 0, 60.0), "select_controller unmatched"
    assert stack.spin_until(lambda: bool(stack.states) and stack.states[-1][0] * 1e-9 >= t_select, 60.0)
    pub.publish(String(data=name))


def test_uvpdw_swap_mid_stride_keeps_walking_and_speeds_up(make_stack: Any) -> None:
    """Realtime mode, so that this test's clock is the sim's: the swap lands mid-stride."""
    fast = _cycle_speed(WalkerParameters(), "uvpdw", phi=0.02)
    stack = make_stack(35)
    stack.record_states()
    pub = _selector(stack)
    stack.start("uvpdw_controller", params={"phi": 0.01})
    stack.start("uvpdw_controller", name="uvpdw_fast", params={"phi": 0.02})
    stack.start(
        "simulator",
        params={
            "mode": "realtime",
            "controller": "uvpdw_controller",
            "controllers": ["uvpdw_fast"],
            "duration": 14.0,
            "wait_for_nodes": ["tester"],
        },
    )
    stack.wait_event("started", 30.0)
    assert stack.spin_until(lambda: len(stack.strikes) >= 2, 30.0)
    # half a step (~0.41 s) after the second heel strike, in sim time: a wall-clock wait after the
    # event's arrival put the swap 0.14 s before the next strike on a loaded machine
    t_select = float(stack.strikes[1]["time"]) + 0.4
    assert stack.spin_until(
        lambda: (
            pub.get_subscription_count() > 0 and bool(stack.states) and stack.states[-1][0] * 1e-9 >= t_select
        ),
        30.0,
    )
    pub.publish(String(data="uvpdw_fast"))
    swap = stack.wait_event("controller_swap", 10.0)
    assert swap["to"] == "uvpdw_fast"
    finished = stack.wait_event("finished", 60.0)
    _all_strikes(stack, finished)
    # mid-stride: well away from both heel strikes around the swap
    assert min(abs(s["time"] - swap["time"]) for s in stack.strikes) > 0.15
    assert not stack.events("fall")
    last = stack.strikes[-1]
    assert last["controller"] == "uvpdw_fast"
    # Converged to the phi = 0.02 gait (0.863 m/s; the phi = 0.01 one walks 0.723). Realtime holds
    # the latest command, which under load is late more often (held_ticks, held_ticks_2 count it):
    # 0.863-0.874 m/s on a lightly loaded machine, hence 3 % and not the lockstep tests' 1 %. The
    # median of the last three steps, not the last alone: the last step's SR came out 6 % off with
    # only 0.6 % of all ticks held two (once, in a full run at load 2-3; the other steps were not
    # logged), as one step hit by a stall of the host would (its ticks run on one old command).
    held = finished["held_ticks_2"] / finished["ticks"]
    said = {k: finished[k] for k in ("ticks", "held_ticks", "held_ticks_2")}  # for a failure's message
    tail = stack.strikes[-3:]
    assert all(s["controller"] == "uvpdw_fast" for s in tail)
    speed = statistics.median(s["speed"] for s in tail)
    sr = statistics.median(s["specific_resistance"] for s in tail)
    slow = _cycle_speed(WalkerParameters(), "uvpdw", phi=0.01)
    assert speed > slow + 0.5 * (fast - slow), (tail, said)  # sped up, in any case
    if held <= HELD_FOR_THE_CYCLE:
        assert speed == pytest.approx(fast, rel=0.03), (tail, said)
        assert sr == pytest.approx(0.02, rel=0.05), (tail, said)


def test_abrupt_ctr_mu_swap_is_detected_as_a_fall(make_stack: Any) -> None:
    stack = make_stack(36)
    stack.record_states()
    pub = _selector(stack)
    flat = {"feet": "flat", "radius": 0.0}
    gait = {"initial_gait.law": "ctr", "initial_gait.phi": 0.02, "initial_gait.mu": 2.5}
    stack.start("ctr_controller", params={"phi": 0.02, "mu": 2.5})
    stack.start("ctr_controller", name="ctr_mu8", params={"phi": 0.02, "mu": 8.0})
    # Lockstep runs at several times real time: the swap lands wherever the message finds the run,
    # so the fall is timed from the swap and the run outlasts any of it (the fall halts it).
    _lockstep(stack, 600.0, controller="ctr_controller", controllers=["ctr_mu8"], **flat, **gait)
    stack.wait_event("started", 30.0)
    _select_at(stack, pub, "ctr_mu8", 1.5)
    swap = stack.wait_event("controller_swap", 10.0)
    assert swap["to"] == "ctr_mu8"
    fall = stack.wait_event("fall", 120.0)
    assert 0.0 < fall["time"] - swap["time"] < 10.0, "the fall comes within a few steps of the swap"
    assert any(w in fall["reason"] for w in ("hip", "stance leg", "heel strike"))
    assert not stack.events("finished")


def test_ctr_mu_swap_2_5_to_5_keeps_walking_and_speeds_up(make_stack: Any) -> None:
    # The compatible CTR swap of issue 3: mu 2.5 -> 5 on flat feet (phi = 0.02) mid-run keeps
    # walking and settles on the mu = 5 limit cycle (1 % on the speed: lockstep zero-order hold
    # at 500 Hz is ~0.1 % off the continuous-feedback cycle, the rest is the tail of the transient).
    flat_params = WalkerParameters(feet=Feet.FLAT, radius=0.0)
    slow = _cycle_speed(flat_params, "ctr", phi=0.02, mu=2.5)
    fast = _cycle_speed(flat_params, "ctr", phi=0.02, mu=5.0)
    assert fast > slow * 1.02
    stack = make_stack(49)
    pub = _selector(stack)
    flat = {"feet": "flat", "radius": 0.0}
    gait = {"initial_gait.law": "ctr", "initial_gait.phi": 0.02, "initial_gait.mu": 2.5}
    stack.start("ctr_controller", params={"phi": 0.02, "mu": 2.5})
    stack.start("ctr_controller", name="ctr_mu5", params={"phi": 0.02, "mu": 5.0})
    stack.record_states()
    # The settling is timed from the swap (wherever the message finds the fast lockstep run): 11 s
    # of sim time after it, then this test stops the run.
    _lockstep(stack, 600.0, controller="ctr_controller", controllers=["ctr_mu5"], **flat, **gait)
    stack.wait_event("started", 30.0)
    _select_at(stack, pub, "ctr_mu5", 1.9)
    swap = stack.wait_event("controller_swap", 10.0)
    assert swap["to"] == "ctr_mu5"
    settled = swap["time"] + 11.0
    assert stack.spin_until(lambda: any(s["time"] > settled for s in stack.strikes), 120.0)
    assert stack.stop("simulator") == 0
    assert not stack.events("fall")
    before = [s for s in stack.strikes if s["time"] < swap["time"] and not s.get("first_step")]
    assert before and before[-1]["speed"] == pytest.approx(slow, rel=0.01)
    last = next(s for s in stack.strikes if s["time"] > settled)
    assert last["controller"] == "ctr_mu5"
    assert last["speed"] == pytest.approx(fast, rel=0.01)


def _bringup(args: list[str], domain: int, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONPATH=str(REPO))
    env.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)  # bringup must set LOCALHOST itself
    return subprocess.run(
        [sys.executable, "-m", "walker_analysis.bringup", *args],
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=REPO,
    )


def test_bringup_runs_swaps_and_prints_the_step_table(tmp_path: Path) -> None:
    out = _bringup(
        [
            "--duration",
            "4",
            "--swap-at",
            "2",
            "--swap-phi",
            "0.02",
            "--no-analysis",
            "--startup-timeout",
            "30",
        ],
        37,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert "per-step table" in out.stdout
    assert "controller_swap" in out.stdout
    assert "uvpdw_controller_b" in out.stdout.split("per-step table")[1]
    assert "Traceback" not in out.stderr


def test_bringup_listens_on_no_shared_memory_port() -> None:
    """``walker bringup``'s own participant (its readers of the status events and the steps) loads
    the nodes' Fast DDS profile, as every node does: no shared-memory port of its own, the one a
    writer's process may mark broken and stop serving (walker_sim/data/fastdds_profile.xml). Run
    with no profile variable set, as a user would; without it the process listens on one."""
    import time

    env = dict(os.environ, ROS_DOMAIN_ID="193", PYTHONPATH=str(REPO))
    for name in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"):
        env.pop(name, None)
    argv = [sys.executable, "-m", "walker_analysis.bringup", "--duration", "2", "--no-analysis"]
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, cwd=REPO)
    ports: set[str] = set()
    seen_ros = False
    try:
        while proc.poll() is None:
            fds = Path(f"/proc/{proc.pid}/fd")
            try:
                links = [os.readlink(fd) for fd in fds.iterdir()]
            except OSError:  # the process ended meanwhile, or a descriptor closed
                continue
            seen_ros = seen_ros or any("fastrtps" in link or "socket:" in link for link in links)
            ports.update(link for link in links if "fastrtps_port" in link)
            time.sleep(0.05)
        out = proc.communicate(timeout=60)[0].decode(errors="replace")
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, out
    assert seen_ros and ports == set(), (ports, out[-2000:])


def test_bringup_rejects_a_law_the_feet_cannot_use() -> None:
    out = _bringup(["--controller", "ctr", "--feet", "semicircular"], 38, timeout=60)
    assert out.returncode == 2
    assert "ankle actuator" in out.stderr
    assert "Traceback" not in out.stderr


def test_model_description_is_latched_and_complete(make_stack: Any) -> None:
    stack = make_stack(39)
    got = stack.latched("model_description")
    stack.start("simulator", params={"mode": "realtime", "initial_state": [-0.3, 0.3, 1.1, 0.8]})
    assert stack.spin_until(lambda: bool(got), 30.0)
    desc = json.loads(got[0])
    params = WalkerParameters.from_dict({k: desc[k] for k in WalkerParameters.__dataclass_fields__})
    assert params == WalkerParameters(feet=Feet.SEMICIRCULAR)
    assert desc["rate"] == 500.0 and desc["mode"] == "realtime" and desc["torque_limit"] == 20.0


def test_bringup_exits_1_when_a_node_dies(tmp_path: Path) -> None:
    params = tmp_path / "bad.yaml"
    params.write_text("/**/simulator:\n  ros__parameters:\n    mass_hip: -1.0\n")
    out = _bringup(["--duration", "2", "--no-analysis", "--params-file", str(params)], 41)
    assert out.returncode == 1, out.stdout + out.stderr
    assert "node simulator+uvpdw_controller died (exit code 2)" in out.stdout  # the container
    assert "mass_hip=-1.0 is invalid" in out.stderr


@pytest.mark.parametrize("how", ["ctrl_c", "sigterm"])
def test_bringup_ctrl_c_stops_everything_and_finalizes_the_bag(tmp_path: Path, how: str) -> None:
    """Ctrl-C in the terminal (SIGINT to the foreground group), or SIGTERM to bringup alone (as a
    supervisor sends it): every node stops (each runs in its own session) and the bag is whole."""
    import signal

    from walker_analysis import executables

    record = executables.available("recorder")
    bag = tmp_path / "bag"
    proc, seen = _bringup_walking("42", bag if record else None)
    try:
        if how == "ctrl_c":
            os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C in the terminal: the whole foreground group
        else:
            proc.send_signal(signal.SIGTERM)
        try:
            rest, _ = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired as exc:  # say what it printed meanwhile
            proc.kill()
            raise AssertionError("".join(seen) + str(exc.output or "")) from None
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        left = _processes_of_domain("42")  # nodes that outlived bringup (each has its own session)
        for pid in left:
            os.kill(pid, signal.SIGKILL)
    output = "".join(seen) + rest
    assert proc.returncode == 0, output
    assert "stopping the nodes" in output and "per-step table" in output
    if record:
        assert (bag / "metadata.yaml").is_file(), output
    assert not left, f"nodes outlived bringup: {left}"


def test_bringup_killed_by_sigkill_leaves_no_node_running(tmp_path: Path) -> None:
    """SIGKILL gives bringup no chance to stop its nodes: each stops on its own (the kernel's
    parent-death SIGTERM, ros_runtime.stop_with_parent), the recorder closing its bag."""
    import signal
    import time

    from walker_analysis import executables

    record = executables.available("recorder")
    bag = tmp_path / "bag"
    proc, seen = _bringup_walking("194", bag if record else None)
    left: list[int] = []
    try:
        started = _processes_of_domain("194")
        assert len(started) >= 2, "".join(seen)  # bringup and its nodes
        proc.kill()
        proc.wait()
        deadline = time.monotonic() + 45  # each node's flush (ros_runtime.FLUSH_TIMEOUT) and exit
        while time.monotonic() < deadline and _processes_of_domain("194"):
            time.sleep(0.1)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        left = _processes_of_domain("194")
        for pid in left:
            os.kill(pid, signal.SIGKILL)
    assert not left, f"nodes outlived a SIGKILLed bringup: {left}"
    if record:
        assert (bag / "metadata.yaml").is_file()


def _bringup_walking(domain: str, bag: Path | None) -> tuple[subprocess.Popen[str], list[str]]:
    """bringup (--duration 0, recording to ``bag`` if given) in its own session, once it has
    printed step 2; and what it printed so far."""
    import time

    env = dict(os.environ, ROS_DOMAIN_ID=domain, PYTHONPATH=str(REPO))
    args = ["--duration", "0", "--no-analysis"] + (["--record", str(bag)] if bag is not None else [])
    proc = subprocess.Popen(
        [sys.executable, "-m", "walker_analysis.bringup", *args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        cwd=REPO,
        start_new_session=True,
    )
    assert proc.stdout is not None
    seen = []
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        seen.append(line)
        if "step    2" in line:
            return proc, seen
    proc.kill()
    proc.wait()
    raise AssertionError("".join(seen))


def _processes_of_domain(domain: str) -> list[int]:
    """The processes started with ROS_DOMAIN_ID=domain (bringup's nodes inherit its environment)."""
    pids = []
    for p in Path("/proc").iterdir():
        try:
            if p.name.isdigit() and f"ROS_DOMAIN_ID={domain}\0".encode() in (p / "environ").read_bytes():
                pids.append(int(p.name))
        except OSError:  # gone meanwhile, or not ours to read
            continue
    return pids


def test_bringup_reports_a_fall_with_exit_code_3() -> None:
    out = _bringup(
        [
            "--feet",
            "flat",
            "--controller",
            "ctr",
            "--phi",
            "0.02",
            "--mu",
            "2.5",
            "--swap-at",
            "1.2",
            "--swap-mu",
            "8.0",
            "--duration",
            "30",
            "--no-analysis",
            "--quiet",
        ],
        43,
    )
    assert out.returncode == 3, out.stdout + out.stderr
    assert "the walker FELL" in out.stdout
