"""walker_sim.engine.trig.sincos against math.sin and math.cos: within 1 ulp everywhere the
walker's angles go and far beyond, the sign of zero kept, and the out-of-range fallback."""

from __future__ import annotations

import math

import numpy as np
import pytest

from walker_sim.engine.trig import MAX_REDUCED, PIO4, sincos


def _ulps(got: float, want: float) -> float:
    return abs(got - want) / math.ulp(want) if want != 0.0 else abs(got) / math.ulp(0.0)


def test_within_one_ulp() -> None:
    rng = np.random.default_rng(20261219)
    xs = np.concatenate(
        [
            rng.uniform(-4.0, 4.0, 200_000),  # leg angles, falls included
            rng.uniform(-PIO4, PIO4, 50_000),  # the kernels without reduction
            rng.uniform(-MAX_REDUCED, MAX_REDUCED, 50_000),
            rng.uniform(-1e-6, 1e-6, 20_000),
            np.arange(-64, 65) * (math.pi / 4),  # near the quadrant boundaries
        ]
    ).tolist()
    worst = 0.0
    for x in xs:
        s, c = sincos(x)
        worst = max(worst, _ulps(s, math.sin(x)), _ulps(c, math.cos(x)))
    assert worst <= 1.0


def test_special_values() -> None:
    assert sincos(0.0) == (0.0, 1.0)
    s, c = sincos(-0.0)
    assert math.copysign(1.0, s) == -1.0 and c == 1.0
    assert sincos(5e-324) == (5e-324, 1.0)
    big = 3.0 * MAX_REDUCED  # beyond the reduction: math.sin, math.cos
    assert sincos(big) == (math.sin(big), math.cos(big))
    s, c = sincos(math.nan)
    assert math.isnan(s) and math.isnan(c)


@pytest.mark.parametrize("x", [math.pi / 2, math.pi, 1.5 * math.pi, -math.pi / 2, 2.0 * math.pi])
def test_quadrants(x: float) -> None:
    s, c = sincos(x)
    assert _ulps(s, math.sin(x)) <= 1.0 and _ulps(c, math.cos(x)) <= 1.0
