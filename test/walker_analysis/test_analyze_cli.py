"""`walker analyze BAG`: the per-step table from a recorded bag equals the analysis of its samples."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

from walker_analysis.run_bag import write_run_bag
from walker_analysis.sampled_run import SampledRun
from walker_analysis.steps import STEP_FIELDS, analyze_steps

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
    assert code == 0 and "specific_resistance" in table.splitlines()[0]


def test_analyze_errors(analyze: Analyze, tmp_path: Path) -> None:
    code, _, err = analyze(str(tmp_path / "missing"))
    assert code == 1 and "no such bag" in err
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not a bag at all, really not")
    code, _, err = analyze(str(junk))
    assert code == 1 and "not an MCAP file" in err and err.count("\n") == 1
