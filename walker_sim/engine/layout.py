"""The parameter array every kernel reads: slot names, codes, and its builder.

One float64 array carries the model (derived constants of Eq. 1/21 included), the control law
(code and gains), the simulation limits and the tolerances, so a kernel needs no closure.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from typing import Any, Final, TypeVar, cast

import numpy as np
from numpy.typing import NDArray

from walker_sim import engine as _engine

Array = NDArray[np.float64]
F = TypeVar("F", bound=Callable[..., Any])

# Every kernel defined (python function, njit options), and the python function of each AOT
# export by id, for switch_to_jit.
_KERNELS: list[tuple[Callable[..., Any], dict[str, Any]]] = []
_AOT_SOURCES: dict[int, Callable[..., Any]] = {}
_JIT_ACTIVE = [_engine.AOT is None]


class _LazyJit:
    """A kernel the ahead-of-time module does not export, in an AOT process: its first call
    switches the engine to the JIT (:func:`switch_to_jit`) and runs its dispatcher."""

    def __init__(self, fn: Callable[..., Any]) -> None:
        self.py_func = fn
        self.__name__ = fn.__name__
        self.__doc__ = fn.__doc__
        self._dispatcher: Callable[..., Any] | None = None

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        if self._dispatcher is None:
            switch_to_jit()
        assert self._dispatcher is not None
        return self._dispatcher(*args, **kwargs)


# numba's default error model ("python") tests every float division for a zero divisor to raise
# ZeroDivisionError; "numpy" divides as IEEE 754 does (inf, nan), which the kernels handle already
# (a non-finite derivative or error estimate shrinks the step to an UNDERFLOW; the laws' divisors
# are guarded by their finite torque limit, the impact solve by its pivot test). Measured on the
# passive 200 x 200 basin (2026-12-25, AOT, interleaved runs): 13 % less CPU, 3.36 s against
# 3.88 s, the same basin.csv byte for byte. The AOT exports themselves keep pycc's default: built
# with "numpy" too they ran as slowly as before.
ERROR_MODEL: Final = "numpy"


def _njit(fn: Callable[..., Any], options: dict[str, Any]) -> Any:
    import numba

    return numba.njit(cache=True, error_model=ERROR_MODEL, **options)(fn)


def _make(fn: F, options: dict[str, Any]) -> F:
    _KERNELS.append((fn, options))
    aot = _engine.AOT
    if aot is None or _JIT_ACTIVE[0]:
        return cast(F, _njit(fn, options))
    exported = getattr(aot, f"{fn.__module__.rsplit('.', 1)[-1]}__{fn.__name__}", None)
    if exported is None:
        return cast(F, _LazyJit(fn))
    _AOT_SOURCES[id(exported)] = fn
    return cast(F, exported)


def switch_to_jit() -> None:
    """Replace every kernel of the engine (in every engine module that names it) by its JIT
    dispatcher, and numba.prange for ``prange``: what a kernel the AOT module does not export
    needs to compile. Idempotent; the exported kernels other modules bound keep working."""
    if _JIT_ACTIVE[0]:
        return
    import numba

    _JIT_ACTIVE[0] = True
    by_name = {(fn.__module__, fn.__name__): _njit(fn, options) for fn, options in _KERNELS}
    for name, module in list(sys.modules.items()):
        if module is None or not name.startswith("walker_sim.engine.") or module is _engine.AOT:
            continue
        for attr, value in list(vars(module).items()):
            if attr == "prange" and value is range:
                setattr(module, attr, numba.prange)
                continue
            src = getattr(value, "py_func", None) if isinstance(value, _LazyJit) else None
            if src is None:
                src = _AOT_SOURCES.get(id(value))
            if src is not None:
                dispatcher = by_name[(src.__module__, src.__name__)]
                if isinstance(value, _LazyJit):
                    value._dispatcher = dispatcher
                setattr(module, attr, dispatcher)


def kernel(fn: F) -> F:
    """``numba.njit(cache=True)`` (or the AOT module's export of it), typed for mypy (the kernel
    keeps its Python signature)."""
    return _make(fn, {})


def inline_kernel(fn: F) -> F:
    """``numba.njit(cache=True, inline="always")``: a small kernel on the per-derivative path,
    inlined into its callers at numba's IR level (a call between compiled functions costs an
    atomic incref/decref of every array argument, more than the arithmetic of these kernels)."""
    return _make(fn, {"inline": "always"})


def parallel_kernel(fn: F) -> F:
    """``numba.njit(cache=True, parallel=True)``: a kernel with ``prange`` loops (never AOT)."""
    return _make(fn, {"parallel": True})


# numba.prange in the JIT, range in an AOT process until switch_to_jit
prange: Callable[..., Any] = range
if _JIT_ACTIVE[0]:
    import numba as _numba

    prange = _numba.prange


# --- slots -------------------------------------------------------------------------------------
FEET = 0  # FEET_FLAT, FEET_SEMICIRCULAR, FEET_VIRTUAL_FLAT
R = 1  # rolling radius of the dynamics (0 for flat and virtual-flat feet)
R_IMPACT = 2  # radius of the heel-strike model (the foot radius)
M_HIP = 3
M_LEG = 4
A = 5
B = 6
L = 7  # l = a + b
M_TOTAL = 8  # M = m_H + 2 m
G = 9
G_N = 10  # g cos(slope)
G_T = 11  # g sin(slope)
K0 = 12  # m_H l + m a + m l (Eq. 6, 33)
K = 13  # K0 - M R
A0 = 14  # M11 = A0 + A1 cos(theta1) (Eq. 21)
A1 = 15
MB = 16  # m b
M22 = 17  # m b^2
VGAIN = 18  # M R g_n of the virtual ankle torque (Eq. 30), virtual-flat only
LAW = 19  # LAW_* code
FORCE = 20  # M g tan(phi) (Eq. 9-11)
MU = 21  # CTR torque ratio
TORQUE_LIMIT = 22
U1 = 23  # the held torques of LAW_HELD (zero-order hold, the simulator's tick)
U2 = 24
FALL_HEIGHT = 25
MAX_LEG_ANGLE = 26
MAX_STEP_TIME = 27
FAIL_ON_SATURATION = 28
RTOL = 29
ATOL = 30
MAX_STEP = 31
GROUND_STEP = 32  # h: the ground beyond the next heel strike is h lower [m] (walker_sim.disturbances)
PUSH_ON = 33  # 1: a push acts during this step
PUSH_PX = 34  # the push's impulse [N s]
PUSH_PZ = 35
PUSH_AT = 36  # s after the step's heel strike; NaN: at midstance (theta1 crossing 0)
FAIL_ON_BACKWARD = 37  # 1: a stance leg turning back (theta1' <= 0) is a failure
FAIL_ON_NO_LIFT_OFF = 38  # 1: an impact that does not lift the trailing foot is a failure
MAX_INTEGRATION_STEPS = 39  # accepted integration steps per walking step before it counts as stalled
STALL_TICK = 40  # > 0: a stalled step is run again with the law sampled every STALL_TICK s (walking.step)
SIZE = 41

FEET_FLAT = 0.0
FEET_SEMICIRCULAR = 1.0
FEET_VIRTUAL_FLAT = 2.0

LAW_PASSIVE = 0.0
LAW_VPDW = 1.0
LAW_CTR = 2.0
LAW_UVPDW = 3.0
LAW_HELD = 4.0

# Outcome codes of a step (walker_sim.hybrid.FailureKind by code; 0 = a heel strike).
OK = 0
FALL = 1
BACKWARD = 2
SINGULARITY = 3
NO_HEEL_STRIKE = 4
NO_LIFT_OFF = 5
UNDERFLOW = 6  # step size underflow: FloatingPointError in the Python API
SINGULAR_IMPACT = 7  # singular impact equations: ZeroDivisionError in the Python API
TRAJECTORY_FULL = 8  # the trajectory buffer is full: the wrapper retries with a larger one
RISER = 9  # a fall: the swing foot hit the riser of a step up
STALLED = 10  # the integration stalled (more than MAX_INTEGRATION_STEPS accepted steps)
# more steps (accepted + rejected) in one integration than dop853.integrate allows (its
# MAX_ATTEMPTED_STEPS, Hairer's NMAX; IDID = -2): IntegrationError in the Python API, as UNDERFLOW
TOO_MANY_STEPS = 11

# keyed by the Feet value ("virtual_flat" is the one spelling printed; see walker_sim.parameters.Feet)
_FEET_CODES = {"flat": FEET_FLAT, "semicircular": FEET_SEMICIRCULAR, "virtual_flat": FEET_VIRTUAL_FLAT}
LAW_CODES = {"passive": LAW_PASSIVE, "vpdw": LAW_VPDW, "ctr": LAW_CTR, "uvpdw": LAW_UVPDW}


def model_array(model: Any) -> Array:
    """The model slots of a :class:`walker_sim.model.WalkerModel` (law: passive; limits/tolerances 0)."""
    p = np.zeros(SIZE)
    p[FEET] = _FEET_CODES[model.feet.value]
    p[R] = model.R
    p[R_IMPACT] = model.params.impact_radius
    p[M_HIP] = model.m_h
    p[M_LEG] = model.m
    p[A] = model.a
    p[B] = model.b
    p[L] = model.l
    p[M_TOTAL] = model.M
    p[G] = model.g
    p[G_N] = model.g_n
    p[G_T] = model.g_t
    p[K0] = model.K0
    p[K] = model.K
    p[A0] = model.A0
    p[A1] = model.A1
    p[MB] = model.mb
    p[M22] = model.M22
    p[VGAIN] = model.virtual_gain
    p[LAW] = LAW_PASSIVE
    p[TORQUE_LIMIT] = math.inf
    p[PUSH_AT] = math.nan
    return p


def set_law(
    p: Array, code: float, force: float = 0.0, mu: float = 0.0, torque_limit: float = math.inf
) -> None:
    p[LAW] = code
    p[FORCE] = force
    p[MU] = mu
    p[TORQUE_LIMIT] = torque_limit


def set_limits(
    p: Array,
    fall_height: float,
    max_leg_angle: float,
    max_step_time: float,
    fail_on_saturation: bool,
    fail_on_backward: bool = True,
    fail_on_no_lift_off: bool = True,
    max_integration_steps: int = 20_000,
    stall_tick: float = 0.0,
) -> None:
    p[FALL_HEIGHT] = fall_height
    p[MAX_LEG_ANGLE] = max_leg_angle
    p[MAX_STEP_TIME] = max_step_time
    p[FAIL_ON_SATURATION] = 1.0 if fail_on_saturation else 0.0
    p[FAIL_ON_BACKWARD] = 1.0 if fail_on_backward else 0.0
    p[FAIL_ON_NO_LIFT_OFF] = 1.0 if fail_on_no_lift_off else 0.0
    p[MAX_INTEGRATION_STEPS] = max_integration_steps
    p[STALL_TICK] = stall_tick


def set_tolerances(p: Array, rtol: float, atol: float, max_step: float) -> None:
    p[RTOL] = rtol
    p[ATOL] = atol
    p[MAX_STEP] = max_step
