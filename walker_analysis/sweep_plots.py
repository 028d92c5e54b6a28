"""``walker sweep``'s figures: the four panels along one parameter, the robustness panels
(``--metrics robustness``) and the heat maps over two parameters (``--param2``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from walker_analysis.outputs import write_figure

PARAM_LABEL = {
    "mu": "torque ratio mu = u1/u2 [-]",
    "phi": "virtual slope phi [rad]",
    "radius": "foot radius R [m]",
}


def plot(rows: Sequence[dict[str, Any]], param: str, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    panels = (
        ("speed", "walking speed v [m/s]"),
        ("period", "step period T [s]"),
        ("specific_resistance", "specific resistance p/(Mgv) [-]"),
        ("max_multiplier", "largest |Floquet multiplier| [-]"),
    )
    ok = [r for r in rows if r["converged"]]
    bad = [r for r in rows if not r["converged"]]
    for ax, (key, label) in zip(axes.flat, panels, strict=True):
        xs = [r["value"] for r in ok]
        ys = [r[key] for r in ok]
        ax.plot(xs, ys, "-", color="0.6", lw=1)
        st = [r for r in ok if r["stable"]]
        un = [r for r in ok if not r["stable"]]
        ax.plot([r["value"] for r in st], [r[key] for r in st], "o", color="C0", ms=4, label="stable cycle")
        if un:
            ax.plot(
                [r["value"] for r in un],
                [r[key] for r in un],
                "o",
                mfc="none",
                color="C3",
                ms=5,
                label="unstable cycle",
            )
        if bad:
            for r in bad:
                ax.axvline(r["value"], color="C1", alpha=0.3, lw=1)
        if key == "max_multiplier":
            ax.axhline(1.0, color="k", lw=0.8, ls="--")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel(PARAM_LABEL[param])
    handles, labels = axes[0, 0].get_legend_handles_labels()
    if bad:
        from matplotlib.lines import Line2D

        handles.append(Line2D([], [], color="C1", alpha=0.5))
        labels.append(f"no cycle ({len(bad)})")
    axes[0, 0].legend(handles, labels, fontsize=8)
    fig.suptitle(title)
    write_figure(fig, path, dpi=110)


def plot_robustness(rows: Sequence[dict[str, Any]], param: str, path: Path, title: str) -> None:
    """Max pushes, max steps and the gait sensitivity norm along the sweep (--metrics robustness)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in rows if r["converged"] and r.get("max_push_forward") is not None]
    xs = [r["value"] for r in ok]
    fig, axes = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    axes[0].plot(xs, [r["max_push_forward"] for r in ok], "o-", label="forward")
    axes[0].plot(xs, [r["max_push_backward"] for r in ok], "s-", label="backward")
    axes[0].set_ylabel("max hip push at midstance [N s]")
    axes[1].plot(xs, [r["max_step_down"] for r in ok], "o-", label="down")
    axes[1].plot(xs, [r["max_step_up"] for r in ok], "s-", label="up")
    axes[1].set_ylabel("max ground step [m]")
    axes[2].plot(xs, [r["gait_sensitivity_norm"] for r in ok], "o-", color="C2")
    axes[2].set_ylabel("gait sensitivity norm [1/m]")
    axes[2].set_xlabel(PARAM_LABEL[param])
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[1].legend(fontsize=8)
    fig.suptitle(title)
    write_figure(fig, path, dpi=110)


MAP_PANELS = (
    ("speed", "walking speed v [m/s]"),
    ("specific_resistance", "specific resistance p/(Mgv) [-]"),
    ("max_multiplier", "largest |Floquet multiplier| [-]"),
)


def plot_map(
    rows: Sequence[dict[str, Any]],
    param: str,
    values: Sequence[float],
    param2: str,
    values2: Sequence[float],
    path: Path,
    title: str,
    robust: bool,
) -> None:
    """Heat maps over (param, param2); cells without a cycle are blank."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    panels = [*MAP_PANELS, *((("max_push_forward", "max forward push [N s]"),) if robust else ())]
    fig, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 4.2), squeeze=False)

    def edges(v: Sequence[float]) -> Any:
        a = np.asarray(v, dtype=float)
        if a.size == 1:
            return np.array([a[0] - 0.5, a[0] + 0.5])
        mid = 0.5 * (a[1:] + a[:-1])
        return np.concatenate([[2 * a[0] - mid[0]], mid, [2 * a[-1] - mid[-1]]])

    for ax, (key, label) in zip(axes[0], panels, strict=True):
        grid = np.full((len(values2), len(values)), np.nan)
        for r in rows:
            v = r.get(key)
            if r["converged"] and isinstance(v, int | float) and math.isfinite(v):
                grid[r["index"] // len(values), r["index"] % len(values)] = v
        mesh = ax.pcolormesh(edges(values), edges(values2), grid, shading="flat", cmap="viridis")
        fig.colorbar(mesh, ax=ax, label=label)
        ax.set_xlabel(PARAM_LABEL[param])
        ax.set_ylabel(PARAM_LABEL[param2])
        ax.set_title(label.split(" [")[0])
    fig.suptitle(title)
    write_figure(fig, path, dpi=110)
