"""Closed-loop scenarios, each built procedurally from a seed: terrain, start, goal and routes.

A :class:`Scenario` is everything a closed-loop run needs besides the robot: the terrain (a
:class:`~vamos_sim.terrain.Terrain`, built into a MuJoCo scene with MjSpec by
``vamos_sim.sim.build_scene``), the start pose, the goal (and, on long courses, the waypoints on
the way, about every 10 m), and the *routes* the scene makes visible (named world polylines: the
ramp, the stairs, around an obstacle, straight through) that the scripted planner sees. Every
obstacle is part of the heightfield, so the elevation map the robot senses holds it too.

Registry: ``SCENARIOS`` (``name -> builder(seed) -> Scenario``), ``scenarios()``,
``get_scenario(name, seed)``; ``COURSES`` names the six courses of the ``courses`` suite.
Frames: world = terrain frame (metres, origin at the corner of cell (0, 0), x along columns).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NoReturn

import numpy as np
from numpy.typing import NDArray

from vamos_sim.errors import UserError
from vamos_sim.nav.rules import EpisodeConfig
from vamos_sim.terrain import Terrain, cell_grid

CELL = 0.05
"""Cell size of every scenario's terrain, metres (the data set's)."""
WALL = 0.8
"""Height of walls and obstacles, metres: above what either robot can pass (0.6 m stops both)."""


@dataclass(frozen=True, kw_only=True, eq=False)
class Route:
    """A way through the scene that the scripted planner can propose."""

    name: str
    """Label for path-choice counts (``"stairs"``, ``"ramp"``, ``"left"``, ``"straight"``...)."""
    points: NDArray[np.float64]
    """(K, 2) metres, world frame: the polyline from near the start to the goal."""
    weight: float = 1.0
    """Prior weight of the route in the planner's sampling (relative, > 0)."""
    mistake: bool = False
    """True for a planner mistake (a path straight through an obstacle)."""


@dataclass(frozen=True, kw_only=True, eq=False)
class Scenario:
    """One seeded closed-loop scene."""

    name: str
    """Registry name (``"cross-embodiment"``, ``"obstacle-filter"``, ``"course-corridor"``...)."""
    seed: int
    """The seed it was built from."""
    terrain: Terrain
    """The ground, obstacles included, metres."""
    start: tuple[float, float, float]
    """Nominal start (x m, y m, yaw rad), world frame; runs jitter it (``start_jitter``)."""
    goal: tuple[float, float]
    """Final goal (x, y) metres, world frame."""
    waypoints: tuple[tuple[float, float], ...] = ()
    """Course waypoints before the goal (x, y) metres, about every 10 m on long courses."""
    routes: tuple[Route, ...] = ()
    """The routes the scripted planner sees."""
    regions: dict[str, tuple[float, float, float, float]] = field(default_factory=dict)
    """Path-choice regions: name -> (x0, x1, y0, y1) metres; a run's choice is the first one
    its base enters (cross-embodiment: ``"stairs"``, ``"ramp"``)."""
    track_m: int = 3
    """Waypoints of each plan's 5 tracked before re-planning (3 short courses, 4 long)."""
    mistake_rate: float = 0.1
    """Probability that a scripted candidate is a planner mistake (straight at the goal)."""
    start_jitter: tuple[float, float] = (0.3, 0.15)
    """Per-run start jitter: (position m, yaw rad), uniform +-."""
    goal_tolerance_m: float = 0.8
    """A run succeeds when the base comes this close to the goal, metres."""
    temperature: float = 0.1
    """Sampling temperature of the scripted planner in this scene (the paper's: 0.1 navigation
    courses, 0.3 the embodiment experiment, 1.0 the obstacle experiment)."""

    @property
    def goals(self) -> tuple[tuple[float, float], ...]:
        """The course waypoints, then the goal."""
        return (*self.waypoints, self.goal)


# --- height-grid helpers (pure numpy on (rows, cols) float arrays) ---------------------------


Grid = NDArray[np.float64]
"""(rows, cols): heights, metres, or the cells' x or y (``terrain.cell_grid``)."""


