"""The engine's JIT cache (walker_sim.engine.warm): a command that will compile says so in one
line, and the cache `make venv` builds holds one compiled copy of the DOP853 step and at most two
of ``integrate`` (numba compiles a kernel again for every distinct argument type a caller passes,
a default or a literal included: each copy of these two costs about a minute of CPU).
"""

from __future__ import annotations

import io
import pickle
from pathlib import Path

import pytest

from walker_sim import engine
from walker_sim.engine import warm


def test_a_cold_engine_says_so_in_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(engine, "AOT", None)
    monkeypatch.setattr(warm, "CACHE_DIR", tmp_path)  # no index of any entry point
    out = io.StringIO()
    warm.note_if_cold(out)
    lines = out.getvalue().splitlines()
    assert len(lines) == 1 and "compiling the simulation engine on first use" in lines[0]
    assert "make venv" in lines[0]


def test_a_warm_engine_says_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(engine, "AOT", None)
    monkeypatch.setattr(warm, "CACHE_DIR", tmp_path)
    for name in warm.ENTRY_POINTS:
        (tmp_path / f"{name}-1.py311.nbi").write_bytes(b"")
    out = io.StringIO()
    warm.note_if_cold(out)
    assert out.getvalue() == ""
    # one entry point without its index is cold again
    next(tmp_path.glob("walking.tick-*.nbi")).unlink()
    warm.note_if_cold(out)
    assert out.getvalue().count("\n") == 1


def _cached_signatures(kernel: str) -> list[str]:
    """The signatures in numba's cache index of ``kernel`` (module.name) under warm.CACHE_DIR: a
    pickled version string, then the pickled (source stamp, {(signature, target, ...): file})."""
    (index,) = warm.CACHE_DIR.glob(f"{kernel}-*.nbi")
    with index.open("rb") as f:
        pickle.load(f)  # numba's version
        _, overloads = pickle.loads(f.read())
    return [str(key[0]) for key in overloads]


def test_the_cache_holds_one_dop853_step_and_two_integrates_at_most() -> None:
    # make venv (the test target's prerequisite) built the AOT module, then the JIT cache
    assert warm.is_cached(), "no engine cache: run `make venv`"
    step, integrate = _cached_signatures("rk_step.dop853_step"), _cached_signatures("dop853.integrate")
    # a second copy of the step comes from a caller passing a literal flag (quadrature's calls once
    # left `quad` at a default, which the generated step no longer has)
    assert len(step) == 1, step
    # walking.step's literal flags (its own specialization, the hot path); everyone else's one copy
    assert len(integrate) == 2, integrate
    assert sum("Literal" not in s for s in integrate) == 1, integrate
    # the AOT exports take C-contiguous arrays, as the JIT's callers pass them: the any-layout
    # copies its build compiled once were a second set that warm then compiled again
    assert not any("'A'" in s for s in step + integrate), step + integrate
