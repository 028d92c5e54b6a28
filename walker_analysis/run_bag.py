"""A run in a rosbag2 bag: :func:`load_bag` reads what the simulator recorded into a
:class:`~walker_analysis.sampled_run.SampledRun`; :func:`write_run_bag` writes a sampled run as the
simulator would publish it (tests and benchmarks). Messages go through :mod:`walker_analysis.codec`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from walker_analysis.codec import (
    JOINT_STATE,
    POSE_STAMPED,
    STRING,
    CdrError,
    decode_joint_row,
    decode_pose_stamped,
    decode_string,
    encode_joint_state,
    encode_pose_stamped,
    encode_string,
)
from walker_analysis.disturbed import parse_disturbance
from walker_analysis.model_args import UsageError
from walker_analysis.sampled_run import SampledRun
from walker_analysis.samples import (
    JointSamples,
    params_from_description,
    parse_heel_strike,
    parse_heel_strike_step,
    parse_reset,
)
from walker_analysis.steps import time_went_back
from walker_sim.parameters import WalkerParameters
from walker_sim.payloads import JSON_ERRORS


def _pick_topic(topics: dict[str, str], basename: str, type_name: str, namespace: str | None) -> str | None:
    cands = [n for n, t in topics.items() if t == type_name and n.rsplit("/", 1)[-1] == basename]
    if namespace is not None:
        want = "/" + "/".join(p for p in (namespace.strip("/"), basename) if p)
        cands = [n for n in cands if n == want]
    cands = [n for n in cands if "/analysis/" not in n]
    if len(cands) > 1:
        raise UsageError(
            f"several {basename} topics in the bag ({', '.join(sorted(cands))}): choose one with --namespace"
        )
    return cands[0] if cands else None


def _namespace_of(topic: str) -> str:
    return topic.rsplit("/", 1)[0] or "/"


def _no_joint_states(path: str | Path, topics: dict[str, str], namespace: str | None) -> str:
    """The error for a bag without (the namespace's) joint_states: what there is instead."""
    states = sorted(n for n, t in topics.items() if t == JOINT_STATE and "/analysis/" not in n)
    if namespace is not None:
        want = "/" + "/".join(p for p in (namespace.strip("/"), "joint_states") if p)
        have = sorted({_namespace_of(n) for n in states})
        if have:
            return (
                f"{path}: no joint_states topic in namespace {namespace!r} (no {want}); the bag has "
                f"joint_states in namespace(s) {', '.join(have)}: use --namespace with one of them"
            )
        listed = ", ".join(sorted(topics)) or "none"
        return (
            f"{path}: no joint_states topic in namespace {namespace!r} (no {want} of type {JOINT_STATE}), "
            f"nor in any other; the bag's topics: {listed}"
        )
    listed = ", ".join(sorted(topics)) or "none"
    return f"{path}: no joint_states topic of type {JOINT_STATE} in the bag; its topics: {listed}"


def load_bag(
    path: str | Path,
    namespace: str | None = None,
    params: WalkerParameters | None = None,
    with_com: bool = True,
) -> SampledRun:
    """Read joint states, heel strikes (and the disturbed steps' labels), resets, CoM poses and the
    model description from a bag, in one pass.

    The model comes from the bag's latched ``model_description`` (the simulator's), else from
    ``params``; raises UsageError when neither is there, BagError subclasses for a bad bag.
    Joint states that do not decode or do not carry two joints are skipped. Where the joint states'
    time goes back (a simulator restarted without a reset starts at 0 again) a new run begins:
    the runs after the first are its ``later_runs``, each with the events logged after its first
    state (com poses split where their own time goes back).
    """
    from walker_analysis.bag.reader import BagReader

    with BagReader(path) as reader:
        topics = {t.name: t.type for t in reader.topics()}
        js = _pick_topic(topics, "joint_states", JOINT_STATE, namespace)
        if js is None:
            raise UsageError(_no_joint_states(path, topics, namespace))
        hs = _pick_topic(topics, "heel_strike", STRING, namespace)
        md = _pick_topic(topics, "model_description", STRING, namespace)
        st = _pick_topic(topics, "status", STRING, namespace)
        cp = _pick_topic(topics, "com_pose", POSE_STAMPED, namespace) if with_com else None
        wanted = [n for n in (js, hs, md, st, cp) if n is not None]
        runs = [_Run()]  # one per simulator run: a new one where the joint states' time goes back
        # com_pose split by its own stamps: a tick's pose may be logged before its joint state
        com_runs: list[list[tuple[float, float, float]]] = [[]]
        description: dict[str, Any] | None = None
        for msg in reader.messages(topics=wanted):
            run = runs[-1]
            try:
                if msg.topic == js:
                    row = decode_joint_row(msg.data)
                    if row is not None:
                        if run.rows and time_went_back(run.rows[-1][0], row[0]):
                            run = _Run()
                            runs.append(run)
                        if not run.rows:
                            run.log_start = msg.log_time_ns
                        run.rows.append(row)
                elif msg.topic == cp:
                    stamp, _frame, pos, _q = decode_pose_stamped(msg.data)
                    if com_runs[-1] and time_went_back(com_runs[-1][-1][0], stamp * 1e-9):
                        com_runs.append([])
                    com_runs[-1].append((stamp * 1e-9, pos[0], pos[2]))
                elif msg.topic == hs:
                    run.add_heel_strike(decode_string(msg.data))
                elif msg.topic == st:
                    t = parse_reset(decode_string(msg.data))
                    if t is not None:
                        run.resets.append(t)
                elif msg.topic == md and description is None:
                    description = json.loads(decode_string(msg.data))
            except (CdrError, *JSON_ERRORS):
                continue
    if description is not None:
        try:
            params = params_from_description(description)
        except (ValueError, TypeError) as exc:
            raise UsageError(f"{path}: the recorded model_description is invalid: {exc}") from None
    if params is None:
        raise UsageError(f"{path}: no model_description in the bag: give the model flags (--feet ...)")
    for run, com in zip(runs, com_runs, strict=False):
        run.com = com
    first, *later = (r.sampled(params, str(path)) for r in runs)
    first.later_runs = later
    return first


@dataclass
class _Run:
    """What load_bag read of one simulator run, in log order."""

    rows: list[tuple[float, ...]] = field(default_factory=list)
    strikes: list[float] = field(default_factory=list)
    numbers: dict[float, int] = field(default_factory=dict)
    resets: list[float] = field(default_factory=list)
    marks: list[tuple[float, str]] = field(default_factory=list)
    com: list[tuple[float, float, float]] = field(default_factory=list)
    log_start: int | None = None  # the log time of its first joint state [ns]

    def add_heel_strike(self, text: str) -> None:
        t = parse_heel_strike(text)
        if t is not None:
            self.strikes.append(t)
            if (number := parse_heel_strike_step(text)) is not None:
                self.numbers[t] = number  # the simulator's: a bag begun mid-run numbers as it
        marked = parse_disturbance(text)
        if marked is not None:
            self.marks.append(marked)

    def sampled(self, params: WalkerParameters, label: str) -> SampledRun:
        rows = sorted(self.rows, key=lambda r: r[0])
        samples = JointSamples.from_rows(rows) if rows else JointSamples.empty()
        c = np.asarray(self.com, dtype=np.float64).reshape(-1, 3)
        c = c[np.argsort(c[:, 0], kind="stable")]
        return SampledRun(
            params,
            samples,
            sorted(self.strikes),
            c[:, 0].copy(),
            c[:, 1].copy(),
            c[:, 2].copy(),
            label,
            reset_times=sorted(self.resets),
            disturbances=self.marks,
            strike_steps=self.numbers,
            log_start_ns=self.log_start,
        )


def several_runs(path: str | Path, run: SampledRun) -> str | None:
    """What to say of a bag of several simulator runs (load_bag's ``later_runs``), or None."""
    if not run.later_runs:
        return None
    return (
        f"{path} holds {len(run.runs())} simulator runs (the joint states' time goes back: a restart "
        "without a reset)"
    )


def several_runs_note(path: str | Path, run: SampledRun, what: str) -> str | None:
    """The one line for a reader of the first run only (``what`` it does with it), or None."""
    head = several_runs(path, run)
    if head is None:
        return None
    first = f"the first only (t = 0 to {float(run.samples.t[-1]):.3f} s)"
    return f"{head}: {what} {first}; `walker analyze` reads them all"


def run_topics() -> tuple[tuple[str, str], ...]:
    """The topics (relative name, type) a run bag holds, as the simulator publishes them."""
    return (
        ("model_description", STRING),
        ("joint_states", JOINT_STATE),
        ("com_pose", POSE_STAMPED),
        ("heel_strike", STRING),
        ("status", STRING),
    )


def write_run_bag(run: SampledRun, directory: str | Path, namespace: str = "/walker") -> Path:
    """Write a sampled run as the simulator would publish it (for tests and benchmarks).

    Topics ``<ns>/model_description`` (String JSON, latched), ``<ns>/joint_states``,
    ``<ns>/com_pose`` (world frame), ``<ns>/heel_strike`` (String ``{"step": k, "time": t}``) and
    ``<ns>/status`` (String, a ``{"event": "reset", "time": t}`` per reset of the run). The
    ``later_runs`` follow, logged after it as a restarted simulator's (their stamps from 0 again).
    """
    from walker_analysis.bag.writer import BagWriter

    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    s = run.samples
    with BagWriter(directory) as w:
        for name, type_name in run_topics():
            w.add_topic(f"{ns}/{name}", type_name)
        rate = 1.0 / float(s.t[1] - s.t[0]) if len(s) > 1 else 0.0
        description = {**run.params.to_dict(), "rate": rate, "mode": "lockstep"}  # as the simulator's
        w.write(f"{ns}/model_description", encode_string(json.dumps(description)), 0)
        log_ns = 0
        for part in (run, *run.later_runs):
            log_ns = _write_samples(w, ns, part, log_ns)
    return Path(directory)


def _write_samples(w: Any, ns: str, run: SampledRun, log_from: int) -> int:
    """One run's messages, logged from ``log_from`` ns on; the log time after its last."""
    s = run.samples
    strikes = list(run.strike_times)
    resets = list(run.reset_times)
    si = ri = number = 0  # number: heel strikes since the start or the reset (StepCounter)
    log_ns = log_from
    for k in range(len(s)):
        t_ns = round(float(s.t[k]) * 1e9)
        log_ns = log_from + t_ns
        while ri < len(resets) and resets[ri] <= s.t[k]:  # before the state, as the simulator
            event = {"event": "reset", "time": resets[ri]}
            w.write(f"{ns}/status", encode_string(json.dumps(event)), log_ns)
            ri, number = ri + 1, 0
        position = (float(s.theta1[k]), float(s.theta_h[k]))
        velocity = (float(s.dtheta1[k]), float(s.dtheta_h[k]))
        effort = (float(s.u1[k]), float(s.u2[k]))
        w.write(f"{ns}/joint_states", encode_joint_state(t_ns, position, velocity, effort), log_ns)
        while si < len(strikes) and strikes[si] <= s.t[k]:  # after the tick's state, as the simulator
            number = run.strike_steps.get(strikes[si], number + 1)
            event = {"event": "heel_strike", "step": number, "time": strikes[si]}
            w.write(f"{ns}/heel_strike", encode_string(json.dumps(event)), log_ns)
            si += 1
        if k < len(run.com_x):
            pose = encode_pose_stamped(t_ns, (float(run.com_x[k]), 0.0, float(run.com_z[k])))
            w.write(f"{ns}/com_pose", pose, log_ns)
    return log_ns + 1_000_000