def _grid(size_x: float, size_y: float) -> tuple[Grid, Grid]:
    """Cell-centre coordinates (X, Y), each (rows, cols), of a size_x x size_y m grid."""
    return cell_grid(size_x, size_y, CELL)


def _inside(x: Grid, y: Grid, x0: float, x1: float, y0: float, y1: float) -> NDArray[np.bool_]:
    """The cells inside [x0, x1) x [y0, y1)."""
    return (x >= x0) & (x < x1) & (y >= y0) & (y < y1)


def _box(h: Grid, x: Grid, y: Grid, x0: float, x1: float, y0: float, y1: float, z: float) -> None:
    """Raise the cells inside [x0, x1) x [y0, y1) to at least z metres, in place."""
    m = _inside(x, y, x0, x1, y0, y1)
    h[m] = np.maximum(h[m], z)


def _terrain(h: NDArray[np.float64], name: str, seed: int, **params: float) -> Terrain:
    return Terrain(h.astype(np.float32), CELL, kind=name, params=dict(params), seed=seed)


def _line(*pts: tuple[float, float]) -> NDArray[np.float64]:
    return np.asarray(pts, dtype=np.float64)


# --- the paper's experiments -----------------------------------------------------------------


def cross_embodiment(seed: int) -> Scenario:
    """Stairs (4 risers of 0.12-0.15 m, 0.4 m run) and a ramp side by side up to an elevated
    floor with the goal on it (paper's Table III). Which side holds the stairs is drawn per
    seed (mirroring), so neither the proposer nor a controller can rely on a side."""
    rng = np.random.default_rng(seed)
    rise = float(rng.uniform(0.12, 0.15))
    n_risers, run = 4, 0.4
    top = n_risers * rise
    slope = 0.15
    xp = 10.5  # front edge of the elevated floor
    x, y = _grid(16.0, 12.0)
    h = np.zeros_like(x)
    h[x >= xp] = top
    stairs_left = bool(rng.integers(2))
    left, right = (6.5, 9.5), (2.5, 5.5)  # 3 m lanes, 1 m of the floor's face between them
    lanes = {"stairs": left if stairs_left else right, "ramp": right if stairs_left else left}
    y0, y1 = lanes["stairs"]
    xs = xp - run * (n_risers - 1)
    lane = (y >= y0) & (y < y1) & (x >= xs) & (x < xp)
    h[lane] = rise * (np.floor((x[lane] - xs) / run) + 1)
    y0, y1 = lanes["ramp"]
    xr = xp - top / slope
    lane = (y >= y0) & (y < y1) & (x >= xr) & (x < xp)
    h[lane] = (x[lane] - xr) * slope
    goal = (13.0, 6.0)
    routes = []
    regions = {}
    for name, (a, b) in lanes.items():
        c = 0.5 * (a + b)
        x_in = xs if name == "stairs" else xr
        routes.append(
            Route(name=name, points=_line((3.0, 6.0), (x_in - 0.8, c), (xp + 0.8, c), goal))
        )
        regions[name] = (x_in - 0.2, xp, a, b)
    return Scenario(
        name="cross-embodiment",
        seed=seed,
        terrain=_terrain(h, "cross-embodiment", seed, rise=rise, slope=slope, top=top),
        # 4.8 m before the first riser: the 16 m map around the robot and the affordance crop
        # (3.8 m ahead of each scored point) reach both the stairs and the ramp's foot from here.
        start=(3.0, 6.0, 0.0),
        goal=goal,
        routes=tuple(routes),
        regions=regions,
        mistake_rate=0.0,
        temperature=0.3,
    )


