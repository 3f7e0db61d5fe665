"""Smooth mounds and irregular stairs (paper appendix "Terrain Generation").

Smooth mounds are a cellular automaton, run on an *automaton grid* of ``automaton_cell_size``
cells covering the terrain:

1. ``n_seeds`` distinct random cells become seeds, each with a height drawn from
   ``U(seed_height)`` (paper: U(1, 3) m);
2. every cell takes the height of its nearest seed (Euclidean distance between cell centres,
   ``scipy.spatial.cKDTree``);
3. smoothing, the paper's rule: wherever the largest and smallest of a cell's 8 neighbours
   (neighbours inside the grid only) differ by more than ``threshold``, the cell becomes the mean
   of those two neighbours. All cells update at once per pass; passes repeat until the terrain
   settles (no cell moves by more than ``settle_tol`` in a pass) or ``max_passes`` is reached.

The automaton grid is then sampled bilinearly at the output cell centres (``cell_size``).

Why a coarser automaton grid by default (0.25 m, against 0.05 m output cells): the rule's
threshold compares heights one cell apart, so on a fine grid the settled terrain keeps slopes of
up to ``threshold / cell`` and the 1-3 m seed plateaus need thousands of passes to blend; at
0.05 m and 10 passes the result is Voronoi terraces with 0.5 m bevels and slopes near 4, not
mounds. On the 0.25 m grid the rule settles in ~100-300 passes (~10 ms for 40 x 40 cells) into
mounds with slopes up to ~0.5. Set ``automaton_cell_size = cell_size`` to run the rule on the
output grid itself.

Irregular stairs: smooth mounds, then every output cell's height rounded to the nearest whole
multiple of one step height drawn from ``U(step_height)`` per terrain. The drawn step is first
rounded to a binary fraction (a relative change below ~1e-5, see :func:`whole_steps`) so that the
float32 heights are *exactly* whole multiples of the recorded ``params["step_height"]``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage
from scipy.spatial import cKDTree

from vamos_sim.terrain._checks import (
    check_difficulty,
    check_int,
    check_number,
    check_range,
    grid_shape,
)
from vamos_sim.terrain._registry import TerrainKind, register
from vamos_sim.terrain._terrain import Terrain

#: Largest |height| a config accepts, metres.
MAX_HEIGHT = 1000.0
#: Largest smoothing threshold a config accepts, metres.
MAX_THRESHOLD = 10.0
#: Most smoothing passes a config accepts.
MAX_PASSES = 100_000
#: Smallest and largest step height an irregular-stairs config accepts, metres.
MIN_STEP_HEIGHT, MAX_STEP_HEIGHT = 0.01, 10.0

#: The 8-neighbourhood of a cell, without the cell itself.
_RING = np.ones((3, 3), dtype=bool)
_RING[1, 1] = False


@dataclass(frozen=True, kw_only=True)
class MoundsConfig:
    """Smooth mounds: nearest-seed heights smoothed by the paper's cellular automaton.

    A documented departure from the literal paper: the automaton (seeds, nearest seed,
    smoothing) runs on a coarser grid of ``automaton_cell_size`` (default 0.25 m, 40 x 40
    cells), which is then sampled bilinearly at the ``cell_size`` output cells (0.05 m). On the
    0.05 m grid itself the rule's cell-to-cell threshold leaves Voronoi terraces with steep
    bevels after hundreds of passes, not mounds. For the literal version, on the output grid,
    set ``automaton_cell_size = cell_size`` (and raise ``max_passes``).
    """

    size_x: float = 10.0
    """Terrain extent along x, metres. Paper: 10 m."""
    size_y: float = 10.0
    """Terrain extent along y, metres. Paper: 10 m."""
    cell_size: float = 0.05
    """Output grid cell edge, metres. Default 0.05 m (200 x 200 cells for 10 m)."""
    automaton_cell_size: float = 0.25
    """Cell edge of the grid the automaton runs on, metres; ``size_x`` and ``size_y`` must be
    whole multiples of it. Default 0.25 m (40 x 40 cells, then bilinear to ``cell_size``; see
    the class and module docstrings for why). ``= cell_size``: the paper's automaton literally
    on the output grid."""
    n_seeds: int = 30
    """Number of seed cells (distinct automaton cells). The paper's ``n`` is not given; 30."""
    seed_height: tuple[float, float] = (1.0, 3.0)
    """``(low, high)`` of the uniform distribution of seed heights, metres, within
    [-1000, 1000]. Paper: U(1, 3) m."""
    threshold: float = 0.1
    """Smoothing threshold, metres, in [0, 10]: a cell whose max and min neighbours differ by
    more than this becomes their mean. The paper's value is not given; 0.1 m."""
    max_passes: int = 300
    """Most smoothing passes, in [0, 100000]. Default 300 (enough to settle at 0.25 m cells)."""
    settle_tol: float = 1e-3
    """Smoothing has settled when no cell moves more than this in one pass, metres, in [0, 1].
    Default 1 mm."""

    def __post_init__(self) -> None:
        name = type(self).__name__
        grid_shape(name, self.size_x, self.size_y, self.cell_size)
        rows, cols = _automaton_shape(self)
        check_int(name, "n_seeds", self.n_seeds, 1, rows * cols)
        check_range(name, "seed_height", self.seed_height, -MAX_HEIGHT, MAX_HEIGHT, "m")
        check_number(name, "threshold", self.threshold, 0.0, MAX_THRESHOLD, "m")
        check_int(name, "max_passes", self.max_passes, 0, MAX_PASSES)
        check_number(name, "settle_tol", self.settle_tol, 0.0, 1.0, "m")


