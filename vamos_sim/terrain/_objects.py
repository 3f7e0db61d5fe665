"""Objects on flat ground: boxes and clutter (families of the ``affordance_mix`` preset that
the paper's five kinds lack).

- boxes: a few flat-topped rectangular boxes, each rotated by its own yaw, their heights
  log-uniform (as many low kerb-like boxes a car's limit lies among as tall ones);
- clutter: many small objects (boxes and discs) scattered over flat ground, as on a floor or a
  yard: low ones a robot rolls or steps over, taller ones it stalls against.

A cell belongs to an object when its centre lies inside it; where objects overlap the taller
wins. Pure functions of ``(cfg, rng)``: every number drawn from ``rng``, in a fixed order.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vamos_sim.terrain._checks import check_difficulty, check_number, check_range, grid_shape
from vamos_sim.terrain._lines import (
    MAX_FEATURE_HEIGHT,
    MAX_FEATURE_WIDTH,
    FieldConfig,
    check_counts,
    draw,
    draw_count,
    draw_log,
    upper_at,
)
from vamos_sim.terrain._registry import TerrainKind, register
from vamos_sim.terrain._terrain import Terrain

#: Most objects on one terrain a config accepts.
MAX_OBJECTS = 500


@dataclass(frozen=True, kw_only=True)
class _ObjectsConfig(FieldConfig):
    """What scattered objects share: the margin their centres keep from the edge."""

    margin: float = 1.0
    """Object centres lie at least this far from every edge, metres, in [0, 5]. Default 1 m."""

    def __post_init__(self) -> None:
        super().__post_init__()
        name = type(self).__name__
        check_number(name, "margin", self.margin, 0.0, 0.5 * min(self.size_x, self.size_y), "m")


@dataclass(frozen=True, kw_only=True)
class BoxesConfig(_ObjectsConfig):
    """Boxes: a few flat-topped rotated boxes on flat ground."""

    n_boxes: tuple[int, int] = (3, 8)
    """``(low, high)`` of the number of boxes, drawn uniformly (both ends included), within
    [1, 500]. Default 3-8."""
    side: tuple[float, float] = (0.3, 2.0)
    """``(low, high)`` of the uniform distribution of each side of a box's footprint, metres,
    within (0, 10]. Default U(0.3, 2.0) m."""
    height: tuple[float, float] = (0.05, 0.5)
    """``(low, high)`` of the log-uniform distribution of each box's height, metres, within
    (0, 5]. Default 0.05-0.5 m (log-uniform: half the boxes below 0.16 m, where the robots'
    limits lie)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        name = type(self).__name__
        check_counts(name, "n_boxes", self.n_boxes, most=MAX_OBJECTS)
        check_range(name, "side", self.side, 1e-3, MAX_FEATURE_WIDTH, "m")
        check_range(name, "height", self.height, 1e-3, MAX_FEATURE_HEIGHT, "m")


@dataclass(frozen=True, kw_only=True)
class ClutterConfig(_ObjectsConfig):
    """Clutter: many small boxes and discs scattered over flat ground."""

    margin: float = 0.5
    """Object centres lie at least this far from every edge, metres, in [0, 5]. Default 0.5 m."""
    n_objects: tuple[int, int] = (15, 50)
    """``(low, high)`` of the number of objects, drawn uniformly (both ends included), within
    [1, 500]. Default 15-50 (0.15-0.5 an m^2 over the 10 m x 10 m terrain)."""
    size: tuple[float, float] = (0.1, 0.6)
    """``(low, high)`` of the uniform distribution of an object's size (a box's side, a disc's
    diameter), metres, within (0, 10]. Default U(0.1, 0.6) m."""
    height: tuple[float, float] = (0.02, 0.3)
    """``(low, high)`` of the log-uniform distribution of an object's height, metres, within
    (0, 5]. Default 0.02-0.3 m."""

    def __post_init__(self) -> None:
        super().__post_init__()
        name = type(self).__name__
        check_counts(name, "n_objects", self.n_objects, most=MAX_OBJECTS)
        check_range(name, "size", self.size, 1e-3, MAX_FEATURE_WIDTH, "m")
        check_range(name, "height", self.height, 1e-3, MAX_FEATURE_HEIGHT, "m")


def _centres(cfg: FieldConfig) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Cell-centre coordinates (x (1, cols), y (rows, 1)), metres, terrain frame."""
    rows, cols = grid_shape(type(cfg).__name__, cfg.size_x, cfg.size_y, cfg.cell_size)
    x = (np.arange(cols, dtype=np.float64) + 0.5) * float(cfg.cell_size)
    y = (np.arange(rows, dtype=np.float64) + 0.5) * float(cfg.cell_size)
    return x[None, :], y[:, None]


def _centre(cfg: _ObjectsConfig, rng: np.random.Generator) -> tuple[float, float]:
    """An object's centre, uniform over the terrain less ``margin`` on every side, metres."""
    m = float(cfg.margin)
    return float(rng.uniform(m, cfg.size_x - m)), float(rng.uniform(m, cfg.size_y - m))