def obstacle_filter(seed: int) -> Scenario:
    """A wide wall on the straight line to the goal, and a planner that often proposes paths
    straight through it (paper's Table V: temperature 1.0, frequent mistakes)."""
    rng = np.random.default_rng(seed)
    x, y = _grid(14.0, 10.0)
    h = np.zeros_like(x)
    off = float(rng.uniform(-0.5, 0.5))
    _box(h, x, y, 6.5, 7.3, 3.0 + off, 7.0 + off, WALL)
    goal = (12.0, 5.0)
    # The detours pass 0.8 m clear of the wall's ends; their corners lie within 37 deg of the
    # start's heading, inside the camera's view (at 5.5 m ahead and 3 m aside, 40 deg: the
    # scripted planner lost them at the image's edge and proposed only mistakes).
    routes = (
        Route(name="left", points=_line((1.5, 5.0), (6.0, 7.8 + off), (8.1, 7.8 + off), goal)),
        Route(name="right", points=_line((1.5, 5.0), (6.0, 2.2 + off), (8.1, 2.2 + off), goal)),
        Route(name="straight", points=_line((1.5, 5.0), goal), mistake=True),
    )
    return Scenario(
        name="obstacle-filter",
        seed=seed,
        terrain=_terrain(h, "obstacle-filter", seed, offset=off),
        start=(1.5, 5.0, 0.0),
        goal=goal,
        routes=routes,
        regions={"straight": (6.0, 7.3, 3.0 + off, 7.0 + off)},
        mistake_rate=0.6,
        temperature=1.0,
    )


# --- the course suite ------------------------------------------------------------------------


def course_corridor(seed: int) -> Scenario:
    """A narrow corridor (1.6 m wide) with two tight 90-degree turns."""
    rng = np.random.default_rng(seed)
    x, y = _grid(12.0, 12.0)
    h = np.full_like(x, WALL)
    w = 0.8 + float(rng.uniform(-0.05, 0.1))
    xa, yb = 6.0 + float(rng.uniform(-0.5, 0.5)), 9.0
    path = _line((1.5, 2.5), (xa, 2.5), (xa, yb), (10.5, yb))
    for (ax, ay), (bx, by) in itertools.pairwise(path):
        h[_inside(x, y, min(ax, bx) - w, max(ax, bx) + w, min(ay, by) - w, max(ay, by) + w)] = 0.0
    return Scenario(
        name="course-corridor",
        seed=seed,
        terrain=_terrain(h, "course-corridor", seed, half_width=w),
        start=(1.5, 2.5, 0.0),
        goal=(10.5, yb),
        routes=(Route(name="corridor", points=path),),
    )


def course_cluttered(seed: int) -> Scenario:
    """An open area cluttered with boxes, three lanes left clear between them."""
    rng = np.random.default_rng(seed)
    x, y = _grid(14.0, 12.0)
    h = np.zeros_like(x)
    lanes = [3.0, 6.0, 9.0]
    for _ in range(40):
        bx, by = rng.uniform(3.5, 10.5), rng.uniform(1.0, 11.0)
        sx, sy = rng.uniform(0.3, 0.8, 2)
        if min(abs(by - c) for c in lanes) < sy / 2 + 0.75:
            continue
        _box(h, x, y, bx - sx / 2, bx + sx / 2, by - sy / 2, by + sy / 2, WALL)
    goal = (12.5, 6.0)
    routes = tuple(
        Route(name=f"lane{i}", points=_line((1.5, 6.0), (3.0, c), (11.0, c), goal))
        for i, c in enumerate(lanes)
    )
    return Scenario(
        name="course-cluttered",
        seed=seed,
        terrain=_terrain(h, "course-cluttered", seed),
        start=(1.5, 6.0, 0.0),
        goal=goal,
        routes=routes,
    )


def course_occluder(seed: int) -> Scenario:
    """One large obstacle (3 m x 5 m, taller than the camera) hiding the goal behind it."""
    rng = np.random.default_rng(seed)
    x, y = _grid(14.0, 12.0)
    h = np.zeros_like(x)
    off = float(rng.uniform(-0.7, 0.7))
    _box(h, x, y, 5.0, 8.0, 3.5 + off, 8.5 + off, 1.5)
    goal = (11.5, 6.0)
    routes = (
        Route(name="left", points=_line((1.5, 6.0), (4.0, 9.6 + off), (9.0, 9.6 + off), goal)),
        Route(name="right", points=_line((1.5, 6.0), (4.0, 2.4 + off), (9.0, 2.4 + off), goal)),
    )
    return Scenario(
        name="course-occluder",
        seed=seed,
        terrain=_terrain(h, "course-occluder", seed, offset=off),
        start=(1.5, 6.0, 0.0),
        goal=goal,
        routes=routes,
    )


