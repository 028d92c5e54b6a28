"""A run (a walker_analysis.animate Track) written as the simulator records it, for the animate and
demo tests: joint_states, com_pose (world: the stance ground's z included), heel_strike events
(time, speed, ground_step), status events (given), latched model_description."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from walker_analysis.animate.track import Track
from walker_analysis.bag.writer import BagWriter
from walker_analysis.codec import (
    encode_joint_state,
    encode_pose_stamped,
    encode_string,
)
from walker_analysis.run_bag import run_topics

NS = "/walker"


def write_track_bag(
    tr: Track, path: Path, *, with_heights: bool = True, status: Sequence[dict[str, Any]] = ()
) -> Path:
    with BagWriter(path) as w:
        for name, type_name in run_topics():
            w.add_topic(f"{NS}/{name}", type_name)
        w.write(f"{NS}/model_description", encode_string(json.dumps(tr.params.to_dict())), 0)
        for e in status:
            w.write(f"{NS}/status", encode_string(json.dumps(e)), round(float(e["time"]) * 1e9))
        heights = tr.ground_steps if tr.ground_steps is not None else [0.0] * len(tr.strike_times)
        for ts, h, v in zip(tr.strike_times, heights, tr.step_speeds, strict=True):
            event: dict[str, Any] = {"event": "heel_strike", "time": float(ts), "speed": float(v)}
            if with_heights:
                event["ground_step"] = float(h)
            w.write(f"{NS}/heel_strike", encode_string(json.dumps(event)), round(float(ts) * 1e9))
        for k in range(len(tr.t)):
            t_ns = round(float(tr.t[k]) * 1e9)
            th = float(tr.theta1[k] - tr.theta2[k])
            state = encode_joint_state(t_ns, (float(tr.theta1[k]), th), (0.0, 0.0), (0.0, 0.0))
            w.write(f"{NS}/joint_states", state, t_ns)
            com = (float(tr.com_x[k]), 0.0, float(tr.com_z[k]))
            w.write(f"{NS}/com_pose", encode_pose_stamped(t_ns, com), t_ns)
    return path


def run_animate(*argv: str) -> tuple[int, str, str]:
    """``walker animate ARGV`` in this process: (exit code, stdout, stderr)."""
    import io
    from contextlib import redirect_stderr, redirect_stdout

    from walker_analysis.animate import cli as animate_cli

    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        try:
            code = animate_cli.main(list(argv))
        except SystemExit as exc:
            code = int(exc.code or 0)
    return code, out.getvalue(), err.getvalue()
