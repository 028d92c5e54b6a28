"""basin.png: the basin map drawn with Pillow, not matplotlib.

A basin is a raster (one outcome per grid cell), so it is drawn as one: the cells' colours are an
(ny, nx) array scaled up with nearest-neighbour sampling, then the axes, ticks, colour bar, legend
and the fixed point are drawn on it. Why not matplotlib: its import alone is 0.45-0.5 s of CPU and
the figure 0.25-0.3 s more, as much as the compiled kernel spends on a third of a 200 x 200 map;
Pillow (already a requirement, for the GIFs) imports in 0.04 s and draws this in about 0.05 s.

The colours are those of the matplotlib version: converged cells by heel strikes to converge
(viridis reversed: few strikes yellow, many purple), fell grey (0.75), undecided #f5d76e, the
fixed point a red star with a black edge; cells whose integration failed (outcome "error") are
black, and the legend names them only when there are some.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
from PIL import Image, ImageDraw, ImageFont

from walker_analysis.outputs import atomic_path

Font = ImageFont.FreeTypeFont | ImageFont.ImageFont

SIZE = (880, 715)  # px: the 8 x 6.5 in figure at 110 dpi of the matplotlib version
PLOT = (88, 40, 742, 650)  # the map's box: left, top, right, bottom [px]
BAR = (770, 40, 788, 650)  # the colour bar's box
FELL = (191, 191, 191)
UNDECIDED = (245, 215, 110)
ERROR = (0, 0, 0)
BACKGROUND = (255, 255, 255)
INK = (0, 0, 0)
STAR = (255, 0, 0)
# viridis at 17 evenly spaced points (matplotlib's table, rounded to 8 bits); interpolated between
VIRIDIS = np.array(
    [
        (68, 1, 84), (72, 24, 106), (71, 45, 123), (66, 64, 134), (59, 82, 139), (51, 99, 141),
        (44, 114, 142), (38, 130, 142), (33, 145, 140), (31, 160, 136), (40, 174, 128),
        (63, 188, 115), (94, 201, 98), (132, 212, 75), (173, 220, 48), (216, 226, 25), (253, 231, 37),
    ],
    dtype=np.float64,
)  # fmt: skip


@dataclass(frozen=True)
class AxisSpan:
    """One axis of the map: its label and the outer edges of its first and last cells."""

    label: str
    lo: float
    hi: float


def viridis_r(v: npt.NDArray[np.float64]) -> npt.NDArray[np.uint8]:
    """Colours of values in [0, 1] on reversed viridis (0 yellow, 1 purple), shape (..., 3)."""
    x = (1.0 - np.clip(v, 0.0, 1.0)) * (len(VIRIDIS) - 1)
    i = np.minimum(np.floor(x).astype(np.int64), len(VIRIDIS) - 2)
    f = (x - i)[..., None]
    rgb = VIRIDIS[i] * (1.0 - f) + VIRIDIS[i + 1] * f
    out: npt.NDArray[np.uint8] = np.rint(rgb).astype(np.uint8)
    return out


def nice_ticks(lo: float, hi: float, most: int = 8) -> list[float]:
    """Round tick values (steps of 1, 2 or 5 times a power of ten) inside [lo, hi], at most ``most``."""
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return [lo]
    raw = (hi - lo) / max(1, most - 1)
    power = 10.0 ** math.floor(math.log10(raw))
    step = next(m * power for m in (1.0, 2.0, 5.0, 10.0) if m * power >= raw)
    first = math.ceil(lo / step - 1e-9)
    ticks = []
    k = first
    while k * step <= hi + 1e-9 * step:
        ticks.append(round(k * step, 12) + 0.0)  # + 0.0: no "-0"
        k += 1
    return ticks


def tick_text(value: float, ticks: Sequence[float]) -> str:
    """A tick label with the fewest decimals that write every tick of the axis exactly."""
    step = abs(ticks[1] - ticks[0]) if len(ticks) > 1 else abs(value) or 1.0
    decimals = next(
        (d for d in range(13) if all(abs(float(f"{t:.{d}f}") - t) <= 1e-6 * step for t in ticks)), 12
    )
    return f"{value:.{decimals}f}"


def steps_span(steps: npt.NDArray[np.float64]) -> float:
    """The steps value at the colour scale's purple end: the most steps of any cell, 1 if none > 0."""
    top = float(np.nanmax(steps)) if np.isfinite(steps).any() else 1.0
    return top if top > 0 else 1.0


def cell_colours(kind: npt.NDArray[np.int64], steps: npt.NDArray[np.float64]) -> npt.NDArray[np.uint8]:
    """(ny, nx, 3) colours, row 0 the lowest y: kind 0 converged (by steps), 1 fell, 2 undecided,
    3 error (the integration failed)."""
    scaled = np.nan_to_num(steps, nan=0.0) / steps_span(steps)
    rgb = viridis_r(scaled)
    rgb[kind == 1] = FELL
    rgb[kind == 2] = UNDECIDED
    rgb[kind == 3] = ERROR
    return rgb


