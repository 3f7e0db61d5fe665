"""Simple stairs and simple ramp (paper appendix "Terrain Generation").

Both kinds share one layout along the direction of travel (``+x`` by default), across the full
width of the terrain::

    | bottom flat (flat_length) | stairs / ramp section | top flat (the rest, >= flat_length) |

With the paper's values (10 m terrain, 2 m flats, 6 m section) the top flat is 2 m long too.

Stairs: the section holds ``stairs_length / step_run`` treads (15 with the paper's values) of
``step_run`` each, at heights ``1 .. n`` rises above the bottom flat; one more riser at the end of
the section lifts the top flat to ``n + 1`` rises. So every riser is ``step_rise`` high, every
tread is exactly ``step_run`` long and both flats are exactly as long as configured, all of which
can be read back from the heights. One rise per staircase is drawn from ``U(step_rise)``, as in the
paper. A cell belongs to the step that contains its centre (steps are half-open intervals
``[start, end)`` along the direction of travel), so every height is ``base_height + k * rise``
exactly (up to float32 rounding).

Ramp: one slope (rise per metre) per ramp drawn from ``U(slope)``; the surface height at a cell's
centre is ``base_height + slope * clip(s - flat_length, 0, ramp_length)``, with ``s`` the centre's
distance along the direction of travel.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import ClassVar, Literal

import numpy as np
from numpy.typing import NDArray

from vamos_sim.terrain._checks import (
    check_difficulty,
    check_number,
    check_positive,
    check_range,
    grid_shape,
    whole_count,
)
from vamos_sim.terrain._registry import TerrainKind, register
from vamos_sim.terrain._terrain import Terrain

Direction = Literal["+x", "-x", "+y", "-y", "random"]
_DIRECTIONS: tuple[str, ...] = ("+x", "-x", "+y", "-y")

#: Largest step rise a config accepts, metres (the paper draws up to 0.15 m).
MAX_STEP_RISE = 0.5
#: Steepest ramp a config accepts, rise per metre (45 degrees; the paper draws up to 0.3).
MAX_SLOPE = 1.0
#: Largest |base_height| and longest flat a config accepts, metres.
MAX_BASE_HEIGHT = 1000.0
MAX_LENGTH = 1000.0
#: A centre this close to a step boundary (in units of the run) counts as past it.
_BOUNDARY_EPS = 1e-9


@dataclass(frozen=True, kw_only=True)
class _SectionConfig:
    """What stairs and a ramp share: the grid, the bottom flat, its height and the direction of
    travel up the section (``_section``: the name of the subclass's length field)."""

    _section: ClassVar[str]

    size_x: float = 10.0
    """Terrain extent along x, metres. Paper: 10 m."""
    size_y: float = 10.0
    """Terrain extent along y, metres. Paper: 10 m."""
    cell_size: float = 0.05
    """Grid cell edge, metres. Default 0.05 m (200 x 200 cells for 10 m)."""
    flat_length: float = 2.0
    """Length of the bottom flat along the direction of travel, metres; the top flat is the rest
    of the terrain and must be at least this long. Paper: 2 m on both sides."""
    base_height: float = 0.0
    """Height of the bottom flat, metres, within [-1000, 1000]. Default 0 m."""
    direction: Direction = "+x"
    """Direction of travel up the section: ``"+x"`` (default), ``"-x"``, ``"+y"``, ``"-y"``, or
    ``"random"``: one of the four drawn uniformly, after the rise or slope (terrain-set presets
    use it, so that no direction is special to a model trained on the set; the paper does not
    say)."""

    def __post_init__(self) -> None:
        name = type(self).__name__
        grid_shape(name, self.size_x, self.size_y, self.cell_size)
        check_direction(name, self.direction)
        check_number(name, "flat_length", self.flat_length, 0.0, MAX_LENGTH, "m")
        self._check_section(name)
        check_number(name, "base_height", self.base_height, -MAX_BASE_HEIGHT, MAX_BASE_HEIGHT, "m")
        length = getattr(self, self._section)
        check_layout(
            name, self.size_x, self.size_y, self.direction, self._section, self.flat_length, length
        )

    def _check_section(self, name: str) -> None:
        """Check the section's own fields (``name``: the config's, for the messages)."""
        raise NotImplementedError


@dataclass(frozen=True, kw_only=True)
class StairsConfig(_SectionConfig):
    """Simple stairs: flat, a straight staircase up along ``direction``, flat."""

    _section: ClassVar[str] = "stairs_length"

    stairs_length: float = 6.0
    """Length of the staircase along the direction of travel, metres; a whole number of
    ``step_run``. Paper: 6 m."""
    step_run: float = 0.4
    """Tread length of every step, metres. Paper: 0.4 m ("step width")."""
    step_rise: tuple[float, float] = (0.05, 0.15)
    """``(low, high)`` of the uniform distribution one rise per staircase is drawn from, metres,
    within [0, 0.5]. Paper: U(0.05, 0.15) m."""

    def _check_section(self, name: str) -> None:
        check_positive(name, "step_run", self.step_run, "m")
        check_positive(name, "stairs_length", self.stairs_length, "m")
        whole_count(name, "stairs_length", self.stairs_length, "step_run", self.step_run)
        check_range(name, "step_rise", self.step_rise, 0.0, MAX_STEP_RISE, "m")


@dataclass(frozen=True, kw_only=True)
class RampConfig(_SectionConfig):
    """Simple ramp: flat, a plane ramp up along ``direction``, flat."""

    _section: ClassVar[str] = "ramp_length"

    ramp_length: float = 6.0
    """Horizontal length of the ramp along the direction of travel, metres. Paper: 6 m."""
    slope: tuple[float, float] = (0.01, 0.3)
    """``(low, high)`` of the uniform distribution one slope per ramp is drawn from, rise per
    metre (dimensionless), within [0, 1]. Paper: U(0.01, 0.3)."""

    def _check_section(self, name: str) -> None:
        check_positive(name, "ramp_length", self.ramp_length, "m")
        check_range(name, "slope", self.slope, 0.0, MAX_SLOPE, "rise per metre")


def check_direction(owner: str, direction: str) -> None:
    """``direction`` must be one of ``+x, -x, +y, -y, random``."""
    if direction not in (*_DIRECTIONS, "random"):
        raise ValueError(
            f"{owner}.direction must be one of {', '.join(_DIRECTIONS)} or random, got "
            f"{direction!r}"
        )


def draw_direction(direction: str, rng: np.random.Generator) -> str:
    """``direction``, or for ``"random"`` one of the four axis directions drawn from ``rng``."""
    return _DIRECTIONS[int(rng.integers(4))] if direction == "random" else direction


def check_layout(
    owner: str,
    size_x: float,
    size_y: float,
    direction: str,
    section_name: str,
    flat_length: float,
    section_length: float,
) -> None:
    """Both flats (at least ``flat_length`` each) and the section must fit along the travel axis
    (along both axes for ``"random"``)."""
    axis = "size_x" if direction in ("+x", "-x") else "size_y"
    if direction == "random":  # the shorter axis decides
        axis = "size_x" if size_x <= size_y else "size_y"
    along = float(size_x if axis == "size_x" else size_y)
    need = 2.0 * float(flat_length) + float(section_length)
    if need > along * (1.0 + 1e-9):
        raise ValueError(
            f"{owner}: 2 * flat_length + {section_name} = {need} m does not fit in {axis} = "
            f"{along} m (direction {direction}); shorten the flats or the section, or enlarge "
            f"{axis}."
        )


def _along(
    direction: str, rows: int, cols: int, cell_size: float
) -> tuple[NDArray[np.float64], int]:
    """Distances (metres) of the cell centres along the direction of travel, and the axis.

    Returns ``(s, axis)``: ``s`` is ``(n,)`` with ``n = cols`` for x (``axis = 1``) or ``rows``
    for y (``axis = 0``); ``s`` increases in the direction of travel, so for ``-x`` the first
    column has the largest distance.
    """
    n, axis = (cols, 1) if direction in ("+x", "-x") else (rows, 0)
    s = (np.arange(n, dtype=np.float64) + 0.5) * cell_size
    if direction.startswith("-"):
        s = s[::-1]
    return s, axis


def _spread(profile: NDArray[np.float64], axis: int, rows: int, cols: int) -> NDArray[np.float32]:
    """A 1-D profile along ``axis`` repeated across the full width: ``(rows, cols)`` float32."""
    shape = (1, cols) if axis == 1 else (rows, 1)
    return np.ascontiguousarray(
        np.broadcast_to(profile.reshape(shape), (rows, cols)), dtype=np.float32
    )


def stair_levels(
    s: NDArray[np.float64], flat_length: float, step_run: float, n_treads: int
) -> NDArray[np.int64]:
    """Step index (0 = bottom flat .. ``n_treads + 1`` = top flat) of centres at distances ``s``.

    ``s``: (n,) metres along the direction of travel. Returns (n,) int64. Step ``k`` in
    ``1..n_treads`` covers ``[flat_length + (k-1)*step_run, flat_length + k*step_run)``.
    """
    k = np.floor((s - flat_length) / step_run + _BOUNDARY_EPS).astype(np.int64) + 1
    return np.clip(k, 0, n_treads + 1)


def generate_stairs(cfg: StairsConfig, rng: np.random.Generator) -> Terrain:
    """Simple stairs terrain from ``cfg``; draws one rise from ``rng``.

    Returns a Terrain of ``(size_y / cell_size, size_x / cell_size)`` cells, kind ``"stairs"``,
    with ``params``: ``step_rise`` (drawn, m), ``step_run`` (m), ``n_treads``, ``n_risers``,
    ``flat_length`` / ``stairs_length`` (m), ``direction``, ``base_height`` / ``top_height`` (m).
    """
    rows, cols = grid_shape("StairsConfig", cfg.size_x, cfg.size_y, cfg.cell_size)
    lo, hi = (float(v) for v in cfg.step_rise)
    rise = float(rng.uniform(lo, hi))
    n_treads = whole_count(
        "StairsConfig", "stairs_length", cfg.stairs_length, "step_run", cfg.step_run
    )
    direction = draw_direction(cfg.direction, rng)
    s, axis = _along(direction, rows, cols, cfg.cell_size)
    levels = stair_levels(s, float(cfg.flat_length), float(cfg.step_run), n_treads)
    heights = _spread(cfg.base_height + rise * levels.astype(np.float64), axis, rows, cols)
    params = {
        "step_rise": rise,
        "step_run": float(cfg.step_run),
        "n_treads": n_treads,
        "n_risers": n_treads + 1,
        "flat_length": float(cfg.flat_length),
        "stairs_length": float(cfg.stairs_length),
        "direction": direction,
        "base_height": float(cfg.base_height),
        "top_height": float(cfg.base_height) + rise * (n_treads + 1),
    }
    return Terrain(heights, float(cfg.cell_size), kind="stairs", params=params)


def generate_ramp(cfg: RampConfig, rng: np.random.Generator) -> Terrain:
    """Simple ramp terrain from ``cfg``; draws one slope from ``rng``.

    Returns a Terrain of ``(size_y / cell_size, size_x / cell_size)`` cells, kind ``"ramp"``, with
    ``params``: ``slope`` (drawn, rise per metre), ``ramp_length`` / ``flat_length`` (m),
    ``direction``, ``base_height`` / ``top_height`` (m).
    """
    rows, cols = grid_shape("RampConfig", cfg.size_x, cfg.size_y, cfg.cell_size)
    lo, hi = (float(v) for v in cfg.slope)
    slope = float(rng.uniform(lo, hi))
    direction = draw_direction(cfg.direction, rng)
    s, axis = _along(direction, rows, cols, cfg.cell_size)
    climb = np.clip(s - float(cfg.flat_length), 0.0, float(cfg.ramp_length))
    heights = _spread(cfg.base_height + slope * climb, axis, rows, cols)
    params = {
        "slope": slope,
        "ramp_length": float(cfg.ramp_length),
        "flat_length": float(cfg.flat_length),
        "direction": direction,
        "base_height": float(cfg.base_height),
        "top_height": float(cfg.base_height) + slope * float(cfg.ramp_length),
    }
    return Terrain(heights, float(cfg.cell_size), kind="ramp", params=params)


def _upper_bound_at(bounds: tuple[float, float], d: float) -> tuple[float, float]:
    """``(low, low + d * (high - low))``: difficulty raises the upper bound from low to high."""
    lo, hi = float(bounds[0]), float(bounds[1])
    return (lo, lo + d * (hi - lo))


def stairs_at_difficulty(cfg: StairsConfig, difficulty: float) -> StairsConfig:
    """Difficulty ``d`` in [0, 1] -> rise range ``(low, low + d * (high - low))`` of ``cfg``.

    With the paper's range: d = 0 gives 0.05 m rises only, d = 1 the full U(0.05, 0.15) m;
    the upper bound grows linearly in between. Returns a new config (``cfg`` is not touched).
    """
    d = check_difficulty(difficulty)
    return dataclasses.replace(cfg, step_rise=_upper_bound_at(cfg.step_rise, d))


def ramp_at_difficulty(cfg: RampConfig, difficulty: float) -> RampConfig:
    """Difficulty ``d`` in [0, 1] -> slope range ``(low, low + d * (high - low))`` of ``cfg``.

    With the paper's range: d = 0 gives slope 0.01 only, d = 1 the full U(0.01, 0.3); the upper
    bound grows linearly in between. Returns a new config (``cfg`` is not touched).
    """
    d = check_difficulty(difficulty)
    return dataclasses.replace(cfg, slope=_upper_bound_at(cfg.slope, d))


STAIRS = register(
    TerrainKind(
        name="stairs",
        generate=generate_stairs,
        config_type=StairsConfig,
        at_difficulty=stairs_at_difficulty,
    )
)
RAMP = register(
    TerrainKind(
        name="ramp",
        generate=generate_ramp,
        config_type=RampConfig,
        at_difficulty=ramp_at_difficulty,
    )
)
