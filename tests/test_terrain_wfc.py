"""The ``wfc`` terrain kind: the WFC solver itself, and every tile rule on 200 seeds.

The rules are checked twice: on the collapsed tile grid the generator reports (``params["tiles"]``)
and, independently, on the rendered heights (which know nothing of tiles).
"""

from __future__ import annotations

import collections
import itertools
import json
from functools import cache

import numpy as np
import pytest

from vamos_sim.terrain import WfcConfig, generate, get_kind, kinds
from vamos_sim.terrain._terrain import Terrain
from vamos_sim.terrain._wfc import DIRECTIONS, Tile, parse_tile, rules, tile_set
from vamos_sim.terrain._wfc_solver import (
    OFFSETS,
    WfcContradiction,
    initial_domains,
    opposite,
    propagate,
    solve,
)

SEEDS = range(200)
N = 40  # cells per 2 m tile at 0.05 m
TOL = 1e-5  # float32 rounding of heights of ~1 m


@cache
def terrain(seed: int) -> Terrain:
    return generate("wfc", seed=seed)


def tile_grid(t: Terrain) -> list[list[Tile]]:
    return [[parse_tile(name) for name in row] for row in t.params["tiles"]]


def box_mask(t: Terrain) -> np.ndarray:
    """(rows, cols) bool: the cells under a box, from the reported box rectangles."""
    mask = np.zeros(t.shape, dtype=bool)
    for box in t.params["boxes"]:
        for x0, y0, x1, y1 in box["rects"]:
            c0, r0, c1, r1 = (round(v / t.cell_size) for v in (x0, y0, x1, y1))
            mask[r0:r1, c0:c1] = True
    return mask


def edge_cells(i: int, j: int, d: int) -> tuple[slice | int, slice | int]:
    """Index of the line of cells of tile (i, j) along its side d."""
    rows, cols = slice(i * N, (i + 1) * N), slice(j * N, (j + 1) * N)
    return [
        (rows, (j + 1) * N - 1),
        ((i + 1) * N - 1, cols),
        (rows, j * N),
        (i * N, cols),
    ][d]


def neighbours(grid: list[list[Tile]]):
    """Every (i, j, d, neighbour tile or None at the border) of the grid."""
    for i, row in enumerate(grid):
        for j, _ in enumerate(row):
            for d, (di, dj) in enumerate(OFFSETS):
                ni, nj = i + di, j + dj
                inside = 0 <= ni < len(grid) and 0 <= nj < len(row)
                yield i, j, d, (grid[ni][nj] if inside else None), (ni, nj)


def test_wfc_is_registered_between_ramp_and_mounds() -> None:
    names = kinds()
    assert names.index("ramp") < names.index("wfc") < names.index("mounds")
    assert get_kind("wfc").config_type is WfcConfig


# ----------------------------------------------------------------------------- the solver


def chain_rules(t: int) -> tuple[np.ndarray, np.ndarray]:
    """Tile k may only have tile k + 1 on its +x side (and k - 1 on its -x side); y is free."""
    compat = np.zeros((4, t, t), dtype=bool)
    for k in range(t - 1):
        compat[0, k, k + 1] = True
        compat[2, k + 1, k] = True
    compat[1] = compat[3] = True
    return compat, np.ones((4, t), dtype=bool)


def test_propagation_forces_the_neighbours_of_a_collapse() -> None:
    compat, border = chain_rules(4)
    dom = initial_domains((1, 3), border)
    assert propagate(dom, compat, [(0, 0), (0, 1), (0, 2)])
    # Arc consistency alone: the first cell cannot be 2 or 3 (no room to its east), etc.
    assert dom[0].tolist() == [
        [True, True, False, False],
        [False, True, True, False],
        [False, False, True, True],
    ]
    dom[0, 0] = [False, True, False, False]  # collapse the first cell to tile 1
    assert propagate(dom, compat, [(0, 0)])
    assert dom[0].argmax(axis=1).tolist() == [1, 2, 3]
    assert dom[0].sum(axis=1).tolist() == [1, 1, 1]


def test_propagation_reports_a_contradiction() -> None:
    compat, border = chain_rules(3)
    dom = initial_domains((1, 3), border)
    dom[0, 0] = [False, False, True]  # tile 2 has nothing that may follow it
    assert not propagate(dom, compat, [(0, 0)])


