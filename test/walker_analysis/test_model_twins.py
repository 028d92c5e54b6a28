"""The vectorised model functions of walker_analysis.virtual_gravity equal walker_sim's model.

virtual_gravity re-states Eq. (2), (21), (33)-(34) and (6) element-wise in numpy (a 60 s bag is
30,000 samples; the scalar model is the integrator's, in plain floats). Two statements of one
physics must not drift apart: they are checked here against each other, for every foot model and
on a slope, at random states, to 1e-12 relative (the same arithmetic in another order).
"""

from __future__ import annotations

import numpy as np
import pytest

from walker_analysis import virtual_gravity as vg
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters
from walker_sim.state import WalkerState

MODELS = [
    WalkerParameters(feet=Feet.FLAT, radius=0.0, slope=0.05),
    WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5, slope=-0.03),
    WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.2, a=0.6, b=0.4, mass_hip=7.0),
    WalkerParameters(feet=Feet.VIRTUAL_FLAT, radius=0.5),
]


@pytest.mark.parametrize("params", MODELS, ids=lambda p: f"{p.feet.value}-R{p.radius}")
def test_vectorised_model_equals_the_scalar_model(params: WalkerParameters) -> None:
    model = WalkerModel(params)
    rng = np.random.default_rng(7)
    n = 50
    t1, t2 = rng.uniform(-0.6, 0.6, n), rng.uniform(-0.6, 0.6, n)
    d1, d2 = rng.uniform(-2.0, 2.0, n), rng.uniform(-3.0, 3.0, n)
    u1, u2 = rng.uniform(-5.0, 5.0, n), rng.uniform(-5.0, 5.0, n)
    x_off = rng.uniform(-3.0, 3.0, n)
    xg, zg = vg.com_position(model, t1, t2)
    jac = vg.com_jacobian(model, t1, t2)
    dg = vg.delta_g(model, t1, t2)
    ke = vg.kinetic_energy(model, t1, t2, d1, d2)
    e = vg.mechanical_energy(model, t1, t2, d1, d2, x_off)
    acc1, acc2 = vg.accelerations(model, t1, t2, d1, d2, u1, u2)
    for i in range(n):
        st = WalkerState(t1[i], t2[i], d1[i], d2[i])
        close = {"rel": 1e-12, "abs": 1e-12}
        assert (xg[i], zg[i]) == pytest.approx(model.com_position(t1[i], t2[i]), **close)
        (j11, j12), (j21, j22) = model.com_jacobian(t1[i], t2[i])
        assert tuple(j[i] for j in jac) == pytest.approx((j11, j12, j21, j22), **close)
        assert dg[i] == pytest.approx(model.delta_g(t1[i], t2[i]), **close)
        assert ke[i] == pytest.approx(model.kinetic_energy(st), **close)
        assert e[i] == pytest.approx(model.mechanical_energy(st, x_off[i]), **close)
        assert (acc1[i], acc2[i]) == pytest.approx(
            model.accelerations(st, (u1[i], u2[i])), rel=1e-10, abs=1e-10
        )
