"""Bags whose String events carry hostile JSON (deep nesting, numbers too large for a float, not
JSON, not UTF-8): the offline readers (`walker analyze`'s load_bag, `walker animate`'s
track_from_bag) skip each such message and read the rest as if it were not there.

A payload of 100,000 '[' makes json.loads raise RecursionError, which a reader's
``except ValueError`` does not catch (walker_sim/payloads.py); before that fix such a message
ended the command with a traceback.

The hostile bag is also read with the `mcap` package and rclpy's deserializer (not the project's
reader): it does carry the hostile payloads, and its joint states are the run's, laid out as the
ROS contract says (walker_sim.ros_contract.JOINT_NAMES: effort [u1, u2], position [theta1, theta_H]).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from walker_analysis.animate.sources import track_from_bag
from walker_analysis.bag.reader import BagReader
from walker_analysis.bag.writer import BagWriter
from walker_analysis.codec import encode_string
from walker_analysis.run_bag import load_bag, write_run_bag
from walker_analysis.sampled_run import SampledRun
from walker_sim.ros_contract import JOINT_NAMES

HOSTILE = [
    "[" * 100_000,  # RecursionError in json.loads
    '{"a":' * 50_000 + "1" + "}" * 50_000,
    '{"event": "heel_strike", "time": 1e999}',  # inf
    '{"event": "reset", "time": ' + "9" * 5000 + "}",  # an int too large for a float
    '{"event": "heel_strike", "time": NaN}',
    "not json at all \u2603",
    '["a list", "not an object"]',
    '{"event": "heel_strike", "time": "0.5"}',
]

Analyze = Callable[..., tuple[int, str, str]]  # the analyze fixture (conftest.py)
NOT_A_STRING = b"\x00\x01\x00\x00\xff\xfe"  # CDR that is no String


def _with_hostile_events(clean: Path, out: Path) -> Path:
    """The clean bag's messages, with every HOSTILE payload on each String topic, before the
    model description and between the samples."""
    with BagReader(clean) as reader:
        topics = [(t.name, t.type) for t in reader.topics()]
        msgs = list(reader.messages())
    strings = [name for name, ty in topics if ty == "std_msgs/msg/String"]
    assert {n.rsplit("/", 1)[-1] for n in strings} >= {"model_description", "heel_strike", "status"}
    with BagWriter(out) as w:
        for name, ty in topics:
            w.add_topic(name, ty)
        for topic in strings:  # before anything else, the model description included
            for text in HOSTILE:
                w.write(topic, encode_string(text), 0)
            w.write(topic, NOT_A_STRING, 0)
        for k, m in enumerate(msgs):
            w.write(m.topic, m.data, m.log_time_ns)
            if k % 97 == 0:
                for topic in strings:
                    w.write(topic, encode_string(HOSTILE[k % len(HOSTILE)]), m.log_time_ns)
    return out


def _read_mcap(bag: Path) -> dict[str, list[tuple[str, int, bytes]]]:
    """Topic -> [(schema name, log time [ns], CDR bytes)], read with the `mcap` package."""
    from mcap.reader import make_reader

    out: dict[str, list[tuple[str, int, bytes]]] = {}
    with next(bag.glob("*.mcap")).open("rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            assert schema is not None
            out.setdefault(channel.topic, []).append((schema.name, message.log_time, bytes(message.data)))
    return out


def _deserialize(data: bytes, type_name: str) -> Any:
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    return deserialize_message(
        data, {"sensor_msgs/msg/JointState": JointState, "std_msgs/msg/String": String}[type_name]
    )


def test_readers_skip_hostile_payloads(uvpdw_run: SampledRun, analyze: Analyze, tmp_path: Path) -> None:
    run = uvpdw_run
    clean = write_run_bag(run, tmp_path / "clean")
    bad = _with_hostile_events(clean, tmp_path / "hostile")
    # what the hostile bag holds, read independently
    topics = _read_mcap(bad)
    s = run.samples
    joint_states = topics["/walker/joint_states"]
    assert len(joint_states) == len(s)
    k = 1000  # t = 2 s, mid-step: u2 != 0 (u1 = 0: no ankle actuator on semicircular feet)
    schema, log_time, data = joint_states[k]
    js = _deserialize(data, schema)
    assert schema == "sensor_msgs/msg/JointState" and list(js.name) == list(JOINT_NAMES)
    assert s.u2[k] > 0.1 and list(js.effort) == [s.u1[k], s.u2[k]]
    assert list(js.position) == [s.theta1[k], s.theta_h[k]]
    assert (js.header.stamp.sec, js.header.stamp.nanosec) == (2, 0) and log_time == 2_000_000_000
    every = [_deserialize(d, ty) for ty, _, d in joint_states]
    assert [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in every] == [
        round(float(t) * 1e9) for t in s.t
    ]
    assert np.array_equal([m.effort for m in every], np.column_stack([s.u1, s.u2]))
    assert np.array_equal([m.position for m in every], np.column_stack([s.theta1, s.theta_h]))
    clean_count = sum(len(m) for m in _read_mcap(clean).values())
    for name in ("model_description", "heel_strike", "status"):
        msgs = topics[f"/walker/{name}"]
        assert sum(d == NOT_A_STRING for _, _, d in msgs) == 1
        texts = [_deserialize(d, ty).data for ty, _, d in msgs if d != NOT_A_STRING]
        assert set(HOSTILE) <= set(texts)
        # every payload before the samples, then one every 97 messages of the clean bag
        assert sum(t in HOSTILE for t in texts) == len(HOSTILE) + len(range(0, clean_count, 97))

    a, b = load_bag(clean), load_bag(bad)
    assert b.params == a.params == run.params
    np.testing.assert_allclose(b.samples.t, s.t, rtol=0.0, atol=1e-9)  # the run's samples (stamps in ns)
    for col in ("theta1", "theta_h", "dtheta1", "dtheta_h", "u1", "u2"):
        assert np.array_equal(getattr(b.samples, col), getattr(s, col)), col
    assert list(b.strike_times) == list(a.strike_times) == list(run.strike_times)
    assert len(a.strike_times) >= 2
    assert list(b.reset_times) == list(a.reset_times)
    code_a, out_a, _ = analyze(str(clean), "--json")
    code_b, out_b, err_b = analyze(str(bad), "--json")
    assert code_a == 0 and code_b == 0, err_b
    assert "Traceback" not in err_b
    assert json.loads(out_b)["steps"] == json.loads(out_a)["steps"]
    ta, tb = track_from_bag(clean), track_from_bag(bad)
    assert np.array_equal(ta.t, tb.t) and np.array_equal(ta.strike_times, tb.strike_times)
    assert ta.resets == tb.resets and ta.falls == tb.falls and ta.pushes == tb.pushes
