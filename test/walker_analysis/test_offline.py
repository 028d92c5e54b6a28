"""`walker analyze BAG`: the per-step table from a recorded bag equals the analysis of its samples."""

from __future__ import annotations

import io
import json
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest

from walker_analysis import offline
from walker_analysis.limit_cycle import find_limit_cycle
from walker_analysis.offline import SampledRun, simulate_samples, write_run_bag
from walker_analysis.steps import STEP_FIELDS, analyze_steps
from walker_control.laws import make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import WalkerParameters


@pytest.fixture(scope="module")
def run() -> SampledRun:
    model = WalkerModel(WalkerParameters())
    law = make_law("uvpdw", model, phi=0.01)
    lc = find_limit_cycle(model, law.torque_flagged)
    assert lc.fixed_point is not None
    return simulate_samples(model, law.torque_flagged, lc.fixed_point, 3.5)


def _analyze(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        code = offline.main(list(argv))
    return code, out.getvalue(), err.getvalue()


def test_cdr_codec_matches_rclpy_serialization() -> None:
    from geometry_msgs.msg import PoseStamped
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    data = offline.encode_joint_state(1_500_000_123, (0.1, -0.2), (1.0, 2.0), (0.0, 0.5), frame_id="w")
    msg = deserialize_message(data, JointState)
    assert list(msg.name) == ["stance_ankle", "hip"] and msg.header.frame_id == "w"
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1, 500_000_123)
    assert list(msg.position) == [0.1, -0.2] and list(msg.effort) == [0.0, 0.5]
    # rclpy's serializer leaves its padding bytes unspecified: compare by decoding its bytes
    assert offline.decode_joint_state(bytes(serialize_message(msg))) == offline.decode_joint_state(data)
    assert len(serialize_message(msg)) == len(data)
    dec = offline.JointStateDecoder()
    for _ in range(2):  # the full decode, then the cached-layout fast path
        assert dec.decode(data) == (1_500_000_123, (0.1, -0.2), (1.0, 2.0), (0.0, 0.5))
    other = offline.encode_joint_state(5, (0.3,), (), (1.0, 2.0, 3.0), names=("a",))
    assert dec.decode(other) == (5, (0.3,), (), (1.0, 2.0, 3.0))
    pose = PoseStamped()
    pose.header.frame_id = "world"
    pose.pose.position.x, pose.pose.position.z = 1.25, 0.75
    assert offline.decode_pose_stamped(bytes(serialize_message(pose)))[2] == (1.25, 0.0, 0.75)
    assert bytes(serialize_message(String(data='{"time": 1.0}'))) == offline.encode_string('{"time": 1.0}')
    assert offline.decode_string(offline.encode_string("héllo")) == "héllo"
    with pytest.raises(offline.CdrError):
        offline.decode_joint_state(data[:20])


def test_analyze_bag_json_equals_the_sample_analysis(run: SampledRun, tmp_path: Path) -> None:
    bag = write_run_bag(run, tmp_path / "bag")
    code, out, err = _analyze(str(bag), "--json")
    assert code == 0, err
    steps = json.loads(out)["steps"]
    expect = [s.record() for s in analyze_steps(run.model, run.samples, run.strike_times)]
    assert steps == json.loads(json.dumps(expect))
    assert len(steps) == 3
    assert all(set(STEP_FIELDS) <= set(s) for s in steps)
    assert all(s["exact_times"] for s in steps)  # the bag's heel_strike events were used
    # a bare .mcap file works the same
    mcap = next(bag.glob("*.mcap"))
    code, out2, _ = _analyze(str(mcap), "--json")
    assert code == 0 and json.loads(out2)["steps"] == steps
    code, csv_out, _ = _analyze(str(bag), "--csv")
    lines = csv_out.strip().splitlines()
    assert code == 0 and lines[0].startswith(",".join(STEP_FIELDS)) and len(lines) == 4
    code, table, _ = _analyze(str(bag))
    assert code == 0 and "specific_resistance" in table.splitlines()[0]


def test_analyze_errors(tmp_path: Path) -> None:
    code, _, err = _analyze(str(tmp_path / "missing"))
    assert code == 1 and "no such bag" in err
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not a bag at all, really not")
    code, _, err = _analyze(str(junk))
    assert code == 1 and "not an MCAP file" in err and err.count("\n") == 1
