"""ros2 launch compass_walker walker.launch.py: what `walker bringup` does, for real ROS installs.

Arguments: feet, radius, controller (passive|vpdw|ctr|uvpdw), phi, mu, mode, duration (sim s),
swap_phi (phi of a second controller `<law>_controller_b`, selectable on /walker/select_controller),
record (bag directory; empty = no recorder), params_file, namespace.

    ros2 launch compass_walker walker.launch.py controller:=uvpdw phi:=0.01 swap_phi:=0.02
    ros2 topic pub --once /walker/select_controller std_msgs/String "{data: uvpdw_controller_b}"

Unlike `walker bringup`, launch does not stop the stack at `duration` (the simulator stops ticking
and reports `finished` on /walker/status) nor print the per-step table: use `walker analyze` on the
bag for that.
"""

from __future__ import annotations

from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription

PACKAGE = "compass_walker"


def _nodes(context, *args, **kwargs):  # type: ignore[no-untyped-def]
    def arg(name: str) -> str:
        return LaunchConfiguration(name).perform(context)

    ns = arg("namespace")
    law = arg("controller")
    feet = arg("feet")
    radius = arg("radius") or ("0.0" if feet == "flat" else "0.5")
    params_file = arg("params_file")
    extra = [params_file] if params_file else []
    gains: dict[str, float] = {}
    if law in ("vpdw", "ctr", "uvpdw"):
        gains["phi"] = float(arg("phi"))
    if law == "ctr":
        gains["mu"] = float(arg("mu"))
    first = f"{law}_controller"
    controllers = [first]
    nodes = [Node(package=PACKAGE, executable=first, name=first, namespace=ns, parameters=[*extra, gains])]
    if arg("swap_phi"):
        swap = f"{first}_b"
        controllers.append(swap)
        swap_gains = {**gains, "phi": float(arg("swap_phi"))}
        nodes.append(
            Node(package=PACKAGE, executable=first, name=swap, namespace=ns, parameters=[*extra, swap_gains])
        )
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
        "initial_gait.phi": float(arg("phi")),
        "initial_gait.mu": float(arg("mu")),
    }
    nodes.append(
        Node(
            package=PACKAGE, executable="simulator", name="simulator", namespace=ns, parameters=[*extra, sim]
        )
    )
    return nodes


def generate_launch_description() -> LaunchDescription:
    defaults = {
        "namespace": "/walker",
        "feet": "semicircular",
        "radius": "",
        "controller": "uvpdw",
        "phi": "0.01",
        "mu": "2.5",
        "mode": "lockstep",
        "duration": "0.0",
        "swap_phi": "",
        "record": "",
        "params_file": "",
    }
    return LaunchDescription(
        [DeclareLaunchArgument(k, default_value=v) for k, v in defaults.items()]
        + [OpaqueFunction(function=_nodes)]
    )
