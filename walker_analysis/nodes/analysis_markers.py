"""The analysis node's ``analysis/markers``: stick figure, CoM orbit and the f_g arrow at the CoM
(Fig. 3), frame world, as one visualization_msgs/MarkerArray (docs/topics.md)."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

from builtin_interfaces.msg import Time as TimeMsg
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from walker_sim.model import WalkerModel


def make_markers() -> MarkerArray:
    """The marker array, reused at every publication: legs, masses, com_orbit, virtual_gravity, ground."""
    arr = MarkerArray()
    specs = (
        (0, "legs", Marker.LINE_LIST, (0.1, 0.1, 0.1, 1.0), (0.02, 0.0, 0.0)),
        (1, "masses", Marker.SPHERE_LIST, (0.2, 0.3, 0.8, 1.0), (0.08, 0.08, 0.08)),
        (2, "com_orbit", Marker.LINE_STRIP, (0.0, 0.6, 0.0, 1.0), (0.01, 0.0, 0.0)),
        (3, "virtual_gravity", Marker.ARROW, (0.85, 0.1, 0.1, 1.0), (0.015, 0.04, 0.05)),
        (4, "ground", Marker.LINE_LIST, (0.4, 0.4, 0.4, 1.0), (0.01, 0.0, 0.0)),
    )
    for mid, ns, kind, rgba, scale in specs:
        m = Marker()
        m.header.frame_id = "world"
        m.ns, m.id, m.type, m.action = ns, mid, kind, Marker.ADD
        m.pose.orientation.w = 1.0
        m.scale.x, m.scale.y, m.scale.z = scale
        m.color = ColorRGBA(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])
        arr.markers.append(m)
    return arr


def fill_markers(
    markers: MarkerArray,
    stamp: TimeMsg,
    model: WalkerModel,
    s: Sequence[float],
    offset: tuple[float, float],
    com: tuple[float, float],
    f_g: tuple[float, float] | None,
    orbit_points: Iterable[Point],
    force_scale: float,
    ground: Sequence[tuple[float, float]],
) -> MarkerArray:
    """Set ``markers`` (from :func:`make_markers`) to the sample ``s`` = (theta1, theta_H, ...):
    the stance frame's world origin ``offset`` = (x, z), the world CoM ``com``, the ground as
    LINE_LIST segment pairs (walker_analysis.live_ground)."""
    legs, masses, orbit, arrow, ground_marker = markers.markers
    for m in markers.markers:
        m.header.stamp = stamp
    pts = stick_figure(model, s[0], s[0] - s[1], *offset)
    legs.points = [Point(x=x, y=0.0, z=z) for x, z in pts["legs"]]
    masses.points = [Point(x=x, y=0.0, z=z) for x, z in pts["masses"]]
    orbit.points = list(orbit_points)  # the caller's Points (rclpy copies them into C at publish)
    ground_marker.points = [Point(x=x, y=0.0, z=z) for x, z in ground]
    if f_g is None:
        arrow.action = Marker.DELETE
        arrow.points = []
    else:
        arrow.action = Marker.ADD
        k = force_scale
        arrow.points = [
            Point(x=com[0], y=0.0, z=com[1]),
            Point(x=com[0] + k * f_g[0], y=0.0, z=com[1] + k * f_g[1]),
        ]
    return markers


def stick_figure(
    model: WalkerModel, theta1: float, theta2: float, x_offset: float, z_offset: float = 0.0
) -> dict[str, list[tuple[float, float]]]:
    """World-frame points: legs as segment pairs (hip to each leg's end), the three point masses;
    the stance frame's origin at world (x_offset, z_offset)."""
    (sx, sz), (hx, hz), (wx, wz) = model.point_masses(theta1, theta2)
    l = model.l
    tip1 = (hx - l * math.sin(theta1), hz - l * math.cos(theta1))
    tip2 = (hx - l * math.sin(theta2), hz - l * math.cos(theta2))
    dx, dz = x_offset, z_offset
    hip = (hx + dx, hz + dz)
    legs = [hip, (tip1[0] + dx, tip1[1] + dz), hip, (tip2[0] + dx, tip2[1] + dz)]
    masses = [(sx + dx, sz + dz), hip, (wx + dx, wz + dz)]
    return {"legs": legs, "masses": masses}
