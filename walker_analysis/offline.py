"""Offline analysis: ``walker analyze BAG``, sampled offline runs, and a small CDR codec.

``walker analyze BAG [--json|--csv]`` reads the recorded raw ``joint_states`` (and the simulator's
``heel_strike`` events and latched ``model_description``) of a rosbag2 MCAP bag through
:mod:`walker_analysis.bag` and prints the per-step table computed by
:func:`walker_analysis.steps.analyze_steps` -- the function the analysis node calls live.

The CDR codec covers the few message types the analysis reads and writes (JointState,
PoseStamped, String, Vector3Stamped), in plain Python (XCDR1 little endian, the encoding of
rosbag2 and of rclpy's serialize_message); the pure layer never imports rclpy.

:func:`simulate_samples` makes sampled data without ROS: the simulator node's tick loop
(:class:`walker_sim.hybrid.TickSimulator`, zero-order hold, the law evaluated once per tick) with
the same sampling conventions, for the figures, the tests and the benchmarks.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import struct
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from walker_analysis.disturbed import annotate, parse_disturbance
from walker_analysis.model_args import UsageError, add_model_arguments, finite_float, params_from_args
from walker_analysis.steps import (
    STEP_FIELDS,
    JointSamples,
    StepMetrics,
    analyze_steps,
    params_from_description,
    parse_heel_strike,
)
from walker_sim.model import WalkerModel
from walker_sim.parameters import WalkerParameters
from walker_sim.state import WalkerState

Array = NDArray[np.float64]
TorqueFlagged = Any  # Callable[[float, float, float, float], tuple[float, float, bool]]

JOINT_STATE = "sensor_msgs/msg/JointState"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
STRING = "std_msgs/msg/String"
VECTOR3_STAMPED = "geometry_msgs/msg/Vector3Stamped"
JOINT_NAMES = ("stance_ankle", "hip")


# --- CDR (XCDR1, little endian) --------------------------------------------------------------------
_ENCAPSULATION = b"\x00\x01\x00\x00"


class CdrError(ValueError):
    """A message's bytes do not decode as the expected type."""


class _Writer:
    def __init__(self) -> None:
        self.buf = bytearray(_ENCAPSULATION)

    def align(self, n: int) -> None:
        pad = (-(len(self.buf) - 4)) % n
        if pad:
            self.buf.extend(b"\x00" * pad)

    def u32(self, v: int) -> None:
        self.align(4)
        self.buf.extend(struct.pack("<I", v))

    def i32(self, v: int) -> None:
        self.align(4)
        self.buf.extend(struct.pack("<i", v))

    def string(self, s: str) -> None:
        b = s.encode("utf-8")
        self.u32(len(b) + 1)
        self.buf.extend(b + b"\x00")

    def f64s(self, values: Sequence[float]) -> None:
        if values:
            self.align(8)
            self.buf.extend(struct.pack(f"<{len(values)}d", *values))

    def f64_seq(self, values: Sequence[float]) -> None:
        self.u32(len(values))
        self.f64s(values)

    def header(self, stamp_ns: int, frame_id: str) -> None:
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        self.i32(sec)
        self.u32(nsec)
        self.string(frame_id)


class _Reader:
    __slots__ = ("data", "pos")

    def __init__(self, data: bytes) -> None:
        if len(data) < 4 or data[1] != 1:
            raise CdrError("not little-endian CDR (bad encapsulation header)")
        self.data = data
        self.pos = 4

    def align(self, n: int) -> None:
        self.pos += (-(self.pos - 4)) % n

    def u32(self) -> int:
        self.align(4)
        (v,) = struct.unpack_from("<I", self.data, self.pos)
        self.pos += 4
        return int(v)

    def i32(self) -> int:
        self.align(4)
        (v,) = struct.unpack_from("<i", self.data, self.pos)
        self.pos += 4
        return int(v)

    def string(self) -> str:
        n = self.u32()
        if n == 0:
            return ""
        end = self.pos + n
        if end > len(self.data):
            raise CdrError("string runs past the end of the message")
        s = self.data[self.pos : end - 1].decode("utf-8", errors="replace")
        self.pos = end
        return s

    def f64s(self, n: int) -> tuple[float, ...]:
        if n == 0:
            return ()
        self.align(8)
        v = struct.unpack_from(f"<{n}d", self.data, self.pos)
        self.pos += 8 * n
        return v

    def f64_seq(self) -> tuple[float, ...]:
        n = self.u32()
        if n > (len(self.data) - self.pos) // 8 + 1:
            raise CdrError("sequence longer than the message")
        return self.f64s(n)

    def stamp_ns(self) -> int:
        sec = self.i32()
        nsec = self.u32()
        return sec * 1_000_000_000 + nsec


