"""The curriculum's terrain grid: tiles of every kind and difficulty in one heightfield.

Tile generators are pure ``(difficulty, size, cell, rng) -> heights`` functions (float32, metres,
row = y, column = x). Stairs and slopes are pyramids (legged_gym's layout): ``stairs_pyramid``
has its top in the tile centre, ``stairs_inverted`` its bottom, so an episode started anywhere
on a tile walks up or down depending on its heading. ``mounds`` and ``irregular_stairs`` come
from the ``vamos_sim.terrain`` generators at the tile's difficulty. Every tile is shifted so that
its rim is at height 0 and blended to 0 over its outer ``blend_m``, so neighbours meet without
cliffs.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vamos_sim.locomotion.config import CurriculumConfig
from vamos_sim.terrain import Terrain, generate

#: Width of the band along a tile's rim that is blended to height 0, metres.
BLEND_M = 0.6
#: Tread of the pyramid stairs, metres (the acceptance staircase's).
STEP_RUN_M = 0.4

TileFn = Callable[[float, int, float, np.random.Generator], NDArray[np.float32]]


def _coords(n: int, cell: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(x, y) of the cell centres of an n x n tile, metres, centred on the tile centre."""
    c = (np.arange(n) + 0.5) * cell - 0.5 * n * cell
    gx, gy = np.meshgrid(c, c)
    return gx, gy


def rolling_tile(d: float, n: int, cell: float, rng: np.random.Generator) -> NDArray[np.float32]:
    """Smooth rolling ground: a sum of 4 plane waves (wavelength 2-5 m, random directions)
    scaled so that the steepest slope is 0.03 + 0.27 d."""
    x, y = _coords(n, cell)
    h = np.zeros_like(x)
    for _ in range(4):
        k = 2 * np.pi / rng.uniform(2.0, 5.0)
        a = rng.uniform(0, 2 * np.pi)
        h += rng.uniform(0.5, 1.0) * np.sin(k * (np.cos(a) * x + np.sin(a) * y) + rng.uniform(0, 6))
    gy, gx = np.gradient(h, cell)
    steepest = float(np.max(np.hypot(gx, gy)))
    return (h * (0.03 + 0.27 * d) / max(steepest, 1e-9)).astype(np.float32)


def slope_pyramid_tile(
    d: float, n: int, cell: float, rng: np.random.Generator
) -> NDArray[np.float32]:
    """A four-sided pyramid of slope 0.05 + 0.3 d with a 1.5 m flat top (legged_gym's slope)."""
    x, y = _coords(n, cell)
    slope = 0.05 + 0.3 * d
    r = np.maximum(np.abs(x), np.abs(y))
    top = 0.75
    rim = 0.5 * n * cell - BLEND_M
    return (slope * (rim - np.clip(r, top, rim))).astype(np.float32)


def _stairs(d: float, n: int, cell: float, sign: float) -> NDArray[np.float32]:
    x, y = _coords(n, cell)
    rise = 0.04 + 0.14 * d
    r = np.maximum(np.abs(x), np.abs(y))
    rim = 0.5 * n * cell - BLEND_M
    steps = np.floor(np.clip(rim - r, 0.0, None) / STEP_RUN_M)
    top = np.floor((rim - 0.75) / STEP_RUN_M)
    return (sign * rise * np.minimum(steps, top)).astype(np.float32)


def stairs_pyramid_tile(
    d: float, n: int, cell: float, rng: np.random.Generator
) -> NDArray[np.float32]:
    """Square stairs up to a 1.5 m top in the centre: rise 0.04 + 0.14 d, tread 0.4 m."""
    return _stairs(d, n, cell, 1.0)


def stairs_inverted_tile(
    d: float, n: int, cell: float, rng: np.random.Generator
) -> NDArray[np.float32]:
    """The same stairs going down to a 1.5 m pit in the centre."""
    return _stairs(d, n, cell, -1.0)