def trap_rules() -> tuple[np.ndarray, np.ndarray]:
    """2 x 2 problem: tiles 0, 1 alternate both ways; tile 2 ('T') survives arc consistency
    everywhere but lies in no solution (T needs T beside it along x and 0 beside it along y,
    which closes an odd cycle)."""
    h = {(0, 1), (1, 0), (2, 2)}  # allowed (west, east) pairs
    v = {(0, 1), (1, 0), (2, 0), (0, 2)}  # allowed (south, north) pairs
    compat = np.zeros((4, 3, 3), dtype=bool)
    for a, b in h:
        compat[0, a, b] = compat[2, b, a] = True
    for a, b in v:
        compat[1, a, b] = compat[3, b, a] = True
    return compat, np.ones((4, 3), dtype=bool)


def valid(tiles: np.ndarray, compat: np.ndarray, border: np.ndarray) -> bool:
    rows, cols = tiles.shape
    for r, c in itertools.product(range(rows), range(cols)):
        for d, (dr, dc) in enumerate(OFFSETS):
            nr, nc = r + dr, c + dc
            if 0 <= nr < rows and 0 <= nc < cols:
                if not compat[d, tiles[r, c], tiles[nr, nc]]:
                    return False
            elif not border[d, tiles[r, c]]:
                return False
    return True


def test_trap_survives_arc_consistency() -> None:
    compat, border = trap_rules()
    dom = initial_domains((2, 2), border)
    assert propagate(dom, compat, [(0, 0), (0, 1), (1, 0), (1, 1)])
    assert dom[..., 2].all()  # so only search can find out
    solutions = [
        s
        for s in itertools.product(range(3), repeat=4)
        if valid(np.array(s).reshape(2, 2), compat, border)
    ]
    assert solutions and all(2 not in s for s in solutions)


@pytest.mark.parametrize("seed", range(10))
def test_contradiction_is_resolved_by_backtracking(seed: int) -> None:
    compat, border = trap_rules()
    weights = np.array([1.0, 1.0, 1e9])  # the first collapse all but surely picks the trap
    tiles, stats = solve((2, 2), compat, border, weights, np.random.default_rng(seed))
    assert valid(tiles, compat, border)
    assert 2 not in tiles
    assert stats.backtracks >= 1
    assert stats.restarts == 0


def test_contradiction_is_resolved_by_restart_when_backtracking_is_off() -> None:
    compat, border = trap_rules()
    weights = np.array([1.0, 1.0, 1.0])
    restarts = []
    for seed in range(20):
        tiles, stats = solve(
            (2, 2),
            compat,
            border,
            weights,
            np.random.default_rng(seed),
            max_backtracks=0,
            max_restarts=100,
        )
        assert valid(tiles, compat, border)
        restarts.append(stats.restarts)
    assert max(restarts) >= 1 and min(restarts) == 0


def test_unsolvable_rules_raise_after_bounded_attempts() -> None:
    compat, border = trap_rules()
    weights = np.array([0.0, 0.0, 1.0])  # only ever tries the trap first
    with pytest.raises(WfcContradiction, match="no tiling found in 4 attempts"):
        solve(
            (2, 2),
            compat,
            border,
            weights,
            np.random.default_rng(0),
            max_backtracks=0,
            max_restarts=3,
        )
    none = np.zeros((4, 3, 3), dtype=bool)
    with pytest.raises(WfcContradiction, match="admit no tiling"):
        solve((2, 2), none, border, weights, np.random.default_rng(0))


@pytest.mark.parametrize("case", range(30))
def test_solver_matches_brute_force_on_random_small_problems(case: int) -> None:
    gen = np.random.default_rng(1000 + case)
    t = 3
    compat = np.zeros((4, t, t), dtype=bool)
    compat[0] = gen.random((t, t)) < 0.5
    compat[1] = gen.random((t, t)) < 0.5
    compat[2], compat[3] = compat[0].T, compat[1].T
    border = gen.random((4, t)) < 0.8
    shape = (2, 3)
    solutions = {
        s
        for s in itertools.product(range(t), repeat=6)
        if valid(np.array(s).reshape(shape), compat, border)
    }
    try:
        tiles, _ = solve(shape, compat, border, np.ones(t), gen, max_backtracks=10_000)
    except WfcContradiction:
        assert not solutions
    else:
        assert tuple(tiles.ravel().tolist()) in solutions


def test_solver_rejects_one_sided_rules() -> None:
    compat, border = trap_rules()
    compat[0, 0, 0] = True  # without the matching compat[2, 0, 0]
    with pytest.raises(ValueError, match="transpose"):
        solve((2, 2), compat, border, np.ones(3), np.random.default_rng(0))


