"""The terrain type: a height grid in metres with a known cell size."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True, eq=False)
class Terrain:
    """A rectangular height grid.

    Frame: the terrain frame has its origin at the outer corner of cell (0, 0); x runs along
    columns, y along rows, z up. Cell ``(r, c)`` covers ``[c*h, (c+1)*h) x [r*h, (r+1)*h)`` and its
    height is the surface height at the cell *centre* ``((c+0.5)*h, (r+0.5)*h)``.
    """

    heights: NDArray[np.float32]
    """(rows, cols) float32, metres. Row index = y, column index = x."""
    cell_size: float
    """Edge length of one square cell, metres (> 0)."""
    kind: str = "custom"
    """Generator name (``"stairs"``, ``"ramp"``, ...) or ``"custom"`` for a hand-built grid."""
    params: dict[str, Any] = field(default_factory=dict)
    """The parameters the generator drew (step rise, slope, seeds...), JSON-serialisable."""
    seed: int | None = None
    """The seed the generator was called with, if any."""

    def __post_init__(self) -> None:
        h = np.asarray(self.heights)
        if h.ndim != 2:
            raise ValueError(
                f"Terrain.heights must be a 2-D (rows, cols) array, got shape {h.shape}; "
                "reshape your grid to (rows, cols)."
            )
        if h.shape[0] < 2 or h.shape[1] < 2:
            raise ValueError(
                f"Terrain.heights must be at least 2 x 2 cells, got {h.shape}; "
                "use a finer cell_size or a larger grid."
            )
        if not np.issubdtype(h.dtype, np.number):
            raise TypeError(f"Terrain.heights must be numeric, got dtype {h.dtype}.")
        if not np.all(np.isfinite(h)):
            bad = int(np.count_nonzero(~np.isfinite(h)))
            raise ValueError(
                f"Terrain.heights has {bad} non-finite cells (NaN or inf); fill them before "
                "building a terrain (elevation maps with unknown cells are not terrains)."
            )
        cs = float(self.cell_size)
        if not np.isfinite(cs) or cs <= 0.0:
            raise ValueError(f"Terrain.cell_size must be a positive number of metres, got {cs!r}.")
        h32 = np.ascontiguousarray(h, dtype=np.float32)
        h32.setflags(write=False)
        object.__setattr__(self, "heights", h32)
        object.__setattr__(self, "cell_size", cs)
        object.__setattr__(self, "params", dict(self.params))

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols)."""
        return (int(self.heights.shape[0]), int(self.heights.shape[1]))

    @property
    def size(self) -> tuple[float, float]:
        """(size_x, size_y) in metres: (cols * cell_size, rows * cell_size)."""
        rows, cols = self.shape
        return (cols * self.cell_size, rows * self.cell_size)

    def contains(self, points: ArrayLike) -> NDArray[np.bool_]:
        """(N, 2) metres, terrain frame -> (N,) bool: inside ``[0, size_x] x [0, size_y]``."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        sx, sy = self.size
        return (p[:, 0] >= 0) & (p[:, 0] <= sx) & (p[:, 1] >= 0) & (p[:, 1] <= sy)

    def height_at(self, points: ArrayLike) -> NDArray[np.float64]:
        """Bilinear surface height at ``points``.

        points: (..., 2) metres, terrain frame (x, y). Returns (...) metres. Points outside the
        grid are clamped to the nearest edge cell (the surface continues flat past the border).
        """
        p = np.asarray(points, dtype=np.float64)
        if p.shape[-1:] != (2,):
            raise ValueError(f"height_at expects points of shape (..., 2), got {p.shape}.")
        rows, cols = self.shape
        # Cell centres sit at (i + 0.5) * h, so continuous index = coord / h - 0.5.
        u = np.clip(p[..., 0] / self.cell_size - 0.5, 0.0, cols - 1.0)
        v = np.clip(p[..., 1] / self.cell_size - 0.5, 0.0, rows - 1.0)
        # u, v >= 0: truncation is the floor. Flat gathers (take) are faster than 2-D indexing
        # (the perceptive trot calls this several times per control step).
        c0 = np.minimum(u.astype(np.intp), cols - 2)
        r0 = np.minimum(v.astype(np.intp), rows - 2)
        fu, fv = u - c0, v - r0
        h, i = self.heights.ravel(), r0 * cols + c0
        h00, h01 = h.take(i), h.take(i + 1)
        h10, h11 = h.take(i + cols), h.take(i + cols + 1)
        return (h00 * (1 - fu) + h01 * fu) * (1 - fv) + (h10 * (1 - fu) + h11 * fu) * fv

    def cell_centres(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(xs (cols,), ys (rows,)) metres: the coordinates of the cell centres."""
        rows, cols = self.shape
        xs = (np.arange(cols, dtype=np.float64) + 0.5) * self.cell_size
        ys = (np.arange(rows, dtype=np.float64) + 0.5) * self.cell_size
        return xs, ys


def cell_grid(
    size_x: float, size_y: float, cell_size: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Cell-centre coordinates (X, Y), each (rows, cols) metres, terrain frame, of a ``size_x``
    x ``size_y`` m grid of ``cell_size`` cells (``round(size / cell_size)`` along each axis,
    rows along y): where a hand-built ``Terrain``'s heights are sampled."""
    xs = (np.arange(round(size_x / cell_size)) + 0.5) * cell_size
    ys = (np.arange(round(size_y / cell_size)) + 0.5) * cell_size
    x, y = np.meshgrid(xs, ys)
    return x, y
