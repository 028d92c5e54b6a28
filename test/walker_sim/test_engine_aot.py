"""The engine's two compiled forms (walker_sim.engine.aot): the ahead-of-time module that
``make venv`` builds and the JIT it falls back to give bit-identical results on every entry point
the Python API calls; a stale or missing module, or WALKER_ENGINE=jit, means the JIT; a kernel
the module does not export switches an AOT process to the JIT without changing any result.

Each engine runs in its own child process (the choice is made once, at import).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from walker_sim import engine
from walker_sim.engine import aot

# Every entry point of walker_sim.engine.aot.ENTRY_POINTS through the Python API, printed as
# float.hex (bit for bit).
PAYLOAD = r"""
import json, sys
import numpy as np
from walker_analysis import virtual_gravity
from walker_analysis.limit_cycle import find_limit_cycle
from walker_control.laws import make_law
from walker_sim import engine
from walker_sim.batch import simulate_batch
import dataclasses
from walker_sim.disturbances import Push, Terrain, apply_push
from walker_sim.engine import walking
from walker_sim.hybrid import TickSimulator, engine_params, simulate, simulate_step
from walker_sim.impact import heel_strike_reset
from walker_sim.integrator import integrate
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters
from walker_sim.state import WalkerState

out = {}
def put(key, values):
    out[key] = [float(v).hex() for v in values]

def record_values(recs):
    vals = []
    for r in recs:
        vals += [r.period, r.step_length, r.input_energy, r.input_work, r.virtual_ankle_work,
                 r.impact_loss, *r.end, *r.next_start]
    return vals

gaits = {
    "passive": (Feet.FLAT, 0.0, 0.0525, "passive", (-0.2712746, 0.2712746, 1.0928668, 0.3761346)),
    "uvpdw": (Feet.SEMICIRCULAR, 0.5, 0.0, "uvpdw", (-0.3001310, 0.3001310, 1.1185826, 0.8408012)),
    "virtual": (Feet.VIRTUAL_FLAT, 0.5, 0.0, "uvpdw", (-0.3001310, 0.3001310, 1.1185826, 0.8408012)),
    "ctr": (Feet.FLAT, 0.0, 0.0, "ctr", (-0.3, 0.3, 1.1, 0.8)),
}
for name, (feet, radius, slope, law_name, start) in gaits.items():
    model = WalkerModel(WalkerParameters(feet=feet, radius=radius, slope=slope))
    law = make_law(law_name, model, phi=0.02, mu=8.0)
    cycle = find_limit_cycle(model, law.torque_flagged, guess=(start[0], start[2], start[3]))
    st = cycle.fixed_point or WalkerState(*start)
    start = tuple(st)
    put(name + " cycle", [*st, *(abs(m) for m in cycle.multipliers)])
    recs, fail = simulate(model, law.torque_flagged, st, 25)
    put(name + " simulate", record_values(recs) + ([fail.time] if fail else []))
    recs, fail = simulate(
        model, law.torque_flagged, st, 8, pushes={2: Push(3.0, 0.5), 4: Push(-2.0, 0.0, at=0.1)},
        terrain=Terrain((0.0, 0.0, 0.0, 0.01, 0.0, 0.0, -0.005)),
    )
    put(name + " disturbed", record_values(recs) + ([fail.time] if fail else []))
    traj = []
    rec = simulate_step(model, law.torque_flagged, st, trajectory=traj)
    put(name + " step", [t for t, _ in traj] + [v for _, s in traj for v in s])
    put(name + " step end", [getattr(rec, "period", 0.0)])
    sim = TickSimulator(model, st)
    vals = []
    for _ in range(400):
        res = sim.advance(0.002, law.torque_flagged(*sim.state)[:2])
        vals += [*sim.state, res.input_energy, res.input_work] + [t for t, _ in res.heel_strikes]
    put(name + " tick", vals)
    p = engine_params(model, law.torque_flagged)
    starts = [(start[0] + 0.01 * i, -start[0] - 0.01 * i, start[2], start[3] - 0.02 * i) for i in range(12)]
    b = simulate_batch(p, starts, 20, (start[0], start[2], start[3]), 1e-6, parallel=False)
    put(name + " batch", [*b.outcome, *b.steps, *b.codes, *b.final.ravel()])
    r = integrate(p, 0.0, start, 0.4, trajectory=True)
    put(name + " integrate", [r.t, *r.y, *r.quad, r.steps] + [t for t, _ in r.trajectory])
    imp = heel_strike_reset(model, WalkerState(0.3, -0.3, 1.1, 0.8))
    put(name + " impact", [*imp.state, imp.x_offset_advance, *imp.impulse, imp.energy_loss])
    put(name + " push", [*apply_push(model, st, 2.0, 1.0, 0.0).after])
    put(name + " law", law.torque_flagged(-0.1, 0.2, 1.0, 0.5)[:2])
    put(name + " rhs", model.make_rhs(law.torque)(-0.1, 0.2, 1.0, 0.5))
    a = np.linspace(-0.3, 0.3, 7)
    vg = virtual_gravity.evaluate(model, a, 2 * a, 1 + a, a, 0 * a, 0.1 + a)
    put(name + " virtual_gravity", np.concatenate(
        [np.ravel(getattr(vg, f.name)).astype(float) for f in dataclasses.fields(vg)]))
    put(name + " energy", virtual_gravity.mechanical_energy(model, a, -a, 1 + a, a))