# ------------------------------------------------------------------- the tile rule set


def test_rule_table_is_symmetric_and_matches_the_stated_rules() -> None:
    tiles = tile_set(3)
    compat, border = rules(3)
    index = {t.name: k for k, t in enumerate(tiles)}

    def fits(a: str, d: int, b: str) -> bool:
        return bool(compat[d, index[a], index[b]])

    assert fits("stairs:+x:0", 0, "flat:1") and fits("stairs:+x:0", 2, "flat:0")
    assert not fits("stairs:+x:0", 0, "flat:0")  # the top is at level 1
    assert not fits("stairs:+x:0", 0, "box:1")  # stairs lead to stairs or flat only
    assert not fits("stairs:+x:0", 0, "ramp:+x:1")
    assert fits("stairs:+x:0", 0, "stairs:+x:1")  # one long staircase
    assert fits("stairs:+x:0", 0, "stairs:-x:0")  # two flights meeting at the top
    assert not fits("stairs:+x:0", 0, "box:wall-x:1")  # never a wall at the end of a run
    assert fits("stairs:+x:0", 1, "stairs:+x:0") and fits("ramp:+x:0", 1, "ramp:+x:0")
    assert not fits("stairs:+x:0", 1, "ramp:+x:0")  # a sideways ledge of up to one rise
    assert not fits("stairs:+x:0", 1, "stairs:+x:1") and not fits("stairs:+x:0", 1, "stairs:-x:0")
    assert fits("stairs:+x:0", 1, "box:wall-y:2")  # a wall beside the stairs
    assert not fits("stairs:+x:0", 1, "flat:0") and not fits("stairs:+x:0", 1, "flat:1")
    assert fits("flat:0", 0, "box:1") is False and fits("flat:1", 0, "box:1")
    assert fits("flat:0", 0, "box:wall-x:2")  # walls separate levels
    assert not border[0, index["stairs:+x:0"]] and border[1, index["stairs:+x:0"]]


# ---------------------------------------------------------- the rules on 200 generated seeds


def test_tile_grid_rules_hold_on_200_seeds() -> None:
    for seed in SEEDS:
        t = terrain(seed)
        grid = tile_grid(t)
        assert len(grid) == 5 and all(len(row) == 5 for row in grid)
        for _i, _j, d, other, _ in neighbours(grid):
            tile = grid[_i][_j]
            if tile.kind not in ("stairs", "ramp") or d % 2 != tile.direction % 2:
                continue
            # Along the run: never the border, only the same kind of run or flat ground.
            assert other is not None, (seed, tile)
            assert other.kind in (tile.kind, "flat"), (seed, tile, other)
            end_level = tile.level + 1 if d == tile.direction else tile.level
            if other.kind == "flat":
                assert other.level == end_level, (seed, tile, other)
            else:  # a run continues, or two runs meet at their tops / bottoms
                assert end_level in (other.level, other.level + 1), (seed, tile, other)


def test_rendered_heights_obey_the_rules_on_200_seeds() -> None:
    for seed in SEEDS:
        t = terrain(seed)
        h = t.heights.astype(np.float64)
        grid = tile_grid(t)
        levels = np.array(t.params["level_heights"])
        rises = np.array(t.params["step_rises"])
        boxed = box_mask(t)
        assert t.shape == (200, 200) and t.cell_size == 0.05
        assert levels[0] == 0.0 and np.all(np.diff(levels) >= 0.25 - 1e-12)
        assert np.all((rises >= 0.05 - 1e-12) & (rises <= 0.12 + 1e-12))  # 5 treads per level
        for i, j, d, other, (ni, nj) in neighbours(grid):
            if other is None:
                continue
            mine, theirs = h[edge_cells(i, j, d)], h[edge_cells(ni, nj, opposite(d))]
            walk = ~boxed[edge_cells(i, j, d)] & ~boxed[edge_cells(ni, nj, opposite(d))]
            # Walkable neighbours agree at their shared edge within one step (a stair's first
            # riser stands on the low edge; a ramp is half a cell off its end heights).
            gap = np.abs(mine - theirs)[walk]
            assert np.all(gap <= rises.max() + TOL), (seed, i, j, d, gap.max())
            tile = grid[i][j]
            runs = ("stairs", "ramp")
            if tile.kind in runs and d % 2 != tile.direction % 2 and other.kind in runs:
                # Runs side by side: the same kind, level and climb, so no ledge anywhere along
                # the shared side.
                assert other.kind == tile.kind and other.direction == tile.direction
                assert np.array_equal(mine, theirs), (seed, i, j, d)
            if tile.kind in ("flat", "box") and other.kind in ("flat", "box"):
                assert np.array_equal(mine[walk], theirs[walk]), (seed, i, j, d)
            if tile.kind == "stairs" and d == tile.direction:
                # The tile at the top of the stairs is exactly at the height of the top tread;
                # a flight that goes on up starts one of its own rises higher.
                top = h[edge_cells(i, j, d)]
                assert np.allclose(top, levels[tile.level + 1], atol=TOL)
                if other.kind == "stairs" and other.direction == tile.direction:
                    top = top + rises[other.level]
                assert np.allclose(theirs[walk], top[walk], atol=TOL), (seed, i, j)
            if tile.kind == "ramp" and d == tile.direction and other.kind == "flat":
                # The plane reaches the top level on the edge: half a cell past the last centre.
                half_cell = (levels[tile.level + 1] - levels[tile.level]) / 2.0 * 0.025
                assert np.allclose(theirs, levels[tile.level + 1], atol=TOL)
                assert np.allclose(mine + half_cell, theirs, atol=TOL), (seed, i, j)