def draw(
    path: Path,
    kind: npt.NDArray[np.int64],
    steps: npt.NDArray[np.float64],
    x: AxisSpan,
    y: AxisSpan,
    fixed_point: tuple[float, float],
    title: str,
) -> None:
    """Write the map to ``path`` (PNG; written whole, then renamed)."""
    font = ImageFont.load_default(12)
    small = ImageFont.load_default(10)
    img = Image.new("RGB", SIZE, BACKGROUND)
    left, top, right, bottom = PLOT
    cells = Image.fromarray(cell_colours(kind, steps)[::-1].copy(), "RGB")  # row 0 at the bottom
    img.paste(cells.resize((right - left, bottom - top), Image.Resampling.NEAREST), (left, top))
    d = ImageDraw.Draw(img)

    def px(v: float) -> float:
        return left + (v - x.lo) / (x.hi - x.lo) * (right - left)

    def py(v: float) -> float:
        return bottom - (v - y.lo) / (y.hi - y.lo) * (bottom - top)

    d.rectangle((left - 1, top - 1, right, bottom), outline=INK)
    xt = nice_ticks(x.lo, x.hi)
    for v in xt:
        u = round(px(v))
        d.line((u, bottom, u, bottom + 5), fill=INK)
        d.text((u, bottom + 7), tick_text(v, xt), fill=INK, font=font, anchor="mt")
    yt = nice_ticks(y.lo, y.hi)
    for v in yt:
        w = round(py(v))
        d.line((left - 6, w, left - 1, w), fill=INK)
        d.text((left - 8, w), tick_text(v, yt), fill=INK, font=font, anchor="rm")
    d.text(((left + right) / 2, bottom + 28), x.label, fill=INK, font=font, anchor="mt")
    _vertical_text(img, y.label, font, (16, (top + bottom) // 2))
    _fit_title(d, title, font, small, (left + right) / 2)

    # the fixed point, where it lies inside the map
    fx, fy = px(fixed_point[0]), py(fixed_point[1])
    if left <= fx <= right and top <= fy <= bottom:
        d.polygon(_star(fx, fy, 10.0), fill=STAR, outline=INK)

    _colour_bar(img, d, steps, font)
    _legend(d, font, right, bool((kind == 3).any()))
    with atomic_path(path) as tmp:
        img.save(tmp, format="PNG")


def _star(cx: float, cy: float, r: float) -> list[tuple[float, float]]:
    points = []
    for k in range(10):
        a = math.pi / 2 + k * math.pi / 5
        rr = r if k % 2 == 0 else 0.4 * r
        points.append((cx + rr * math.cos(a), cy - rr * math.sin(a)))
    return points


def _vertical_text(img: Image.Image, text: str, font: Font, centre: tuple[int, int]) -> None:
    x0, y0, x1, y1 = ImageDraw.Draw(img).textbbox((0, 0), text, font=font)
    label = Image.new("RGB", (int(x1 - x0) + 4, int(y1 - y0) + 4), BACKGROUND)
    ImageDraw.Draw(label).text((2 - x0, 2 - y0), text, fill=INK, font=font)
    turned = label.rotate(90, expand=True)
    img.paste(turned, (centre[0] - turned.width // 2, centre[1] - turned.height // 2))


def _fit_title(d: ImageDraw.ImageDraw, title: str, font: Font, small: Font, centre: float) -> None:
    """The title on one line, in the smaller font if it is too wide, on two lines if still so."""
    text = f"basin of attraction ({title})"
    for f in (font, small):
        if d.textlength(text, font=f) <= SIZE[0] - 20:
            d.text((centre, 14), text, fill=INK, font=f, anchor="mm")
            return
    parts = text.split(", ")
    half = len(parts) // 2
    d.text((centre, 8), ", ".join(parts[:half]) + ",", fill=INK, font=small, anchor="mm")
    d.text((centre, 22), ", ".join(parts[half:]), fill=INK, font=small, anchor="mm")


def _colour_bar(img: Image.Image, d: ImageDraw.ImageDraw, steps: npt.NDArray[np.float64], font: Font) -> None:
    left, top, right, bottom = BAR
    span = steps_span(steps)
    ramp = viridis_r(np.linspace(1.0, 0.0, bottom - top)[:, None].repeat(right - left, axis=1))
    img.paste(Image.fromarray(ramp, "RGB"), (left, top))
    d.rectangle((left - 1, top - 1, right, bottom), outline=INK)
    ticks = [t for t in nice_ticks(0.0, span, 7) if t == int(t)] or [0.0]
    for t in ticks:
        w = round(bottom - t / span * (bottom - top))
        d.line((right, w, right + 5, w), fill=INK)
        d.text((right + 8, w), f"{t:.0f}", fill=INK, font=font, anchor="lm")
    _vertical_text(img, "heel strikes to converge", font, (right + 70, (top + bottom) // 2))


def _legend(d: ImageDraw.ImageDraw, font: Font, right: int, errors: bool = False) -> None:
    x0, y0 = right - 120, PLOT[1] + 8
    rows = ["fixed point", "fell", "undecided", *(["integration failed"] if errors else [])]
    if errors:
        x0 = right - 8 - max(112, round(d.textlength(rows[-1], font=font)) + 42)
    d.rectangle((x0, y0, right - 8, y0 + 26 + 18 * len(rows[1:])), fill=BACKGROUND, outline=(160, 160, 160))
    d.polygon(_star(x0 + 16, y0 + 13, 7.0), fill=STAR, outline=INK)
    for row, colour in enumerate((FELL, UNDECIDED, ERROR)[: len(rows) - 1], start=1):
        d.rectangle((x0 + 9, y0 + 9 + 18 * row, x0 + 23, y0 + 19 + 18 * row), fill=colour)
    for row, text in enumerate(rows):
        d.text((x0 + 32, y0 + 13 + 18 * row), text, fill=INK, font=font, anchor="lm")