def _generated(kind: str) -> TileFn:
    def tile(d: float, n: int, cell: float, rng: np.random.Generator) -> NDArray[np.float32]:
        size = n * cell
        t = generate(
            kind,
            seed=int(rng.integers(2**31)),
            difficulty=float(d),
            size_x=size,
            size_y=size,
            cell_size=cell,
        )
        return t.heights.astype(np.float32)

    tile.__doc__ = f"The ``{kind}`` generator of ``vamos_sim.terrain`` at difficulty d."
    return tile


TILE_KINDS: dict[str, TileFn] = {
    "rolling": rolling_tile,
    "slope_pyramid": slope_pyramid_tile,
    "stairs_pyramid": stairs_pyramid_tile,
    "stairs_inverted": stairs_inverted_tile,
    "mounds": _generated("mounds"),
    "irregular_stairs": _generated("irregular_stairs"),
}


def blend_to_rim(h: NDArray[np.float32], cell: float) -> NDArray[np.float32]:
    """Shift ``h`` so that its rim cells average 0, then blend it to 0 over ``BLEND_M``."""
    out = h.astype(np.float64)
    rim = np.concatenate([out[0], out[-1], out[:, 0], out[:, -1]])
    out -= float(rim.mean())
    n = out.shape[0]
    idx = np.arange(n)
    edge = np.minimum(idx, n - 1 - idx) * cell
    w1 = np.clip(edge / BLEND_M, 0.0, 1.0)
    w1 = 0.5 - 0.5 * np.cos(np.pi * w1)
    return (out * np.minimum(w1[:, None], w1[None, :])).astype(np.float32)


@dataclass(frozen=True, eq=False)
class TerrainGrid:
    """The curriculum's heightfield and where its tiles are."""

    terrain: Terrain
    """The whole grid, terrain frame (origin at the outer corner of the border)."""
    origins: NDArray[np.float64]
    """(levels, kinds, 2) the lower-left corner of each tile, metres, terrain frame."""
    tile_size: float
    """Edge of a tile, metres."""
    kinds: tuple[str, ...]
    """Column kinds."""

    @property
    def num_levels(self) -> int:
        """Rows of tiles (difficulty levels)."""
        return int(self.origins.shape[0])

    def tile_of(self, xy: NDArray[np.float64]) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """(N, 2) terrain-frame points -> (level, kind) indices of the tile under each (clipped
        to the grid)."""
        o = self.origins[0, 0]
        col = np.clip(((xy[:, 0] - o[0]) // self.tile_size).astype(np.intp), 0, len(self.kinds) - 1)
        row = np.clip(((xy[:, 1] - o[1]) // self.tile_size).astype(np.intp), 0, self.num_levels - 1)
        return row, col


def build_grid(cfg: CurriculumConfig) -> TerrainGrid:
    """The grid of ``cfg``: row r (y) is level r, column c (x) is kind ``cfg.kinds[c]``.
    Deterministic in ``cfg.seed``."""
    cell = cfg.cell_size_m
    n = round(cfg.tile_size_m / cell)
    b = round(cfg.border_m / cell)
    rows, cols = cfg.num_levels, len(cfg.kinds)
    h = np.zeros((2 * b + rows * n, 2 * b + cols * n), dtype=np.float32)
    rng = np.random.default_rng(cfg.seed)
    origins = np.zeros((rows, cols, 2))
    for r in range(rows):
        d = r / max(1, rows - 1)
        for c, kind in enumerate(cfg.kinds):
            tile = TILE_KINDS[kind](d, n, cell, rng)
            y0, x0 = b + r * n, b + c * n
            h[y0 : y0 + n, x0 : x0 + n] = blend_to_rim(tile, cell)
            origins[r, c] = (x0 * cell, y0 * cell)
    terrain = Terrain(h, cell, kind="curriculum", params={"kinds": list(cfg.kinds)}, seed=cfg.seed)
    return TerrainGrid(terrain=terrain, origins=origins, tile_size=n * cell, kinds=tuple(cfg.kinds))
