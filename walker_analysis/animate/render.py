"""Draws the frames of a :class:`~walker_analysis.animate.track.Track` on one matplotlib Agg canvas.

The figure and its artists are made once; a frame only moves them (``set_data``), draws the
canvas once and hands out its RGBA buffer, which the writer encodes as it is (no PNG round trip,
no second draw as matplotlib's stock animation writers do).

Geometry (ground frame, then rotated by the slope so that downhill is down and to the right):
a leg is the line from the hip to its foot; a semicircular foot is an arc of radius R whose
centre lies l - R down the leg from the hip, so the stance foot's centre is R above the contact
point X = R theta1 (Sec. IV-C, ``WalkerModel.hip_position``); a flat foot is a sole across the
leg's end, lying on the ground while it stands; virtual-flat feet show the virtual sole of radius R
dashed (Sec. V-B). The stance leg is drawn thicker; the legs keep their colours across steps.
The ground is the track's profile: level, with a riser at each ground step (:class:`GroundEdge`),
the walker standing on the level of its stance foot (the track's z_offset).
"""

from __future__ import annotations

import math
import textwrap
from typing import Any

import numpy as np

from walker_analysis.animate.track import GroundEdge, Track
from walker_sim.parameters import Feet

LEG_COLORS = ("#1f4e9c", "#e07b00")  # the two physical legs
SWAP_COLOR = "#c0152f"
PUSH_COLOR = "#7b1fa2"
BANNER_S = 2.0  # sim seconds a swap banner stays up
BANNER_CHARS = 40  # characters per banner line: at 640 px the lines end left of the speed plot
STEP_BANNER_S = 1.0  # sim seconds a ground-step banner stays up
GROUND_FILL = "0.88"
PUSH_SHOW_S = 0.6  # sim seconds a push arrow stays up (at least)
TRAIL_S = 4.0  # sim seconds of CoM path shown
SOLE_HALF_ANGLE = 0.5  # rad each side of the leg axis drawn of a round sole
FLAT_SOLE = (-0.04, 0.10)  # m: heel and toe of a flat sole from the ankle, along the ground
GROUND_MARGIN = 0.12  # m of picture below the ground under the CoM
ARROW_LENGTH = 0.18  # m: the track's median |f_g| is drawn this long
ARROW_CAP = 0.45  # m: longer arrows are cut (f_g grows without bound near theta1 = theta2)


