"""Generalized virtual gravity and its projections, per sample, vectorised over arrays of samples.

One set of functions serves the analysis node (arrays of one sample), ``walker analyze`` and
``walker figures`` (arrays of tens of thousands), so a number computed online and offline is the
same number: every function here is element-wise, so the value for a sample does not depend on
how many other samples were evaluated with it. The model terms (kinematics, energies, Eq. 21's
accelerations) are the compiled engine's element-wise kernels (walker_sim.engine.vector): one
model for the simulator and the analysis.

Conventions (design.md): angles from the ground normal, positive forward; theta_H = theta1 -
theta2; u = [u1 (ankle), u2 (hip)] with S = [[1, 1], [0, -1]] (Eq. 1). Vectors are [X, Z] in the
stance frame (origin: the stance foot's contact point at theta1 = 0, X along the ground, Z along
its normal), whose axes are those of the world frame. The rolling radius of the dynamics is
``WalkerModel.R`` (R for semicircular feet, 0 for flat and virtual-flat feet), so Eq. (1) is the
case R = 0 of Eq. (21) throughout.

Torques: the *applied* torques are used, as the equations of motion see them (Eq. 1/21): u1 as
sampled for flat feet, u1 = 0 for semicircular feet (no ankle actuator), u1 = -M R g_n sin(theta1)
for the virtual-flat model (Eq. 30, recomputed from theta1 so it does not depend on what a
simulator writes into an effort field).

The singularity theta1 = theta2 (Sec. II-B): det J_g = Delta_g vanishes and f_g, f_1, f_2 diverge.
A sample is flagged ``singular`` when |Delta_g| < SINGULAR_RATIO * Delta_ref, where
Delta_ref = m b (m_H l + m a + m l) / M^2 is the largest |Delta_g| of the flat model (Eq. 6 at
|theta1 - theta2| = pi/2). With SINGULAR_RATIO = 0.05 that is |sin(theta1 - theta2)| < 0.05
(|theta_H| < 2.9 deg) for flat feet: there |f_g| exceeds ~20 |u| / (Delta_ref) -- hundreds of
newtons for the paper's gaits, against M g tan(phi) ~ 4 N. The vectors of flagged samples are NaN
(never huge numbers); the projections pf_1, pf_2, pf_g (Eq. 18), which avoid the singularity, stay
finite.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from walker_sim.engine import vector as _v
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet

Array = NDArray[np.float64]

SINGULAR_RATIO = 0.05
"""Samples with |Delta_g| < SINGULAR_RATIO * Delta_ref are flagged singular (see module doc)."""


def _arr(x: ArrayLike) -> Array:
    return np.asarray(x, dtype=np.float64)


def _flat(*xs: ArrayLike) -> tuple[tuple[int, ...], list[Array]]:
    """Broadcast the inputs and flatten them to contiguous 1-d float64 arrays (for the kernels)."""
    arrs = np.broadcast_arrays(*(np.asarray(x, dtype=np.float64) for x in xs))
    shape = arrs[0].shape
    return shape, [np.ascontiguousarray(a.reshape(-1)) for a in arrs]


def delta_ref(model: WalkerModel) -> float:
    """m b (m_H l + m a + m l) / M^2: the largest |Delta_g| of the flat model (Eq. 6)."""
    return model.mb * model.K0 / (model.M * model.M)


# --- kinematics: Eq. (33), J_g, Eq. (6) ----------------------------------------------------------
def com_position(model: WalkerModel, theta1: ArrayLike, theta2: ArrayLike) -> tuple[Array, Array]:
    """r_g = [X_g, Z_g] in the stance frame, Eq. (33) (Z_g = R + (K cos theta1 - m b cos theta2)/M)."""
    shape, (t1, t2) = _flat(theta1, theta2)
    x, z = np.empty(t1.size), np.empty(t1.size)
    _v.com_position_v(model.engine_array, t1, t2, x, z)
    return x.reshape(shape), z.reshape(shape)


def com_jacobian(
    model: WalkerModel, theta1: ArrayLike, theta2: ArrayLike
) -> tuple[Array, Array, Array, Array]:
    """(j11, j12, j21, j22) of J_g with r_g' = J_g theta' (the derivative of Eq. 33; Eq. 34 is row 1)."""
    shape, (t1, t2) = _flat(theta1, theta2)
    js = [np.empty(t1.size) for _ in range(4)]
    _v.com_jacobian_v(model.engine_array, t1, t2, *js)
    return js[0].reshape(shape), js[1].reshape(shape), js[2].reshape(shape), js[3].reshape(shape)


def delta_g(model: WalkerModel, theta1: ArrayLike, theta2: ArrayLike) -> Array:
    """Delta_g = det J_g; for R = 0 it is Eq. (6): -m b (m_H l + m a + m l) sin(theta1 - theta2) / M^2."""
    j11, j12, j21, j22 = com_jacobian(model, theta1, theta2)
    out: Array = j11 * j22 - j12 * j21
    return out


def applied_ankle_torque(model: WalkerModel, theta1: ArrayLike, u1: ArrayLike) -> Array:
    """The ankle torque in the equations of motion: u1 (flat), 0 (semicircular), Eq. (30) (virtual-flat)."""
    t1 = _arr(theta1)
    if model.feet is Feet.FLAT:
        return np.broadcast_to(_arr(u1), t1.shape).astype(np.float64)
    if model.feet is Feet.SEMICIRCULAR:
        return np.zeros_like(t1)
    return -model.virtual_gain * np.sin(t1)


def rolling_ankle_torque(model: WalkerModel, theta1: ArrayLike) -> Array:
    """The virtual ankle torque -M R g_n sin(theta1) of the rolling effect (Eq. 30), R the foot radius.

    For semicircular feet it is what the rolling contact does to the CoM (Sec. V-A); for the
    virtual-flat model it is the applied ankle torque; 0 for flat feet.
    """
    t1 = _arr(theta1)
    return -(model.M * model.params.radius * model.g_n) * np.sin(t1)


def rolling_ankle_work(model: WalkerModel, theta1: ArrayLike, theta1_start: ArrayLike) -> Array:
    """Running work of the virtual ankle torque since the step's start, Eq. (31) in closed form:

    int_{0+}^{t} theta1' (-M R g sin theta1) dt = M R g (cos theta1(t) - cos theta1(0+)).
    """
    k = model.M * model.params.radius * model.g_n
    out: Array = k * (np.cos(_arr(theta1)) - np.cos(_arr(theta1_start)))
    return out


def accelerations(
    model: WalkerModel,
    theta1: ArrayLike,
    theta2: ArrayLike,
    dtheta1: ArrayLike,
    dtheta2: ArrayLike,
    u1: ArrayLike,
    u2: ArrayLike,
) -> tuple[Array, Array]:
    """theta'' = M^-1 (S u - C theta' - g) of Eq. (21) (Eq. 1 for R = 0), u the applied torques.

    The engine's own kernel (walker_sim.engine.dynamics.accelerations), element-wise.
    """
    shape, (t1, t2, d1, d2, ua, uh) = _flat(theta1, theta2, dtheta1, dtheta2, u1, u2)
    dd1, dd2 = np.empty(t1.size), np.empty(t1.size)
    _v.accelerations_v(model.engine_array, t1, t2, d1, d2, ua, uh, dd1, dd2)
    return dd1.reshape(shape), dd2.reshape(shape)


def kinetic_energy(
    model: WalkerModel, theta1: ArrayLike, theta2: ArrayLike, dtheta1: ArrayLike, dtheta2: ArrayLike
) -> Array:
    """1/2 theta'^T M(theta) theta' (Eq. 2)."""
    shape, (t1, t2, d1, d2) = _flat(theta1, theta2, dtheta1, dtheta2)
    out = np.empty(t1.size)
    _v.kinetic_energy_v(model.engine_array, t1, t2, d1, d2, out)
    return out.reshape(shape)


def potential_energy(
    model: WalkerModel, theta1: ArrayLike, theta2: ArrayLike, x_offset: ArrayLike = 0.0
) -> Array:
    """P = M (g_n Z_g - g_t (X_g + x_offset)): gravity's potential on the slope (Eq. 2)."""
    x, z = com_position(model, theta1, theta2)
    out: Array = model.M * (model.g_n * z - model.g_t * (x + _arr(x_offset)))
    return out


def mechanical_energy(
    model: WalkerModel,
    theta1: ArrayLike,
    theta2: ArrayLike,
    dtheta1: ArrayLike,
    dtheta2: ArrayLike,
    x_offset: ArrayLike = 0.0,
) -> Array:
    """E = K + P (Eq. 2), P = M (g_n Z_g - g_t (X_g + x_offset)); x_offset: the stance frame's world x."""
    pot = potential_energy(model, theta1, theta2, x_offset)
    out: Array = kinetic_energy(model, theta1, theta2, dtheta1, dtheta2) + pot
    return out


# --- the per-sample analysis -----------------------------------------------------------------------
@dataclass(frozen=True)
class VirtualGravity:
    """Per-sample quantities (arrays of one shape); vectors [X, Z] in the stance frame (world axes).

    f_g, f_1, f_2 and pf_g_perp are NaN where ``singular``.
    """

    com_x: Array  # X_g, stance frame [m] (Eq. 33)
    com_z: Array  # Z_g [m]
    com_vx: Array  # X_g' [m/s] (Eq. 34)
    com_vz: Array  # Z_g' [m/s]
    delta_g: Array  # det J_g [m^2] (Eq. 6)
    singular: NDArray[np.bool_]  # |Delta_g| < SINGULAR_RATIO * Delta_ref
    u1: Array  # applied ankle torque [N m]
    u2: Array  # applied hip torque [N m]
    f_g_x: Array  # generalized virtual gravity f_g = J_g^-T S u [N] (Eq. 4)
    f_g_z: Array
    f_1_x: Array  # ankle part f_1 [N] (Eq. 5)
    f_1_z: Array
    f_2_x: Array  # hip part f_2 [N] (Eq. 5; Eq. 28 for semicircular feet)
    f_2_z: Array
    f1_f2_ratio: Array  # |f_1| / |f_2| (Eq. 7; NaN where u2 = 0), finite at the singularity
    energy_rate: Array  # dE/dt = theta'^T S u [W] (Eq. 3)
    pf_1: Array  # theta1' u1 / |r_g'| [N] (Eq. 18)
    pf_2: Array  # theta_H' u2 / |r_g'| [N] (Eq. 18)
    pf_g: Array  # dE/dt / |r_g'| [N] (Eq. 18)
    pf_g_perp_x: Array  # f_g - pf_g r_g'/|r_g'| [N] (Eq. 20)
    pf_g_perp_z: Array
    pf_g_perp_norm: Array  # |pf_g-perp| [N] (Fig. 5)
    eq13_residual: Array  # r_g'^T f_g - dE/dt [W] (Eq. 13; 0 up to rounding, NaN where singular)
    contact_x: Array  # stance contact point X [m]: R theta1 (Sec. IV-C), 0 for flat feet
    zmp_x: Array  # ZMP X [m], stance frame: the contact point R theta1 (semicircular, the ZMP of
    # this model), -u1 / N at the ankle (flat and virtual-flat feet)
    normal_force: Array  # N = M (Z_g'' + g_n) [N], the ground's normal reaction
    rolling_torque: Array  # -M R g_n sin(theta1) [N m] (Eq. 30; 0 for flat feet)

    def take(self, index: int) -> dict[str, float]:
        """The sample ``index`` as plain floats (for messages and JSON)."""
        return {f.name: float(getattr(self, f.name)[index]) for f in fields(self)}


def evaluate(
    model: WalkerModel,
    theta1: ArrayLike,
    theta_h: ArrayLike,
    dtheta1: ArrayLike,
    dtheta_h: ArrayLike,
    u1: ArrayLike,
    u2: ArrayLike,
) -> VirtualGravity:
    """f_g, f_1, f_2 (Eq. 4-5), Eq. (7), the projections (Eq. 16-18, 20), Eq. (13) and the ZMP.

    Inputs are the joint-state samples (theta1, theta_H, their rates, the torques as sampled).
    """
    t1, th, d1, dh = _arr(theta1), _arr(theta_h), _arr(dtheta1), _arr(dtheta_h)
    t2, d2 = t1 - th, d1 - dh
    ua = applied_ankle_torque(model, t1, u1)
    uh = np.broadcast_to(_arr(u2), t1.shape).astype(np.float64)
    j11, j12, j21, j22 = com_jacobian(model, t1, t2)
    det = j11 * j22 - j12 * j21
    singular = np.abs(det) < SINGULAR_RATIO * delta_ref(model)
    inv = np.where(singular, np.nan, 1.0 / np.where(singular, 1.0, det))
    # J_g^-T = (1/Delta_g) [[j22, -j21], [-j12, j11]]
    # f_1 = J_g^-T [1, 0]^T u1 = m b u1 / (M Delta_g) [sin theta2, cos theta2]  (Eq. 5)
    f1x = j22 * ua * inv
    f1z = -j12 * ua * inv
    # f_2 = J_g^-T [1, -1]^T u2 = u2 / Delta_g ([R theta1, 0] - r_g)  (Eq. 5 for R = 0, Eq. 28)
    f2x = (j22 + j21) * uh * inv
    f2z = -(j12 + j11) * uh * inv
    fgx, fgz = f1x + f2x, f1z + f2z  # Eq. (4)
    vx = j11 * d1 + j12 * d2
    vz = j21 * d1 + j22 * d2
    x, z = com_position(model, t1, t2)
    contact = model.R * t1
    rho = np.hypot(x - contact, z)  # |r_g - contact point|
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(uh != 0.0, (model.mb * np.abs(ua)) / (model.M * rho * np.abs(uh)), np.nan)  # Eq. (7)
    p1 = d1 * ua
    p2 = dh * uh
    e_rate = p1 + p2  # Eq. (3): theta'^T S u = theta1' u1 + theta_H' u2
    speed2 = vx * vx + vz * vz
    speed = np.sqrt(speed2)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_speed = np.where(speed > 0.0, 1.0 / speed, np.nan)
        scale = e_rate * inv_speed * inv_speed  # pf_g vector = dE/dt r_g' / |r_g'|^2  (Eq. 15)
    perp_x = fgx - scale * vx  # Eq. (20)
    perp_z = fgz - scale * vz
    # Eq. (13) residual
    eq13 = vx * fgx + vz * fgz - e_rate
    # Normal reaction from the CoM acceleration: N = M (Z_g'' + g_n), Z_g'' = d/dt (J_g theta')_Z.
    dd1, dd2 = accelerations(model, t1, t2, d1, d2, ua, uh)
    c1, s1, c2, s2 = np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2)
    zdd = -(model.K / model.M) * (c1 * d1 * d1 + s1 * dd1) + (model.mb / model.M) * (c2 * d2 * d2 + s2 * dd2)
    normal = model.M * (zdd + model.g_n)
    if model.feet is Feet.SEMICIRCULAR:
        zmp = contact.copy()
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            zmp = np.where(normal > 0.0, -ua / normal, np.nan)  # x_p = -u1 / N about the ankle
    return VirtualGravity(
        com_x=x,
        com_z=z,
        com_vx=vx,
        com_vz=vz,
        delta_g=det,
        singular=singular,
        u1=ua,
        u2=uh,
        f_g_x=fgx,
        f_g_z=fgz,
        f_1_x=f1x,
        f_1_z=f1z,
        f_2_x=f2x,
        f_2_z=f2z,
        f1_f2_ratio=ratio,
        energy_rate=e_rate,
        pf_1=p1 * inv_speed,
        pf_2=p2 * inv_speed,
        pf_g=e_rate * inv_speed,
        pf_g_perp_x=perp_x,
        pf_g_perp_z=perp_z,
        pf_g_perp_norm=np.hypot(perp_x, perp_z),
        eq13_residual=eq13,
        contact_x=contact,
        zmp_x=zmp,
        normal_force=normal,
        rolling_torque=rolling_ankle_torque(model, t1),
    )


