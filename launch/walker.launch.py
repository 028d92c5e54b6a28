"""ros2 launch compass_walker walker.launch.py: what `walker bringup` does, for real ROS installs.

Arguments: feet, radius, controller (passive|vpdw|ctr|uvpdw), phi, mu, mode, duration (sim s),
swap_phi (phi of a second controller `<law>_controller_b`, selectable on /walker/select_controller),
record (bag directory; empty = no recorder), params_file, namespace, compose (auto|true|false:
the simulator and the controllers in one `container` process, as `walker bringup --compose`;
auto = in lockstep mode, where it doubles the real-time factor; every node keeps its name,
parameters and topics either way).

    ros2 launch compass_walker walker.launch.py controller:=uvpdw phi:=0.01 swap_phi:=0.02
    ros2 topic pub --once /walker/select_controller std_msgs/String "{data: uvpdw_controller_b}"

phi, mu and swap_phi are taken only where the controller reads them (vpdw, uvpdw: phi; ctr: phi
and mu; passive: neither) and refused otherwise, as `walker bringup` refuses --phi, --mu and
--swap-phi; unset, phi is 0.01 rad and mu 2.5.

Unlike `walker bringup`, launch does not stop the stack at `duration` (the simulator stops ticking
and reports `finished` on /walker/status) nor print the per-step table: use `walker analyze` on the
bag for that.
"""

from __future__ import annotations

import shlex
from typing import Any

from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription
from walker_analysis.executables import ros_value
from walker_analysis.model_args import GAIN_DEFAULTS, GAINS

PACKAGE = "compass_walker"
COMPOSE = ("auto", "true", "false")


def _composed(ns: str, extra: list[str], inside: list[tuple[str, str, dict[str, Any]]]) -> Node:
    """One `container` process for (executable, node name, parameters) of the simulator and the
    controllers: each --node carries its own name and parameters; the namespace and params_file
    apply to all (launch appends them after the arguments). No `name=`: it would rename every
    node of the process."""
    arguments: list[str] = []
    for exe, name, params in inside:
        words = [exe, "--ros-args", "-r", f"__node:={name}"]
        for key, value in params.items():
            words += ["-p", f"{key}:={ros_value(value)}"]
        arguments += ["--node", shlex.join(words)]
    return Node(package=PACKAGE, executable="container", namespace=ns, arguments=arguments, parameters=extra)


def _number(name: str, text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"{name}:={text!r}: expected a number") from None


def _gains(arg):  # type: ignore[no-untyped-def]
    """(phi and mu, given or default, for the initial gait; the controller's own gains; swap_phi
    or None). ValueError for a gain the controller does not read (walker bringup's rule)."""
    law = arg("controller")
    if law not in GAINS:
        raise ValueError(f"controller:={law!r}: expected one of {', '.join(GAINS)}")
    for name, gain in (("phi", "phi"), ("mu", "mu"), ("swap_phi", "phi")):
        if arg(name) and gain not in GAINS[law]:
            reads = ", ".join(GAINS[law]) or "no gain"
            users = ", ".join(n for n, gains in GAINS.items() if gain in gains)
            raise ValueError(
                f"{name}:={arg(name)} does not apply to controller:={law} (it reads {reads}): "
                f"drop it or use controller:={users}"
            )
    values = {g: _number(g, arg(g)) if arg(g) else default for g, default in GAIN_DEFAULTS.items()}
    swap = _number("swap_phi", arg("swap_phi")) if arg("swap_phi") else None
    return values, {g: values[g] for g in GAINS[law]}, swap


def _nodes(context, *args, **kwargs):  # type: ignore[no-untyped-def]
    def arg(name: str) -> str:
        return LaunchConfiguration(name).perform(context)

    ns = arg("namespace")
    law = arg("controller")
    feet = arg("feet")
    radius = arg("radius") or ("0.0" if feet == "flat" else "0.5")
    params_file = arg("params_file")
    extra = [params_file] if params_file else []
    values, gains, swap_phi = _gains(arg)
    compose = arg("compose")
    if compose not in COMPOSE:
        raise ValueError(f"compose:={compose!r}: expected one of {', '.join(COMPOSE)}")
    composed = compose == "true" or (compose == "auto" and arg("mode") == "lockstep")
    first = f"{law}_controller"
    controllers = [first]
    inside: list[tuple[str, str, dict[str, Any]]] = [(first, first, gains)]
    if swap_phi is not None:
        controllers.append(f"{first}_b")
        inside.append((first, f"{first}_b", {**gains, "phi": swap_phi}))
    nodes = []
    if not composed:
        nodes += [
            Node(package=PACKAGE, executable=exe, name=name, namespace=ns, parameters=[*extra, params])
            for exe, name, params in inside
        ]
    waits = list(controllers)
    nodes.append(
        Node(package=PACKAGE, executable="analysis", name="analysis", namespace=ns, parameters=extra)
    )
    waits.append("analysis")
    if arg("record"):
        nodes.append(
            Node(
                package=PACKAGE,
                executable="recorder",
                name="recorder",
                namespace=ns,
                parameters=[*extra, {"output": arg("record")}],
            )
        )
        waits.append("recorder")
    sim = {
        "feet": feet,
        "radius": float(radius),
        "mode": arg("mode"),
        "duration": float(arg("duration")),
        "controller": first,
        "controllers": controllers,
        "wait_for_nodes": waits,
        "initial_gait.law": law,
        "initial_gait.phi": values["phi"],
        "initial_gait.mu": values["mu"],
    }
    if arg("record"):  # set only when recording: launch_ros cannot type an empty list
        sim["wait_for_recorders"] = ["recorder"]
    if composed:  # the simulator first: the controllers' state subscriptions go on its command thread
        nodes.append(_composed(ns, extra, [("simulator", "simulator", sim), *inside]))
    else:
        nodes.append(
            Node(
                package=PACKAGE,
                executable="simulator",
                name="simulator",
                namespace=ns,
                parameters=[*extra, sim],
            )
        )
    return nodes


def generate_launch_description() -> LaunchDescription:
    defaults = {
        "namespace": "/walker",
        "feet": "semicircular",
        "radius": "",
        "controller": "uvpdw",
        "phi": "",  # unset: GAIN_DEFAULTS (0.01 rad, 2.5); set, only where the controller reads it
        "mu": "",
        "mode": "lockstep",
        "duration": "0.0",
        "swap_phi": "",
        "record": "",
        "params_file": "",
        "compose": "auto",
    }
    return LaunchDescription(
        [DeclareLaunchArgument(k, default_value=v) for k, v in defaults.items()]
        + [OpaqueFunction(function=_nodes)]
    )
