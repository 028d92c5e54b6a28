"""`walker figures`: every figure is written, from offline runs and from a bag, and plots the
quantities it is named for.

What is plotted is read back from the matplotlib Figure objects themselves (each is recorded as
it is saved) and compared with the quantities computed here, independently of
walker_analysis.figures: the limit-cycle trajectory sampled at 1 kHz, evaluated with
walker_analysis.virtual_gravity (the node's functions), the paper's closed forms where there is
one (Eq. 19, 28, 30), and, for a bag, the joint states read with the `mcap` package and rclpy's
deserializer instead of the project's bag reader.
"""

from __future__ import annotations

import io
import math
import re
from collections.abc import Iterator
from contextlib import redirect_stderr, redirect_stdout
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.quiver import Quiver
from numpy.typing import NDArray

from walker_analysis import figures
from walker_analysis import virtual_gravity as vg
from walker_analysis.limit_cycle import find_limit_cycle
from walker_analysis.offline import simulate_samples, write_run_bag
from walker_analysis.samples import JointSamples
from walker_control.laws import make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters

Array = NDArray[np.float64]
RTOL, ATOL = 1e-9, 1e-9  # the same trajectory evaluated by the same kernels: equal up to rounding


def _main(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        code = figures.main(list(argv))
    return code, out.getvalue(), err.getvalue()


def _is_png(path: Path) -> bool:
    data = path.read_bytes()
    return data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000


@pytest.fixture
def drawn(monkeypatch: pytest.MonkeyPatch) -> Iterator[dict[str, Figure]]:
    """PNG file name -> the Figure saved to it (Figure.savefig records, then saves as usual)."""
    saved: dict[str, Figure] = {}
    real = Figure.savefig

    def savefig(self: Figure, fname: Any, *args: Any, **kwargs: Any) -> None:
        name = Path(fname).name  # the target's, not that of the temporary it is written to
        saved[re.sub(r"^\.(.+)\.[^.]+\.tmp$", r"\1", name)] = self
        real(self, fname, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", savefig)
    yield saved


# --- the reference quantities ---------------------------------------------------------------------
@dataclass(frozen=True)
class Trajectory(JointSamples):
    """Joint-state columns (walker_analysis.samples), the model, and their virtual-gravity
    evaluation."""

    model: WalkerModel

    @property
    def r(self) -> vg.VirtualGravity:
        m = self.model
        return vg.evaluate(m, self.theta1, self.theta_h, self.dtheta1, self.dtheta_h, self.u1, self.u2)

    def strikes(self) -> NDArray[np.intp]:
        """Indices of the first samples after a heel strike: theta1 jumps from +alpha to -alpha."""
        out: NDArray[np.intp] = np.flatnonzero(np.diff(self.theta1) < -0.1) + 1
        return out


def _limit_cycle(feet: Feet, controller: str, phi: float, mu: float = 2.5, steps: int = 1) -> Trajectory:
    """The paper's gait from just after a heel strike, `steps` steps (+5 %) sampled at 1 kHz."""
    model = WalkerModel(WalkerParameters(feet=feet, radius=0.0 if feet is Feet.FLAT else 0.5))
    law = make_law(controller, model, phi=phi, mu=mu)
    lc = find_limit_cycle(model, law.torque_flagged)
    assert lc.fixed_point is not None and lc.step is not None
    run = simulate_samples(model, law.torque_flagged, lc.fixed_point, lc.step.period * (steps + 0.05), 1000.0)
    s = run.samples
    return Trajectory(s.t, s.theta1, s.theta_h, s.dtheta1, s.dtheta_h, s.u1, s.u2, model)


def _bag_joint_states(bag: Path, model: WalkerModel, topic: str = "/walker/joint_states") -> Trajectory:
    """The bag's joint states, read with the `mcap` package and rclpy.serialization."""
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    rows = []
    with next(bag.glob("*.mcap")).open("rb") as f:
        for _schema, _channel, message in make_reader(f).iter_messages(topics=[topic]):
            m = deserialize_message(message.data, JointState)
            stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
            rows.append((stamp * 1e-9, *m.position, *m.velocity, *m.effort))
    a = np.asarray(rows, dtype=np.float64)
    assert a.shape[1] == 7
    return Trajectory(*(a[:, k].copy() for k in range(7)), model)


# --- reading the figures ----------------------------------------------------------------------------
def _line(ax: Axes, label: str) -> tuple[Array, Array]:
    lines = [ln for ln in ax.get_lines() if ln.get_label() == label]
    assert len(lines) == 1, (label, [ln.get_label() for ln in ax.get_lines()])
    ln: Line2D = lines[0]
    return np.asarray(ln.get_xdata(), dtype=np.float64), np.asarray(ln.get_ydata(), dtype=np.float64)


def _close(got: Array, want: Array) -> None:
    assert got.shape == want.shape
    np.testing.assert_allclose(got, want, rtol=RTOL, atol=ATOL, equal_nan=True)


def _check_arrows(ax: Axes, x: Array, z: Array, fx: Array, fz: Array) -> int:
    """Every f_g arrow starts on the orbit point (x, z) of a sample and is (fx, fz) there times one
    positive scale (the arrows drawn full length; those cut short keep the direction). Returns the
    number of arrows."""
    quivers = [c for c in ax.collections if isinstance(c, Quiver) and str(c.get_label()).startswith("$f_g$")]
    assert quivers
    ratios, n = [], 0
    for q in quivers:
        off = np.asarray(q.get_offsets(), dtype=np.float64)
        u, v = np.asarray(q.U, dtype=np.float64), np.asarray(q.V, dtype=np.float64)
        d = np.hypot(off[:, :1] - x[None, :], off[:, 1:] - z[None, :])
        j = np.argmin(d, axis=1)
        assert np.all(d[np.arange(len(j)), j] < 1e-12)  # on a sample of the orbit
        _parallel(u, v, fx[j], fz[j])
        if "cut" not in str(q.get_label()):
            ratios.append(np.hypot(u, v) / np.hypot(fx[j], fz[j]))
        n += len(j)
    k = np.concatenate(ratios)
    assert np.ptp(k) <= 1e-9 * k.max()
    return n


def _parallel(u: Array, v: Array, dx: Array, dz: Array) -> None:
    """(u, v) and (dx, dz) point the same way, sample by sample."""
    norm = np.hypot(u, v) * np.hypot(dx, dz)
    assert np.all(np.abs(u * dz - v * dx) <= 1e-9 * norm)
    assert np.all(u * dx + v * dz > 0.0)


def _check_window(ax: Axes, label: str, tr: Trajectory, start: int, stop: int, want: Array) -> None:
    """The line ``label`` plots ``want[start:stop]`` against the samples' time."""
    x, y = _line(ax, label)
    _close(x, tr.t[start:stop])
    _close(y, want[start:stop])


# --- the tests ----------------------------------------------------------------------------------
def test_paper_figures_offline(tmp_path: Path, drawn: dict[str, Figure]) -> None:
    code, out, err = _main("--out", str(tmp_path))
    assert code == 0, err
    names = sorted(p.name for p in tmp_path.glob("*.png"))
    assert names == sorted(
        [
            "fig3_virtual_gravity_ctr.png",
            "fig4_projections.png",
            "fig5_perpendicular_norm.png",
            "fig8_uvpdw_time_histories.png",
            "fig9_stick_diagrams.png",
            "fig10_virtual_gravity_semicircular.png",
            "fig12_virtual_flat_feet.png",
        ]
    )
    assert all(_is_png(p) for p in tmp_path.glob("*.png"))
    assert len(out.strip().splitlines()) == 7
    assert sorted(drawn) == names

    # Fig. 3-5: CTR, flat feet, phi = 0.02, mu = 2.5 and 8, one step from a heel strike
    ctr = [_limit_cycle(Feet.FLAT, "ctr", 0.02, mu) for mu in (2.5, 8.0)]
    p = ctr[0].model.params
    bound = p.total_mass * p.gravity * math.tan(0.02)  # Eq. (19)
    fig3, fig4 = drawn["fig3_virtual_gravity_ctr.png"].axes, drawn["fig4_projections.png"].axes
    (fig5,) = drawn["fig5_perpendicular_norm.png"].axes
    assert len(fig3) == len(fig4) == 2
    perp_lines = fig5.get_lines()
    assert len(perp_lines) == 2
    for tr, ax3, ax4, perp in zip(ctr, fig3, fig4, perp_lines, strict=True):
        n = int(tr.strikes()[0])  # the window: from the run's start to its first heel strike
        r = tr.r
        assert np.all(r.pf_g[:n] > 1.0)  # a quantity worth comparing (3.7-3.9 N for mu = 2.5)
        t, pf1 = _line(ax4, "$^pf_1$ (ankle)")
        _close(t, tr.t[:n] - tr.t[0])
        _close(pf1, r.pf_1[:n])
        _close(_line(ax4, "$^pf_2$ (hip)")[1], r.pf_2[:n])
        _close(_line(ax4, "$^pf_g$")[1], r.pf_g[:n])
        _close(_line(ax4, "$Mg\\tan\\phi$ (Eq. 19)")[1], np.array([bound, bound]))
        _close(np.asarray(perp.get_xdata(), dtype=np.float64), tr.t[:n] - tr.t[0])
        want = np.where(r.singular, np.nan, r.pf_g_perp_norm)[:n]
        _close(np.asarray(perp.get_ydata(), dtype=np.float64), want)
        assert np.isfinite(want).sum() > n // 2
        x, z = _line(ax3, "CoM orbit $r_g$")
        _close(x, r.com_x[:n])
        _close(z, r.com_z[:n])
        assert _check_arrows(ax3, r.com_x[:n], r.com_z[:n], r.f_g_x[:n], r.f_g_z[:n]) >= 20

    # Fig. 10: semicircular feet, f_g along the contact point -> CoM (Eq. 28)
    semi = _limit_cycle(Feet.SEMICIRCULAR, "uvpdw", 0.01)
    n = int(semi.strikes()[0])
    r = semi.r
    (ax10,) = drawn["fig10_virtual_gravity_semicircular.png"].axes
    x, z = _line(ax10, "CoM orbit $r_g$")
    _close(x, r.com_x[:n])
    _close(z, r.com_z[:n])
    contact = semi.model.params.radius * semi.theta1[:n]  # R theta1 (Sec. IV-C)
    _close(_line(ax10, "contact point $R\\theta_1$")[0], contact)
    assert _check_arrows(ax10, r.com_x[:n], r.com_z[:n], r.f_g_x[:n], r.f_g_z[:n]) >= 20
    ok = ~r.singular[:n]  # Eq. (28): f_g = u_H / Delta_g ([R theta1, 0] - r_g), along contact -> CoM
    k = semi.u2[:n][ok] / r.delta_g[:n][ok]
    _parallel(r.f_g_x[:n][ok], r.f_g_z[:n][ok], k * (contact[ok] - r.com_x[:n][ok]), -k * r.com_z[:n][ok])

    # Fig. 12: virtual flat feet, UVPDW, three steps
    vf = _limit_cycle(Feet.VIRTUAL_FLAT, "uvpdw", 0.01, steps=3)
    n = int(vf.strikes()[2])
    r = vf.r
    ax = drawn["fig12_virtual_flat_feet.png"].axes
    p = vf.model.params
    _check_window(ax[0], "$\\theta_1$ (stance)", vf, 0, n, vf.theta1)
    _check_window(ax[0], "$\\theta_2$ (swing)", vf, 0, n, vf.theta1 - vf.theta_h)
    _check_window(ax[1], "$\\dot\\theta_1$", vf, 0, n, vf.dtheta1)
    _check_window(ax[3], "$u_H$ (Eq. 23)", vf, 0, n, vf.u2)
    rolling = -p.total_mass * p.radius * p.gravity * math.cos(p.slope) * np.sin(vf.theta1)  # Eq. (30)
    _check_window(ax[4], "$-MRg\\sin\\theta_1$ (Eq. 30)", vf, 0, n, rolling)
    assert np.all(r.normal_force[:n] > 0.0)  # the foot stays on the ground: x_p = -u1 / N throughout
    _check_window(ax[5], "virtual ZMP $-u_1/N$", vf, 0, n, -rolling / r.normal_force)
    assert np.ptp(vf.u2[:n]) > 1.0 and np.ptp(rolling[:n]) > 1.0


def test_figures_from_a_bag(tmp_path: Path, drawn: dict[str, Figure]) -> None:
    model = WalkerModel(WalkerParameters(feet=Feet.VIRTUAL_FLAT, radius=0.5))
    law = make_law("uvpdw", model, phi=0.01)
    lc = find_limit_cycle(model, law.torque_flagged)
    assert lc.fixed_point is not None
    run = simulate_samples(model, law.torque_flagged, lc.fixed_point, 3.6)
    bag = write_run_bag(run, tmp_path / "bag")
    code, _out, err = _main(str(bag), "--out", str(tmp_path / "figs"))
    assert code == 0, err
    pngs = sorted((tmp_path / "figs").glob("*.png"))
    assert len(pngs) == 5 and all(_is_png(p) for p in pngs)
    assert sorted(drawn) == [p.name for p in pngs]

    rec = _bag_joint_states(bag, model)
    assert len(rec.t) == len(run.samples)
    _close(rec.u2, run.samples.u2)  # the bag holds the run (so the figures' values are not zeros)
    k = [int(i) for i in rec.strikes()]
    assert len(k) == 4  # a bag's windows start at its first heel strike
    r = rec.r

    # one step: the projections of the bag's samples
    (proj,) = drawn["bag_projections.png"].axes
    t, pf1 = _line(proj, "$^pf_1$ (ankle)")
    _close(t, rec.t[k[0] : k[1]] - rec.t[k[0]])
    _close(pf1, r.pf_1[k[0] : k[1]])
    _close(_line(proj, "$^pf_2$ (hip)")[1], r.pf_2[k[0] : k[1]])
    _close(_line(proj, "$^pf_g$")[1], r.pf_g[k[0] : k[1]])
    assert np.ptp(r.pf_1[k[0] : k[1]]) > 1.0

    # three steps: the bag's angles, torques and the virtual ankle torque / ZMP of its theta1
    ax = drawn["bag_time_histories.png"].axes
    a, b = k[0], k[3]
    p = model.params
    _check_window(ax[0], "$\\theta_1$ (stance)", rec, a, b, rec.theta1)
    _check_window(ax[0], "$\\theta_2$ (swing)", rec, a, b, rec.theta1 - rec.theta_h)
    _check_window(ax[1], "$\\dot\\theta_2$", rec, a, b, rec.dtheta1 - rec.dtheta_h)
    _check_window(ax[3], "$u_H$ (Eq. 23)", rec, a, b, rec.u2)
    rolling = -p.total_mass * p.radius * p.gravity * math.cos(p.slope) * np.sin(rec.theta1)  # Eq. (30)
    _check_window(ax[4], "$-MRg\\sin\\theta_1$ (Eq. 30)", rec, a, b, rolling)
    assert np.all(r.normal_force[a:b] > 0.0)
    _check_window(ax[5], "virtual ZMP $-u_1/N$", rec, a, b, -rolling / r.normal_force)


def test_window_covers_whole_steps() -> None:
    run = figures.gait_run(Feet.FLAT, "ctr", 0.02, 8.0, steps=2)
    w = figures.analyse(run, 2)
    s = run.samples
    assert w.start == 0  # offline runs start just after a heel strike
    assert s.theta1[w.stop - 1] > 0.0 > s.theta1[w.stop]  # ends at the second heel strike
    assert int(np.sum(np.diff(s.theta1[w.start : w.stop]) < 0.0)) == 1  # one heel strike inside


def test_bad_only_and_bad_bag(tmp_path: Path) -> None:
    code, _, err = _main("--out", str(tmp_path), "--only", "fig99")
    assert code == 2 and "fig99" in err and err.count("\n") == 1
    code, _, err = _main(str(tmp_path / "nope"), "--out", str(tmp_path))
    assert code == 1 and "no such bag" in err