@dataclass(frozen=True, kw_only=True)
class IrregularStairsConfig(MoundsConfig):
    """Irregular stairs: smooth mounds rounded to whole multiples of a step height."""

    step_height: tuple[float, float] = (0.05, 0.15)
    """``(low, high)`` of the uniform distribution one step height per terrain is drawn from,
    metres, within [0.01, 10]. The paper gives no range; the simple-stairs rise range."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_range(
            type(self).__name__, "step_height", self.step_height, MIN_STEP_HEIGHT,
            MAX_STEP_HEIGHT, "m",
        )  # fmt: skip


def _automaton_shape(cfg: MoundsConfig) -> tuple[int, int]:
    """(rows, cols) of the automaton grid (validated: whole cells, at least 2 x 2)."""
    return grid_shape(type(cfg).__name__, cfg.size_x, cfg.size_y, cfg.automaton_cell_size)


def nearest_seed_heights(
    shape: tuple[int, int], seed_cells: NDArray[np.intp], seed_heights: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Every cell of a ``shape`` grid takes the height of its nearest seed.

    seed_cells: (n, 2) int (row, col); seed_heights: (n,) metres. Returns ``shape`` float64.
    Distances are Euclidean between cell centres; ties go to cKDTree's choice (deterministic).
    """
    rows, cols = shape
    rr, cc = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    cells = np.stack([rr.ravel(), cc.ravel()], axis=1)
    _, nearest = cKDTree(seed_cells).query(cells)
    return np.asarray(seed_heights, dtype=np.float64)[nearest].reshape(rows, cols)


def smooth_pass(heights: NDArray[np.float64], threshold: float) -> NDArray[np.float64]:
    """One synchronous pass of the paper's smoothing rule.

    heights: (rows, cols) metres. Wherever ``max - min`` of a cell's in-grid 8 neighbours exceeds
    ``threshold`` (metres) the cell becomes ``(max + min) / 2``; other cells keep their height.
    Returns a new (rows, cols) float64 array.
    """
    hi = ndimage.maximum_filter(heights, footprint=_RING, mode="constant", cval=-np.inf)
    lo = ndimage.minimum_filter(heights, footprint=_RING, mode="constant", cval=np.inf)
    return np.where(hi - lo > threshold, 0.5 * (hi + lo), heights)


def smooth(
    heights: NDArray[np.float64], *, threshold: float, max_passes: int, settle_tol: float
) -> tuple[NDArray[np.float64], int, bool]:
    """Repeat :func:`smooth_pass` until no cell moves more than ``settle_tol`` or ``max_passes``.

    heights: (rows, cols) metres. Returns ``(heights, passes, settled)``: the smoothed grid, the
    number of passes run (the settling pass included) and whether it settled.

    Same arithmetic as :func:`smooth_pass`, with the neighbour max / min taken over eight shifted
    views of reused padded buffers (about 1.5x faster than ``scipy.ndimage`` on 40 x 40 grids,
    where per-call overhead dominates; the tests check the two agree bit for bit).
    """
    h = np.array(heights, dtype=np.float64)
    rows, cols = h.shape
    up = np.full((rows + 2, cols + 2), -np.inf)  # padding never wins a max ...
    down = np.full((rows + 2, cols + 2), np.inf)  # ... nor a min: in-grid neighbours only
    views = [
        (slice(dr, dr + rows), slice(dc, dc + cols))
        for dr in range(3)
        for dc in range(3)
        if (dr, dc) != (1, 1)
    ]
    hi, lo, mean = np.empty_like(h), np.empty_like(h), np.empty_like(h)
    for done in range(1, max_passes + 1):
        up[1:-1, 1:-1] = h
        down[1:-1, 1:-1] = h
        np.maximum(up[views[0]], up[views[1]], out=hi)
        np.minimum(down[views[0]], down[views[1]], out=lo)
        for view in views[2:]:
            np.maximum(hi, up[view], out=hi)
            np.minimum(lo, down[view], out=lo)
        rough = hi - lo > threshold
        np.add(hi, lo, out=mean)
        mean *= 0.5
        moved = np.abs(mean[rough] - h[rough])
        h = np.where(rough, mean, h)
        if moved.size == 0 or float(moved.max()) <= settle_tol:
            return h, done, True
    return h, max_passes, False


