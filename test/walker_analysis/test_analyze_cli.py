"""`walker analyze BAG`: the per-step table from a recorded bag equals the analysis of its samples;
the bag written for it holds the joint states as the ROS contract lays them out (read back with
the `mcap` package and rclpy's deserializer, not the project's reader)."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from walker_analysis.run_bag import write_run_bag
from walker_analysis.sampled_run import SampledRun
from walker_analysis.steps import STEP_FIELDS, analyze_steps
from walker_sim.ros_contract import JOINT_NAMES

Analyze = Callable[..., tuple[int, str, str]]  # the analyze fixture (conftest.py)


def test_analyze_bag_json_equals_the_sample_analysis(
    uvpdw_run: SampledRun, analyze: Analyze, tmp_path: Path
) -> None:
    run = uvpdw_run
    bag = write_run_bag(run, tmp_path / "bag")
    code, out, err = analyze(str(bag), "--json")
    assert code == 0, err
    steps = json.loads(out)["steps"]
    expect = [s.record() for s in analyze_steps(run.model, run.samples, run.strike_times)]
    assert steps == json.loads(json.dumps(expect))
    assert [s["step"] for s in steps] == [1, 2, 3, 4]  # step k ends with heel strike k
    assert [s["partial"] for s in steps] == [True, False, False, False]  # step 1 from the start
    assert all(set(STEP_FIELDS) <= set(s) for s in steps)
    assert all(s["exact_times"] for s in steps)  # the bag's heel_strike events were used
    # a bare .mcap file works the same
    mcap = next(bag.glob("*.mcap"))
    code, out2, _ = analyze(str(mcap), "--json")
    assert code == 0 and json.loads(out2)["steps"] == steps
    code, csv_out, _ = analyze(str(bag), "--csv")
    lines = csv_out.strip().splitlines()
    assert code == 0 and lines[0].startswith(",".join(STEP_FIELDS)) and len(lines) == 5
    assert [line.split(",")[:2] for line in lines[1:3]] == [["1", "True"], ["2", "False"]]
    code, table, _ = analyze(str(bag))
    rows = table.splitlines()
    assert code == 0 and rows[0].split() == list(STEP_FIELDS) and len(rows) == 5
    # right-aligned columns as wide as their widest entry: every row ends where the header does,
    # each column two spaces from the next, and the values are the JSON's (at 6 significant digits)
    assert len({len(r) for r in rows}) == 1 and not rows[0].startswith(" ")
    assert [float(r.split()[STEP_FIELDS.index("period")]) for r in rows[1:]] == [
        float(f"{s['period']:.6g}") for s in steps
    ]


def _joint_states(bag: Path, topic: str = "/walker/joint_states") -> list[tuple[str, int, Any]]:
    """(schema name, log time [ns], sensor_msgs JointState) of each message on ``topic``, read with
    the `mcap` package and rclpy.serialization (independently of walker_analysis.bag and codec)."""
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    out = []
    with next(bag.glob("*.mcap")).open("rb") as f:
        for schema, _channel, message in make_reader(f).iter_messages(topics=[topic]):
            assert schema is not None
            out.append((schema.name, message.log_time, deserialize_message(message.data, JointState)))
    return out


def test_run_bag_joint_states_as_the_contract_lays_them_out(uvpdw_run: SampledRun, tmp_path: Path) -> None:
    """joint_states: name (stance_ankle, hip) (walker_sim.ros_contract.JOINT_NAMES), position
    [theta1, theta_H], velocity [theta1', theta_H'], effort [u1, u2], header stamp = log time =
    the sample's time."""
    s = uvpdw_run.samples
    msgs = _joint_states(write_run_bag(uvpdw_run, tmp_path / "bag"))
    assert len(msgs) == len(s)
    k = 1000  # t = 2 s, mid-step: u2 != 0 (u1 = 0: no ankle actuator on semicircular feet)
    schema, log_time, js = msgs[k]
    assert schema == "sensor_msgs/msg/JointState"
    assert JOINT_NAMES == ("stance_ankle", "hip") and list(js.name) == list(JOINT_NAMES)
    assert s.u2[k] > 0.1 and s.u1[k] == 0.0 and s.theta1[k] != s.theta_h[k]
    assert list(js.effort) == [s.u1[k], s.u2[k]]
    assert list(js.position) == [s.theta1[k], s.theta_h[k]]
    assert list(js.velocity) == [s.dtheta1[k], s.dtheta_h[k]]
    assert (js.header.stamp.sec, js.header.stamp.nanosec) == (2, 0) and log_time == 2_000_000_000
    assert js.header.frame_id == ""
    # and every message so
    stamps = [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for _, _, m in msgs]
    assert stamps == [t for _, t, _ in msgs] == [round(float(t) * 1e9) for t in s.t]
    assert all(list(m.name) == list(JOINT_NAMES) for _, _, m in msgs)
    pos = np.array([m.position for _, _, m in msgs])
    vel = np.array([m.velocity for _, _, m in msgs])
    eff = np.array([m.effort for _, _, m in msgs])
    assert np.array_equal(pos, np.column_stack([s.theta1, s.theta_h]))
    assert np.array_equal(vel, np.column_stack([s.dtheta1, s.dtheta_h]))
    assert np.array_equal(eff, np.column_stack([s.u1, s.u2]))


def test_analyze_errors(analyze: Analyze, tmp_path: Path) -> None:
    code, _, err = analyze(str(tmp_path / "missing"))
    assert code == 1 and "no such bag" in err
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not a bag at all, really not")
    code, _, err = analyze(str(junk))
    assert code == 1 and "not an MCAP file" in err and err.count("\n") == 1
