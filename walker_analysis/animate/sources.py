"""The two sources of a :class:`~walker_analysis.animate.track.Track`: a recorded bag, the engine.

From a bag: the simulator's ``joint_states``, ``com_pose`` (the world CoM, hence the stance
frame's world x and z: the ground under the stance foot), ``heel_strike`` (exact strike times,
per-step speed, controller, the ground step h at the strike), ``status`` resets, latched
``model_description`` (via :func:`walker_analysis.run_bag.load_bag`),
then the analysis node's ``analysis/virtual_gravity`` (f_g), the simulator's ``status`` events
(``controller_swap``, ``stats``' active controller, ``push``) and, if a bag has one, a ``push``
topic of JSON events ``{"time": s, "force": [fx, fz], "duration": s}``. Times are the events'
sim times (log times are wall clock unless the recorder ran with use_sim_time).

Offline: the simulator node's tick loop (:class:`walker_sim.hybrid.TickSimulator`, the law
evaluated once per tick and held, as :func:`walker_analysis.sampled_run.simulate_samples`) from the
law's limit cycle, with an optional swap of gains at a sim time, pushes at the midstance of given
steps (theta1 crossing 0, at the first tick after it, as the node applies a push at a tick) and a
terrain (ground steps at the heel strikes), stopping at a fall.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from walker_analysis.animate.errors import AnimateError
from walker_analysis.animate.track import Push, Swap, Track, track_from_samples
from walker_analysis.steps import JointSamples
from walker_sim.disturbances import Terrain
from walker_sim.payloads import finite_number, json_object

VECTOR3_STAMPED = "geometry_msgs/msg/Vector3Stamped"
STRING = "std_msgs/msg/String"
TorqueFlagged = Callable[[float, float, float, float], tuple[float, float, bool]]


def _json(data: bytes) -> dict[str, Any] | None:
    from walker_analysis.codec import CdrError, decode_string

    try:
        text = decode_string(data)
    except CdrError:
        return None
    return json_object(text)


def _push(event: dict[str, Any]) -> Push | None:
    t = finite_number(event.get("time"))
    if t is None:
        return None
    force = event.get("force", event.get("impulse", (0.0, 0.0)))
    fx, fz = 0.0, 0.0
    if isinstance(force, list | tuple) and len(force) >= 2:
        fx, fz = finite_number(force[0]) or 0.0, finite_number(force[-1]) or 0.0
    label = event.get("label")
    if not isinstance(label, str):
        label = push_label(fx, fz, finite_number(event.get("energy_change")))
    return Push(t, (fx, fz), finite_number(event.get("duration")) or 0.0, label)


def push_label(px: float, pz: float, energy_change: float | None) -> str:
    """``push 3, 0 N s (+2.36 J)``: the impulse and the kinetic energy it added (the push event's)."""
    energy = f" ({energy_change:+.3g} J)" if energy_change is not None else ""
    return f"push {px:g}, {pz:g} N s{energy}"


def _in_namespace(name: str, namespace: str | None) -> bool:
    return namespace is None or name.startswith("/" + namespace.strip("/") + "/")


def check_namespace(path: str | Path, namespace: str | None) -> None:
    """AnimateError naming ``namespace`` and what the bag has (the namespaces of its joint_states
    topics, else its topics) when the namespace holds no joint_states topic."""
    from walker_analysis.bag.reader import BagReader
    from walker_analysis.codec import JOINT_STATE

    if namespace is None:
        return
    with BagReader(path) as reader:
        topics = sorted((t.name, t.type) for t in reader.topics())
    js = [n for n, ty in topics if ty == JOINT_STATE and n.rsplit("/", 1)[-1] == "joint_states"]
    js = [n for n in js if "/analysis/" not in n]
    want = "/" + "/".join(p for p in (namespace.strip("/"), "joint_states") if p)
    if want in js:
        return
    if js:
        spaces = sorted({n.rsplit("/", 1)[0] or "/" for n in js})
        has = f"the bag's joint_states topics are in {', '.join(spaces)} ({', '.join(js)})"
    else:
        shown = ", ".join(n for n, _ in topics[:12]) + (", ..." if len(topics) > 12 else "")
        has = f"the bag has no joint_states topic at all; its topics: {shown or '(none)'}"
    raise AnimateError(f"--namespace {namespace}: no {want} topic of type {JOINT_STATE}: {has}")


def track_from_bag(
    path: str | Path, namespace: str | None = None, warn: Callable[[str], None] | None = None
) -> Track:
    """Read a bag into a track. Raises UsageError (no joint_states, no model), AnimateError (no
    joint_states in ``namespace``) or BagError. Of a bag across a simulator restart (load_bag's
    ``later_runs``) the first run, its overlays read up to the next run's first state (their
    times would repeat the first run's), and one line to ``warn`` saying so."""
    from walker_analysis.bag.reader import BagReader
    from walker_analysis.codec import decode_vector3_stamped
    from walker_analysis.run_bag import load_bag, several_runs_note

    check_namespace(path, namespace)
    run = load_bag(path, namespace)
    until = run.later_runs[0].log_start_ns if run.later_runs else None
    if (note := several_runs_note(path, run, "an animation of")) is not None and warn is not None:
        warn(note)
    with BagReader(path) as reader:
        topics = {t.name: t.type for t in reader.topics() if _in_namespace(t.name, namespace)}
        vg_topics = [
            n for n, ty in topics.items() if ty == VECTOR3_STAMPED and n.endswith("/analysis/virtual_gravity")
        ]
        events = {
            n: n.rsplit("/", 1)[-1]
            for n, ty in topics.items()
            if ty == STRING
            and "/analysis/" not in n
            and n.rsplit("/", 1)[-1] in ("status", "heel_strike", "push")
        }
        fg: list[tuple[float, float, float]] = []
        swaps: list[Swap] = []
        pushes: list[Push] = []
        falls: list[tuple[float, str]] = []
        speeds: dict[float, float] = {}
        heights: dict[float, float] = {}
        seen: list[tuple[float, str]] = []  # (sim time, active controller) reported along the run
        wanted = [*vg_topics[:1], *events]
        for msg in reader.messages(topics=wanted) if wanted else ():
            if until is not None and msg.log_time_ns >= until:
                break  # the next run's (messages come in log order)
            if msg.topic in vg_topics:
                stamp, _frame, v = decode_vector3_stamped(msg.data)
                fg.append((stamp * 1e-9, v[0], v[2]))
                continue
            event = _json(msg.data)
            if event is None:
                continue
            kind, t = events[msg.topic], finite_number(event.get("time"))
            name = event.get("event")
            if kind == "heel_strike" and t is not None:
                speed = finite_number(event.get("speed"))
                if speed is not None:  # the first step too: it began at the start state
                    speeds[t] = speed
                h = finite_number(event.get("ground_step"))
                if h is not None:
                    heights[t] = h
                if isinstance(event.get("controller"), str):
                    seen.append((t, event["controller"]))
            elif kind == "push" or name == "push":
                p = _push(event)
                if p is not None:
                    pushes.append(p)
            elif name == "fall" and t is not None:
                falls.append((t, str(event.get("reason", ""))))
            elif name == "controller_swap" and t is not None:
                swaps.append(Swap(t, str(event.get("from", "")), str(event.get("to", ""))))
            elif (
                name in ("stats", "started")
                and t is not None
                and isinstance(event.get("active_controller"), str)
            ):
                seen.append((t, event["active_controller"]))
    seen.sort()
    first = swaps[0].before if swaps else (seen[0][1] if seen else "")
    controllers = [(-math.inf, first), *((s.time, s.after) for s in sorted(swaps, key=lambda s: s.time))]
    f = np.asarray(sorted(fg), dtype=np.float64).reshape(-1, 3)
    return track_from_samples(
        run.params,
        run.samples,
        run.strike_times,
        f_g=(f[:, 0].copy(), f[:, 1].copy(), f[:, 2].copy()) if len(f) else None,
        com=(run.com_t, run.com_x, run.com_z),
        step_speeds=speeds,
        ground_steps=heights,
        resets=run.reset_times,
        falls=falls,
        controllers=controllers if first or swaps else (),
        swaps=swaps,
        pushes=pushes,
        title=f"{Path(path).name}: {run.params.feet.value} feet, slope {run.params.slope:g} rad",
    )


def simulate_track(
    model: Any,
    law: TorqueFlagged,
    label: str,
    duration: float,
    rate: float = 500.0,
    swap: tuple[float, TorqueFlagged, str] | None = None,
    pushes: dict[int, tuple[float, float]] | None = None,
    terrain: Terrain | None = None,
) -> Track:
    """Walk ``duration`` s of sim time from the law's limit cycle; ``swap`` = (time, law, label);
    ``pushes[i]`` = (P_x, P_z) [N s] at the midstance of step i (0-based: step 1 is index 0);
    ``terrain.height(i)``: the ground step at the heel strike ending step i.

    Raises AnimateError when the law has no limit cycle to start from.
    """
    from walker_analysis.limit_cycle import find_limit_cycle
    from walker_sim.hybrid import SimulationLimits, fall_reason
    from walker_sim.hybrid import TickSimulator as Sim

    cycle = find_limit_cycle(model, law)
    if not cycle.converged or cycle.fixed_point is None:
        raise AnimateError(f"{label}: no limit cycle to start from ({cycle.reason})")
    limits = SimulationLimits()
    dt = 1.0 / rate
    n_ticks = round(duration * rate)
    sim = Sim(model, cycle.fixed_point)
    sim.terrain = terrain
    todo = dict(pushes or {})
    rows = np.zeros((n_ticks + 1, 7))
    com = np.zeros((n_ticks + 1, 2))  # the world CoM, as the simulator publishes com_pose
    strikes: list[float] = []
    heights: dict[float, float] = {}
    done: list[Push] = []
    falls: list[tuple[float, str]] = []
    first_speed: dict[float, float] = {}
    active, active_label = law, label
    controllers: list[tuple[float, str]] = [(-math.inf, label)]
    swaps: list[Swap] = []
    cmd = active(*sim.state)[:2]
    applied = sim.applied_torque(cmd)
    s = sim.state
    rows[0] = (0.0, s.theta1, s.theta_h, s.dtheta1, s.dtheta_h, applied[0], applied[1])
    com[0] = _world_com(model, sim)
    n = 1
    for k in range(1, n_ticks + 1):
        applied = sim.applied_torque(cmd)
        try:
            res = sim.advance(dt, cmd)
        except (FloatingPointError, ArithmeticError) as exc:
            falls.append((k * dt, f"the integration failed: {exc}"))
            break
        for (t, impact), h in zip(res.heel_strikes, res.ground_steps, strict=False):
            heights[t] = h
            if not strikes:
                # the run starts on the fixed point, just after a strike: over this first step the
                # CoM advances as much as the stance origin does (the state repeats), Eq. (26)
                first_speed[t] = impact.x_offset_advance / t
            strikes.append(t)
        t_k = k * dt
        sim.time = t_k
        s = sim.state
        rows[k] = (t_k, s.theta1, s.theta_h, s.dtheta1, s.dtheta_h, applied[0], applied[1])
        com[k] = _world_com(model, sim)
        n = k + 1
        fell = sim.tripped or fall_reason(model, s.theta1, limits.fall_height, limits.max_leg_angle)
        if fell:
            falls.append((t_k, fell))
            break
        if sim.steps in todo and not res.heel_strikes and rows[k - 1, 1] < 0.0 <= s.theta1:
            px, pz = todo.pop(sim.steps)  # midstance of this step: at this tick, as the node would
            pushed = sim.apply_push(px, pz)
            done.append(Push(t_k, (px, pz), 0.0, push_label(px, pz, pushed.energy_change)))
        if swap is not None and active is not swap[1] and t_k >= swap[0]:
            swaps.append(Swap(t_k, active_label, swap[2]))
            controllers.append((t_k, swap[2]))
            active, active_label = swap[1], swap[2]
        cmd = active(*sim.state)[:2]
    samples = JointSamples(*(np.ascontiguousarray(rows[:n, i]) for i in range(7)))
    p = model.params
    ground = "" if terrain is None or not any(terrain.steps) else ", ground steps"
    return track_from_samples(
        p,
        samples,
        strikes,
        com=(samples.t, np.ascontiguousarray(com[:n, 0]), np.ascontiguousarray(com[:n, 1])),
        step_speeds=first_speed,
        ground_steps=heights,
        controllers=controllers,
        swaps=swaps,
        pushes=done,
        falls=falls,
        title=f"offline: {p.feet.value} feet, R = {p.radius:g} m, slope {p.slope:g} rad{ground}",
    )


def _world_com(model: Any, sim: Any) -> tuple[float, float]:
    x_g, z_g = model.com_position(sim.state.theta1, sim.state.theta2)
    return (sim.x_offset + x_g, sim.z_offset + z_g)
