"""The engine compiled ahead of time: ``python -m walker_sim.engine.aot`` (run by ``make venv``).

numba's own start-up (importing numba, which imports scipy.linalg, and loading the cached kernels)
costs about 0.8 s of CPU per process here, more than a whole ``walker simulate --steps 300``. The
same kernel source is therefore also compiled by ``numba.pycc`` into one extension module,
``walker_sim/engine/_aot*.so``, which needs numpy only. ENTRY_POINTS are its exports: the kernels
the Python API calls, with the argument types it passes (arrays of any layout).

The module is used only when its stamp (``_aot.stamp``) names the digest of the engine's sources
(:func:`walker_sim.engine.sources_digest`, the key of the JIT cache too), the Python and the CPU
(its feature flags: the module is compiled for this CPU) it was built with; otherwise, with
``WALKER_ENGINE=jit`` and with ``NUMBA_DISABLE_JIT=1``, the engine is the JIT
(walker_sim.engine.layout.kernel). The compiled code is LLVM's from the same source with the same
options (no fast-math, this machine's CPU), so both give bit-identical results
(test/walker_sim/test_engine_aot.py checks that).
"""

from __future__ import annotations

import os
import sys
import sysconfig
import tempfile
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
MODULE = "_aot"
STAMP = HERE / f"{MODULE}.stamp"

# C-contiguous arrays, as every caller passes (numpy's default): the kernels the exports call are
# compiled (and cached) for exactly the types the JIT sees, so `python -m walker_sim.engine.warm`
# after this build loads them instead of compiling a second set for any-layout arrays.
F1 = "float64[::1]"
F2 = "float64[:, ::1]"
I1 = "int64[::1]"
F = "float64"

# (engine module, kernel, signature): what walker_sim.hybrid, batch, integrator, impact,
# disturbances, model, walker_control.laws and walker_analysis.virtual_gravity call.
ENTRY_POINTS: tuple[tuple[str, str, str], ...] = (
    ("walking", "step", f"UniTuple(int64, 2)({F1}, {F1}, {F}, {F}, {F2}, {F1})"),
    ("walking", "walk", f"UniTuple(int64, 2)({F1}, {F1}, int64, {F2}, {F1}, {F2}, {F1})"),
    (
        "walking",
        "tick",
        f"UniTuple(int64, 2)({F1}, {F1}, {F}, {F}, {F}, {F}, int64, boolean, {F}, {F1}, {F2}, {F1})",
    ),
    ("batch", "walk_batch", f"void({F2}, {F2}, int64, {F2}, {F}, {I1}, {I1}, {I1}, {F2})"),
    (
        "dop853",
        "integrate",
        f"UniTuple(int64, 2)({F1}, {F}, {F1}, {F}, {F}, int64, boolean, boolean, {F2}, int64, {F1})",
    ),
    ("impact", "heel_strike", f"boolean({F1}, {F}, {F}, {F}, {F}, {F1})"),
    ("pushes", "push_velocity_change", f"UniTuple(float64, 2)({F1}, {F}, {F}, {F}, {F})"),
    ("laws", "law_torque", f"Tuple((float64, float64, boolean))({F1}, {F}, {F}, {F}, {F})"),
    ("dynamics", "stance_rhs", f"UniTuple(float64, 7)({F1}, {F}, {F}, {F}, {F})"),
    ("vector", "accelerations_v", f"void({F1}, {F1}, {F1}, {F1}, {F1}, {F1}, {F1}, {F1}, {F1})"),
    ("vector", "kinetic_energy_v", f"void({F1}, {F1}, {F1}, {F1}, {F1}, {F1})"),
    ("vector", "com_position_v", f"void({F1}, {F1}, {F1}, {F1}, {F1})"),
    ("vector", "com_jacobian_v", f"void({F1}, {F1}, {F1}, {F1}, {F1}, {F1}, {F1})"),
)


def export_name(module: str, name: str) -> str:
    return f"{module}__{name}"


def stamp_text(digest: str) -> str:
    """What the stamp of a module built from sources of ``digest`` says (numba's version too: the
    module embeds its runtime)."""
    import importlib.metadata

    from walker_sim.engine import cpu_key

    numba_version = importlib.metadata.version("numba")
    python = f"{sys.version_info[0]}.{sys.version_info[1]}"
    return f"{digest} python {python} cpu {cpu_key()} numba {numba_version}\n"


def module_path() -> Path:
    return HERE / f"{MODULE}{sysconfig.get_config_var('EXT_SUFFIX')}"


def build(verbose: bool = False) -> float:
    """Compile ENTRY_POINTS into ``_aot*.so`` next to this file and write its stamp; the seconds
    it took. The JIT must be on (the kernels are numba dispatchers while this runs)."""
    t0 = time.monotonic()
    import importlib
    import warnings

    from walker_sim.engine.layout import switch_to_jit

    switch_to_jit()  # the engine modules must be the JIT's (dispatchers with their py_func)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # numba.pycc's pending deprecation
        from numba import pycc

    from walker_sim.engine import sources_digest

    digest = sources_digest()
    STAMP.unlink(missing_ok=True)  # no stamp while the module is being replaced
    cc: Any = pycc.CC(MODULE)  # type: ignore[attr-defined, no-untyped-call]
    cc.verbose = verbose
    cc.target_cpu = "host"  # as the JIT compiles (pycc's default is the generic x86-64)
    for module, name, sig in ENTRY_POINTS:
        mod = importlib.import_module(f"walker_sim.engine.{module}")
        cc.export(export_name(module, name), sig)(getattr(mod, name).py_func)
    with tempfile.TemporaryDirectory(dir=HERE) as tmp:
        cc.output_dir = tmp
        cc.compile()
        built = Path(tmp) / module_path().name
        os.replace(built, module_path())
    STAMP.write_text(stamp_text(digest))
    return time.monotonic() - t0


def main() -> int:
    if os.environ.get("NUMBA_DISABLE_JIT", "0").strip() not in ("", "0"):
        print("walker_sim.engine.aot: NUMBA_DISABLE_JIT is set; nothing to compile", file=sys.stderr)
        return 1
    from walker_sim import engine

    if engine.AOT is not None and "--force" not in sys.argv:
        print(f"walker_sim.engine: {module_path().name} is up to date")
        return 0
    seconds = build("-v" in sys.argv)
    print(f"walker_sim.engine: ahead-of-time module {module_path().name} built in {seconds:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