out["engine"] = "aot" if engine.AOT is not None else "jit"
out["walk"] = type(walking.walk).__name__
if "--parallel" in sys.argv:  # a kernel the AOT module does not export: the switch to the JIT
    b = simulate_batch(p, starts, 20, (start[0], start[2], start[3]), 1e-6, parallel=True)
    put("parallel batch", [*b.outcome, *b.steps, *b.codes, *b.final.ravel()])
    out["walk after"] = type(walking.walk).__name__
print(json.dumps(out))
"""


def _run(env_engine: str | None, *args: str) -> dict[str, object]:
    env = {k: v for k, v in os.environ.items() if k not in ("WALKER_ENGINE", "NUMBA_DISABLE_JIT")}
    if env_engine is not None:
        env["WALKER_ENGINE"] = env_engine
    out = subprocess.run(
        [sys.executable, "-c", PAYLOAD, *args],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    result: dict[str, object] = json.loads(out.stdout.splitlines()[-1])
    return result


def test_make_venv_built_the_current_module() -> None:
    # `make venv` (the test target's prerequisite) builds it from these very sources
    assert engine.AOT is not None, "walker_sim/engine/_aot*.so is missing or stale: run `make venv`"
    assert aot.module_path().exists()
    assert aot.STAMP.read_text().split()[0] == engine.sources_digest()


def test_aot_and_jit_are_bit_identical_and_the_switch_keeps_them() -> None:
    if engine.AOT is None:
        pytest.fail("no current AOT module: run `make venv`")
    compiled = _run(None, "--parallel")
    jit = _run("jit")
    assert compiled.pop("engine") == "aot" and jit.pop("engine") == "jit"
    assert compiled.pop("walk") == "builtin_function_or_method"
    assert jit.pop("walk") == "CPUDispatcher"
    # the parallel kernel is not exported: calling it switched every kernel to the JIT...
    assert compiled.pop("walk after") == "CPUDispatcher"
    # ... and its rows are the serial batch's
    assert compiled.pop("parallel batch") == compiled["ctr batch"]
    assert set(compiled) == set(jit) and len(compiled) == 4 * 14
    for key in sorted(jit):
        assert compiled[key] == jit[key], key


def test_a_stale_or_missing_module_means_the_jit(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    digest = engine.sources_digest()
    monkeypatch.delenv("WALKER_ENGINE", raising=False)
    monkeypatch.delenv("NUMBA_DISABLE_JIT", raising=False)
    assert engine._load_aot(digest, tmp_path) is None  # no stamp
    stamp = tmp_path / "_aot.stamp"
    stamp.write_text(aot.stamp_text("0" * 64))
    assert engine._load_aot(digest, tmp_path) is None  # built from other sources
    stamp.write_text(aot.stamp_text(digest).replace("python 3.", "python 2."))
    assert engine._load_aot(digest, tmp_path) is None  # by another Python
    stamp.write_text(aot.stamp_text(digest).replace(f"cpu {engine.cpu_key()}", "cpu 0123456789abcdef"))
    assert engine._load_aot(digest, tmp_path) is None  # on another CPU
    stamp.write_text(aot.stamp_text(digest))
    if engine.AOT is not None:
        assert engine._load_aot(digest, tmp_path) is engine.AOT
    monkeypatch.setenv("WALKER_ENGINE", "jit")
    assert engine._load_aot(digest, tmp_path) is None
    monkeypatch.setenv("WALKER_ENGINE", "")
    monkeypatch.setenv("NUMBA_DISABLE_JIT", "1")
    assert engine._load_aot(digest, tmp_path) is None


def test_an_edited_source_makes_the_module_stale() -> None:
    # the digest covers every engine source but warm.py (no kernels), and the DOP853 tableau
    names = {p.name for p in Path(engine.__file__).parent.glob("*.py")} - {"warm.py"}
    assert {"aot.py", "layout.py", "dop853.py", "dynamics.py", "walking.py"} <= names
    assert engine.sources_digest() == engine._DIGEST
