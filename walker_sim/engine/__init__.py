"""The compiled hybrid engine: stance dynamics, laws, DOP853 with event location, impact, batches.

Every function here is a module-level numba kernel over a float64 parameter array (layout.py
names its slots), compiled with ``cache=True``. With ``NUMBA_DISABLE_JIT=1`` the very same source
runs as plain Python (the test reference). The typed Python API (walker_sim.hybrid,
walker_analysis.limit_cycle, walker_control.laws) wraps these kernels.
"""

from __future__ import annotations

import hashlib as _hashlib
from pathlib import Path as _Path


def _invalidate_stale_cache() -> None:
    """numba keys each cached kernel on its own file only, so a kernel that inlines one from an
    edited module would load stale code: when any engine source changed, drop the whole cache."""
    here = _Path(__file__).resolve().parent
    digest = _hashlib.sha256()
    for src in sorted(here.glob("*.py")):
        if src.name == "warm.py":  # no kernels there
            continue
        digest.update(src.name.encode())
        digest.update(src.read_bytes())
    tableau = here.parent / "_dop853_tableau.py"
    digest.update(tableau.read_bytes())
    cache = here / "__pycache__"
    stamp = cache / "engine-sources.sha256"
    want = digest.hexdigest()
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


_invalidate_stale_cache()
