"""basin.png drawn with Pillow (walker_analysis.basin_png): each cell where it belongs, in its colour."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from walker_analysis import basin_png as bp


def test_nice_ticks_are_round_and_inside() -> None:
    assert bp.nice_ticks(-0.36, -0.18) == [-0.35, -0.3, -0.25, -0.2]
    assert bp.nice_ticks(0.0, 0.75) == [0.0, 0.2, 0.4, 0.6]
    assert bp.nice_ticks(0.0, 0.75, 10) == [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]
    assert bp.nice_ticks(0.0, 21.0, 7) == [0.0, 5.0, 10.0, 15.0, 20.0]
    assert bp.nice_ticks(1.0, 1.0) == [1.0]
    for lo, hi in ((-20.0, 20.0), (0.6, 1.8), (1e-4, 3e-4), (-1.2, -1.1)):
        ticks = bp.nice_ticks(lo, hi)
        assert 2 <= len(ticks) <= 8 and lo - 1e-12 <= ticks[0] and ticks[-1] <= hi + 1e-12
    assert [bp.tick_text(v, [0.0, 0.25]) for v in (0.0, 0.25)] == ["0.00", "0.25"]
    assert bp.tick_text(-0.3, [-0.35, -0.3]) == "-0.30" and bp.tick_text(10.0, [0.0, 5.0]) == "10"


def test_reversed_viridis_is_matplotlibs() -> None:
    import matplotlib

    cm = matplotlib.colormaps["viridis_r"]
    v = np.linspace(0.0, 1.0, 101)
    ours = bp.viridis_r(v).astype(int)
    theirs = np.rint(np.array([cm(float(x))[:3] for x in v]) * 255).astype(int)
    assert np.abs(ours - theirs).max() <= 4  # of 255: 17 anchors, linear between them


def test_each_cell_is_drawn_where_it_lies_in_its_colour(tmp_path: Path) -> None:
    ny, nx = 5, 7
    kind = np.zeros((ny, nx), dtype=np.int64)
    steps = np.full((ny, nx), np.nan)
    kind[0, 0] = 1  # lowest row, first column: fell
    kind[4, 6] = 2  # top right: undecided
    steps[2, 3] = 0.0  # the middle: converged at once (yellow end)
    steps[1, 5] = 8.0  # the most strikes (purple end)
    for iy, ix in ((0, 1), (3, 3)):
        steps[iy, ix] = 4.0
    # any other cell: converged, steps nan would be a bug; give them 2
    steps[(kind == 0) & np.isnan(steps)] = 2.0
    x = bp.AxisSpan("theta1(0+) [rad]", -0.35, -0.15)
    y = bp.AxisSpan("dtheta2(0+) [rad/s]", 0.0, 1.0)
    out = tmp_path / "basin.png"
    bp.draw(out, kind, steps, x, y, (-0.30, 0.5), "a title")
    img = np.asarray(Image.open(out).convert("RGB")).astype(int)
    assert img.shape == (bp.SIZE[1], bp.SIZE[0], 3)
    left, top, right, bottom = bp.PLOT

    def centre(ix: int, iy: int) -> tuple[int, int]:  # (row, column) of a cell's centre pixel
        col = left + (ix + 0.5) / nx * (right - left)
        row = bottom - (iy + 0.5) / ny * (bottom - top)
        return int(row), int(col)

    expect = bp.cell_colours(kind, steps)
    for iy in range(ny):
        for ix in range(nx):
            if (ix, iy) in ((6, 4), (5, 4)):  # under the legend box
                continue
            got = img[centre(ix, iy)]
            assert tuple(got) == tuple(expect[iy, ix]), (ix, iy)
    assert tuple(img[centre(0, 0)]) == bp.FELL
    assert tuple(img[centre(3, 2)]) == tuple(bp.viridis_r(np.array([0.0]))[0])  # 0 of 8: yellow
    assert tuple(img[centre(5, 1)]) == tuple(bp.viridis_r(np.array([1.0]))[0])  # 8 of 8: purple
    # the fixed point's star: red at its centre, at (-0.30, 0.5) in axis units
    fx = left + (-0.30 - x.lo) / (x.hi - x.lo) * (right - left)
    fy = bottom - 0.5 * (bottom - top)
    assert tuple(img[round(fy), round(fx)]) == bp.STAR
    assert not (tmp_path / "basin.png.tmp").exists()


def test_a_map_with_no_converged_cell_still_draws(tmp_path: Path) -> None:
    kind = np.ones((3, 3), dtype=np.int64)
    steps = np.full((3, 3), np.nan)
    out = tmp_path / "b.png"
    bp.draw(out, kind, steps, bp.AxisSpan("x", 0.0, 1.0), bp.AxisSpan("y", 0.0, 1.0), (5.0, 5.0), "t" * 400)
    img = np.asarray(Image.open(out).convert("RGB"))
    left, top, right, bottom = bp.PLOT
    assert tuple(img[(top + bottom) // 2, (left + right) // 2]) == bp.FELL
    inside = img[top:bottom, left : right - 130]  # left of the legend (its star)
    assert not (inside == bp.STAR).all(axis=2).any()