def test_tiles_render_as_their_kind_on_200_seeds() -> None:
    for seed in SEEDS:
        t = terrain(seed)
        h = t.heights.astype(np.float64)
        grid = tile_grid(t)
        levels = np.array(t.params["level_heights"])
        boxed = box_mask(t)
        for i, row in enumerate(grid):
            for j, tile in enumerate(row):
                block = h[i * N : (i + 1) * N, j * N : (j + 1) * N]
                ground = ~boxed[i * N : (i + 1) * N, j * N : (j + 1) * N]
                if tile.kind in ("flat", "box"):
                    assert np.allclose(block[ground], levels[tile.level], atol=TOL)
                    assert (tile.kind == "box") == (not ground.all()), (seed, tile)
                    continue
                # Profile from the low edge to the high edge, averaged across the run.
                prof = block.mean(axis=0 if tile.direction % 2 == 0 else 1)
                prof = prof if tile.direction < 2 else prof[::-1]
                lo, hi = levels[tile.level], levels[tile.level + 1]
                if tile.kind == "stairs":  # 5 treads of 0.4 m (8 cells), one even rise
                    treads = prof.reshape(5, 8)
                    assert np.allclose(treads, treads[:, :1], atol=TOL)
                    steps = np.diff(np.concatenate([[lo], treads[:, 0]]))
                    assert np.allclose(steps, (hi - lo) / 5, atol=TOL)
                else:  # a plane from lo to hi
                    slope = np.diff(prof) / t.cell_size
                    assert np.allclose(slope, (hi - lo) / 2.0, atol=1e-3)
                    assert 0.125 - 1e-9 <= (hi - lo) / 2.0 <= 0.3 + 1e-9


def test_boxes_stand_above_all_the_ground_they_touch_on_200_seeds() -> None:
    for seed in SEEDS:
        t = terrain(seed)
        grid = tile_grid(t)
        levels = t.params["level_heights"]
        boxes = {tuple(b["tile"]): b for b in t.params["boxes"]}
        assert set(boxes) == {
            (i, j) for i, row in enumerate(grid) for j, x in enumerate(row) if x.kind == "box"
        }
        for (i, j), box in boxes.items():
            tile = grid[i][j]
            ground = [levels[tile.level]]
            for w in tile.walls:
                ni, nj = i + OFFSETS[w][0], j + OFFSETS[w][1]
                if 0 <= ni < 5 and 0 <= nj < 5:
                    ground.append(levels[grid[ni][nj].top_level])
            height = box["top"] - max(ground)
            assert 0.1 - 1e-9 <= height <= 0.5 + 1e-9, (seed, tile, height)
            for x0, y0, x1, y1 in box["rects"]:
                assert 2 * j <= x0 < x1 <= 2 * j + 2 and 2 * i <= y0 < y1 <= 2 * i + 2
                w_, d_ = x1 - x0, y1 - y0
                if not tile.walls:  # free-standing: 0.4 .. 1.2 m, 0.2 m from every edge
                    assert 0.4 - 1e-9 <= min(w_, d_) and max(w_, d_) <= 1.2 + 1e-9
                    assert x0 >= 2 * j + 0.2 - 1e-9 and x1 <= 2 * j + 1.8 + 1e-9
                else:  # a wall spans its whole side
                    assert max(w_, d_) == pytest.approx(2.0)


