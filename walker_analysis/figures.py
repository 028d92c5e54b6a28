"""``walker figures [BAG] --out DIR``: PNG figures reproducing the paper's Fig. 3, 4, 5, 8, 9, 10, 12.

Without a bag the figures come from offline runs of the paper's gaits: the limit cycle of each
(:func:`walker_analysis.limit_cycle.find_limit_cycle`), then sampled like the simulator node
samples it, at 1 kHz (:func:`walker_analysis.offline.simulate_samples`: the law evaluated per
tick, zero-order hold). With a bag, the same plots are drawn from the bag's recorded joint
states. Either way the quantities are those of :mod:`walker_analysis.virtual_gravity` and
:mod:`walker_analysis.steps`, the node's functions.

Flagged (near-singular, |Delta_g| small) samples are left out of the f_g plots. Ctrl-C: one
line naming the figures written before it (each is whole), exit 130.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from walker_analysis import virtual_gravity as vg
from walker_analysis.offline import SampledRun, load_bag, simulate_samples
from walker_analysis.outputs import OutputError, out_dir, report, write_figure
from walker_analysis.run_bag import several_runs_note
from walker_analysis.steps import find_strikes, running_quantities
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters

Array = NDArray[np.float64]
FIGURE_RATE = 1000.0  # Hz: sampling of the offline runs
FIGURES = ("fig3", "fig4", "fig5", "fig8", "fig9", "fig10", "fig12")


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({"figure.dpi": 110, "axes.grid": True, "grid.alpha": 0.3, "font.size": 9})
    return plt


@dataclass
class Window:
    """Samples [start, stop) of a run, with the evaluated per-sample quantities."""

    run: SampledRun
    model: WalkerModel
    start: int
    stop: int
    r: vg.VirtualGravity  # of the whole run
    x_offset: Array
    energy: Array
    energy_restored: Array
    virtual_work: Array

    @property
    def sl(self) -> slice:
        return slice(self.start, self.stop)

    @property
    def t(self) -> Array:
        return self.run.samples.t[self.sl]

    def col(self, name: str) -> Array:
        out: Array = getattr(self.r, name)[self.sl]
        return out


def analyse(run: SampledRun, steps: int = 1, skip: int = 0) -> Window:
    """A window of ``steps`` whole steps after ``skip`` complete ones (all samples if no strike).

    Offline runs (``run.controller["starts_at_strike"]``) start just after a heel strike.
    """
    model = run.model
    s = run.samples
    strikes = find_strikes(model, s, run.strike_times)
    idx = [st.index for st in strikes]
    if run.controller.get("starts_at_strike"):
        idx = [0, *idx]
    if len(idx) >= skip + steps + 1:
        start, stop = idx[skip], idx[skip + steps]
    elif len(idx) >= 2:
        start, stop = idx[0], idx[-1]
    else:
        start, stop = 0, len(s)
    rq = running_quantities(model, s)
    return Window(
        run,
        model,
        start,
        stop,
        s.evaluate(model),
        rq.x_offset,
        rq.energy,
        rq.energy_restored,
        rq.virtual_ankle_work,
    )


def gait_run(
    feet: Feet,
    controller: str,
    phi: float,
    mu: float = 2.5,
    radius: float = 0.5,
    steps: int = 1,
    label: str = "",
) -> SampledRun:
    """The limit cycle of a paper's gait, sampled over ``steps`` steps (+ a margin) at 1 kHz."""
    from walker_analysis.limit_cycle import find_limit_cycle
    from walker_control.laws import make_law

    params = WalkerParameters(feet=feet, radius=0.0 if feet is Feet.FLAT else radius)
    model = WalkerModel(params)
    law = make_law(controller, model, phi=phi, mu=mu)
    cycle = find_limit_cycle(model, law.torque_flagged)
    if not cycle.converged or cycle.fixed_point is None or cycle.step is None:
        raise RuntimeError(f"{label or controller}: no limit cycle ({cycle.reason})")
    duration = cycle.step.period * (steps + 0.05)  # from just after a heel strike: `steps` whole steps
    run = simulate_samples(model, law.torque_flagged, cycle.fixed_point, duration, FIGURE_RATE, label)
    run.controller = {"controller": controller, "phi": phi, "mu": mu, "starts_at_strike": True}
    return run


def _finite(w: Window, *names: str) -> NDArray[np.bool_]:
    ok: NDArray[np.bool_] = ~np.asarray(w.r.singular[w.sl], dtype=bool)
    for n in names:
        ok = ok & np.isfinite(w.col(n))
    return ok