def _bilinear_taps(
    n_out: int, out_cell: float, n_in: int, in_cell: float
) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    """Where output cell centres fall on a cell-centred 1-D input grid: ``(i0, frac)``, (n_out,).

    Output centre ``(i + 0.5) * out_cell`` sits at fractional input index ``(i+0.5)*out/in - 0.5``,
    clamped to the input range (the surface continues flat past the outer input centres); it
    interpolates between inputs ``i0`` and ``i0 + 1`` with weight ``frac`` on the latter.
    """
    u = np.clip((np.arange(n_out) + 0.5) * (out_cell / in_cell) - 0.5, 0.0, n_in - 1.0)
    i0 = np.minimum(np.floor(u).astype(np.intp), n_in - 2)
    return i0, u - i0


def resample_bilinear(
    grid: NDArray[np.float64], in_cell: float, shape: tuple[int, int], out_cell: float
) -> NDArray[np.float64]:
    """Sample a cell-centred ``grid`` (metres, ``in_cell`` cells) at the centres of a ``shape``
    grid of ``out_cell`` cells with the same origin: separable bilinear, (rows, cols) float64.

    Gathers and weighted sums only (no BLAS: a 200 x 40 matmul waiting on OpenBLAS threads on a
    busy 2-core machine took ~17 ms against ~0.1 ms for this).
    """
    rows, cols = shape
    r0, fr = _bilinear_taps(rows, out_cell, grid.shape[0], in_cell)
    c0, fc = _bilinear_taps(cols, out_cell, grid.shape[1], in_cell)
    along_y = grid[r0] * (1.0 - fr)[:, None] + grid[r0 + 1] * fr[:, None]
    return along_y[:, c0] * (1.0 - fc)[None, :] + along_y[:, c0 + 1] * fc[None, :]


def _mounds(cfg: MoundsConfig, rng: np.random.Generator) -> tuple[NDArray, dict[str, Any]]:
    """Output-grid mound heights (rows, cols) float64 metres, and the drawn parameters."""
    rows, cols = grid_shape(type(cfg).__name__, cfg.size_x, cfg.size_y, cfg.cell_size)
    arows, acols = _automaton_shape(cfg)
    flat = rng.choice(arows * acols, size=cfg.n_seeds, replace=False)
    seed_cells = np.stack(np.divmod(flat, acols), axis=1)
    lo, hi = (float(v) for v in cfg.seed_height)
    seed_heights = rng.uniform(lo, hi, size=cfg.n_seeds)
    coarse = nearest_seed_heights((arows, acols), seed_cells, seed_heights)
    coarse, passes, settled = smooth(
        coarse,
        threshold=float(cfg.threshold),
        max_passes=int(cfg.max_passes),
        settle_tol=float(cfg.settle_tol),
    )
    a = float(cfg.automaton_cell_size)
    heights = resample_bilinear(coarse, a, (rows, cols), float(cfg.cell_size))
    seed_xy = (seed_cells[:, ::-1] + 0.5) * a  # (col, row) -> (x, y) of the seed cell centres
    params: dict[str, Any] = {
        "n_seeds": int(cfg.n_seeds),
        "seed_xy": seed_xy.tolist(),
        "seed_heights": seed_heights.tolist(),
        "threshold": float(cfg.threshold),
        "automaton_cell_size": a,
        "passes": passes,
        "settled": settled,
    }
    return heights, params


def generate_mounds(cfg: MoundsConfig, rng: np.random.Generator) -> Terrain:
    """Smooth mounds from ``cfg``; draws seed cells and seed heights from ``rng``.

    Returns a Terrain of ``(size_y / cell_size, size_x / cell_size)`` cells, kind ``"mounds"``,
    with ``params``: ``n_seeds``, ``seed_xy`` ((n, 2) metres, terrain frame, the seed cells'
    centres on the automaton grid), ``seed_heights`` ((n,) m), ``threshold`` (m),
    ``automaton_cell_size`` (m), ``passes`` (smoothing passes run) and ``settled``.
    """
    heights, params = _mounds(cfg, rng)
    return Terrain(heights.astype(np.float32), float(cfg.cell_size), kind="mounds", params=params)