def course_long(seed: int) -> Scenario:
    """A 30 m course with waypoints every 10 m, a staircase (0.12-0.15 m rise) and a ramp side by
    side up to a terrace on the way; m = 4 waypoints tracked per plan."""
    rng = np.random.default_rng(seed)
    rise = float(rng.uniform(0.12, 0.15))
    top = 4 * rise
    x, y = _grid(34.0, 10.0)
    h = np.zeros_like(x)
    xp = 17.0
    h[x >= xp] = top
    xs = xp - 0.4 * 3
    lane = (y >= 1.0) & (y < 4.0) & (x >= xs) & (x < xp)
    h[lane] = rise * (np.floor((x[lane] - xs) / 0.4) + 1)
    xr = xp - top / 0.15
    lane = (y >= 6.0) & (y < 9.0) & (x >= xr) & (x < xp)
    h[lane] = (x[lane] - xr) * 0.15
    goal = (31.0, 5.0)
    routes = (
        Route(name="stairs", points=_line((2.0, 5.0), (xs - 2.0, 2.5), (xp + 1.0, 2.5), goal)),
        Route(name="ramp", points=_line((2.0, 5.0), (xr - 1.5, 7.5), (xp + 1.0, 7.5), goal)),
    )
    return Scenario(
        name="course-long",
        seed=seed,
        terrain=_terrain(h, "course-long", seed, rise=rise),
        start=(2.0, 5.0, 0.0),
        goal=goal,
        waypoints=((11.0, 5.0), (21.0, 5.0)),
        routes=routes,
        regions={"stairs": (xs - 0.2, xp, 1.0, 4.0), "ramp": (xr - 0.2, xp, 6.0, 9.0)},
        track_m=4,
        mistake_rate=0.0,
    )


def course_mounds(seed: int) -> Scenario:
    """Rough ground: smooth random mounds (up to ~0.25 m, slopes up to ~0.2)."""
    rng = np.random.default_rng(seed)
    x, y = _grid(14.0, 10.0)
    h = np.zeros_like(x)
    for _ in range(14):
        cx, cy = rng.uniform(3.0, 11.0), rng.uniform(1.0, 9.0)
        r, a = rng.uniform(0.8, 1.6), rng.uniform(0.08, 0.25)
        h += a * np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / (2 * r**2))
    goal = (12.5, 5.0)
    return Scenario(
        name="course-mounds",
        seed=seed,
        terrain=_terrain(h, "course-mounds", seed),
        start=(1.5, 5.0, 0.0),
        goal=goal,
        routes=(Route(name="straight", points=_line((1.5, 5.0), goal)),),
    )


def course_down_ramp(seed: int) -> Scenario:
    """Start on a 0.6 m terrace and descend a ramp (slope 0.15) to the goal; the terrace's edge
    beside the ramp is a drop neither robot survives well."""
    rng = np.random.default_rng(seed)
    x, y = _grid(14.0, 10.0)
    top = 0.6
    xe = 5.0
    h = np.where(x < xe, top, 0.0)
    yc = 5.0 + float(rng.uniform(-1.0, 1.0))
    lane = (y >= yc - 1.5) & (y < yc + 1.5) & (x >= xe) & (x < xe + top / 0.15)
    h[lane] = top - (x[lane] - xe) * 0.15
    goal = (12.5, 5.0)
    return Scenario(
        name="course-down-ramp",
        seed=seed,
        terrain=_terrain(h, "course-down-ramp", seed, lane_y=yc),
        start=(1.5, 5.0, 0.0),
        goal=goal,
        routes=(
            Route(name="ramp", points=_line((1.5, 5.0), (xe - 1.0, yc), (xe + 4.5, yc), goal)),
            Route(name="straight", points=_line((1.5, 5.0), goal), mistake=True),
        ),
    )


COURSES: tuple[str, ...] = (
    "course-corridor",
    "course-cluttered",
    "course-occluder",
    "course-long",
    "course-mounds",
    "course-down-ramp",
)
"""The six courses of the ``courses`` suite."""

SCENARIOS: dict[str, Callable[[int], Scenario]] = {
    "cross-embodiment": cross_embodiment,
    "obstacle-filter": obstacle_filter,
    "course-corridor": course_corridor,
    "course-cluttered": course_cluttered,
    "course-occluder": course_occluder,
    "course-long": course_long,
    "course-mounds": course_mounds,
    "course-down-ramp": course_down_ramp,
}
"""Registry: scenario name -> ``builder(seed) -> Scenario``."""

