"""Features along straight lines across flat ground: isolated steps and kerbs, ditches, walls
with gaps (the families of the ``affordance_mix`` preset that the paper's five kinds lack).

Each terrain is flat ground (height 0) crossed by a few straight features, all parallel to one
line through the terrain's middle at an angle drawn per terrain (``angle_deg``, measured from
+x to the feature's normal), so a rollout meets them square-on, obliquely or along them. A
feature's position is an offset along that normal from the terrain's centre, drawn in
``offset`` (so the features lie where the starts of a data set reach them within one horizon).
A cell belongs to a feature when its centre does (``s``: the centre's coordinate along the
normal, ``t``: along the feature):

- steps: edge ``k`` at ``s = b_k`` raises (or lowers) everything beyond it by ``rise_k``; two
  edges close together are a kerb or a raised strip (up, then down) or a double step;
- ditches: ``|s - c| < width / 2`` is ``depth`` below the ground, full length;
- walls: ``|s - c| < thickness / 2`` is ``height`` above the ground except in the wall's gaps,
  ``|t - g| < gap / 2`` (gaps within ``gap_span`` of the centre, where starts reach them).

Pure functions of ``(cfg, rng)``: every number drawn from ``rng``, in a fixed order.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vamos_sim.terrain._checks import (
    check_difficulty,
    check_int,
    check_number,
    check_range,
    grid_shape,
)
from vamos_sim.terrain._registry import TerrainKind, register
from vamos_sim.terrain._terrain import Terrain

#: Largest feature height or depth a config accepts, metres.
MAX_FEATURE_HEIGHT = 5.0
#: Largest feature width (ditch, gap, kerb spacing) a config accepts, metres.
MAX_FEATURE_WIDTH = 10.0
#: Most features of one kind on a terrain a config accepts.
MAX_FEATURES = 20


@dataclass(frozen=True, kw_only=True)
class FieldConfig:
    """The grid every feature terrain shares: flat ground of ``size_x`` x ``size_y`` metres."""

    size_x: float = 10.0
    """Terrain extent along x, metres. Default 10 m (as the paper's terrains)."""
    size_y: float = 10.0
    """Terrain extent along y, metres. Default 10 m."""
    cell_size: float = 0.05
    """Grid cell edge, metres. Default 0.05 m (200 x 200 cells for 10 m)."""

    def __post_init__(self) -> None:
        grid_shape(type(self).__name__, self.size_x, self.size_y, self.cell_size)


@dataclass(frozen=True, kw_only=True)
class _LineConfig(FieldConfig):
    """What features along lines share: their orientation and where they lie."""

    angle_deg: tuple[float, float] = (0.0, 180.0)
    """``(low, high)`` of the uniform distribution of the features' normal, degrees from +x,
    within [0, 360]. Default U(0, 180): every orientation (a line's normal and its opposite are
    the same line)."""
    offset: tuple[float, float] = (-2.5, 2.5)
    """``(low, high)`` of the uniform distribution of each feature's offset from the terrain's
    centre along the normal, metres, within [-10, 10]. Default U(-2.5, 2.5): within the part of
    a 10 m terrain that a 3 s rollout at 1 m/s from the starts of a data set reaches."""

    def __post_init__(self) -> None:
        super().__post_init__()
        name = type(self).__name__
        check_range(name, "angle_deg", self.angle_deg, 0.0, 360.0, "deg")
        check_range(name, "offset", self.offset, -MAX_FEATURE_WIDTH, MAX_FEATURE_WIDTH, "m")


@dataclass(frozen=True, kw_only=True)
class StepsConfig(_LineConfig):
    """Isolated steps and kerbs: flat ground cut by a few parallel step edges."""

    n_edges: tuple[int, int] = (1, 3)
    """``(low, high)`` of the number of step edges, drawn uniformly (both ends included), within
    [1, 20]. Default 1-3."""
    rise: tuple[float, float] = (0.05, 0.40)
    """``(low, high)`` of the log-uniform distribution of each edge's rise, metres, within
    (0, 5]; each edge goes up or down (beyond it, along the normal) with probability 1/2.
    Default 0.05-0.40 m, from a kerb a car rolls over to a ledge no robot here climbs;
    log-uniform, so that half the edges are below 0.14 m: Hound climbs ~0.06 m and rolls down
    ~0.1 m, Spot climbs and steps down ~0.2-0.25 m (measured on single steps)."""
    spacing: tuple[float, float] = (0.3, 3.0)
    """``(low, high)`` of the uniform distribution of the distance from one edge to the next,
    metres, within (0, 10]. Default U(0.3, 3.0) m: kerbs, raised strips, double steps."""

    def __post_init__(self) -> None:
        super().__post_init__()
        name = type(self).__name__
        check_counts(name, "n_edges", self.n_edges)
        check_range(name, "rise", self.rise, 1e-3, MAX_FEATURE_HEIGHT, "m")
        check_range(name, "spacing", self.spacing, 1e-3, MAX_FEATURE_WIDTH, "m")


@dataclass(frozen=True, kw_only=True)
class DitchesConfig(_LineConfig):
    """Ditches: flat ground cut by a few parallel trenches with vertical sides."""

    n_ditches: tuple[int, int] = (1, 2)
    """``(low, high)`` of the number of ditches, drawn uniformly (both ends included), within
    [1, 20]. Default 1-2."""
    width: tuple[float, float] = (0.1, 1.0)
    """``(low, high)`` of the uniform distribution of each ditch's width, metres, within
    (0, 10]. Default U(0.1, 1.0) m: from a crack a robot steps over to one it falls into."""
    depth: tuple[float, float] = (0.1, 0.5)
    """``(low, high)`` of the uniform distribution of each ditch's depth, metres, within
    [0, 5]. Default U(0.1, 0.5) m."""

    def __post_init__(self) -> None:
        super().__post_init__()
        name = type(self).__name__
        check_counts(name, "n_ditches", self.n_ditches)
        check_range(name, "width", self.width, 1e-3, MAX_FEATURE_WIDTH, "m")
        check_range(name, "depth", self.depth, 0.0, MAX_FEATURE_HEIGHT, "m")


@dataclass(frozen=True, kw_only=True)
class WallsConfig(_LineConfig):
    """Walls with gaps: flat ground crossed by a few parallel walls no robot here passes over,
    each with gaps it may pass through."""

    offset: tuple[float, float] = (-2.0, 2.0)
    """``(low, high)`` of each wall's offset from the centre along the normal, metres, within
    [-10, 10]. Default U(-2, 2) m."""
    n_walls: tuple[int, int] = (1, 2)
    """``(low, high)`` of the number of walls, drawn uniformly (both ends included), within
    [1, 20]. Default 1-2."""
    height: tuple[float, float] = (0.6, 1.2)
    """``(low, high)`` of the uniform distribution of each wall's height, metres, within
    [0, 5]. Default U(0.6, 1.2) m: above what Spot or Hound climbs."""
    thickness: tuple[float, float] = (0.1, 0.4)
    """``(low, high)`` of the uniform distribution of each wall's thickness, metres, within
    (0, 10]. Default U(0.1, 0.4) m."""
    n_gaps: tuple[int, int] = (1, 2)
    """``(low, high)`` of the number of gaps per wall, drawn uniformly, within [0, 20]. Default
    1-2."""
    gap: tuple[float, float] = (0.3, 1.6)
    """``(low, high)`` of the uniform distribution of each gap's width, metres, within (0, 10].
    Default U(0.3, 1.6) m: narrower than either robot to wide enough for both."""
    gap_span: float = 3.0
    """Gap centres lie within this distance of the terrain's centre along the wall, metres, in
    [0, 10]. Default 3 m."""

    def __post_init__(self) -> None:
        super().__post_init__()
        name = type(self).__name__
        check_counts(name, "n_walls", self.n_walls)
        check_range(name, "height", self.height, 0.0, MAX_FEATURE_HEIGHT, "m")
        check_range(name, "thickness", self.thickness, 1e-3, MAX_FEATURE_WIDTH, "m")
        check_counts(name, "n_gaps", self.n_gaps, least=0)
        check_range(name, "gap", self.gap, 1e-3, MAX_FEATURE_WIDTH, "m")
        check_number(name, "gap_span", self.gap_span, 0.0, MAX_FEATURE_WIDTH, "m")


def check_counts(
    owner: str, name: str, value: object, *, least: int = 1, most: int = MAX_FEATURES
) -> tuple[int, int]:
    """``(low, high)`` whole numbers with ``least <= low <= high <= most``, else ``ValueError``."""
    pair = value if isinstance(value, tuple | list) and len(value) == 2 else (None, None)
    lo = check_int(owner, name + "[0]", pair[0], least, most)
    hi = check_int(owner, name + "[1]", pair[1], lo, most)
    return lo, hi


def draw_count(bounds: tuple[int, int], rng: np.random.Generator) -> int:
    """A whole number drawn uniformly from ``bounds`` (both ends included)."""
    return int(rng.integers(int(bounds[0]), int(bounds[1]) + 1))


def draw(bounds: tuple[float, float], rng: np.random.Generator) -> float:
    """``U(bounds)`` from ``rng`` (one float)."""
    return float(rng.uniform(float(bounds[0]), float(bounds[1])))


def draw_log(bounds: tuple[float, float], rng: np.random.Generator) -> float:
    """Log-uniform on ``bounds`` (both > 0) from ``rng`` (one float): as many draws in
    ``[a, 2a]`` as in ``[b, 2b]``."""
    lo, hi = math.log(float(bounds[0])), math.log(float(bounds[1]))
    return float(math.exp(rng.uniform(lo, hi)))


def line_frame(
    cfg: FieldConfig, angle_rad: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], tuple[int, int]]:
    """Cell centres in the frame of a line through the terrain's centre with normal at
    ``angle_rad`` from +x: ``(s, t, shape)``, ``s`` along the normal and ``t`` along the line,
    each (rows, cols) metres."""
    rows, cols = grid_shape(type(cfg).__name__, cfg.size_x, cfg.size_y, cfg.cell_size)
    x = (np.arange(cols) + 0.5) * cfg.cell_size - 0.5 * cfg.size_x
    y = (np.arange(rows) + 0.5) * cfg.cell_size - 0.5 * cfg.size_y
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return x[None, :] * c + y[:, None] * s, -x[None, :] * s + y[:, None] * c, (rows, cols)