def generate_irregular_stairs(cfg: IrregularStairsConfig, rng: np.random.Generator) -> Terrain:
    """Irregular stairs from ``cfg``: smooth mounds rounded to multiples of a drawn step height.

    Draws the mounds first, then one step height from ``U(step_height)``. Returns a Terrain of
    kind ``"irregular_stairs"`` whose heights are all ``k * step_height`` (k integer, up to float32
    rounding), with the mounds' ``params`` plus ``step_height`` (m).
    """
    heights, params = _mounds(cfg, rng)
    lo, hi = (float(v) for v in cfg.step_height)
    step, k = whole_steps(heights, float(rng.uniform(lo, hi)))
    params["step_height"] = step
    terraced = (k * step).astype(np.float32)  # exact: k * step fits in float32's 24 bits
    return Terrain(terraced, float(cfg.cell_size), kind="irregular_stairs", params=params)


def whole_steps(heights: NDArray[np.float64], step: float) -> tuple[float, NDArray[np.float64]]:
    """Round ``heights`` (metres) to whole multiples of (almost) ``step`` metres, exactly.

    Returns ``(step', k)``: ``k`` the (rows, cols) whole numbers (as float64) nearest to
    ``heights / step'``, and ``step'`` the drawn ``step`` rounded to a binary fraction with few
    enough significant bits that every ``k * step'`` is exactly representable in float32
    (``bits(max |k|) + bits(step') <= 24``). So the float32 heights are *exactly*
    ``k * step'`` and ``heights / step'`` is exactly ``k``, with no rounding residue; ``step'``
    differs from ``step`` by less than ``2 ** -(24 - bits(max |k|))`` relative (about 4e-6 for
    60 steps of 5 cm).
    """
    k = np.round(heights / step)
    for _ in range(8):  # settles at once unless rounding the step adds a bit to max |k|
        kbits = _bits(k)
        quantum = math.ldexp(1.0, math.frexp(step)[1] - max(1, 24 - kbits))
        quantised = round(step / quantum) * quantum  # at most 24 - kbits significant bits
        k = np.round(heights / quantised)
        if _bits(k) <= kbits:
            return quantised, k
    raise AssertionError("whole_steps did not settle")  # unreachable: kbits only grows


def _bits(k: NDArray[np.float64]) -> int:
    """Bits of the largest ``|k|`` (whole numbers held as floats)."""
    return int(np.abs(k).max(initial=0.0)).bit_length()


def _spread_at(bounds: tuple[float, float], d: float) -> tuple[float, float]:
    """``(mid - d * half, mid + d * half)``: difficulty widens a range about its midpoint."""
    lo, hi = float(bounds[0]), float(bounds[1])
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    return (mid - d * half, mid + d * half)


def mounds_at_difficulty(cfg: MoundsConfig, difficulty: float) -> MoundsConfig:
    """Difficulty ``d`` in [0, 1] -> seed heights in ``(mid - d * half, mid + d * half)``.

    ``mid`` and ``half`` are the midpoint and half-width of ``cfg.seed_height``. With the paper's
    U(1, 3) m: d = 0 gives flat ground at 2 m, d = 0.5 seeds in U(1.5, 2.5), d = 1 the full
    U(1, 3); the relief grows linearly with d. Returns a new config.
    """
    d = check_difficulty(difficulty)
    return dataclasses.replace(cfg, seed_height=_spread_at(cfg.seed_height, d))


def irregular_stairs_at_difficulty(
    cfg: IrregularStairsConfig, difficulty: float
) -> IrregularStairsConfig:
    """Difficulty ``d`` in [0, 1] -> the mounds' seed-height spread (see
    :func:`mounds_at_difficulty`) and step heights in ``(low, low + d * (high - low))``.

    With the defaults: d = 0 gives flat ground, d = 1 seeds in U(1, 3) m with steps
    U(0.05, 0.15) m. Returns a new config.
    """
    d = check_difficulty(difficulty)
    lo, hi = float(cfg.step_height[0]), float(cfg.step_height[1])
    return dataclasses.replace(
        cfg, seed_height=_spread_at(cfg.seed_height, d), step_height=(lo, lo + d * (hi - lo))
    )


MOUNDS = register(
    TerrainKind(
        name="mounds",
        generate=generate_mounds,
        config_type=MoundsConfig,
        at_difficulty=mounds_at_difficulty,
    )
)
IRREGULAR_STAIRS = register(
    TerrainKind(
        name="irregular_stairs",
        generate=generate_irregular_stairs,
        config_type=IrregularStairsConfig,
        at_difficulty=irregular_stairs_at_difficulty,
    )
)