SUITES: dict[str, tuple[str, ...]] = {"courses": COURSES}
"""Names that stand for several scenarios."""


def scenarios() -> tuple[str, ...]:
    """Every registered scenario name, then the suites."""
    return (*SCENARIOS, *SUITES)


def expand(name: str) -> tuple[str, ...]:
    """A scenario or suite name -> the scenario names it stands for; unknown names list the
    valid ones."""
    if name in SCENARIOS:
        return (name,)
    if name in SUITES:
        return SUITES[name]
    raise ValueError(f"unknown scenario {name!r}; valid scenarios: {', '.join(scenarios())}.")


def get_scenario(name: str, seed: int = 0) -> Scenario:
    """Build scenario ``name`` from ``seed``."""
    if name not in SCENARIOS:
        expand(name)  # raises for unknown names
        raise ValueError(
            f"{name!r} is a suite of {', '.join(SUITES[name])}; build those one by one."
        )
    return check_scenario(SCENARIOS[name](int(seed)), f"scenario {name!r} (seed {int(seed)})")


# --- the checks every scenario passes, built in or read from a file --------------------------

STEP_M = 0.3
"""The highest height step between two adjacent cells that :func:`check_scenario` counts as
ground, metres: above the courses' 0.15 m risers, below their 0.6 m drops and 0.8 m walls."""
FOOTPRINT_M = 0.3
"""Radius around the start (its jitter added) that holds no step above ``STEP_M``, metres:
about the half-width of the built-in robots."""


def check_scenario(sc: Scenario, where: str) -> Scenario:
    """``sc`` if it is a scene a run can start in, else a one-line ``UserError`` that begins with
    ``where`` (``"scenario file 'x.json'"``) and names the field and the fix. Geometry only, and
    robot-independent (whether a robot makes it is what the benchmark measures):

    - the start and every goal (waypoints, then the goal) lie on the map, the loop's off-map
      margin (``EpisodeConfig.off_map_margin_m``) inside its edges, the start its position
      jitter further;
    - **the start is not inside an obstacle**: no two adjacent cells within ``FOOTPRINT_M`` (plus
      the jitter) of it differ by more than ``STEP_M``;
    - **no goal is inside an obstacle**: its cell joins the start's through adjacent cells
      that differ by at most ``STEP_M`` each (a goal inside or on top of a wall, or walled off,
      does not);
    - routes have (K >= 2, 2) finite points and a weight > 0, regions x0 < x1 and y0 < y1, and
      ``track_m``, ``mistake_rate``, ``start_jitter``, ``goal_tolerance_m``, ``temperature`` their
      ranges.
    """
    t = sc.terrain

    def fail(message: str) -> NoReturn:
        raise UserError(f"{where}: {message}")

    checks = (
        ("track_m", isinstance(sc.track_m, int) and 1 <= sc.track_m <= 5, "an integer in 1..5"),
        ("mistake_rate", 0.0 <= sc.mistake_rate <= 1.0, "a probability in [0, 1]"),
        ("goal_tolerance_m", 0.0 < sc.goal_tolerance_m < math.inf, "a distance > 0 (metres)"),
        ("temperature", 0.0 < sc.temperature < math.inf, "a number > 0"),
        (
            "start_jitter",
            len(sc.start_jitter) == 2 and all(0.0 <= v < math.inf for v in sc.start_jitter),
            "[position m, yaw rad], each >= 0",
        ),
    )
    for key, ok, rule in checks:
        if not ok:
            fail(f'"{key}" must be {rule}, got {getattr(sc, key)!r}; give one in that range')
    for r in sc.routes:
        p = np.asarray(r.points)
        if p.ndim != 2 or p.shape[0] < 2 or p.shape[1] != 2 or not np.isfinite(p).all():
            fail(
                f'route {r.name!r}: "points" must be at least 2 finite [x, y] points (metres), '
                f"got shape {p.shape}; give the polyline from near the start to the goal"
            )
        if not 0.0 < r.weight < math.inf:
            fail(f'route {r.name!r}: "weight" must be a number > 0, got {r.weight!r}')
    for name, (x0, x1, y0, y1) in sc.regions.items():
        if not (x0 < x1 and y0 < y1):
            fail(
                f"region {name!r} must be [x0, x1, y0, y1] with x0 < x1 and y0 < y1 (metres), "
                f"got {[x0, x1, y0, y1]}"
            )
    sx, sy = t.size
    edge = EpisodeConfig().off_map_margin_m
    jitter = float(sc.start_jitter[0])
    goals = [(f"waypoints[{i}]", w) for i, w in enumerate(sc.waypoints)] + [("goal", sc.goal)]
    for key, point, margin in [("start", sc.start[:2], edge + jitter)] + [
        (k, p, edge) for k, p in goals
    ]:
        x, y = float(point[0]), float(point[1])
        if not (margin <= x <= sx - margin and margin <= y <= sy - margin):
            fail(
                f'"{key}" ({x:g}, {y:g}) is off the map: the terrain spans 0..{sx:g} x 0..{sy:g} '
                f"m and the point must lie {margin:g} m inside its edges (the loop's off-map "
                "margin"
                + (", plus the start's jitter" if key == "start" else "")
                + "); move it onto the map"
            )
    step = _footprint_step(t, sc.start[:2], FOOTPRINT_M + jitter)
    if step > STEP_M:
        fail(
            f'"start" ({sc.start[0]:g}, {sc.start[1]:g}) is inside an obstacle: a step of '
            f"{step:.2f} m lies within {FOOTPRINT_M + jitter:g} m of it (the footprint and "
            f"jitter; steps above {STEP_M:g} m are obstacles); move it onto open ground"
        )
    if goals:
        component = _reachable(t, sc.start[:2])
        for key, (x, y) in goals:
            if not component[_cell(t, x, y)]:
                fail(
                    f'"{key}" ({x:g}, {y:g}) is inside an obstacle or walled off: no path from '
                    f"the start over steps of at most {STEP_M:g} m reaches its cell; move it "
                    "onto ground the start connects to"
                )
    return sc


