"""The analysis node's parameters (validated) and its ``analysis/scalars`` vector (names and order).

See the analysis node's docstring (walker_analysis/nodes/analysis_node.py) and docs/topics.md.
"""

from __future__ import annotations

import math
from typing import Any

from walker_analysis import virtual_gravity as vg
from walker_analysis.steps import STRIKE_WAIT
from walker_sim.ros_contract import simulator_parameter_error

SCALAR_NAMES = (
    "pf_1",  # theta1' u1 / |r_g'| [N] (Eq. 18)
    "pf_2",  # theta_H' u2 / |r_g'| [N] (Eq. 18)
    "pf_g",  # dE/dt / |r_g'| [N] (Eq. 18)
    "pf_g_perp_norm",  # |f_g - pf_g| [N] (Eq. 20, Fig. 5); NaN if singular
    "f1_f2_ratio",  # |f_1| / |f_2| [-] (Eq. 7)
    "energy",  # E [J] (Eq. 2), slope potential in world x
    "energy_rate",  # dE/dt = theta'^T S u [W] (Eq. 3)
    "energy_restored",  # E(0+) + int theta_H' u_H dt [J] (Eq. 32)
    "hip_work",  # int theta_H' u_H dt since the step's first sample [J]
    "virtual_ankle_torque",  # -M R g sin(theta1) [N m] (Eq. 30)
    "virtual_ankle_work",  # M R g (cos theta1 - cos theta1(0+)) [J] (Eq. 31)
    "zmp_x",  # ZMP, world x [m]: R theta1 (semicircular), -u1/N (flat feet)
    "contact_x",  # stance contact point, world x [m]
    "normal_force",  # M (Z_g'' + g_n) [N]
    "delta_g",  # det J_g [m^2] (Eq. 6)
    "singular",  # 1.0 where |Delta_g| < SINGULAR_RATIO * Delta_ref, else 0.0
    "com_x",  # CoM world x [m]
    "com_z",  # CoM height [m]
    "com_vx",  # X_g' [m/s]
    "com_vz",  # Z_g' [m/s]
    "eq13_residual",  # r_g'^T f_g - dE/dt [W] (Eq. 13); NaN if singular
)

PARAMETERS: dict[str, tuple[Any, str]] = {
    "publish_every": (10, "analyse and publish every N-th joint state (int >= 1)"),
    "marker_period": (0.05, "s of sim time between marker arrays (>= 0; 0 = off)"),
    "strike_wait": (STRIKE_WAIT, "joint states to wait for a heel_strike event (int >= 0)"),
    "force_scale": (0.02, "marker arrow length per newton [m/N] (> 0)"),
    "orbit_length": (400, "CoM orbit points in the marker (int >= 2)"),
    "simulator": (
        "simulator",
        "the node whose joint_states, heel_strike, status and model_description are analysed: a node "
        "name in this node's namespace or fully qualified (/ns/name); read-only",
    ),
}
READ_ONLY = frozenset({"simulator"})


def validate_parameter(name: str, value: Any) -> str | None:
    """None if ``value`` is valid for ``name``, else the reason."""
    if name not in PARAMETERS:
        return None
    is_int = isinstance(value, int) and not isinstance(value, bool)
    is_num = (is_int or isinstance(value, float)) and math.isfinite(float(value))
    if name == "publish_every":
        return None if is_int and value >= 1 else f"publish_every={value!r}: expected an integer >= 1"
    if name == "strike_wait":
        return None if is_int and value >= 0 else f"strike_wait={value!r}: expected an integer >= 0"
    if name == "orbit_length":
        return None if is_int and 2 <= value <= 100_000 else f"orbit_length={value!r}: expected 2..100000"
    if name == "marker_period":
        return None if is_num and value >= 0.0 else f"marker_period={value!r}: expected a number >= 0 s"
    if name == "force_scale":
        return None if is_num and value > 0.0 else f"force_scale={value!r}: expected a number > 0 m/N"
    if name == "simulator":
        return simulator_parameter_error(value)
    return None


def scalar_values(
    r: vg.VirtualGravity,
    i: int,
    x_offset: float,
    energy: float,
    hip_work: float,
    restored: float,
    virtual_work: float,
) -> list[float]:
    """The ``analysis/scalars`` vector (SCALAR_NAMES order) of sample ``i`` of an evaluation."""
    return [
        float(r.pf_1[i]),
        float(r.pf_2[i]),
        float(r.pf_g[i]),
        float(r.pf_g_perp_norm[i]),
        float(r.f1_f2_ratio[i]),
        energy,
        float(r.energy_rate[i]),
        restored,
        hip_work,
        float(r.rolling_torque[i]),
        virtual_work,
        x_offset + float(r.zmp_x[i]),
        x_offset + float(r.contact_x[i]),
        float(r.normal_force[i]),
        float(r.delta_g[i]),
        1.0 if bool(r.singular[i]) else 0.0,
        x_offset + float(r.com_x[i]),
        float(r.com_z[i]),
        float(r.com_vx[i]),
        float(r.com_vz[i]),
        float(r.eq13_residual[i]),
    ]