def even_size(width: int) -> tuple[int, int]:
    """(width, height) in pixels, both multiples of 16 (H.264 macroblocks), aspect about 2:1."""
    w = max(16, int(width) // 16 * 16)
    return w, max(16, round(w / 2.0 / 16.0) * 16)


class Renderer:
    """``render(t)`` -> the RGBA pixels (height x width x 4, uint8) of the frame at sim time t."""

    def __init__(self, track: Track, width: int = 800, dpi: float = 100.0) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.track = track
        self.model = track.model
        self.width, self.height = even_size(width)
        self.fig = Figure(figsize=(self.width / dpi, self.height / dpi), dpi=dpi, facecolor="white")
        self.canvas: Any = FigureCanvasAgg(self.fig)  # matplotlib's canvas API is untyped
        p = track.params
        self.l, self.R, self.radius = self.model.l, self.model.R, p.radius
        self.cos_g, self.sin_g = math.cos(p.slope), math.sin(p.slope)
        fg = np.hypot(track.f_g_x, track.f_g_z)
        fg = fg[np.isfinite(fg)]
        self.force_scale = ARROW_LENGTH / float(np.median(fg)) if len(fg) and np.median(fg) > 0 else 0.0
        self._make_artists()

    # -- coordinates ---------------------------------------------------------------------------
    def to_view(self, x: Any, z: Any) -> tuple[Any, Any]:
        """Ground frame -> picture: rotated by the slope (positive downhill goes down to the right)."""
        return x * self.cos_g + z * self.sin_g, -x * self.sin_g + z * self.cos_g

    def _vec(self, fx: float, fz: float) -> tuple[float, float]:
        return fx * self.cos_g + fz * self.sin_g, -fx * self.sin_g + fz * self.cos_g

    # -- the figure ------------------------------------------------------------------------------
    def _make_artists(self) -> None:
        t = self.track
        fig = self.fig
        ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
        self.ax = ax
        ax.set_axis_off()
        self.view_h = self.l + GROUND_MARGIN + 0.7
        self.view_w = self.view_h * (self.width / self.height)
        self.ground_fill = ax.fill([0.0], [0.0], color=GROUND_FILL, lw=0)[0]
        self.ground = ax.plot([], [], color="0.25", lw=1.5)[0]
        self.hatch = ax.plot([], [], color="0.55", lw=0.8)[0]
        self.swap_marks = ax.plot([], [], color=SWAP_COLOR, lw=1.0, ls="--", alpha=0.8)[0]
        self.trail = ax.plot([], [], color="#2e7d32", lw=1.2, alpha=0.8, label="CoM path")[0]
        self.legs = [ax.plot([], [], color=c, lw=2.0, solid_capstyle="round")[0] for c in LEG_COLORS]
        self.soles = [ax.plot([], [], color=c, lw=2.4)[0] for c in LEG_COLORS]
        self.virtual_soles = [ax.plot([], [], color=c, lw=0.9, ls=":")[0] for c in LEG_COLORS]
        self.hip = ax.plot([], [], "o", color="k", ms=7)[0]
        self.com = ax.plot([], [], "o", color="#2e7d32", ms=5, mec="white")[0]
        arrow = {"arrowstyle": "-|>", "color": "#d32f2f", "lw": 1.6, "mutation_scale": 12}
        self.fg_arrow = ax.annotate("", xy=(0, 0), xytext=(0, 0), arrowprops=arrow, annotation_clip=False)
        self.fg_label = ax.text(0, 0, "$f_g$", color="#d32f2f", fontsize=9)
        push = {"arrowstyle": "-|>", "color": PUSH_COLOR, "lw": 2.4, "mutation_scale": 16}
        self.push_arrow = ax.annotate("", xy=(0, 0), xytext=(0, 0), arrowprops=push, annotation_clip=False)
        self.push_label = ax.text(0, 0, "push", color=PUSH_COLOR, fontsize=10, weight="bold")
        fig.text(0.01, 0.955, t.title, fontsize=9, va="center", color="0.3")
        self.info = fig.text(0.01, 0.89, "", fontsize=11, va="top", family="monospace")
        self.ctrl = fig.text(0.01, 0.82, "", fontsize=10, va="top", family="monospace")
        self.banner = fig.text(0.01, 0.75, "", fontsize=11, va="top", color=SWAP_COLOR, weight="bold")
        # speed of each step over the whole run, with a cursor: a speed-up is a rising line
        ins = fig.add_axes((0.70, 0.58, 0.28, 0.27))
        ins.tick_params(labelsize=7, length=2, pad=1)
        ins.set_title("step speed [m/s]", fontsize=8, pad=2)
        ins.grid(alpha=0.3)
        ok = np.isfinite(t.step_speeds)
        static = ins.plot(t.strike_times[ok], t.step_speeds[ok], ".-", color="0.35", ms=3, lw=0.8)
        for s in t.swaps:
            static.append(ins.axvline(s.time, color=SWAP_COLOR, ls="--", lw=0.8))
        ins.set_xlim(t.start, max(t.end, t.start + 1e-3))
        if ok.any():
            lo, hi = float(np.min(t.step_speeds[ok])), float(np.max(t.step_speeds[ok]))
            pad = max(0.05 * (hi - lo), 0.01)
            ins.set_ylim(lo - pad, hi + pad)
        self.inset = ins
        self._freeze_inset(static)
        self.cursor = ins.axvline(t.start, color="k", lw=0.8)
        self.speed_dot = ins.plot([], [], "o", color="k", ms=4)[0]

    def _freeze_inset(self, static: list[Any]) -> None:
        """Draw the speed plot once and paste its pixels into every frame (a figure image):
        its ticks and labels are most of a frame's text layout. The axes stay, with the same
        limits, as a transparent overlay for the cursor and the dot."""
        ins, ax = self.inset, self.ax
        ax.set_visible(False)
        self.canvas.draw()
        tight = ins.get_tightbbox(self.canvas.get_renderer())
        if tight is None:  # nothing drawn (cannot happen with ticks on): keep drawing it per frame
            ax.set_visible(True)
            return
        box = tight.padded(2)
        pixels = np.asarray(self.canvas.buffer_rgba())
        h, w = pixels.shape[:2]
        x0, x1 = max(0, math.floor(box.x0)), min(w, math.ceil(box.x1))
        y0, y1 = max(0, math.floor(box.y0)), min(h, math.ceil(box.y1))
        self.fig.figimage(pixels[h - y1 : h - y0, x0:x1].copy(), xo=x0, yo=y0, origin="upper", zorder=1)
        ax.set_visible(True)
        ax.patch.set_visible(False)  # the figure's white shows through; the pasted plot stays visible
        for artist in static:
            artist.set_visible(False)
        ins.set_title("")
        ins.set_axis_off()
        ins.set_zorder(2)

    # -- one frame -------------------------------------------------------------------------------
    def _leg_points(
        self, hip: tuple[float, float], theta: float, stance: bool, x_off: float
    ) -> dict[str, Any]:
        """Leg line, sole curve (and virtual sole) of a leg at angle theta, ground frame, world x."""
        hx, hz = hip
        s, c = math.sin(theta), math.cos(theta)
        out: dict[str, Any] = {}
        if self.R > 0.0:
            cx, cz = hx - (self.l - self.R) * s, hz - (self.l - self.R) * c  # the sole's centre
            a = np.linspace(-SOLE_HALF_ANGLE, SOLE_HALF_ANGLE, 17) - theta - math.pi / 2
            out["leg"] = ([hx, hx - self.l * s], [hz, hz - self.l * c])
            out["sole"] = (cx + self.R * np.cos(a), cz + self.R * np.sin(a))
        else:
            ax_, az = hx - self.l * s, hz - self.l * c  # the ankle, on the sole
            out["leg"] = ([hx, ax_], [hz, az])
            if stance:  # flat on the ground
                out["sole"] = ([ax_ + FLAT_SOLE[0], ax_ + FLAT_SOLE[1]], [az, az])
            else:  # across the leg's end
                out["sole"] = (
                    [ax_ + FLAT_SOLE[0] * c, ax_ + FLAT_SOLE[1] * c],
                    [az - FLAT_SOLE[0] * s, az - FLAT_SOLE[1] * s],
                )
            if self.track.params.feet is Feet.VIRTUAL_FLAT and self.radius > 0.0:
                r = self.radius
                cx, cz = hx - (self.l - r) * s, hz - (self.l - r) * c
                a = np.linspace(-SOLE_HALF_ANGLE, SOLE_HALF_ANGLE, 17) - theta - math.pi / 2
                out["virtual"] = (cx + r * np.cos(a), cz + r * np.sin(a))
        return out

    def _set(self, artist: Any, xz: tuple[Any, Any]) -> None:
        artist.set_data(*self.to_view(np.asarray(xz[0], dtype=float), np.asarray(xz[1], dtype=float)))

    def draw(self, time: float) -> None:
        """Move the artists to sim time ``time`` and draw the canvas."""
        t = self.track
        k = t.index_at(time)
        t1, t2, x_off = float(t.theta1[k]), float(t.theta2[k]), float(t.x_offset[k])
        z_off = float(t.z_offset[k]) if t.z_offset is not None else 0.0
        hx, hz = self.model.hip_position(t1)
        hip = (hx + x_off, hz + z_off)
        steps = t.steps_at(time)
        stance_leg = steps % 2  # leg 0 stands first; the legs swap roles at every heel strike
        for leg, theta, stance in ((stance_leg, t1, True), (1 - stance_leg, t2, False)):
            pts = self._leg_points(hip, theta, stance, x_off)
            self._set(self.legs[leg], pts["leg"])
            self._set(self.soles[leg], pts["sole"])
            self.legs[leg].set_linewidth(3.2 if stance else 2.0)
            self.legs[leg].set_zorder(3 if stance else 2)
            if "virtual" in pts:
                self._set(self.virtual_soles[leg], pts["virtual"])
        self._set(self.hip, ([hip[0]], [hip[1]]))
        cx, cz = float(t.com_x[k]), float(t.com_z[k])
        self._set(self.com, ([cx], [cz]))
        k0 = t.index_at(time - TRAIL_S)
        self._set(self.trail, (t.com_x[k0 : k + 1], t.com_z[k0 : k + 1]))
        # f_g at the CoM (Eq. 4), cut to ARROW_CAP
        fx, fz = float(t.f_g_x[k]), float(t.f_g_z[k])
        vcx, vcz = self.to_view(cx, cz)
        if self.force_scale > 0.0 and math.isfinite(fx) and math.isfinite(fz):
            dx, dz = self._vec(fx * self.force_scale, fz * self.force_scale)
            n = math.hypot(dx, dz)
            if n > ARROW_CAP:
                dx, dz = dx * ARROW_CAP / n, dz * ARROW_CAP / n
            self.fg_arrow.xy, self.fg_arrow.xyann = (vcx + dx, vcz + dz), (vcx, vcz)
            self.fg_arrow.set_visible(n > 1e-4)
            self.fg_label.set_position((vcx + dx + 0.02, vcz + dz))
            self.fg_label.set_visible(n > 1e-4)
        else:
            self.fg_arrow.set_visible(False)
            self.fg_label.set_visible(False)
        # the camera follows the CoM along the ground, at the level of the stance foot
        center, ground_z = self.to_view(cx, z_off)
        self.ax.set_xlim(center - self.view_w / 2, center + self.view_w / 2)
        self.ax.set_ylim(ground_z - GROUND_MARGIN, ground_z - GROUND_MARGIN + self.view_h)
        edges = t.ground_at(time)
        gx, gz = ground_profile(edges, cx - self.view_w, cx + self.view_w, z_off)
        self._set(self.ground, (gx, gz))
        bottom = float(np.min(gz)) - self.view_h
        self.ground_fill.set_xy(
            np.column_stack(self.to_view(np.r_[gx, gx[-1], gx[0]], np.r_[gz, bottom, bottom]))
        )
        marks = np.arange(math.floor((cx - self.view_w) / 0.2), math.ceil((cx + self.view_w) / 0.2)) * 0.2
        mz = level_at(edges, marks, z_off)
        hx_ = np.stack([marks, marks - 0.05, np.full_like(marks, np.nan)], axis=1).ravel()
        hz_ = np.stack([mz, mz - 0.06, np.full_like(marks, np.nan)], axis=1).ravel()
        self._set(self.hatch, (hx_, hz_))
        past = [s for s in t.swaps if s.time <= time]
        at = [t.index_at(s.time) for s in past]
        sx = [float(t.com_x[i]) for i in at]
        sz = [float(t.z_offset[i]) if t.z_offset is not None else 0.0 for i in at]
        self._set(
            self.swap_marks,
            (
                np.repeat(sx, 3).astype(float),
                (np.repeat(sz, 3) + np.tile([0.0, self.l + 0.15, np.nan], len(sx))).astype(float),
            ),
        )
        # pushes: an arrow at the hip while it acts (at least PUSH_SHOW_S)
        push = next((p for p in t.pushes if p.time <= time <= p.time + max(p.duration, PUSH_SHOW_S)), None)
        self.push_arrow.set_visible(push is not None)
        self.push_label.set_visible(push is not None)
        if push is not None:
            fx_, fz_ = push.force
            n = math.hypot(fx_, fz_)
            ux, uz = (fx_ / n, fz_ / n) if n > 0 else (1.0, 0.0)
            vhx, vhz = self.to_view(hip[0], hip[1])
            dx, dz = self._vec(ux * 0.3, uz * 0.3)
            self.push_arrow.xy, self.push_arrow.xyann = (vhx, vhz), (vhx - dx, vhz - dz)
            self.push_label.set_position((vhx - dx, vhz - dz + 0.03))
        # text
        v = t.speed_at(time)
        speed = f"{v:6.3f} m/s" if math.isfinite(v) else "   -   m/s"
        self.info.set_text(f"t = {time:7.2f} s   step {steps:3d}   v = {speed}")
        ctrl = t.controller_at(time)
        self.ctrl.set_text(f"controller: {ctrl}" if ctrl else "")
        recent = [s for s in past if time - s.time <= BANNER_S]
        fell = t.fall_at(time)
        if fell is not None:
            self.banner.set_text(banner_text("fell:", fell))
        elif recent:
            s = recent[-1]
            self.banner.set_text(banner_text("controller swap:", f"{s.before} \u2192 {s.after}"))
        elif push is not None:
            self.banner.set_text(push.label)
        else:
            stepped = [g for g in t.ground if g.time <= time <= g.time + STEP_BANNER_S]
            h = stepped[-1].height if stepped else 0.0
            self.banner.set_text(f"step {'down' if h > 0 else 'up'} {abs(h) * 100:.1f} cm" if stepped else "")
        self.banner.set_color(
            "k" if fell else SWAP_COLOR if recent else PUSH_COLOR if push is not None else "0.2"
        )
        self.cursor.set_xdata([time, time])
        self._set_speed_dot(time, v)
        self.canvas.draw()

    def _set_speed_dot(self, time: float, v: float) -> None:
        self.speed_dot.set_data([time] if math.isfinite(v) else [], [v] if math.isfinite(v) else [])

    def render(self, time: float) -> memoryview:
        """The frame at sim time ``time``: a (height, width, 4) uint8 RGBA buffer, valid until the next."""
        self.draw(time)
        return memoryview(self.canvas.buffer_rgba())

    def close(self) -> None:
        self.fig.clear()


def banner_text(head: str, detail: str) -> str:
    """``head`` over at most two lines of ``detail`` of BANNER_CHARS each (cut with an ellipsis)."""
    lines = textwrap.wrap(detail, BANNER_CHARS, break_on_hyphens=False) or [""]
    if len(lines) > 2:
        lines = [lines[0], lines[1][: BANNER_CHARS - 1] + "\u2026"]
    return "\n".join([head, *lines])


def level_at(edges: list[GroundEdge], x: Any, level: float) -> Any:
    """The ground's z at world x (array) for the edges in x order; ``level`` without edges."""
    x = np.asarray(x, dtype=np.float64)
    if not edges:
        return np.full(x.shape, level)
    xs = np.array([g.x for g in edges])
    levels = np.array([edges[0].z_before, *(g.z_after for g in edges)])
    return levels[np.searchsorted(xs, x, side="right")]


def ground_profile(edges: list[GroundEdge], x0: float, x1: float, level: float) -> tuple[Any, Any]:
    """The ground line from x0 to x1: level stretches joined by vertical risers at the edges."""
    xs: list[float] = [x0]
    zs: list[float] = [float(level_at(edges, [x0], level)[0])]
    for g in edges:
        if x0 < g.x < x1:
            xs += [g.x, g.x]
            zs += [g.z_before, g.z_after]
    xs.append(x1)
    zs.append(float(level_at(edges, [x1], level)[0]))
    return np.asarray(xs), np.asarray(zs)