# --- the figures ------------------------------------------------------------------------------------
def fig_orbit_arrows(windows: Sequence[Window], title: str, path: Path, contact: bool = False) -> None:
    """Fig. 3 / Fig. 10: f_g arrows along the CoM orbit (stance frame), one panel per run.

    One force scale for all panels (the median |f_g| of the first run is drawn 6 cm long); arrows
    longer than 0.25 m are cut to 0.25 m and drawn lighter (f_g diverges near theta1 = theta2).
    """
    plt = _plt()
    fig, axes = plt.subplots(
        1, len(windows), figsize=(5.4 * len(windows), 4.6 if not contact else 6.0), squeeze=False
    )
    w0 = windows[0]
    med = float(np.nanmedian(np.hypot(w0.col("f_g_x"), w0.col("f_g_z"))[_finite(w0, "f_g_x")]))
    scale = 0.06 / max(med, 1e-9)  # m per N
    cap = 0.25
    for ax, w in zip(axes[0], windows, strict=True):
        x, z = w.col("com_x"), w.col("com_z")
        ax.plot(x, z, color="0.3", lw=1.2, label="CoM orbit $r_g$", zorder=3)
        ok = _finite(w, "f_g_x", "f_g_z")
        every = max(1, len(x) // 40)
        sel = np.zeros(len(x), dtype=bool)
        sel[::every] = True
        sel &= ok
        fx, fz = w.col("f_g_x")[sel] * scale, w.col("f_g_z")[sel] * scale
        length = np.hypot(fx, fz)
        cut = length > cap
        k = np.where(cut, cap / np.maximum(length, 1e-12), 1.0)
        for mask, alpha, lab in ((~cut, 1.0, "$f_g$ (Eq. 4)"), (cut, 0.35, f"$f_g$ cut to {cap:g} m")):
            if mask.any():
                ax.quiver(
                    x[sel][mask],
                    z[sel][mask],
                    (fx * k)[mask],
                    (fz * k)[mask],
                    angles="xy",
                    scale_units="xy",
                    scale=1.0,
                    color="C3",
                    alpha=alpha,
                    width=0.004,
                    label=lab,
                )
        sing = ~ok
        if sing.any():
            ax.plot(
                x[sing], z[sing], ".", color="C1", ms=3, label="flagged: near $\\theta_1=\\theta_2$", zorder=4
            )
        if contact:
            cx = w.col("contact_x")
            ax.plot(cx, np.zeros_like(cx), color="C2", lw=3, label="contact point $R\\theta_1$")
            for j in np.flatnonzero(sel)[:: max(1, int(sel.sum()) // 6)]:
                ax.plot([cx[j], x[j]], [0.0, z[j]], color="C2", lw=0.6, alpha=0.6)
        ref = 10.0 ** math.floor(math.log10(max(med, 1e-9)))
        x0, z0 = float(x.min()), float(z.max()) + 0.12
        ax.quiver(
            [x0], [z0], [ref * scale], [0.0], angles="xy", scale_units="xy", scale=1.0, color="k", width=0.004
        )
        ax.annotate(f"{ref:g} N", (x0, z0 + 0.01), fontsize=8)
        ax.set_title(w.run.label)
        ax.set_xlabel("$X_g$ [m] (stance frame)")
        ax.set_ylabel("$Z_g$ [m]")
        ax.set_aspect("equal")
        ax.set_xlim(float(x.min()) - 0.15, float(x.max()) + 0.15)
        ax.set_ylim(-0.05 if contact else float(z.min()) - 0.25, float(z.max()) + 0.25)
        ax.legend(fontsize=7, loc="lower left" if not contact else "center left")
    fig.suptitle(title)
    write_figure(fig, path)


def fig_projections(windows: Sequence[Window], bound: float | None, path: Path) -> None:
    """Fig. 4: the coefficients pf_1, pf_2, pf_g (Eq. 18) over a step."""
    plt = _plt()
    fig, axes = plt.subplots(1, len(windows), figsize=(5.2 * len(windows), 3.8), squeeze=False, sharey=True)
    for ax, w in zip(axes[0], windows, strict=True):
        t = w.t - w.t[0]
        ax.plot(t, w.col("pf_1"), label="$^pf_1$ (ankle)")
        ax.plot(t, w.col("pf_2"), label="$^pf_2$ (hip)")
        ax.plot(t, w.col("pf_g"), "k", lw=1.6, label="$^pf_g$")
        if bound is not None:
            ax.axhline(bound, color="C3", ls="--", lw=1, label="$Mg\\tan\\phi$ (Eq. 19)")
        ax.set_title(w.run.label)
        ax.set_xlabel("time since heel strike [s]")
        ax.legend(fontsize=7)
    axes[0][0].set_ylabel("projection coefficient [N]")
    fig.suptitle("Orthogonal projections of $f_1$, $f_2$, $f_g$ on $\\dot r_g$ (Eq. 16-18)")
    write_figure(fig, path)


def fig_perp(windows: Sequence[Window], path: Path) -> None:
    """Fig. 5: |pf_g-perp| (Eq. 20) over a step, runs overlaid."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.2, 3.8))
    for w in windows:
        t = w.t - w.t[0]
        v = np.where(_finite(w, "pf_g_perp_norm"), w.col("pf_g_perp_norm"), np.nan)
        ax.plot(t, v, label=f"{w.run.label} (mean {np.nanmean(v):.2f} N)")
    ax.set_xlabel("time since heel strike [s]")
    ax.set_ylabel("$|^pf_g^{\\perp}|$ [N]")
    ax.set_title(
        "Norm of the part of $f_g$ perpendicular to $\\dot r_g$ (Eq. 20)\n"
        "(gaps: flagged samples near $\\theta_1=\\theta_2$)"
    )
    ax.legend(fontsize=8)
    write_figure(fig, path)


def fig_time_histories(w: Window, title: str, path: Path, virtual: bool = False) -> None:
    """Fig. 8 / Fig. 12: angles, rates, hip torque, energy (and the virtual ankle torque, ZMP)."""
    plt = _plt()
    s = w.run.samples
    sl = w.sl
    t = w.t
    rows = 3 if virtual else 2
    fig, axes = plt.subplots(rows, 2, figsize=(10, 2.7 * rows), sharex=True)
    ax = axes.flat
    ax[0].plot(t, s.theta1[sl], label="$\\theta_1$ (stance)")
    ax[0].plot(t, s.theta2[sl], label="$\\theta_2$ (swing)")
    ax[0].set_ylabel("angle [rad]")
    ax[0].set_title("(a) leg angles")
    ax[1].plot(t, s.dtheta1[sl], label="$\\dot\\theta_1$")
    ax[1].plot(t, s.dtheta2[sl], label="$\\dot\\theta_2$")
    ax[1].set_ylabel("angular velocity [rad/s]")
    ax[1].set_title(
        "(b) angular velocities: $\\dot\\theta_1 > \\dot\\theta_2$"
        if not virtual
        else "(b) angular velocities"
    )
    ax[2].plot(t, w.energy[sl], color="k", label="$E$ (Eq. 2)")
    if virtual:
        ax[2].plot(
            t, w.energy_restored[sl], "--", color="C3", label="$E(0^+)+\\int\\dot\\theta_H u_H dt$ (Eq. 32)"
        )
    ax[2].set_ylabel("mechanical energy [J]")
    ax[2].set_title("(c) mechanical energy")
    ax[3].plot(t, w.col("u2"), color="C2", label="$u_H$ (Eq. 23)")
    ax[3].set_ylabel("hip torque [N m]")
    ax[3].set_title("(d) hip-joint torque")
    if virtual:
        ax[4].plot(t, w.col("rolling_torque"), color="C4", label="$-MRg\\sin\\theta_1$ (Eq. 30)")
        ax[4].axhline(0.0, color="k", lw=0.6)
        ax[4].set_ylabel("virtual ankle torque [N m]")
        ax[4].set_title("(e) virtual ankle-joint torque")
        ax[5].plot(t, w.col("zmp_x"), color="C5", label="virtual ZMP $-u_1/N$")
        ax[5].set_ylabel("ZMP, stance frame [m]")
        ax[5].set_title("(f) virtual ZMP on the virtual sole")
    for a in ax:
        a.legend(fontsize=7)
    for a in axes[-1]:
        a.set_xlabel("time [s]")
    fig.suptitle(title)
    write_figure(fig, path)


def _draw_stick(ax: Any, model: WalkerModel, t1: float, t2: float, x_off: float, alpha: float) -> None:
    """Legs from the hip; a semicircular foot is the arc of radius R about the point R above its sole."""
    (_sx, _sz), (hx, hz), (_wx, _wz) = model.point_masses(t1, t2)
    R, l = model.params.radius, model.l
    for theta, color in ((t1, "C0"), (t2, "C3")):
        if R > 0.0:
            cx, cz = hx - (l - R) * math.sin(theta) + x_off, hz - (l - R) * math.cos(theta)
            a = np.linspace(-0.45, 0.45, 15) - theta - math.pi / 2
            tip = (hx + x_off - l * math.sin(theta), hz - l * math.cos(theta))  # the sole's middle
            ax.plot([hx + x_off, tip[0]], [hz, tip[1]], color=color, lw=1.0, alpha=alpha)
            ax.plot(cx + R * np.cos(a), cz + R * np.sin(a), color=color, lw=1.4, alpha=alpha)
        else:
            ax.plot(
                [hx + x_off, hx + x_off - l * math.sin(theta)],
                [hz, hz - l * math.cos(theta)],
                color=color,
                lw=1.0,
                alpha=alpha,
            )
    ax.plot([hx + x_off], [hz], "o", color="k", ms=3, alpha=alpha)


def fig_sticks(windows: Sequence[Window], path: Path) -> None:
    """Fig. 9: stick diagrams (world frame), one row per run."""
    plt = _plt()
    fig, axes = plt.subplots(len(windows), 1, figsize=(10, 2.6 * len(windows)), squeeze=False)
    for ax, w in zip(axes[:, 0], windows, strict=True):
        s = w.run.samples
        ks = range(w.start, w.stop, max(1, (w.stop - w.start) // 9))
        for k in ks:
            _draw_stick(ax, w.model, float(s.theta1[k]), float(s.theta2[k]), float(w.x_offset[k]), 0.8)
        x = w.x_offset[w.sl] + w.col("com_x")
        ax.plot(x, w.col("com_z"), color="C2", lw=1, label="CoM")
        ax.axhline(0.0, color="0.4", lw=1)
        ax.set_aspect("equal")
        ax.set_ylabel("z [m]")
        ax.set_title(w.run.label + ": blue stance leg, red swing leg (semicircular soles, R = 0.5 m)")
        ax.legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("x [m] (world)")
    write_figure(fig, path)


# --- the two sources -------------------------------------------------------------------------------
def paper_figures(
    out: Path, only: Sequence[str] = FIGURES, echo: Callable[[str], None] = print
) -> list[Path]:
    """The paper's figures from offline runs."""
    written: list[Path] = []

    def done(p: Path) -> None:
        written.append(p)
        echo(str(p))

    flat_bound = vg.uniform_virtual_gravity(WalkerModel(WalkerParameters(feet=Feet.FLAT, radius=0.0)), 0.02)
    if {"fig3", "fig4", "fig5"} & set(only):
        ctr = [
            analyse(gait_run(Feet.FLAT, "ctr", 0.02, mu, label=f"CTR $\\mu$ = {mu:g}, $\\phi$ = 0.02"))
            for mu in (2.5, 8.0)
        ]
        if "fig3" in only:
            p = out / "fig3_virtual_gravity_ctr.png"
            fig_orbit_arrows(
                ctr, "Fig. 3: generalized virtual gravity along the CoM orbit, VPDW with CTR, flat feet", p
            )
            done(p)
        if "fig4" in only:
            p = out / "fig4_projections.png"
            fig_projections(ctr, flat_bound, p)
            done(p)
        if "fig5" in only:
            p = out / "fig5_perpendicular_norm.png"
            fig_perp(ctr, p)
            done(p)
    if "fig8" in only:
        w = analyse(
            gait_run(Feet.SEMICIRCULAR, "uvpdw", 0.01, steps=3, label="UVPDW R = 0.5 m, $\\phi$ = 0.01"), 3
        )
        p = out / "fig8_uvpdw_time_histories.png"
        fig_time_histories(w, "Fig. 8: UVPDW with semicircular feet, R = 0.5 m, $\\phi$ = 0.01 rad", p)
        done(p)
    if "fig9" in only:
        ws = [
            analyse(
                gait_run(Feet.SEMICIRCULAR, "uvpdw", phi, steps=2, label=f"UVPDW $\\phi$ = {phi:g} rad"), 2
            )
            for phi in (0.02, 0.03)
        ]
        p = out / "fig9_stick_diagrams.png"
        fig_sticks(ws, p)
        done(p)
    if "fig10" in only:
        w = analyse(gait_run(Feet.SEMICIRCULAR, "uvpdw", 0.01, label="UVPDW R = 0.5 m, $\\phi$ = 0.01"))
        p = out / "fig10_virtual_gravity_semicircular.png"
        fig_orbit_arrows(
            [w],
            "Fig. 10: $f_g$ of the semicircular feet model\n(Eq. 28: along contact point $\\to$ CoM)",
            p,
            contact=True,
        )
        done(p)
    if "fig12" in only:
        w = analyse(gait_run(Feet.VIRTUAL_FLAT, "uvpdw", 0.01, steps=3, label="virtual flat feet"), 3)
        p = out / "fig12_virtual_flat_feet.png"
        fig_time_histories(
            w,
            "Fig. 12: UVPDW of the virtual flat feet model (R = 0.5 m, $\\phi$ = 0.01 rad)",
            p,
            virtual=True,
        )
        done(p)
    return written


def bag_figures(
    run: SampledRun, out: Path, only: Sequence[str] = FIGURES, echo: Callable[[str], None] = print
) -> list[Path]:
    """The same kinds of figures drawn from a recorded run (its first complete steps)."""
    written: list[Path] = []
    if len(run.samples) < 3:
        raise ValueError(f"{run.label}: only {len(run.samples)} joint-state samples")
    feet = run.params.feet
    run.label = f"bag: {feet.value} feet"
    one = analyse(run, 1)
    several = analyse(run, 3)
    phi = run.controller.get("phi")
    bound = vg.uniform_virtual_gravity(one.model, phi) if isinstance(phi, float) else None

    def done(p: Path) -> None:
        written.append(p)
        echo(str(p))

    if "fig3" in only or ("fig10" in only and feet is Feet.SEMICIRCULAR):
        p = out / "bag_virtual_gravity_orbit.png"
        fig_orbit_arrows(
            [one], f"$f_g$ along the CoM orbit ({run.label})", p, contact=feet is Feet.SEMICIRCULAR
        )
        done(p)
    if "fig4" in only:
        p = out / "bag_projections.png"
        fig_projections([one], bound, p)
        done(p)
    if "fig5" in only:
        p = out / "bag_perpendicular_norm.png"
        fig_perp([one], p)
        done(p)
    if "fig8" in only or "fig12" in only:
        p = out / "bag_time_histories.png"
        fig_time_histories(several, f"Time histories ({run.label})", p, virtual=feet is Feet.VIRTUAL_FLAT)
        done(p)
    if "fig9" in only:
        p = out / "bag_stick_diagram.png"
        fig_sticks([analyse(run, 2)], p)
        done(p)
    return written


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("figures", help="PNG figures reproducing the paper's")
    _configure(p)


def _configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("bag", nargs="?", default=None, help="draw from this bag (default: offline runs)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--only", default=",".join(FIGURES), help=f"comma-separated subset of {','.join(FIGURES)}")
    p.add_argument("--namespace", default=None, help="the simulator's namespace when the bag has several")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from walker_analysis.distributed import interrupted
    from walker_analysis.model_args import UsageError

    only = [x.strip() for x in args.only.split(",") if x.strip()]
    unknown = [x for x in only if x not in FIGURES]
    if unknown or not only:
        raise UsageError(f"--only {args.only!r}: expected a comma-separated subset of {','.join(FIGURES)}")
    written: list[str] = []

    def echo(path: str) -> None:
        written.append(path)
        print(path)

    try:
        out = out_dir(args.out)
        if args.bag is None:
            paper_figures(out, only, echo)
            return 0
        return _bag_run(args, out, only, echo)
    except OutputError as exc:
        return report("figures", exc)
    except KeyboardInterrupt:  # the figures written before it are whole (written, then renamed)
        total = len(only) if args.bag is None else None  # a bag's figures are not one per --only
        return interrupted("figures", len(written), total, "figures", False, written)


def _bag_run(args: argparse.Namespace, out: Path, only: Sequence[str], echo: Callable[[str], None]) -> int:
    from walker_analysis.bag.errors import BagError

    try:
        run = load_bag(args.bag, args.namespace)
        if (note := several_runs_note(args.bag, run, "figures of")) is not None:
            print(f"walker figures: {note}", file=sys.stderr)
        bag_figures(run, out, only, echo)
    except (BagError, ValueError) as exc:
        print(f"walker figures: {exc}", file=sys.stderr)
        return 1
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    from walker_analysis.cli import run_subcommand

    return run_subcommand("figures", argv)


if __name__ == "__main__":
    sys.exit(main())