def _cell(t: Terrain, x: float, y: float) -> tuple[int, int]:
    """(row, col) of the cell holding (x, y) metres."""
    rows, cols = t.shape
    r = min(max(int(y / t.cell_size), 0), rows - 1)
    c = min(max(int(x / t.cell_size), 0), cols - 1)
    return r, c


def _footprint_step(t: Terrain, at: tuple[float, ...], radius: float) -> float:
    """The largest height difference between two adjacent cells whose centres both lie within
    ``radius`` metres of ``at``, metres (0 if none)."""
    xs, ys = t.cell_centres()
    near = (xs[None, :] - at[0]) ** 2 + (ys[:, None] - at[1]) ** 2 <= radius**2
    h = t.heights.astype(np.float64)
    steps = [
        np.abs(np.diff(h, axis=a))[near[1:] & near[:-1] if a == 0 else near[:, 1:] & near[:, :-1]]
        for a in (0, 1)
    ]
    return max((float(s.max()) for s in steps if s.size), default=0.0)


def _reachable(t: Terrain, at: tuple[float, ...]) -> NDArray[np.bool_]:
    """(rows, cols): the cells joined to the cell at ``at`` through adjacent cells whose heights
    differ by at most ``STEP_M``."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    h = t.heights.astype(np.float64)
    rows, cols = h.shape
    idx = np.arange(rows * cols).reshape(rows, cols)
    pairs = []
    for a, b, dh in (
        (idx[:, :-1], idx[:, 1:], np.diff(h, axis=1)),
        (idx[:-1], idx[1:], np.diff(h, axis=0)),
    ):
        ok = np.abs(dh) <= STEP_M
        pairs.append((a[ok], b[ok]))
    i = np.concatenate([p[0] for p in pairs])
    j = np.concatenate([p[1] for p in pairs])
    graph = coo_matrix((np.ones(len(i), np.int8), (i, j)), shape=(rows * cols, rows * cols))
    _, labels = connected_components(graph, directed=False)
    return (labels == labels[idx[_cell(t, at[0], at[1])]]).reshape(rows, cols)