def encode_joint_state(
    stamp_ns: int,
    position: Sequence[float],
    velocity: Sequence[float],
    effort: Sequence[float],
    names: Sequence[str] = JOINT_NAMES,
    frame_id: str = "",
) -> bytes:
    w = _Writer()
    w.header(stamp_ns, frame_id)
    w.u32(len(names))
    for n in names:
        w.string(n)
    w.f64_seq(position)
    w.f64_seq(velocity)
    w.f64_seq(effort)
    return bytes(w.buf)


@dataclass(frozen=True)
class JointStateMsg:
    stamp_ns: int
    frame_id: str
    name: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


def decode_joint_state(data: bytes) -> JointStateMsg:
    try:
        r = _Reader(data)
        stamp = r.stamp_ns()
        frame = r.string()
        names = tuple(r.string() for _ in range(r.u32()))
        return JointStateMsg(stamp, frame, names, r.f64_seq(), r.f64_seq(), r.f64_seq())
    except struct.error as exc:
        raise CdrError(f"truncated JointState: {exc}") from None


class JointStateDecoder:
    """Decodes JointState bytes into (stamp_ns, position, velocity, effort), fast for a fixed layout.

    Messages of one publisher share frame_id, names and array lengths, hence one byte layout:
    after the first full decode the layout is cached (the bytes between the stamp and the first
    array, and a struct format for the rest) and reused whenever a message matches it.
    """

    __slots__ = ("_counts", "_fmt", "_prefix", "_size")

    def __init__(self) -> None:
        self._prefix = b""
        self._fmt: struct.Struct | None = None
        self._counts = (0, 0, 0)
        self._size = -1

    def decode(self, data: bytes) -> tuple[int, tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
        fmt = self._fmt
        if fmt is not None and len(data) == self._size and data[12 : 12 + len(self._prefix)] == self._prefix:
            sec, nsec = _STAMP.unpack_from(data, 4)
            v = fmt.unpack_from(data, 12 + len(self._prefix))
            a, b, _c = self._counts
            # v = (n_pos, pos..., n_vel, vel..., n_eff, eff...)
            return sec * 1_000_000_000 + nsec, v[1 : 1 + a], v[2 + a : 2 + a + b], v[3 + a + b :]
        m = decode_joint_state(data)
        self._learn(data, m)
        return m.stamp_ns, m.position, m.velocity, m.effort

    def _learn(self, data: bytes, m: JointStateMsg) -> None:
        r = _Reader(data)
        r.stamp_ns()
        r.string()
        for _ in range(r.u32()):
            r.string()
        r.align(4)
        start = r.pos
        parts = ["<"]
        pos = start
        for n in (len(m.position), len(m.velocity), len(m.effort)):
            pad = (-(pos - 4)) % 4
            parts.append("x" * pad + "I")
            pos += pad + 4
            if n:
                pad = (-(pos - 4)) % 8
                parts.append("x" * pad + f"{n}d")
                pos += pad + 8 * n
        if pos != len(data):
            self._fmt = None
            return
        self._fmt = struct.Struct("".join(parts))
        self._prefix = bytes(data[12:start])
        self._counts = (len(m.position), len(m.velocity), len(m.effort))
        self._size = len(data)


_STAMP = struct.Struct("<iI")


def encode_pose_stamped(
    stamp_ns: int,
    position: Sequence[float],
    orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
    frame_id: str = "world",
) -> bytes:
    w = _Writer()
    w.header(stamp_ns, frame_id)
    w.f64s([*position, *orientation])
    return bytes(w.buf)


def decode_pose_stamped(data: bytes) -> tuple[int, str, tuple[float, ...], tuple[float, ...]]:
    """(stamp_ns, frame_id, (x, y, z), (qx, qy, qz, qw))."""
    try:
        r = _Reader(data)
        stamp = r.stamp_ns()
        frame = r.string()
        v = r.f64s(7)
        return stamp, frame, v[:3], v[3:]
    except struct.error as exc:
        raise CdrError(f"truncated PoseStamped: {exc}") from None


def encode_vector3_stamped(stamp_ns: int, vector: Sequence[float], frame_id: str = "world") -> bytes:
    w = _Writer()
    w.header(stamp_ns, frame_id)
    w.f64s(list(vector))
    return bytes(w.buf)


def decode_vector3_stamped(data: bytes) -> tuple[int, str, tuple[float, ...]]:
    try:
        r = _Reader(data)
        stamp = r.stamp_ns()
        frame = r.string()
        return stamp, frame, r.f64s(3)
    except struct.error as exc:
        raise CdrError(f"truncated Vector3Stamped: {exc}") from None


def encode_string(text: str) -> bytes:
    w = _Writer()
    w.string(text)
    return bytes(w.buf)


def decode_string(data: bytes) -> str:
    try:
        return _Reader(data).string()
    except struct.error as exc:
        raise CdrError(f"truncated String: {exc}") from None


# --- sampled runs ------------------------------------------------------------------------------------
@dataclass
class SampledRun:
    """Joint-state samples of one run plus what the simulator reports beside them."""

    params: WalkerParameters
    samples: JointSamples
    strike_times: list[float] = field(default_factory=list)
    com_t: Array = field(default_factory=lambda: np.zeros(0))  # com_pose stamps [s]
    com_x: Array = field(default_factory=lambda: np.zeros(0))  # world CoM x [m]
    com_z: Array = field(default_factory=lambda: np.zeros(0))  # CoM height [m]
    label: str = ""
    controller: dict[str, Any] = field(default_factory=dict)

    @property
    def model(self) -> WalkerModel:
        return WalkerModel(self.params)

    def steps(self) -> list[StepMetrics]:
        return analyze_steps(self.model, self.samples, self.strike_times)


def simulate_samples(
    model: WalkerModel,
    torque_flagged: TorqueFlagged,
    start: WalkerState,
    duration: float,
    rate: float = 500.0,
    label: str = "",
) -> SampledRun:
    """Sample a run the way the simulator node does: one tick per 1/rate s, the law's command held.

    Sample k carries the state at t_k and the torques applied over (t_{k-1}, t_k] (sample 0: the
    torques about to be applied). Heel-strike times are the exact ones located in the ticks.
    """
    from walker_sim.hybrid import TickSimulator

    if not (rate > 0.0 and duration >= 0.0):
        raise ValueError("rate must be > 0 and duration >= 0")
    dt = 1.0 / rate
    n_ticks = round(duration * rate)
    sim = TickSimulator(model, start)
    out = np.zeros((n_ticks + 1, 7))
    com = np.zeros((n_ticks + 1, 2))
    strikes: list[float] = []

    def record(k: int, state: WalkerState, u: tuple[float, float], t: float, x_offset: float) -> None:
        out[k] = (t, state.theta1, state.theta_h, state.dtheta1, state.dtheta_h, u[0], u[1])
        x, z = model.com_position(state.theta1, state.theta2)
        com[k] = (x + x_offset, z)

    cmd = torque_flagged(*sim.state)[:2]
    record(0, sim.state, sim.applied_torque(cmd), 0.0, 0.0)
    for k in range(1, n_ticks + 1):
        applied = sim.applied_torque(cmd)
        res = sim.advance(dt, cmd)
        strikes.extend(t for t, _ in res.heel_strikes)
        t_k = k * dt  # the simulator's stamps: tick count / rate, no accumulated rounding
        sim.time = t_k
        record(k, sim.state, applied, t_k, sim.x_offset)
        cmd = torque_flagged(*sim.state)[:2]
    samples = JointSamples(*(np.ascontiguousarray(out[:, i]) for i in range(7)))
    return SampledRun(
        model.params, samples, strikes, out[:, 0].copy(), com[:, 0].copy(), com[:, 1].copy(), label
    )


# --- bags -------------------------------------------------------------------------------------------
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


def load_bag(
    path: str | Path,
    namespace: str | None = None,
    params: WalkerParameters | None = None,
    with_com: bool = True,
) -> SampledRun:
    """Read joint states, heel strikes, CoM poses and the model description from a bag.

    The model comes from the bag's latched ``model_description`` (the simulator's), else from
    ``params``; raises UsageError when neither is there, BagError subclasses for a bad bag.
    """
    from walker_analysis.bag.reader import BagReader

    with BagReader(path) as reader:
        topics = {t.name: t.type for t in reader.topics()}
        js = _pick_topic(topics, "joint_states", JOINT_STATE, namespace)
        if js is None:
            raise UsageError(f"{path}: no joint_states topic of type {JOINT_STATE} in the bag")
        hs = _pick_topic(topics, "heel_strike", STRING, namespace)
        md = _pick_topic(topics, "model_description", STRING, namespace)
        cp = _pick_topic(topics, "com_pose", POSE_STAMPED, namespace) if with_com else None
        wanted = [n for n in (js, hs, md, cp) if n is not None]
        rows: list[tuple[float, ...]] = []
        strikes: list[float] = []
        com: list[tuple[float, float, float]] = []
        description: dict[str, Any] | None = None
        bad = 0
        decoder = JointStateDecoder()
        for msg in reader.messages(topics=wanted):
            if msg.topic == js:
                try:
                    stamp, p, v, e = decoder.decode(msg.data)
                except CdrError:
                    bad += 1
                    continue
                if len(p) != 2 or len(v) != 2 or len(e) != 2:
                    bad += 1
                    continue
                rows.append((stamp * 1e-9, p[0], p[1], v[0], v[1], e[0], e[1]))
            elif msg.topic == cp:
                stamp, _frame, pos, _q = decode_pose_stamped(msg.data)
                com.append((stamp * 1e-9, pos[0], pos[2]))
            elif msg.topic == hs:
                t = parse_heel_strike(decode_string(msg.data))
                if t is not None:
                    strikes.append(t)
            elif msg.topic == md and description is None:
                try:
                    description = json.loads(decode_string(msg.data))
                except ValueError:
                    description = None
    if description is not None:
        try:
            params = params_from_description(description)
        except (ValueError, TypeError) as exc:
            raise UsageError(f"{path}: the recorded model_description is invalid: {exc}") from None
    if params is None:
        raise UsageError(f"{path}: no model_description in the bag: give the model flags (--feet ...)")
    rows.sort(key=lambda r: r[0])
    samples = JointSamples.from_rows(rows) if rows else JointSamples.empty()
    c = np.asarray(com, dtype=np.float64).reshape(-1, 3)
    order = np.argsort(c[:, 0], kind="stable")
    c = c[order]
    return SampledRun(
        params, samples, sorted(strikes), c[:, 0].copy(), c[:, 1].copy(), c[:, 2].copy(), str(path)
    )


def write_run_bag(run: SampledRun, directory: str | Path, namespace: str = "/walker") -> Path:
    """Write a sampled run as the simulator would publish it (for tests and benchmarks).

    Topics ``<ns>/model_description`` (String JSON, latched), ``<ns>/joint_states``,
    ``<ns>/com_pose`` (world frame) and ``<ns>/heel_strike`` (String ``{"time": t}``).
    """
    from walker_analysis.bag.writer import BagWriter

    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    s = run.samples
    with BagWriter(directory) as w:
        for name, type_name in (
            ("model_description", STRING),
            ("joint_states", JOINT_STATE),
            ("com_pose", POSE_STAMPED),
            ("heel_strike", STRING),
        ):
            w.add_topic(f"{ns}/{name}", type_name)
        rate = 1.0 / float(s.t[1] - s.t[0]) if len(s) > 1 else 0.0
        description = {**run.params.to_dict(), "rate": rate, "mode": "lockstep"}  # as the simulator's
        w.write(f"{ns}/model_description", encode_string(json.dumps(description)), 0)
        strikes = list(run.strike_times)
        si = 0
        for k in range(len(s)):
            t_ns = round(float(s.t[k]) * 1e9)
            w.write(
                f"{ns}/joint_states",
                encode_joint_state(
                    t_ns,
                    (float(s.theta1[k]), float(s.theta_h[k])),
                    (float(s.dtheta1[k]), float(s.dtheta_h[k])),
                    (float(s.u1[k]), float(s.u2[k])),
                ),
                t_ns,
            )
            while si < len(strikes) and strikes[si] <= s.t[k]:  # after the tick's state, as the simulator
                event = {"event": "heel_strike", "time": strikes[si]}
                w.write(f"{ns}/heel_strike", encode_string(json.dumps(event)), t_ns)
                si += 1
            if k < len(run.com_x):
                w.write(
                    f"{ns}/com_pose",
                    encode_pose_stamped(t_ns, (float(run.com_x[k]), 0.0, float(run.com_z[k]))),
                    t_ns,
                )
    return Path(directory)


# --- walker analyze -----------------------------------------------------------------------------------
def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def write_table(steps: Sequence[StepMetrics], out: Any) -> None:
    cols = ("step", *STEP_FIELDS)
    out.write("  ".join(f"{c:>19}" for c in cols) + "\n")
    for i, s in enumerate(steps):
        rec = s.record()
        out.write("  ".join(f"{_fmt(v):>19}" for v in (i, *(rec[c] for c in STEP_FIELDS))) + "\n")


def write_csv(steps: Sequence[StepMetrics], out: Any, records: list[dict[str, Any]] | None = None) -> None:
    rows = records if records is not None else [s.record() for s in steps]
    names = list(STEP_FIELDS) + [k for k in (rows[0] if rows else {}) if k not in STEP_FIELDS]
    if records is not None:  # disturbance columns
        names += [k for k in ("disturbance", "recovered_after") if k not in names]
    w = csv.DictWriter(out, fieldnames=names, lineterminator="\n", restval="")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if v is None else v) for k, v in r.items()})


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("analyze", help="per-step table of a recorded bag")
    _configure(p)