def generate_steps(cfg: StepsConfig, rng: np.random.Generator) -> Terrain:
    """Flat ground with ``n_edges`` parallel step edges, each ``+-rise`` (kind ``"steps"``).

    Draws the angle, the edge count, the first edge's offset, then per edge its rise, its sign
    and the spacing to the next. The ground before the first edge is at 0 m. Returns
    (size_y / cell_size, size_x / cell_size) heights; ``params``: ``angle_deg``, ``edges``
    (``[{offset, rise}]``, m, ``rise`` signed: + up along the normal).
    """
    angle = draw(cfg.angle_deg, rng)
    n = draw_count(cfg.n_edges, rng)
    at = draw(cfg.offset, rng)
    s, _, _ = line_frame(cfg, math.radians(angle))
    heights = np.zeros_like(s)
    edges = []
    for _ in range(n):
        rise = draw_log(cfg.rise, rng) * (1.0 if rng.random() < 0.5 else -1.0)
        heights += np.where(s >= at, rise, 0.0)
        edges.append({"offset": at, "rise": rise})
        at += draw(cfg.spacing, rng)
    params = {"angle_deg": angle, "edges": edges}
    return Terrain(heights.astype(np.float32), float(cfg.cell_size), kind="steps", params=params)


def generate_ditches(cfg: DitchesConfig, rng: np.random.Generator) -> Terrain:
    """Flat ground (0 m) with ``n_ditches`` parallel ditches (kind ``"ditches"``).

    Draws the angle and the count, then per ditch its offset, width and depth; where two
    overlap the deeper wins. ``params``: ``angle_deg``, ``ditches`` (``[{offset, width,
    depth}]``, m).
    """
    angle = draw(cfg.angle_deg, rng)
    n = draw_count(cfg.n_ditches, rng)
    s, _, _ = line_frame(cfg, math.radians(angle))
    heights = np.zeros_like(s)
    ditches = []
    for _ in range(n):
        at, width, depth = draw(cfg.offset, rng), draw(cfg.width, rng), draw(cfg.depth, rng)
        heights = np.minimum(heights, np.where(np.abs(s - at) < 0.5 * width, -depth, 0.0))
        ditches.append({"offset": at, "width": width, "depth": depth})
    params = {"angle_deg": angle, "ditches": ditches}
    return Terrain(heights.astype(np.float32), float(cfg.cell_size), kind="ditches", params=params)