def semicircular_f_g(
    model: WalkerModel, theta1: ArrayLike, theta2: ArrayLike, u_h: ArrayLike
) -> tuple[Array, Array]:
    """Eq. (28): f_g = u_H / Delta_g ([R theta1, 0] - r_g), the vector from the contact point to the CoM.

    Closed form of the semicircular model, for cross-checking :func:`evaluate` (no singularity mask).
    """
    t1 = _arr(theta1)
    x, z = com_position(model, t1, theta2)
    k = _arr(u_h) / delta_g(model, t1, theta2)
    return k * (model.R * t1 - x), k * (0.0 - z)


def uniform_virtual_gravity(model: WalkerModel, phi: float) -> float:
    """M g tan(phi): the f_g of VPDW (Eq. 14) and the bound of pf_g (Eq. 19) [N]."""
    return model.M * model.g * math.tan(phi)


def energy_restoration(energy_start: ArrayLike, hip_work: ArrayLike) -> Array:
    """Eq. (32): E(t1) = E(0+) + int_{0+}^{t1} theta_H' u_H dt, from the running hip work."""
    out: Array = _arr(energy_start) + _arr(hip_work)
    return out


def as_dict(vg: VirtualGravity) -> dict[str, Any]:
    """Column name -> array (for CSV/figures)."""
    return {f.name: getattr(vg, f.name) for f in fields(vg)}
