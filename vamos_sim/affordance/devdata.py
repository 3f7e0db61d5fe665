"""Small labelled data for development and tests, in the data set's column layout.

``rollout_columns`` labels random starts with the robot's own controller (``label_rollouts``,
MuJoCo physics); ``geometric_columns`` labels them with a purely geometric rule (no physics:
a fast, known ground truth for learning tests). Both return ``(columns, terrain_accessor)`` with
the columns ``vamos_sim.data.load_dataset`` gives (``terrain_index, kind, x, y, heading_bin,
heading, success, valid, cause, returns, duration_s``), so training code cannot tell them apart.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vamos_sim.terrain import Terrain

Columns = dict[str, NDArray[Any]]
TerrainOf = Callable[[int], Terrain]
Rows = tuple[NDArray[Any], ...]
"""One terrain's labelled rows: (xy (n, 2) metres, heading bins (n,), success, cause, returns,
duration_s), each (n,)."""


def random_starts(
    terrain: Terrain, n: int, rng: np.random.Generator, margin_m: float = 1.0
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """(n, 2) start positions at least ``margin_m`` from the edges and (n,) heading bins 0..7."""
    sx, sy = terrain.size
    xy = np.column_stack(
        [rng.uniform(margin_m, sx - margin_m, n), rng.uniform(margin_m, sy - margin_m, n)]
    )
    return xy, rng.integers(0, 8, n).astype(np.int64)


def _columns(terrains: Sequence[Terrain], rows: list[Rows]) -> tuple[Columns, TerrainOf]:
    """The data set's columns of ``rows[i]``, terrain ``i``'s rows, and the terrain accessor."""
    parts = [[np.asarray(v) for v in r] for r in rows]
    xy, bins, success, cause, returns, duration = (list(c) for c in zip(*parts, strict=True))
    t_index = [np.full(len(b), i) for i, b in enumerate(bins)]
    kinds = [t.kind for t in terrains]
    p = np.concatenate(xy)
    b = np.concatenate(bins)
    cols = {
        "terrain_index": np.concatenate(t_index),
        "kind": np.concatenate([np.full(len(t), k) for t, k in zip(t_index, kinds, strict=True)]),
        "x": p[:, 0],
        "y": p[:, 1],
        "heading_bin": b,
        "heading": b * (math.pi / 4),
        "success": np.concatenate(success),
        "valid": np.concatenate(cause) != "invalid",
        "cause": np.concatenate(cause),
        "returns": np.concatenate(returns),
        "duration_s": np.concatenate(duration),
    }
    return cols, lambda i: terrains[i]


def rollout_columns(
    robot: str, terrains: Sequence[Terrain], n_per_terrain: int, *, seed: int
) -> tuple[Columns, TerrainOf]:
    """Rollouts of ``robot``'s own controller from random starts on each terrain, labelled."""
    from vamos_sim.data import label_rollouts

    rng = np.random.default_rng(seed)
    rows: list[Rows] = []
    for i, ter in enumerate(terrains):
        xy, b = random_starts(ter, n_per_terrain, rng)
        lab = label_rollouts(robot, ter, xy, b * (math.pi / 4), seed=seed + i)
        rows.append((xy, b, lab.success, lab.cause, lab.returns, lab.duration_s))
    return _columns(terrains, rows)


def geometric_success(
    terrain: Terrain,
    xy: NDArray[np.float64],
    headings: NDArray[np.float64],
    *,
    length_m: float = 3.0,
    step_m: float = 0.1,
    max_rise_m: float = 0.04,
) -> NDArray[np.bool_]:
    """A known rule: success iff no rise or drop over ``step_m`` along the straight path of
    ``length_m`` exceeds ``max_rise_m`` (0.04 m per 0.1 m: slopes under 0.4, no step > 4 cm)."""
    s = np.arange(0.0, length_m + 1e-9, step_m)
    d = np.column_stack([np.cos(headings), np.sin(headings)])
    path = xy[:, None, :] + s[None, :, None] * d[:, None, :]
    z = terrain.height_at(path)
    out: NDArray[np.bool_] = np.abs(np.diff(z, axis=1)).max(axis=1) <= max_rise_m
    return out


def geometric_columns(
    terrains: Sequence[Terrain], n_per_terrain: int, *, seed: int, **rule: float
) -> tuple[Columns, TerrainOf]:
    """Random starts labelled by :func:`geometric_success` (returns -1 / 0, cause wall/timeout)."""
    rng = np.random.default_rng(seed)
    rows: list[Rows] = []
    for ter in terrains:
        xy, b = random_starts(ter, n_per_terrain, rng)
        ok = geometric_success(ter, xy, b.astype(np.float64) * (math.pi / 4), **rule)
        cause = np.where(ok, "timeout", "wall")
        rows.append((xy, b, ok, cause, np.where(ok, 0.0, -1.0), np.where(ok, 3.0, 1.0)))
    return _columns(terrains, rows)