def test_all_tile_types_orientations_and_levels_occur_across_seeds() -> None:
    seen: collections.Counter[str] = collections.Counter()
    per_terrain: collections.Counter[str] = collections.Counter()
    for seed in SEEDS:
        tiles = [x for row in tile_grid(terrain(seed)) for x in row]
        kinds_here = set()
        for x in tiles:
            seen[x.kind] += 1
            seen[f"level{x.level}"] += 1
            if x.kind in ("stairs", "ramp"):
                seen[f"{x.kind}{DIRECTIONS[x.direction]}"] += 1
            if x.walls:
                seen[f"walls{len(x.walls)}"] += 1
            kinds_here.add(x.kind)
        for k in kinds_here:
            per_terrain[k] += 1
    for kind in ("flat", "box", "stairs", "ramp"):
        assert seen[kind] >= 0.05 * 25 * len(SEEDS), (kind, seen)  # each >= 5 % of all tiles
    for run in ("stairs", "ramp"):
        for d in DIRECTIONS:
            assert seen[f"{run}{d}"] > 0, (run, d)
    assert seen["walls1"] > 0 and seen["walls2"] > 0
    assert all(seen[f"level{k}"] > 0 for k in range(3))
    assert per_terrain["stairs"] >= 0.4 * len(SEEDS)  # stairs in at least 40 % of terrains
    assert per_terrain["ramp"] >= 0.3 * len(SEEDS)


def test_every_terrain_is_a_stair_or_ramp_environment_on_200_seeds() -> None:
    # The paper's procedural terrains are "stair and ramp environments": min_runs = 1 (default).
    for seed in SEEDS:
        assert any(x.kind in ("stairs", "ramp") for row in tile_grid(terrain(seed)) for x in row)
    # Without the constraint, WFC alone leaves some terrains with neither.
    without = [
        any(n.split(":")[0] in ("stairs", "ramp") for row in t.params["tiles"] for n in row)
        for t in (generate("wfc", seed=s, min_runs=0, cell_size=0.2) for s in range(60))
    ]
    assert 0 < sum(without) < len(without)
    many = generate("wfc", seed=1, min_runs=4, cell_size=0.2)
    assert sum(n.split(":")[0] in ("stairs", "ramp") for r in many.params["tiles"] for n in r) >= 4


def test_same_seed_same_terrain_other_seed_differs() -> None:
    a, b = generate("wfc", seed=7), generate("wfc", seed=7)
    assert np.array_equal(a.heights, b.heights) and a.params == b.params
    assert a.heights.dtype == np.float32 and a.seed == 7 and a.kind == "wfc"
    assert not np.array_equal(a.heights, generate("wfc", seed=8).heights)
    json.dumps(a.params)  # the manifest stores params as JSON


def test_overrides_and_difficulty() -> None:
    small = generate("wfc", seed=3, grid_shape=(2, 3), cell_size=0.1)
    assert small.shape == (40, 60)
    easy = generate("wfc", seed=3, difficulty=0.0)
    assert np.allclose(np.diff(easy.params["level_heights"]), 0.25)
    flat = generate("wfc", seed=3, n_levels=1, weight_box=0.0, weight_wall=0.0, min_runs=0)
    assert np.all(flat.heights == 0.0)
    assert get_kind("wfc").at_difficulty(WfcConfig(), 0.5).level_rise == pytest.approx(
        (0.25, 0.425)
    )


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("n_levels", 0, r"WfcConfig.n_levels must be in \[1, 16\]"),
        ("level_rise", (0.5, 0.2), "WfcConfig.level_rise must be a"),
        ("tile_size", 2.1, "WfcConfig.tile_size"),
        ("step_run", 0.3, "whole, positive number of step_run"),
        ("grid_shape", (5,), "WfcConfig.grid_shape"),
        ("weight_flat", -1.0, "WfcConfig.weight_flat"),
        ("box_margin", 1.0, "WfcConfig.box_margin"),
        ("min_runs", 5, r"WfcConfig.min_runs must be in \[0, 4\]"),
        ("n_levels", 1, "WfcConfig.min_runs = 1 needs runs to exist: n_levels >= 2"),
    ],
)
def test_bad_config_names_the_field(field: str, value: object, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        WfcConfig(**{field: value})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="at least one of weight_"):
        WfcConfig(weight_flat=0, weight_box=0, weight_wall=0, weight_stairs=0, weight_ramp=0)
