"""Model and controller command-line flags shared by `walker gait`, `simulate` and `sweep`.

One place turns flags into the same `WalkerParameters` and control law the nodes build from their
ROS parameters, so a gait found on the command line is the gait the simulator walks.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence

from walker_control.errors import ControlError
from walker_control.laws import DEFAULT_TORQUE_LIMIT, LAWS, ControlLaw, make_law
from walker_sim.errors import ParameterError
from walker_sim.model import WalkerModel
from walker_sim.parameters import SPECS, TORQUE_LIMIT, Feet, WalkerParameters

DEFAULT_PHI = 0.01  # rad, the paper's Fig. 8
DEFAULT_MU = 2.5  # the paper's Fig. 3 (a)
DEFAULT_RADIUS_ROUND = 0.5  # m, the paper's Fig. 8, for semicircular and virtual-flat feet


class UsageError(ValueError):
    """A flag combination or value that makes no sense; the message names the flag and the fix."""


def finite_float(text: str) -> float:
    """argparse type: a finite float (NaN and inf are rejected with the value in the message)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def _feet_name(text: str) -> str:
    """--feet: the canonical spelling (virtual-flat -> virtual_flat); argparse checks the choices."""
    return text.strip().lower().replace("-", "_")


def add_model_arguments(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("model (Table I defaults)")
    g.add_argument(
        "--feet",
        type=_feet_name,
        choices=[f.value for f in Feet],
        default=Feet.SEMICIRCULAR.value,
        help="foot model (virtual-flat is accepted for virtual_flat)",
    )
    g.add_argument(
        "--radius", type=finite_float, default=None, help="foot radius R [m] (default 0.5; 0 for flat feet)"
    )
    g.add_argument("--slope", type=finite_float, default=0.0, help="ground slope [rad], positive downhill")
    for name, flag in (("mass_hip", "--mass-hip"), ("mass_leg", "--mass-leg"), ("a", "--a"), ("b", "--b")):
        spec = SPECS[name]
        g.add_argument(
            flag, type=finite_float, default=spec.default, help=f"{spec.description} [{spec.unit}]"
        )
    g.add_argument("--gravity", type=finite_float, default=SPECS["gravity"].default, help="g [m/s^2]")
    c = parser.add_argument_group("controller")
    c.add_argument(
        "--controller",
        choices=list(LAWS),
        default=None,
        help="torque law (default: uvpdw; ctr for flat feet)",
    )
    c.add_argument("--phi", type=finite_float, default=DEFAULT_PHI, help="virtual slope phi [rad]")
    c.add_argument("--mu", type=finite_float, default=DEFAULT_MU, help="CTR torque ratio mu = u1/u2")
    c.add_argument(
        "--torque-limit",
        type=finite_float,
        default=DEFAULT_TORQUE_LIMIT,
        help=f"saturation of every torque [N m], in {TORQUE_LIMIT.range_text()}",
    )


# The gains each law reads; a parser that defaults --phi/--mu to None (walker gait, simulate)
# has a flag the chosen law does not read refused by check_gains (as sweep refuses --param mu
# without ctr) instead of silently ignored.
GAINS = {"passive": (), "vpdw": ("phi",), "uvpdw": ("phi",), "ctr": ("phi", "mu")}
GAIN_DEFAULTS = {"phi": DEFAULT_PHI, "mu": DEFAULT_MU}


def gain_refusal(flag: str, gain: str, laws: Sequence[str]) -> str | None:
    """Why ``flag`` (it sets ``gain``: phi or mu) does not apply to a run whose controllers are
    ``laws``, or None when at least one of them reads it (walker bringup's flags go to every
    controller the run starts or swaps to). The reason names the laws that do read it.

    ``flag`` ends with the gain's name; its prefix (``--``, ``--swap-``) spells what they read."""
    if not laws or any(gain in GAINS.get(law, (gain,)) for law in laws):
        return None
    controllers = list(dict.fromkeys(laws))
    prefix = flag[: -len(gain)]
    reads = ", ".join(dict.fromkeys(f"{prefix}{g}" for law in controllers for g in GAINS[law])) or "no gain"
    verb = "it reads" if len(controllers) == 1 else "they read"
    users = " or ".join(n for n, gains in GAINS.items() if gain in gains)
    return (
        f"{flag} does not apply to --controller {', '.join(controllers)} ({verb} {reads}): "
        f"drop it or use --controller {users}"
    )


def check_gains(args: argparse.Namespace) -> None:
    """Refuse a --phi/--mu given (not None) that the controller does not read; fill in the defaults.

    Only for parsers whose --phi/--mu default to None (call it before :func:`model_and_law`)."""
    name = controller_name(args, Feet.parse(args.feet))
    for gain, default in GAIN_DEFAULTS.items():
        if getattr(args, gain, None) is None:
            setattr(args, gain, default)
        else:
            why = gain_refusal(f"--{gain}", gain, [name])
            if why is not None:
                raise UsageError(why)


def params_from_args(args: argparse.Namespace) -> WalkerParameters:
    feet = Feet.parse(args.feet)
    radius = args.radius
    if radius is None:
        radius = 0.0 if feet is Feet.FLAT else DEFAULT_RADIUS_ROUND
    try:
        return WalkerParameters(
            feet=feet,
            radius=radius,
            slope=args.slope,
            mass_hip=args.mass_hip,
            mass_leg=args.mass_leg,
            a=args.a,
            b=args.b,
            gravity=args.gravity,
        )
    except ParameterError as exc:
        raise UsageError(
            f"--{exc.name.replace('_', '-')}={exc.value!r} is invalid: expected {exc.expected}"
        ) from None


def controller_name(args: argparse.Namespace, feet: Feet) -> str:
    if args.controller is not None:
        return str(args.controller)
    return "ctr" if feet is Feet.FLAT else "uvpdw"


def law_from_args(args: argparse.Namespace, model: WalkerModel) -> ControlLaw:
    name = controller_name(args, model.feet)
    try:
        TORQUE_LIMIT.check(args.torque_limit)
    except ParameterError as exc:
        raise UsageError(f"--torque-limit={exc.value!r} is invalid: expected {exc.expected}") from None
    try:
        return make_law(name, model, phi=args.phi, mu=args.mu, torque_limit=args.torque_limit)
    except ControlError as exc:
        raise UsageError(f"--controller {name}: {exc}") from None


def model_and_law(args: argparse.Namespace) -> tuple[WalkerModel, ControlLaw]:
    """Build the model and the law from the shared flags, or raise UsageError."""
    model = WalkerModel(params_from_args(args))
    return model, law_from_args(args, model)
