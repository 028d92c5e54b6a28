"""Bags whose String events carry hostile JSON (deep nesting, numbers too large for a float, not
JSON, not UTF-8): the offline readers (`walker analyze`'s load_bag, `walker animate`'s
track_from_bag) skip each such message and read the rest as if it were not there.

A payload of 100,000 '[' makes json.loads raise RecursionError, which a reader's
``except ValueError`` does not catch (walker_sim/payloads.py); before that fix such a message
ended the command with a traceback.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from walker_analysis.animate.sources import track_from_bag
from walker_analysis.bag.reader import BagReader
from walker_analysis.bag.writer import BagWriter
from walker_analysis.codec import encode_string
from walker_analysis.run_bag import load_bag, write_run_bag
from walker_analysis.sampled_run import SampledRun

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
            w.write(topic, b"\x00\x01\x00\x00\xff\xfe", 0)  # CDR that is no String
        for k, m in enumerate(msgs):
            w.write(m.topic, m.data, m.log_time_ns)
            if k % 97 == 0:
                for topic in strings:
                    w.write(topic, encode_string(HOSTILE[k % len(HOSTILE)]), m.log_time_ns)
    return out


def test_readers_skip_hostile_payloads(uvpdw_run: SampledRun, analyze: Analyze, tmp_path: Path) -> None:
    run = uvpdw_run
    clean = write_run_bag(run, tmp_path / "clean")
    bad = _with_hostile_events(clean, tmp_path / "hostile")
    a, b = load_bag(clean), load_bag(bad)
    assert b.params == a.params
    assert list(b.strike_times) == list(a.strike_times) and len(a.strike_times) >= 2
    assert list(b.reset_times) == list(a.reset_times)
    code_a, out_a, _ = analyze(str(clean), "--json")
    code_b, out_b, err_b = analyze(str(bad), "--json")
    assert code_a == 0 and code_b == 0, err_b
    assert "Traceback" not in err_b
    assert json.loads(out_b)["steps"] == json.loads(out_a)["steps"]
    ta, tb = track_from_bag(clean), track_from_bag(bad)
    assert np.array_equal(ta.t, tb.t) and np.array_equal(ta.strike_times, tb.strike_times)
    assert ta.resets == tb.resets and ta.falls == tb.falls and ta.pushes == tb.pushes