def _box(
    x: NDArray[np.float64],
    y: NDArray[np.float64],
    centre: tuple[float, float],
    sides: tuple[float, float],
    yaw: float,
) -> NDArray[np.bool_]:
    """(rows, cols): cell centres inside the box of ``sides`` (metres) at ``centre`` rotated by
    ``yaw`` radians."""
    dx, dy = x - centre[0], y - centre[1]
    c, s = math.cos(yaw), math.sin(yaw)
    u, v = dx * c + dy * s, -dx * s + dy * c
    return np.asarray((np.abs(u) < 0.5 * sides[0]) & (np.abs(v) < 0.5 * sides[1]))


def generate_boxes(cfg: BoxesConfig, rng: np.random.Generator) -> Terrain:
    """Flat ground (0 m) with ``n_boxes`` boxes (kind ``"boxes"``).

    Draws the count, then per box its centre, two sides, yaw (U(0, 90) deg) and height.
    ``params``: ``boxes`` (``[{x, y, sides, yaw_deg, height}]``, m, terrain frame).
    """
    x, y = _centres(cfg)
    heights = np.zeros((y.shape[0], x.shape[1]))
    boxes = []
    for _ in range(draw_count(cfg.n_boxes, rng)):
        centre = _centre(cfg, rng)
        sides = (draw(cfg.side, rng), draw(cfg.side, rng))
        yaw = float(rng.uniform(0.0, 90.0))
        height = draw_log(cfg.height, rng)
        inside = _box(x, y, centre, sides, math.radians(yaw))
        heights = np.maximum(heights, np.where(inside, height, 0.0))
        boxes.append(
            {"x": centre[0], "y": centre[1], "sides": list(sides), "yaw_deg": yaw, "height": height}
        )
    return Terrain(
        heights.astype(np.float32), float(cfg.cell_size), kind="boxes", params={"boxes": boxes}
    )


def generate_clutter(cfg: ClutterConfig, rng: np.random.Generator) -> Terrain:
    """Flat ground (0 m) with ``n_objects`` small objects (kind ``"clutter"``).

    Draws the count, then per object its shape (box or disc, 1/2 each), centre, size, height
    and (a box's) yaw. ``params``: ``objects`` (the count), ``boxes`` / ``discs`` (how many of
    each), ``max_height`` (m).
    """
    x, y = _centres(cfg)
    heights = np.zeros((y.shape[0], x.shape[1]))
    n = draw_count(cfg.n_objects, rng)
    boxes = 0
    for _ in range(n):
        is_box = bool(rng.random() < 0.5)
        centre = _centre(cfg, rng)
        size = draw(cfg.size, rng)
        height = draw_log(cfg.height, rng)
        if is_box:
            yaw = float(rng.uniform(0.0, 0.5 * math.pi))
            inside = _box(x, y, centre, (size, size), yaw)
            boxes += 1
        else:
            inside = (x - centre[0]) ** 2 + (y - centre[1]) ** 2 < (0.5 * size) ** 2
        heights = np.maximum(heights, np.where(inside, height, 0.0))
    params = {"objects": n, "boxes": boxes, "discs": n - boxes, "max_height": float(heights.max())}
    return Terrain(heights.astype(np.float32), float(cfg.cell_size), kind="clutter", params=params)


def boxes_at_difficulty(cfg: BoxesConfig, difficulty: float) -> BoxesConfig:
    """Difficulty ``d`` -> height range ``(low, low + d * (high - low))``: d = 0 gives 0.05 m
    boxes only, d = 1 the full 0.05-0.5 m."""
    d = check_difficulty(difficulty)
    return dataclasses.replace(cfg, height=upper_at(cfg.height, d))


def clutter_at_difficulty(cfg: ClutterConfig, difficulty: float) -> ClutterConfig:
    """Difficulty ``d`` -> height range ``(low, low + d * (high - low))``: d = 0 gives 0.02 m
    objects only, d = 1 the full 0.02-0.3 m."""
    d = check_difficulty(difficulty)
    return dataclasses.replace(cfg, height=upper_at(cfg.height, d))


BOXES = register(
    TerrainKind(
        name="boxes",
        generate=generate_boxes,
        config_type=BoxesConfig,
        at_difficulty=boxes_at_difficulty,
    )
)
CLUTTER = register(
    TerrainKind(
        name="clutter",
        generate=generate_clutter,
        config_type=ClutterConfig,
        at_difficulty=clutter_at_difficulty,
    )
)
