"""Procedural tile terrain by wave function collapse (paper appendix "Terrain Generation").

The terrain is a ``grid_shape`` grid (paper: 5 x 5) of square tiles of ``tile_size`` (paper: 2 m).
Every tile sits at one of ``n_levels`` discrete *levels*; level 0 is at 0 m and each level is
``U(level_rise)`` above the previous one (drawn per terrain). The tiles:

``flat``
    flat at its level ``k``.
``stairs`` / ``ramp``
    from level ``k`` to ``k + 1``, rising towards one of the 4 directions ``+x, +y, -x, -y``.
    Stairs have ``tile_size / step_run`` treads (paper run 0.4 m: 5 treads per 2 m tile) of
    ``rise = (h[k+1] - h[k]) / n_treads`` each; the first riser stands on the low edge and the top
    tread is at ``h[k+1]``, so chained stair tiles make one even staircase. Ramps are planes
    from ``h[k]`` on the low edge to ``h[k+1]`` on the high edge.
``box``
    flat at its level with a raised block (an obstacle) of random size and height on it: either
    free-standing (at least ``box_margin`` from every edge), a *wall* along one whole edge, or a
    *corner* (walls along two adjacent edges, an L-shaped block).

Each tile side has an *edge label*: ``flat(k)`` (the whole side at level ``k``), ``end(k)`` (the
low or high end of a stair / ramp run, at level ``k``), ``side(k, d, kind)`` (the side of a
stair or ramp run from ``k`` rising towards ``d``) or ``blocked`` (a wall's face). Two tiles may be
neighbours when their facing labels fit:

- ``flat(k)`` fits ``flat(k)``: walkable neighbours agree in height at their shared edge;
- ``end(k)`` of stairs fits only ``end(k)`` of stairs or ``flat(k)`` of a flat tile: stairs
  connect only to stairs or flat along their run, and the tile at the top of a run has the
  height of its top (likewise ramps, which connect to ramps or flat);
- ``side(k, d, kind)`` fits ``side(k, d, kind)``: stairs beside stairs, or ramps beside ramps,
  climb together and meet at the same height all along their shared side (a stair beside a ramp
  would leave a sideways ledge of up to one rise, so it is not allowed);
- ``blocked`` fits anything but a run end (walls may separate levels; a wall's top is drawn
  above both sides, so it is an obstacle, never a step).

No run end faces the terrain border. The paper's procedural terrains are "stair and ramp
environments", so before collapsing, ``min_runs`` distinct random cells (among those where a run
fits) are restricted to stair / ramp tiles; the constraint propagates like the rules do.
:mod:`vamos_sim.terrain._wfc_solver` fills the grid (lowest-entropy collapse, AC-3 propagation,
backtracking, bounded restarts); :func:`render` turns the tile grid into heights.

With the defaults, over seeds 0..999 (measured by generating them and counting tiles): 40 % of
tiles are flat, 23 % stairs, 15 % ramps, 14 % walls / corners and 7 % free-standing boxes; every
terrain holds a stair or ramp tile (61 % stairs, 46 % ramps, 7 % both; with ``min_runs = 0``
only half of them would), two in three a box or wall. Runs sit side by side in bands that end at
the border or at a wall. This rule set never needed a backtrack on those seeds (walls fit
almost anything); the solver's backtracking and restarts are exercised by the tests on rules
built to contradict.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vamos_sim.terrain._checks import (
    check_difficulty,
    check_int,
    check_number,
    check_positive,
    check_range,
    whole_count,
)
from vamos_sim.terrain._registry import TerrainKind, register
from vamos_sim.terrain._terrain import Terrain
from vamos_sim.terrain._wfc_solver import OFFSETS, WfcStats, initial_domains, opposite, solve

#: Direction names, indexed like :data:`vamos_sim.terrain._wfc_solver.OFFSETS`.
DIRECTIONS: tuple[str, ...] = ("+x", "+y", "-x", "-y")
KINDS: tuple[str, ...] = ("flat", "box", "stairs", "ramp")
#: The config's ``weight_*`` fields: one per kind, walled boxes apart from free-standing ones.
WEIGHT_GROUPS: tuple[str, ...] = ("flat", "box", "wall", "stairs", "ramp")
#: Edge labels: ("flat", level, owner kind), ("end", level, run kind), ("side", level, dir),
#: ("blocked",).
EdgeLabel = tuple[Any, ...]
#: Most cells ``min_runs`` may force to runs (more can contradict the rules on small grids).
MAX_MIN_RUNS = 4


@dataclass(frozen=True, kw_only=True)
class WfcConfig:
    """Wave-function-collapse tile terrain (defaults: the paper's 5 x 5 tiles of 2 m)."""

    grid_shape: tuple[int, int] = (5, 5)
    """(rows along y, columns along x) of tiles, each in [1, 50]. Paper: 5 x 5 = 25 tiles."""
    tile_size: float = 2.0
    """Edge of one square tile, metres; a whole number of ``cell_size`` and of ``step_run``.
    Paper: 2 m (so the terrain is 10 m x 10 m)."""
    cell_size: float = 0.05
    """Grid cell edge, metres. Default 0.05 m (40 x 40 cells per tile)."""
    n_levels: int = 3
    """Number of discrete tile heights (level 0 at 0 m .. level ``n_levels - 1``), in [1, 16].
    Stairs and ramps climb exactly one level. Default 3."""
    level_rise: tuple[float, float] = (0.25, 0.6)
    """``(low, high)`` of the uniform height between consecutive levels, metres, within [0, 2];
    one draw per level per terrain. Default (0.25, 0.6): stair rises of 0.05 .. 0.12 m with 5
    treads per tile (inside the simple-stairs U(0.05, 0.15) m) and ramp slopes of 0.125 .. 0.3
    (inside the simple-ramp U(0.01, 0.3); a higher top would make ramps steeper than the paper)."""
    step_run: float = 0.4
    """Tread length of the stairs, metres; a whole number of ``cell_size``. Paper: 0.4 m."""
    box_size: tuple[float, float] = (0.4, 1.2)
    """``(low, high)`` of the box footprint, metres, within [cell_size, tile_size]: edge lengths
    of free-standing boxes, depth of walls, drawn uniformly in whole cells (each edge apart).
    Default (0.4, 1.2) m."""
    box_height: tuple[float, float] = (0.1, 0.5)
    """``(low, high)`` of the uniform box height, metres, within [0, 5], above the highest ground
    it touches. Default (0.1, 0.5) m."""
    box_margin: float = 0.2
    """Free ground kept around a free-standing box and beside a wall, metres, in
    [0, tile_size / 2 - cell_size]. Default 0.2 m."""
    weight_flat: float = 1.0
    """Relative frequency of flat tiles when a cell is collapsed (>= 0). Default 1."""
    weight_box: float = 1.0
    """Relative frequency of free-standing box tiles (all levels together, >= 0). Default 1."""
    weight_wall: float = 0.3
    """Relative frequency of walls and corners (boxes flush with a side, all placements and levels
    together, >= 0); the only tiles that may separate two levels without a run. Default 0.3."""
    weight_stairs: float = 6.0
    """Relative frequency of stair tiles (all directions and levels together, >= 0). Runs need
    flat ground at both ends and runs or walls beside them, so propagation prunes them often;
    the high default offsets that. Default 6 (about 23 % of tiles, see the module docstring)."""
    weight_ramp: float = 4.5
    """Relative frequency of ramp tiles (all directions and levels together, >= 0). Default 4.5
    (about 15 % of tiles)."""
    min_runs: int = 1
    """Cells that must hold a stair or ramp tile, in [0, 4]: that many distinct random cells
    (where a run fits: not a grid corner) are restricted to runs before the collapse. The paper's
    procedural terrains are stair and ramp environments; with 0 and the default weights, about
    half of the terrains have neither. Default 1."""
    max_backtracks: int = 100
    """Collapses the solver may undo per attempt before it restarts, in [0, 100000]."""
    max_restarts: int = 20
    """Fresh attempts after the first before giving up with an error, in [0, 1000]."""

    def __post_init__(self) -> None:
        name = type(self).__name__
        shape = self.grid_shape
        if isinstance(shape, str) or len(shape) != 2:
            raise ValueError(f"{name}.grid_shape must be (rows, cols) of tiles, got {shape!r}")
        for i, n in enumerate(shape):
            check_int(name, f"grid_shape[{i}]", n, 1, 50)
        check_positive(name, "cell_size", self.cell_size, "m")
        check_positive(name, "tile_size", self.tile_size, "m")
        check_positive(name, "step_run", self.step_run, "m")
        whole_count(name, "tile_size", self.tile_size, "cell_size", self.cell_size)
        whole_count(name, "tile_size", self.tile_size, "step_run", self.step_run)
        whole_count(name, "step_run", self.step_run, "cell_size", self.cell_size)
        check_int(name, "n_levels", self.n_levels, 1, 16)
        check_range(name, "level_rise", self.level_rise, 0.0, 2.0, "m")
        check_range(name, "box_size", self.box_size, self.cell_size, self.tile_size, "m")
        check_range(name, "box_height", self.box_height, 0.0, 5.0, "m")
        check_number(
            name, "box_margin", self.box_margin, 0.0, self.tile_size / 2 - self.cell_size, "m"
        )
        weights = {k: getattr(self, f"weight_{k}") for k in WEIGHT_GROUPS}
        for k, w in weights.items():
            check_number(name, f"weight_{k}", w, 0.0, 1e9)
        if sum(weights.values()) <= 0.0:
            raise ValueError(
                f"{name}: at least one of weight_{', weight_'.join(WEIGHT_GROUPS)} must be > 0"
            )
        check_int(name, "min_runs", self.min_runs, 0, MAX_MIN_RUNS)
        if self.min_runs > 0 and (self.n_levels < 2 or max(self.grid_shape) < 3):
            raise ValueError(
                f"{name}.min_runs = {self.min_runs} needs runs to exist: n_levels >= 2 and a grid "
                f"at least 3 tiles long (got n_levels = {self.n_levels}, grid_shape = "
                f"{tuple(self.grid_shape)}); set min_runs = 0"
            )
        check_int(name, "max_backtracks", self.max_backtracks, 0, 100_000)
        check_int(name, "max_restarts", self.max_restarts, 0, 1000)


@dataclass(frozen=True)
class Tile:
    """One tile prototype: kind, level, direction of climb (runs) or walled sides (boxes)."""

    kind: str
    """``flat``, ``box``, ``stairs`` or ``ramp``."""
    level: int
    """Level of a flat / box tile; the *low* level of a run (it climbs to ``level + 1``)."""
    direction: int = -1
    """Runs: index into :data:`DIRECTIONS` of the uphill direction; -1 otherwise."""
    walls: tuple[int, ...] = ()
    """Boxes: the sides (direction indices) the block is flush against; () = free-standing."""

    @property
    def name(self) -> str:
        """E.g. ``flat:0``, ``stairs:+x:1`` (climbs 1 -> 2 towards +x), ``box:wall+y-x:2``."""
        if self.kind in ("stairs", "ramp"):
            return f"{self.kind}:{DIRECTIONS[self.direction]}:{self.level}"
        if self.kind == "box" and self.walls:
            return f"box:wall{''.join(DIRECTIONS[w] for w in self.walls)}:{self.level}"
        return f"{self.kind}:{self.level}"

    @property
    def top_level(self) -> int:
        """The highest level the tile's ground reaches (``level + 1`` for runs)."""
        return self.level + 1 if self.kind in ("stairs", "ramp") else self.level

    def edge(self, d: int) -> EdgeLabel:
        """The label of side ``d`` (see the module docstring)."""
        if self.kind in ("stairs", "ramp"):
            if d == self.direction:
                return ("end", self.level + 1, self.kind)
            if d == opposite(self.direction):
                return ("end", self.level, self.kind)
            return ("side", self.level, self.direction, self.kind)
        if d in self.walls:
            return ("blocked",)
        return ("flat", self.level, self.kind)


def edges_fit(a: EdgeLabel, b: EdgeLabel) -> bool:
    """Whether two facing sides may touch (symmetric; the rules of the module docstring)."""
    if a[0] == "blocked" or b[0] == "blocked":
        return a[0] != "end" and b[0] != "end"
    if a[0] != b[0]:
        if {a[0], b[0]} != {"flat", "end"}:
            return False
        flat, _ = (a, b) if a[0] == "flat" else (b, a)
        return a[1] == b[1] and flat[2] == "flat"
    if a[0] == "flat":
        return bool(a[1] == b[1])
    return a[1:] == b[1:]  # end: same level and run kind; side: same level, direction and kind


@lru_cache(maxsize=16)
def tile_set(n_levels: int) -> tuple[Tile, ...]:
    """Every tile prototype for ``n_levels`` levels, in a fixed order."""
    tiles: list[Tile] = [Tile("flat", k) for k in range(n_levels)]
    box_walls: list[tuple[int, ...]] = [(), *((d,) for d in range(4))]
    box_walls += [(d, (d + 1) % 4) for d in range(4)]
    tiles += [Tile("box", k, walls=w) for k in range(n_levels) for w in box_walls]
    for kind in ("stairs", "ramp"):
        tiles += [Tile(kind, k, direction=d) for k in range(n_levels - 1) for d in range(4)]
    return tuple(tiles)


@lru_cache(maxsize=16)
def rules(n_levels: int) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """``(compat (4, T, T), border (4, T))`` bool for :func:`tile_set` ``(n_levels)``."""
    tiles = tile_set(n_levels)
    t = len(tiles)
    compat = np.zeros((4, t, t), dtype=np.bool_)
    for d in range(4):
        for i, a in enumerate(tiles):
            ea = a.edge(d)
            for j, b in enumerate(tiles):
                compat[d, i, j] = edges_fit(ea, b.edge(opposite(d)))
    border = np.array([[a.edge(d)[0] != "end" for a in tiles] for d in range(4)], dtype=np.bool_)
    compat.setflags(write=False)
    border.setflags(write=False)
    return compat, border


def tile_weights(cfg: WfcConfig) -> NDArray[np.float64]:
    """(T,) collapse weights: each kind's weight shared equally among its tiles."""
    tiles = tile_set(cfg.n_levels)
    groups = [_weight_group(t) for t in tiles]
    size = {g: groups.count(g) for g in set(groups)}
    return np.array([getattr(cfg, f"weight_{g}") / size[g] for g in groups], dtype=np.float64)


def _weight_group(tile: Tile) -> str:
    """The config weight a tile draws from: its kind, or ``wall`` for walled boxes."""
    return "wall" if tile.walls else tile.kind


def draw_levels(cfg: WfcConfig, rng: np.random.Generator) -> NDArray[np.float64]:
    """(n_levels,) metres: level 0 at 0, then cumulative ``U(level_rise)`` rises."""
    lo, hi = (float(v) for v in cfg.level_rise)
    rises = rng.uniform(lo, hi, size=cfg.n_levels - 1)
    return np.concatenate([[0.0], np.cumsum(rises)])


def run_profile(
    kind: str, h_low: float, h_high: float, n: int, cells_per_step: int
) -> NDArray[np.float64]:
    """(n,) metres: heights of a run's cell centres from its low edge to its high edge."""
    idx = np.arange(n, dtype=np.float64)
    if kind == "stairs":
        tread = np.floor_divide(np.arange(n), cells_per_step).astype(np.float64)
        return np.asarray(h_low + (tread + 1.0) * ((h_high - h_low) / (n // cells_per_step)))
    return np.asarray(h_low + (idx + 0.5) * ((h_high - h_low) / n))


def _draw_box(
    tile: Tile, n: int, margin: int, size: tuple[int, int], rng: np.random.Generator
) -> list[tuple[int, int, int, int]]:
    """Block footprint in tile cells: rectangles ``(col0, row0, col1, row1)``, half-open."""
    lo, hi = size
    if not tile.walls:
        free = n - 2 * margin
        w, d = (min(int(rng.integers(lo, hi + 1)), free) for _ in range(2))
        c0 = int(rng.integers(margin, n - margin - w + 1))
        r0 = int(rng.integers(margin, n - margin - d + 1))
        return [(c0, r0, c0 + w, r0 + d)]
    rects = []
    for wall in tile.walls:
        depth = min(int(rng.integers(lo, hi + 1)), n - margin)
        rects.append(
            [
                (n - depth, 0, n, n),  # +x
                (0, n - depth, n, n),  # +y
                (0, 0, depth, n),  # -x
                (0, 0, n, depth),  # -y
            ][wall]
        )
    return rects


def required_runs(
    cfg: WfcConfig, border: NDArray[np.bool_], rng: np.random.Generator
) -> NDArray[np.bool_] | None:
    """(rows, cols, T) bool: ``cfg.min_runs`` random cells restricted to stair / ramp tiles.

    Candidates are the cells whose border-allowed tiles include a run (every cell but the grid
    corners on a grid of at least 3 x 3); ``min_runs`` distinct ones are drawn from ``rng``.
    None when ``min_runs`` is 0.
    """
    if cfg.min_runs == 0:
        return None
    rows, cols = cfg.grid_shape
    runs = np.array([t.kind in ("stairs", "ramp") for t in tile_set(cfg.n_levels)])
    start = initial_domains((rows, cols), border)
    candidates = np.flatnonzero((start & runs).any(axis=2).ravel())
    if candidates.size < cfg.min_runs:
        raise ValueError(
            f"WfcConfig.min_runs = {cfg.min_runs}, but only {candidates.size} cells of a "
            f"{rows} x {cols} grid can hold a run; lower min_runs"
        )
    allowed = np.ones_like(start)
    for cell in rng.choice(candidates, size=cfg.min_runs, replace=False):
        allowed[divmod(int(cell), cols)] = runs
    return allowed


def render(
    cfg: WfcConfig, tiles: NDArray[np.int64], levels: NDArray[np.float64], rng: np.random.Generator
) -> tuple[NDArray[np.float32], list[dict[str, Any]]]:
    """Heights of a collapsed tile grid, and the boxes drawn on it.

    tiles: (rows, cols) indices into :func:`tile_set`; levels: (n_levels,) metres. Returns
    ``(heights (rows * n, cols * n) float32 metres, boxes)`` with ``n = tile_size / cell_size``;
    each box is ``{"tile": [row, col], "top": m, "rects": [[x0, y0, x1, y1], ...]}`` (terrain
    frame metres, half-open cell-aligned rectangles). Box sizes and heights come from ``rng``.
    """
    protos = tile_set(cfg.n_levels)
    n = whole_count("WfcConfig", "tile_size", cfg.tile_size, "cell_size", cfg.cell_size)
    cps = whole_count("WfcConfig", "step_run", cfg.step_run, "cell_size", cfg.cell_size)
    cs = float(cfg.cell_size)
    size = tuple(max(1, round(float(v) / cs)) for v in cfg.box_size)
    margin = round(float(cfg.box_margin) / cs)
    grid_r, grid_c = tiles.shape
    heights = np.empty((grid_r * n, grid_c * n), dtype=np.float64)
    boxes: list[dict[str, Any]] = []
    for i in range(grid_r):
        for j in range(grid_c):
            t = protos[tiles[i, j]]
            block = heights[i * n : (i + 1) * n, j * n : (j + 1) * n]
            if t.kind in ("flat", "box"):
                block[:] = levels[t.level]
            else:
                p = run_profile(t.kind, levels[t.level], levels[t.level + 1], n, cps)
                p = p if t.direction < 2 else p[::-1]
                block[:] = p[None, :] if t.direction % 2 == 0 else p[:, None]
            if t.kind != "box":
                continue
            base = float(levels[t.level])
            for w in t.walls:  # a wall stands above the ground on both of its sides
                ni, nj = i + OFFSETS[w][0], j + OFFSETS[w][1]
                if 0 <= ni < grid_r and 0 <= nj < grid_c:
                    base = max(base, float(levels[protos[tiles[ni, nj]].top_level]))
            top = base + float(rng.uniform(*cfg.box_height))
            rects = _draw_box(t, n, margin, (int(size[0]), int(size[1])), rng)
            for c0, r0, c1, r1 in rects:
                block[r0:r1, c0:c1] = top
            boxes.append(
                {
                    "tile": [i, j],
                    "top": top,
                    "rects": [
                        [(j * n + c0) * cs, (i * n + r0) * cs, (j * n + c1) * cs, (i * n + r1) * cs]
                        for c0, r0, c1, r1 in rects
                    ],
                }
            )
    return heights.astype(np.float32), boxes


def generate_wfc(cfg: WfcConfig, rng: np.random.Generator) -> Terrain:
    """WFC tile terrain from ``cfg``; every random draw comes from ``rng``.

    Returns a Terrain of ``(rows * n, cols * n)`` cells (``n = tile_size / cell_size``; 200 x 200
    by default), kind ``"wfc"``, with ``params``: ``tiles`` (rows x cols tile names, row = y),
    ``level_heights`` (m), ``step_rises`` (m, per level step), ``boxes`` (see :func:`render`),
    ``tile_size`` / ``step_run`` (m), ``restarts`` / ``backtracks`` / ``collapses``.
    """
    compat, border = rules(cfg.n_levels)
    levels = draw_levels(cfg, rng)
    rows, cols = cfg.grid_shape
    tiles, stats = solve(
        (rows, cols),
        compat,
        border,
        tile_weights(cfg),
        rng,
        max_backtracks=cfg.max_backtracks,
        max_restarts=cfg.max_restarts,
        allowed=required_runs(cfg, border, rng),
    )
    heights, boxes = render(cfg, tiles, levels, rng)
    return Terrain(
        heights, float(cfg.cell_size), kind="wfc", params=_params(cfg, tiles, levels, boxes, stats)
    )


def _params(
    cfg: WfcConfig,
    tiles: NDArray[np.int64],
    levels: NDArray[np.float64],
    boxes: list[dict[str, Any]],
    stats: WfcStats,
) -> dict[str, Any]:
    protos = tile_set(cfg.n_levels)
    n_treads = round(float(cfg.tile_size) / float(cfg.step_run))
    return {
        "tiles": [[protos[t].name for t in row] for row in tiles.tolist()],
        "level_heights": [float(h) for h in levels],
        "step_rises": [float(r) / n_treads for r in np.diff(levels)],
        "boxes": boxes,
        "tile_size": float(cfg.tile_size),
        "step_run": float(cfg.step_run),
        "collapses": stats.collapses,
        "backtracks": stats.backtracks,
        "restarts": stats.restarts,
    }


def parse_tile(name: str) -> Tile:
    """The :class:`Tile` of a name written by :attr:`Tile.name` (for reading ``params``)."""
    parts = name.split(":")
    kind, level = parts[0], int(parts[-1])
    if kind in ("stairs", "ramp"):
        return Tile(kind, level, direction=DIRECTIONS.index(parts[1]))
    if kind == "box" and len(parts) == 3:
        walls = parts[1].removeprefix("wall")
        return Tile(
            kind,
            level,
            walls=tuple(DIRECTIONS.index(walls[i : i + 2]) for i in range(0, len(walls), 2)),
        )
    return Tile(kind, level)


def wfc_at_difficulty(cfg: WfcConfig, difficulty: float) -> WfcConfig:
    """Difficulty ``d`` in [0, 1] -> upper bounds of ``level_rise`` and ``box_height``.

    Each range becomes ``(low, low + d * (high - low))``: d = 0 gives the lowest levels and boxes
    only, d = 1 the config's full ranges. Returns a new config (``cfg`` is not touched).
    """
    d = check_difficulty(difficulty)

    def upper(bounds: tuple[float, float]) -> tuple[float, float]:
        lo, hi = float(bounds[0]), float(bounds[1])
        return (lo, lo + d * (hi - lo))

    return dataclasses.replace(
        cfg, level_rise=upper(cfg.level_rise), box_height=upper(cfg.box_height)
    )


WFC = register(
    TerrainKind(
        name="wfc", generate=generate_wfc, config_type=WfcConfig, at_difficulty=wfc_at_difficulty
    )
)
