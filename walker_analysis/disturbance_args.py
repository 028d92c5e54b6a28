"""Disturbance flags of `walker simulate` (pushes, ground steps, random terrain).

Each flag's text is checked here, with the valid range in the message (UsageError, exit 2):
``--push STEP:PX[,PZ]`` (an impulse at the hip at the midstance of step STEP, N s),
``--step-down STEP:H`` (the ground beyond the heel strike ending step STEP is H lower, m; H < 0 is
a step up), ``--terrain-sigma M --terrain-seed N`` (a random step at every heel strike). Step
indices count from 0, as the per-step records do.
"""

from __future__ import annotations

import argparse
import math

from walker_analysis.model_args import UsageError
from walker_sim.disturbances import (
    MAX_PUSH,
    MAX_STEP_HEIGHT_FRACTION,
    DisturbanceError,
    Push,
    Terrain,
    random_terrain,
)


def add_disturbance_arguments(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("disturbances")
    g.add_argument(
        "--push",
        action="append",
        default=[],
        metavar="STEP:PX[,PZ]",
        help=f"impulse at the hip at the midstance of step STEP [N s], |P| <= {MAX_PUSH:g} (repeatable)",
    )
    g.add_argument(
        "--step-down",
        action="append",
        default=[],
        metavar="STEP:H",
        help="the ground beyond the heel strike ending step STEP is H lower [m] (H < 0: up; repeatable)",
    )
    g.add_argument("--terrain-sigma", default=None, metavar="M", help="random ground steps ~ N(0, M^2) [m]")
    g.add_argument("--terrain-seed", default=None, metavar="N", help="seed of the random terrain (default 0)")
    g.add_argument(
        "--falls",
        choices=("strict", "simulator"),
        default="strict",
        help="strict: any failure ends the walk (backward stance leg, torque limit, ...); simulator: "
        "only the simulator node's falls, as `walker robustness` counts them",
    )


def _number(flag: str, text: str, what: str, valid: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise UsageError(f"{flag} {what}={text!r} is not a number: expected {valid}") from None
    if not math.isfinite(value):
        raise UsageError(f"{flag} {what}={text!r} is not finite: expected {valid}")
    return value


def _step_index(flag: str, text: str, steps: int) -> int:
    valid = f"a step index in [0, {steps - 1}] (steps count from 0; --steps {steps})"
    try:
        index = int(text)
    except ValueError:
        raise UsageError(f"{flag} STEP={text!r} is not an integer: expected {valid}") from None
    if index < 0:
        raise UsageError(f"{flag} STEP={index} is in the past: expected {valid}")
    if index >= steps:
        raise UsageError(f"{flag} STEP={index} is never reached: expected {valid}")
    return index


def parse_push(text: str, steps: int, max_push: float = MAX_PUSH) -> tuple[int, Push]:
    """'STEP:PX[,PZ]' -> (step, Push at midstance)."""
    flag = f"--push {text!r}:"
    step_text, sep, impulse = text.partition(":")
    if not sep:
        raise UsageError(f"{flag} expected STEP:PX[,PZ], e.g. 3:2.5 or 3:2.5,-1 (N s)")
    index = _step_index("--push", step_text.strip(), steps)
    parts = impulse.split(",")
    if len(parts) > 2 or not parts[0].strip():
        raise UsageError(f"{flag} expected STEP:PX[,PZ], e.g. 3:2.5 or 3:2.5,-1 (N s)")
    valid = f"a finite impulse with |P| <= {max_push:g} N s"
    px = _number("--push", parts[0], "PX", valid)
    pz = _number("--push", parts[1], "PZ", valid) if len(parts) == 2 else 0.0
    if math.hypot(px, pz) > max_push:
        raise UsageError(f"--push {text!r}: |P| = {math.hypot(px, pz):g} N s is too large: expected {valid}")
    return index, Push(px, pz)


def parse_step(text: str, steps: int, leg_length: float) -> tuple[int, float]:
    """'STEP:H' -> (step, h)."""
    step_text, sep, h_text = text.partition(":")
    if not sep:
        raise UsageError(f"--step-down {text!r}: expected STEP:H, e.g. 2:0.01 (m; H < 0 is a step up)")
    index = _step_index("--step-down", step_text.strip(), steps)
    limit = MAX_STEP_HEIGHT_FRACTION * leg_length
    valid = f"a finite height with |H| < {limit:g} m (0.5 l)"
    h = _number("--step-down", h_text, "H", valid)
    if abs(h) >= limit:
        raise UsageError(f"--step-down {text!r}: H={h:g} m is too large: expected {valid}")
    return index, h


def pushes_from_args(args: argparse.Namespace, steps: int) -> dict[int, Push]:
    out: dict[int, Push] = {}
    for text in args.push:
        index, push = parse_push(text, steps)
        if index in out:
            raise UsageError(f"--push {text!r}: step {index} already has a push (one push per step)")
        out[index] = push
    return out


def terrain_from_args(args: argparse.Namespace, steps: int, leg_length: float) -> Terrain | None:
    """The random terrain (if any) with the explicit --step-down heights put in at their steps."""
    heights = [0.0] * steps
    terrain: Terrain | None = None
    if args.terrain_seed is not None and args.terrain_sigma is None:
        raise UsageError("--terrain-seed needs --terrain-sigma M (the spread of the ground steps, m)")
    if args.terrain_sigma is not None:
        top = leg_length / 6.0
        sigma = _number(
            "--terrain-sigma", args.terrain_sigma, "M", f"a finite number in [0, {top:g}) m (l / 6)"
        )
        seed_text = args.terrain_seed if args.terrain_seed is not None else "0"
        try:
            seed = int(seed_text)
        except ValueError:
            raise UsageError(f"--terrain-seed {seed_text!r}: expected an integer in [0, 2**63)") from None
        if not 0 <= seed < 2**63:
            raise UsageError(f"--terrain-seed {seed}: expected an integer in [0, 2**63)")
        try:
            terrain = random_terrain(sigma, seed, steps, leg_length)
        except DisturbanceError as exc:
            raise UsageError(f"--terrain-sigma: {exc}") from None
        heights = list(terrain.steps)
    explicit = [parse_step(text, steps, leg_length) for text in args.step_down]
    seen: set[int] = set()
    for index, h in explicit:
        if index in seen:
            raise UsageError(f"--step-down: step {index} is given twice (one ground step per heel strike)")
        seen.add(index)
        heights[index] = h
    if terrain is None and not explicit:
        return None
    return Terrain(tuple(heights), terrain.sigma if terrain else 0.0, terrain.seed if terrain else None)