def generate_walls(cfg: WallsConfig, rng: np.random.Generator) -> Terrain:
    """Flat ground (0 m) with ``n_walls`` parallel walls, each with ``n_gaps`` gaps (kind
    ``"walls"``).

    Draws the angle and the count, then per wall its offset, height, thickness, gap count and
    per gap its centre along the wall (U(-gap_span, gap_span) m from the terrain's centre) and
    width. ``params``: ``angle_deg``, ``walls`` (``[{offset, height, thickness, gaps: [{at,
    width}]}]``, m).
    """
    angle = draw(cfg.angle_deg, rng)
    n = draw_count(cfg.n_walls, rng)
    s, t, _ = line_frame(cfg, math.radians(angle))
    heights = np.zeros_like(s)
    walls = []
    for _ in range(n):
        at, height, thick = draw(cfg.offset, rng), draw(cfg.height, rng), draw(cfg.thickness, rng)
        wall = np.abs(s - at) < 0.5 * thick
        gaps = []
        for _ in range(draw_count(cfg.n_gaps, rng)):
            g = float(rng.uniform(-cfg.gap_span, cfg.gap_span))
            w = draw(cfg.gap, rng)
            wall &= ~(np.abs(t - g) < 0.5 * w)
            gaps.append({"at": g, "width": w})
        heights = np.maximum(heights, np.where(wall, height, 0.0))
        walls.append({"offset": at, "height": height, "thickness": thick, "gaps": gaps})
    params = {"angle_deg": angle, "walls": walls}
    return Terrain(heights.astype(np.float32), float(cfg.cell_size), kind="walls", params=params)