def _configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("bag", help="a bag directory or a bare .mcap file")
    fmt = p.add_mutually_exclusive_group()
    fmt.add_argument("--json", action="store_true", help='print {"steps": [...]}')
    fmt.add_argument("--csv", action="store_true", help="print CSV")
    p.add_argument("--namespace", default=None, help="the simulator's namespace when the bag has several")
    p.add_argument(
        "--phi", type=finite_float, default=None, help="virtual slope phi [rad] for the VPDW check"
    )
    add_model_arguments_optional(p)
    p.set_defaults(func=run)


def add_model_arguments_optional(p: argparse.ArgumentParser) -> None:
    """Model flags, used only when the bag has no model_description."""
    sub = argparse.ArgumentParser(add_help=False)
    add_model_arguments(sub)
    g = p.add_argument_group("model (only if the bag has no model_description)")
    for action in sub._actions:
        if action.dest in ("feet", "radius", "slope", "mass_hip", "mass_leg", "a", "b", "gravity"):
            if action.dest == "feet":
                action.default = None  # no --feet: no fallback model (never a silent default)
            g._add_action(action)


def run(args: argparse.Namespace) -> int:
    from walker_analysis.bag.errors import BagError

    params = params_from_args(args) if getattr(args, "feet", None) is not None else None
    try:
        run_ = load_bag(args.bag, args.namespace, params, with_com=False)  # steps need joint states only
    except BagError as exc:
        print(f"walker analyze: {exc}", file=sys.stderr)
        return 1
    steps = run_.steps()
    phi = getattr(args, "phi", None)
    marks = load_disturbances(args.bag, args.namespace)
    recs = annotate([s.record() for s in steps], marks) if marks else [s.record() for s in steps]
    if args.json:
        if phi is not None:
            model = run_.model
            for r, s in zip(recs, steps, strict=True):
                r["vpdw_error"] = s.vpdw_error(model, phi)
        json.dump({"steps": recs}, sys.stdout)
        sys.stdout.write("\n")
    elif args.csv:
        write_csv(steps, sys.stdout, recs if marks else None)
    else:
        write_table(steps, sys.stdout)
        if not steps:
            print(f"(no complete step among {len(run_.samples)} joint-state samples)")
        for i, r in enumerate(recs):
            if r.get("disturbance"):
                print(f"step {i}: {r['disturbance']}; recovered_after {_fmt(r.get('recovered_after'))} steps")
    return 0


def load_disturbances(path: str, namespace: str | None) -> list[tuple[float, str]]:
    """(heel-strike time, label) of the disturbed steps, from the bag's heel_strike events (a
    second, quiet read: load_bag has warned about the bag already)."""
    from walker_analysis.bag.reader import BagReader

    with BagReader(path, warn=False) as reader:
        topics = {t.name: t.type for t in reader.topics()}
        hs = _pick_topic(topics, "heel_strike", STRING, namespace)
        if hs is None:
            return []
        out = []
        for msg in reader.messages(topics=[hs]):
            marked = parse_disturbance(decode_string(msg.data))
            if marked is not None:
                out.append(marked)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    from walker_analysis.cli import run_subcommand

    return run_subcommand("analyze", argv)


def finite_or_none(x: float) -> float | None:
    return x if math.isfinite(x) else None


if __name__ == "__main__":
    sys.exit(main())
