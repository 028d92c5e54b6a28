"""The compiled hybrid engine: stance dynamics, laws, DOP853 with event location, impact, batches.

Every function here is a module-level numba kernel over a float64 parameter array (layout.py
names its slots). Two compiled forms of the one source (walker_sim.engine.layout.kernel):

* ahead of time (walker_sim/engine/aot.py, built by ``make venv``): the entry points the Python
  API calls, in one extension module that needs numpy only, so a process does not pay numba's
  start-up; used when its stamp matches the sources (:func:`sources_digest`);
* just in time (numba ``cache=True``): with ``WALKER_ENGINE=jit``, without a current AOT module,
  and, in an AOT process, as soon as a kernel that is not exported is called (then every kernel
  of the engine switches to its JIT dispatcher; see layout.switch_to_jit).

With ``NUMBA_DISABLE_JIT=1`` the very same source runs as plain Python (the test reference). The
typed Python API (walker_sim.hybrid, walker_analysis.limit_cycle, walker_control.laws) wraps
these kernels.
"""

from __future__ import annotations

import hashlib as _hashlib
import os as _os
import sys as _sys
from pathlib import Path as _Path
from types import ModuleType as _ModuleType

_HERE = _Path(__file__).resolve().parent
_NOT_KERNELS = ("warm.py", "rk_codegen.py")  # no kernels there (rk_codegen writes rk_step.py)


def sources_digest() -> str:
    """sha256 over the engine's sources (and the DOP853 tableau): the key of both compiled forms."""
    digest = _hashlib.sha256()
    for src in sorted(_HERE.glob("*.py")):
        if src.name in _NOT_KERNELS:
            continue
        digest.update(src.name.encode())
        digest.update(src.read_bytes())
    digest.update((_HERE.parent / "_dop853_tableau.py").read_bytes())
    return digest.hexdigest()


def _invalidate_stale_cache(want: str) -> None:
    """numba keys each cached kernel on its own file only, so a kernel that inlines one from an
    edited module would load stale code: when any engine source changed, drop the whole cache."""
    cache = _HERE / "__pycache__"
    stamp = cache / "engine-sources.sha256"
    try:
        if stamp.read_text() == want:
            return
    except OSError:
        pass
    try:
        cache.mkdir(exist_ok=True)
        for old in [*cache.glob("*.nbi"), *cache.glob("*.nbc")]:
            old.unlink(missing_ok=True)
        stamp.write_text(want)
    except OSError:  # a read-only install: numba then caches elsewhere or compiles in memory
        pass


def cpu_key() -> str:
    """A short hash of this CPU's feature flags (/proc/cpuinfo): the AOT module is compiled for
    the CPU that built it, so a copy on another CPU (which could lack an instruction it uses) is
    stale too."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            flags = next((line for line in f if line.startswith(("flags", "Features"))), "")
    except OSError:
        flags = ""
    return _hashlib.sha256(flags.encode()).hexdigest()[:16]


def jit_requested() -> bool:
    """The JIT (or the interpreter) is asked for: WALKER_ENGINE=jit or NUMBA_DISABLE_JIT=1."""
    if _os.environ.get("WALKER_ENGINE", "").strip().lower() == "jit":
        return True
    return _os.environ.get("NUMBA_DISABLE_JIT", "0").strip() not in ("", "0")


def _load_aot(digest: str, here: _Path = _HERE) -> _ModuleType | None:
    """The ahead-of-time module if its stamp (in ``here``) says it was built from these sources
    by this Python on this CPU, else None."""
    if jit_requested():
        return None
    try:
        words = (here / "_aot.stamp").read_text().split()
    except OSError:
        return None
    python = f"{_sys.version_info[0]}.{_sys.version_info[1]}"
    if words[:5] != [digest, "python", python, "cpu", cpu_key()]:
        return None
    try:
        from walker_sim.engine import _aot  # type: ignore[attr-defined]
    except ImportError:
        return None
    module: _ModuleType = _aot
    return module


_DIGEST = sources_digest()
_invalidate_stale_cache(_DIGEST)
AOT: _ModuleType | None = _load_aot(_DIGEST)