def upper_at(bounds: tuple[float, float], d: float) -> tuple[float, float]:
    """``(low, low + d * (high - low))``: difficulty raises the upper bound from low to high."""
    lo, hi = float(bounds[0]), float(bounds[1])
    return (lo, lo + d * (hi - lo))


def lower_at(bounds: tuple[float, float], d: float) -> tuple[float, float]:
    """``(high - d * (high - low), high)``: difficulty lowers the lower bound from high to low."""
    lo, hi = float(bounds[0]), float(bounds[1])
    return (hi - d * (hi - lo), hi)


def steps_at_difficulty(cfg: StepsConfig, difficulty: float) -> StepsConfig:
    """Difficulty ``d`` -> rise range ``(low, low + d * (high - low))``: d = 0 gives 0.05 m
    edges only, d = 1 the full U(0.05, 0.40) m."""
    d = check_difficulty(difficulty)
    return dataclasses.replace(cfg, rise=upper_at(cfg.rise, d))


def ditches_at_difficulty(cfg: DitchesConfig, difficulty: float) -> DitchesConfig:
    """Difficulty ``d`` -> width and depth ranges ``(low, low + d * (high - low))``."""
    d = check_difficulty(difficulty)
    return dataclasses.replace(cfg, width=upper_at(cfg.width, d), depth=upper_at(cfg.depth, d))


def walls_at_difficulty(cfg: WallsConfig, difficulty: float) -> WallsConfig:
    """Difficulty ``d`` -> gap range ``(high - d * (high - low), high)``: d = 0 gives only the
    widest gaps, d = 1 the full U(0.3, 1.6) m."""
    d = check_difficulty(difficulty)
    return dataclasses.replace(cfg, gap=lower_at(cfg.gap, d))


STEPS = register(
    TerrainKind(
        name="steps",
        generate=generate_steps,
        config_type=StepsConfig,
        at_difficulty=steps_at_difficulty,
    )
)
DITCHES = register(
    TerrainKind(
        name="ditches",
        generate=generate_ditches,
        config_type=DitchesConfig,
        at_difficulty=ditches_at_difficulty,
    )
)
WALLS = register(
    TerrainKind(
        name="walls",
        generate=generate_walls,
        config_type=WallsConfig,
        at_difficulty=walls_at_difficulty,
    )
)
