"""PNG previews of terrains: a height colour map, hillshaded with cast shadows, and contours.

Figures are drawn on matplotlib's Agg canvas through the object API (``Figure``), so nothing here
touches pyplot's global state or needs a display.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from vamos_sim.outputs import atomic_path
from vamos_sim.terrain._terrain import Terrain

if TYPE_CHECKING:  # matplotlib takes ~1 s to import: only when a preview is drawn
    from matplotlib.axes import Axes
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

_CMAP = "terrain"
#: Elevation range below which a terrain is drawn as flat (no contours, a fixed colour range).
_FLAT = 1e-6


def _title(terrain: Terrain, label: str | None) -> str:
    seed = "-" if terrain.seed is None else str(terrain.seed)
    head = f"{label}: " if label else ""
    return f"{head}{terrain.kind} (seed {seed})"


#: The sun of the hillshade: from the north-east (+x, +y), 30 degrees up. Not the cartographic
#: north-west: stairs climbing +x (the paper's layout) then face away from the sun, so every
#: tread carries its riser's shadow (0.17 m for a 0.1 m rise) and a staircase reads as steps.
SUN_AZIMUTH_DEG = 45.0
SUN_ALTITUDE_DEG = 30.0
#: Vertical exaggeration of the shading (slopes shade as if twice as steep; shadows are true).
VERT_EXAG = 2.0
#: Colour kept in a cast shadow (a multiplier on the shaded colour).
SHADOW = 0.55


def cast_shadows(
    heights: NDArray[np.floating],
    cell_size: float,
    *,
    azdeg: float = SUN_AZIMUTH_DEG,
    altdeg: float = SUN_ALTITUDE_DEG,
) -> NDArray[np.bool_]:
    """(rows, cols) bool: cells whose centre the terrain hides from a sun at ``azdeg, altdeg``.

    heights: (rows, cols) metres, row index = y (north up), column index = x (east); azdeg:
    degrees clockwise from +y (north); altdeg: the sun's elevation in degrees. The ray from each
    cell centre towards the sun is sampled at whole-cell offsets (rounded to the nearest cell)
    out to where it clears the highest cell; the cell is shadowed when some sample is above the
    ray. E.g. a 1 m wall under a 45 degree sun from the west shades 1 m of ground east of it.
    """
    h = np.asarray(heights, dtype=np.float64)
    rows, cols = h.shape
    az = math.radians(azdeg)
    ux, uy = math.sin(az), math.cos(az)  # towards the sun: x (columns), y (rows)
    tan_alt = math.tan(math.radians(altdeg))
    relief = float(h.max() - h.min())
    shadow = np.zeros(h.shape, dtype=np.bool_)
    if relief <= _FLAT or tan_alt <= 0.0:
        return shadow
    n = min(math.ceil(relief / (tan_alt * cell_size)) + 1, rows + cols)
    seen: set[tuple[int, int]] = set()
    for k in range(1, n + 1):
        dr, dc = round(k * uy), round(k * ux)
        if (dr, dc) in seen or (dr, dc) == (0, 0):
            continue
        seen.add((dr, dc))
        if abs(dr) >= rows or abs(dc) >= cols:
            break
        drop = math.hypot(dr, dc) * cell_size * tan_alt  # the ray's rise over that distance
        src = h[max(dr, 0) : rows + min(dr, 0), max(dc, 0) : cols + min(dc, 0)]
        tgt = (slice(max(-dr, 0), rows + min(-dr, 0)), slice(max(-dc, 0), cols + min(-dc, 0)))
        shadow[tgt] |= src - drop > h[tgt] + 1e-9
    return shadow


def relief_rgb(
    terrain: Terrain,
    *,
    norm: Normalize | None = None,
    azdeg: float = SUN_AZIMUTH_DEG,
    altdeg: float = SUN_ALTITUDE_DEG,
) -> NDArray[np.float64]:
    """(rows, cols, 3) RGB in [0, 1]: the height colour map, hillshaded, with cast shadows.

    Row 0 is y = 0 (draw with ``origin="lower"``). The colour of a cell is the ``terrain``
    colour map of its height (``norm``: metres -> [0, 1]; default min..max), blended by "soft
    light" (``matplotlib.colors.LightSource.blend_soft_light``) with its hillshade: the cosine
    between the surface normal (slopes exaggerated ``VERT_EXAG`` times) and the sun direction,
    scaled so that level ground is neutral (its colour unchanged), ground facing the sun
    brighter and ground facing away darker; cells in a cast shadow (``cast_shadows``) are then
    darkened to ``SHADOW`` of their colour. So risers, ramps and box sides read as relief.
    """
    from matplotlib import colormaps
    from matplotlib.colors import LightSource

    h = terrain.heights.astype(np.float64)
    if norm is None:
        norm = _norm(h)
    ls = LightSource(azdeg=azdeg, altdeg=altdeg)
    sun = ls.direction  # (east, north, up) unit vector towards the sun
    dz_dy, dz_dx = np.gradient(h * VERT_EXAG, terrain.cell_size)  # rows = y (north), cols = x
    normal_len = np.sqrt(dz_dx**2 + dz_dy**2 + 1.0)
    cosine = (-dz_dx * sun[0] - dz_dy * sun[1] + sun[2]) / normal_len
    intensity = np.clip(0.5 * cosine / sun[2], 0.0, 1.0)  # level ground: 0.5 = neutral
    base = colormaps[_CMAP](norm(h))[..., :3]
    rgb = ls.blend_soft_light(base, intensity[..., None])
    shadow = cast_shadows(h, terrain.cell_size, azdeg=azdeg, altdeg=altdeg)
    rgb[shadow] *= SHADOW
    return np.clip(rgb, 0.0, 1.0)


def _norm(h: NDArray[np.float64]) -> Normalize:
    from matplotlib.colors import Normalize

    lo, hi = float(h.min()), float(h.max())
    if hi - lo < _FLAT:
        lo, hi = lo - 0.5, hi + 0.5
    return Normalize(vmin=lo, vmax=hi)


def _draw(ax: Axes, terrain: Terrain, *, contours: int) -> ScalarMappable:
    """Hillshade + contours of ``terrain`` on ``ax`` in metres (x right, y up); returns the image.

    The returned mappable maps elevation in metres to colour, for a colorbar.
    """
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable

    h = terrain.heights.astype(np.float64)
    norm = _norm(h)
    sx, sy = terrain.size
    # Row 0 is y = 0 (bottom): origin="lower".
    ax.imshow(
        relief_rgb(terrain, norm=norm),
        origin="lower",
        extent=(0.0, sx, 0.0, sy),
        interpolation="antialiased",
    )
    if contours > 0 and float(h.max() - h.min()) >= _FLAT:
        xs, ys = terrain.cell_centres()
        levels = np.linspace(float(h.min()), float(h.max()), contours + 2)[1:-1]
        ax.contour(xs, ys, h, levels=levels, colors="k", linewidths=0.4, alpha=0.5)
    # The elevation colours (not the shaded ones), for the colorbar.
    mappable = ScalarMappable(norm=norm, cmap=colormaps[_CMAP])
    ax.set_xlim(0.0, sx)
    ax.set_ylim(0.0, sy)
    ax.set_aspect("equal")
    return mappable


def save_preview(
    terrain: Terrain,
    path: str | PathLike[str],
    *,
    title: str | None = None,
    contours: int = 12,
    dpi: int = 100,
) -> Path:
    """Write a PNG preview of ``terrain``: hillshade, contours, colorbar in metres, axes in metres.

    title: a label put before ``kind (seed N)`` in the title (e.g. the terrain's index in a set).
    contours: number of contour levels between the lowest and highest cell (0 for none).
    Returns the path written (atomically: temporary file, then rename).
    """
    _check_png(path)
    fig = _figure(figsize=(6.0, 5.0), dpi=dpi)
    ax = fig.add_subplot()
    mappable = _draw(ax, terrain, contours=contours)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(_title(terrain, title))
    fig.colorbar(mappable, ax=ax, label="height [m]")
    fig.tight_layout()
    return _save(fig, path)


def save_contact_sheet(
    terrains: Sequence[Terrain],
    path: str | PathLike[str],
    *,
    ncols: int = 5,
    labels: Sequence[str] | None = None,
    contours: int = 8,
    dpi: int = 80,
) -> Path:
    """Write a grid of previews of ``terrains`` to a PNG, ``ncols`` panels per row.

    Each panel has its own colour range and a colorbar in metres (terrains of different kinds
    span very different heights). labels: one per terrain, put before ``kind (seed N)`` in the
    panel titles (e.g. the indices in a set). Returns the path written (atomically).
    """
    _check_png(path)
    n = len(terrains)
    if n == 0:
        raise ValueError("save_contact_sheet needs at least one terrain, got none")
    if ncols < 1:
        raise ValueError(f"ncols must be >= 1, got {ncols}")
    if labels is not None and len(labels) != n:
        raise ValueError(f"got {len(labels)} labels for {n} terrains; give one label per terrain")
    ncols = min(ncols, n)
    nrows = math.ceil(n / ncols)
    fig = _figure(figsize=(3.2 * ncols, 2.9 * nrows), dpi=dpi)
    axes = fig.subplots(nrows, ncols, squeeze=False)
    for k, ax in enumerate(axes.ravel()):
        if k >= n:
            ax.set_axis_off()
            continue
        terrain = terrains[k]
        mappable = _draw(ax, terrain, contours=contours)
        ax.set_title(_title(terrain, None if labels is None else labels[k]), fontsize=8)
        ax.tick_params(labelsize=6)
        cbar = fig.colorbar(mappable, ax=ax, fraction=0.046, pad=0.03)
        cbar.ax.tick_params(labelsize=6)
        cbar.set_label("m", fontsize=7)
    fig.tight_layout()
    return _save(fig, path)


def _figure(figsize: tuple[float, float], dpi: int) -> Figure:
    """A figure on its own Agg canvas (no pyplot, no display)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def _check_png(path: str | PathLike[str]) -> None:
    if Path(path).suffix.lower() != ".png":
        raise ValueError(f"previews are PNG files: give a path ending in .png, got {str(path)!r}")


def _save(fig: Figure, path: str | PathLike[str]) -> Path:
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format="png")
    return out
