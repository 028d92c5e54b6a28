"""sin and cos of one angle in one inlined kernel, for the derivative evaluations.

Profiled on the passive basin (perf, ahead-of-time module): glibc's sincos took 37 % of the CPU,
as much as the rest of the DOP853 step. The calls cannot be inlined and are correctly rounded
through a slow path the walker never needs. This is fdlibm's (musl's) method: reduce x by pi/2
(Cody-Waite, pi/2 in three parts: exact to about 118 bits), then the minimax kernels __sin and
__cos on [-pi/4, pi/4]. musl documents both kernels as accurate to under 1 ulp; the test checks
that against math.sin and math.cos on a million angles. Angles beyond 2^19 pi/2 (the reduction's
range), and inf and nan, go to math.sin and math.cos.
"""

from __future__ import annotations

import math

from walker_sim.engine.layout import inline_kernel

# musl src/math/__sin.c, __cos.c (from FreeBSD's fdlibm): |error| < 2^-58.1 on [-pi/4, pi/4]
S1 = -1.66666666666666324348e-01
S2 = 8.33333333332248946124e-03
S3 = -1.98412698298579493134e-04
S4 = 2.75573137070700676789e-06
S5 = -2.50507602534068634195e-08
S6 = 1.58969099521155010221e-10
C1 = 4.16666666666666019037e-02
C2 = -1.38888888888741095749e-03
C3 = 2.48015872894767294178e-05
C4 = -2.75573143513906633035e-07
C5 = 2.08757232129817482790e-09
C6 = -1.13596475577881948265e-11
# musl src/math/__rem_pio2.c: pi/2 = PIO2_1 + PIO2_2 + PIO2_3 + ..., each part 33 bits, so that
# fn * PIO2_k is exact for |fn| < 2^20
INV_PIO2 = 6.36619772367581382433e-01
PIO2_1 = 1.57079632673412561417e00
PIO2_2 = 6.07710050630396597660e-11
PIO2_2T = 2.02226624879595063154e-21
TO_INT = 1.5 / 2.220446049250313e-16  # adding and subtracting it rounds to an integer
PIO4 = 7.85398163397448278999e-01
TINY = 7.450580596923828e-09  # 2^-27
MAX_REDUCED = 823550.0  # about 2^19 pi/2: the range of the reduction


@inline_kernel
def _ksin0(x: float) -> float:
    """sin x for |x| <= pi/4 (musl __sin with iy = 0)."""
    z = x * x
    w = z * z
    r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6)
    return x + z * x * (S1 + z * r)


@inline_kernel
def _ksin(x: float, y: float) -> float:
    """sin(x + y) for |x + y| <= pi/4, y the tail of x (musl __sin with iy = 1)."""
    z = x * x
    w = z * z
    r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6)
    v = z * x
    return x - ((z * (0.5 * y - v * r) - y) - v * S1)


@inline_kernel
def _kcos(x: float, y: float) -> float:
    """cos(x + y) for |x + y| <= pi/4 (musl __cos)."""
    z = x * x
    w = z * z
    r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6))
    hz = 0.5 * z
    w = 1.0 - hz
    return w + (((1.0 - w) - hz) + (z * r - x * y))


@inline_kernel
def sincos(x: float) -> tuple[float, float]:
    """(sin x, cos x), each within 1 ulp."""
    if abs(x) < TINY:  # sin x = x and cos x = 1 after rounding; keeps the sign of -0.0
        return x, 1.0
    if abs(x) <= PIO4:
        return _ksin0(x), _kcos(x, 0.0)
    if not abs(x) < MAX_REDUCED:  # also inf and nan
        return math.sin(x), math.cos(x)
    fn = x * INV_PIO2 + TO_INT - TO_INT  # the nearest integer to x / (pi/2)
    n = int(fn)
    # two rounds of the reduction (musl's second, good to 118 bits), whether or not the first
    # lost bits to cancellation near a multiple of pi/2
    r = x - fn * PIO2_1
    w = fn * PIO2_2
    t = r
    r = t - w
    w = fn * PIO2_2T - ((t - r) - w)
    y0 = r - w
    y1 = (r - y0) - w
    s, c = _ksin(y0, y1), _kcos(y0, y1)
    q = n & 3
    if q == 0:
        return s, c
    if q == 1:
        return c, -s
    if q == 2:
        return -s, -c
    return -c, s
