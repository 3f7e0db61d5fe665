"""PNG previews of terrains: hillshade coloured by height, with contour lines.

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

from vamos_sim.terrain._terrain import Terrain

if TYPE_CHECKING:  # matplotlib takes ~1 s to import: only when a preview is drawn
    from matplotlib.axes import Axes
    from matplotlib.cm import ScalarMappable
    from matplotlib.figure import Figure

_CMAP = "terrain"
#: Elevation range below which a terrain is drawn as flat (no contours, a fixed colour range).
_FLAT = 1e-6


def _title(terrain: Terrain, label: str | None) -> str:
    seed = "-" if terrain.seed is None else str(terrain.seed)
    head = f"{label}: " if label else ""
    return f"{head}{terrain.kind} (seed {seed})"


def _draw(ax: Axes, terrain: Terrain, *, contours: int) -> ScalarMappable:
    """Hillshade + contours of ``terrain`` on ``ax`` in metres (x right, y up); returns the image.

    The returned mappable maps elevation in metres to colour, for a colorbar.
    """
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import LightSource, Normalize

    h = terrain.heights.astype(np.float64)
    lo, hi = float(h.min()), float(h.max())
    if hi - lo < _FLAT:
        lo, hi = lo - 0.5, hi + 0.5
    norm = Normalize(vmin=lo, vmax=hi)
    cmap = colormaps[_CMAP]
    sx, sy = terrain.size
    # Light from the north-west; vertical exaggeration 1 with the real cell spacing, so steps and
    # slopes shade by their true steepness.
    ls = LightSource(azdeg=315, altdeg=45)
    rgb = ls.shade(
        h,
        cmap=cmap,
        norm=norm,
        blend_mode="soft",
        vert_exag=1.0,
        dx=terrain.cell_size,
        dy=terrain.cell_size,
    )
    # Row 0 is y = 0 (bottom): origin="lower".
    ax.imshow(rgb, origin="lower", extent=(0.0, sx, 0.0, sy), interpolation="nearest")
    if contours > 0 and float(h.max() - h.min()) >= _FLAT:
        xs, ys = terrain.cell_centres()
        levels = np.linspace(float(h.min()), float(h.max()), contours + 2)[1:-1]
        ax.contour(xs, ys, h, levels=levels, colors="k", linewidths=0.4, alpha=0.6)
    # The elevation colours (not the shaded ones), for the colorbar.
    mappable = ScalarMappable(norm=norm, cmap=cmap)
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
    tmp = out.with_name(f".{out.name}.tmp")
    fig.savefig(tmp, format="png")
    tmp.replace(out)
    return out
