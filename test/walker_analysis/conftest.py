"""Shared fixtures of the analysis tests: a sampled run of the default gait, and `walker analyze`
called in process."""

from __future__ import annotations

import io
from collections.abc import Callable
from contextlib import redirect_stderr, redirect_stdout

import pytest

from walker_analysis import analyze_cli
from walker_analysis.limit_cycle import find_limit_cycle
from walker_analysis.sampled_run import SampledRun, simulate_samples
from walker_control.laws import make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import WalkerParameters


@pytest.fixture(scope="session")
def uvpdw_run() -> SampledRun:
    """3.5 s of the default gait (UVPDW, R = 0.5, phi = 0.01) sampled as the simulator does."""
    model = WalkerModel(WalkerParameters())
    law = make_law("uvpdw", model, phi=0.01)
    lc = find_limit_cycle(model, law.torque_flagged)
    assert lc.fixed_point is not None
    return simulate_samples(model, law.torque_flagged, lc.fixed_point, 3.5)


def _analyze(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        code = analyze_cli.main(list(argv))
    return code, out.getvalue(), err.getvalue()


@pytest.fixture
def analyze() -> Callable[..., tuple[int, str, str]]:
    """`walker analyze ARGV...` in process: (exit code, stdout, stderr)."""
    return _analyze
