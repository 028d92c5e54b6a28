"""Element-wise kernels over arrays of samples: the scalar kernels of dynamics.py in a loop, so a
number computed for one sample online is the number computed for it in a batch of thousands
(walker_analysis.virtual_gravity wraps these)."""

from __future__ import annotations

from walker_sim.engine.dynamics import accelerations, com_jacobian, com_position, kinetic_energy
from walker_sim.engine.layout import Array, kernel


@kernel
def accelerations_v(
    p: Array, t1: Array, t2: Array, d1: Array, d2: Array, u1: Array, u2: Array, dd1: Array, dd2: Array
) -> None:
    for i in range(t1.shape[0]):
        dd1[i], dd2[i] = accelerations(p, t1[i], t2[i], d1[i], d2[i], u1[i], u2[i])


@kernel
def kinetic_energy_v(p: Array, t1: Array, t2: Array, d1: Array, d2: Array, out: Array) -> None:
    for i in range(t1.shape[0]):
        out[i] = kinetic_energy(p, t1[i], t2[i], d1[i], d2[i])


@kernel
def com_position_v(p: Array, t1: Array, t2: Array, x: Array, z: Array) -> None:
    for i in range(t1.shape[0]):
        x[i], z[i] = com_position(p, t1[i], t2[i])


@kernel
def com_jacobian_v(p: Array, t1: Array, t2: Array, j11: Array, j12: Array, j21: Array, j22: Array) -> None:
    for i in range(t1.shape[0]):
        j11[i], j12[i], j21[i], j22[i] = com_jacobian(p, t1[i], t2[i])
