"""Procedural navigation worlds (``bench --worlds``): scenes nobody tuned the loop on, like BARN's.

Six families, each world drawn from ``(world_seed, family, index, attempt)`` alone, so the
worlds of a seed are the same for every robot:

- ``stairs-ramp``: a flight of 3-6 risers of 0.10-0.18 m and a ramp of slope 0.08-0.15 side
  by side up to one terrace (its face elsewhere a wall of the flight's height), the flight
  1.5-3 m wide, the ramp 2.5-4 m, 0.5-3 m apart, the start 4-10 m before the flight, the
  goal on the terrace;
- ``wall-gap``: a 0.6-1.0 m wall across the straight line at up to 30 deg from square to it,
  with one or two gaps of 1.2-3 m, none on the straight line;
- ``boxes``: a field of boxes and isolated steps of 0.05-0.40 m, a lane kept clear along a
  random route;
- ``mounds``: smooth random mounds (0.08-0.25 m high, 0.8-1.6 m wide);
- ``wfc``: the terrain generators' own ``wfc`` terrain (levels, stairs, boxes; 18 m x 18 m)
  with the start and the goal across it, the route planned over its geometry (cell steps of at most
  ``WFC_STEP_M``, ``WFC_CLEARANCE_M`` from anything steeper);
- ``corridor``: a corridor 1.6-2.4 m wide of 3-4 straight legs with turns of 45-90 deg.

Every world is a ``TILE_M`` square tile walled in by ``BORDER_H_M`` walls, its content rotated
by a random angle about the tile's centre (``wfc``: its start and goal are), on 0.05 m cells.
Each has a *route* (the generator's: up the ramp, through a gap, along the lane...) that every
built-in robot's own controller drives: :func:`check_worlds` drives it, in physics, for each
robot (the robot's nav driver tracking the route, no interventions), and :func:`make_worlds`
redraws a world (``attempt + 1``) whose route one of them fails, ``MAX_ATTEMPTS`` times at
most, counting the redraws. The route's length over the robot's command speed is BARN's
optimal time, OT (``metrics.barn_score``).

Worlds are run tiled (:func:`sheet`): the tiles of a family side by side on one terrain, so
all of a family's runs step together in one engine batch (``runner.run_batch(episodes=...)``);
``World.scenario`` is the world alone, what ``--save-worlds`` writes as a scenario file.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from vamos_sim.nav.rules import EpisodeConfig
from vamos_sim.nav.scenarios import CELL, WALL, Route, Scenario, check_scenario
from vamos_sim.terrain import Terrain, cell_grid, generate

FAMILIES: tuple[str, ...] = ("stairs-ramp", "wall-gap", "boxes", "mounds", "wfc", "corridor")
"""The world families, in the order they are run and reported."""
TILE_M = 20.0
"""Side of a world's square tile, metres."""
BORDER_M = 0.4
"""Thickness of the wall around a tile, metres."""
BORDER_H_M = 1.5
"""Height of that wall, metres: above both robots' cameras, so no tile sees into the next."""
REACH_R_M = 8.8
"""Radius around the tile's centre inside which a world's content lies, metres (inside the
border in every orientation)."""
MAX_ATTEMPTS = 40
"""Draws of one world before its family is reported as unable to make it."""
WFC_STEP_M = 0.07
"""``wfc``'s route: the largest height step between adjacent cells it crosses, metres (its
stair risers, 0.05-0.07 m, are single-cell steps)."""
WFC_CLEARANCE_M = 0.45
"""``wfc``'s route keeps this far from any steeper step, metres."""
WFC_TILES = 9
"""``wfc`` worlds: tiles of the wfc generator per side (2 m each)."""
FAMILY_IDS = {f: i for i, f in enumerate(FAMILIES)}


@dataclass(frozen=True, kw_only=True, eq=False)
class World:
    """One generated world."""

    family: str
    """Its family (``FAMILIES``)."""
    index: int
    """Its index in the family, 0..N-1."""
    attempt: int
    """The draw that passed the route check (0: the first; each redraw adds 1)."""
    scenario: Scenario
    """The world alone: its tile's terrain (world frame = the tile's), start, goal, and its
    route as the scenario's one route (``"route"``)."""

    @property
    def route(self) -> NDArray[np.float64]:
        """(K, 2) the generator's route, metres, from the start to the goal."""
        return np.asarray(self.scenario.routes[0].points, dtype=np.float64)

    @property
    def route_m(self) -> float:
        """The route's length, metres."""
        return float(np.hypot(*np.diff(self.route, axis=0).T).sum())


def world_rng(world_seed: int, family: str, index: int, attempt: int) -> np.random.Generator:
    """The generator of one draw of one world."""
    return np.random.default_rng([int(world_seed), FAMILY_IDS[family], int(index), int(attempt)])


# --- the tile and its local frame ----------------------------------------------------------


@dataclass(frozen=True)
class _Frame:
    """A tile's local frame: ``u`` along the world's main direction, ``v`` to its left, origin
    at the tile's centre, rotated by ``angle`` radians."""

    angle: float

    @property
    def centre(self) -> NDArray[np.float64]:
        return np.array([TILE_M / 2, TILE_M / 2])

    def grids(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(U, V), each (rows, cols), of the tile's cell centres."""
        x, y = cell_grid(TILE_M, TILE_M, CELL)
        c, s = math.cos(self.angle), math.sin(self.angle)
        dx, dy = x - TILE_M / 2, y - TILE_M / 2
        return c * dx + s * dy, -s * dx + c * dy

    def world(self, uv: NDArray[np.float64] | Sequence[Sequence[float]]) -> NDArray[np.float64]:
        """(K, 2) local points -> world (tile) metres."""
        p = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        c, s = math.cos(self.angle), math.sin(self.angle)
        return self.centre + np.column_stack([c * p[:, 0] - s * p[:, 1], s * p[:, 0] + c * p[:, 1]])


def _border(h: NDArray[np.float64]) -> NDArray[np.float64]:
    n = round(BORDER_M / CELL)
    h[:n, :] = h[-n:, :] = h[:, :n] = h[:, -n:] = BORDER_H_M
    return h


def _scenario(
    family: str,
    index: int,
    seed: int,
    h: NDArray[np.float64],
    frame: _Frame,
    route_local: NDArray[np.float64],
    params: dict[str, float],
    start_yaw: float | None = None,
) -> Scenario:
    route = frame.world(route_local)
    start, goal = route[0], route[-1]
    if start_yaw is None:
        start_yaw = math.atan2(goal[1] - start[1], goal[0] - start[0])
    terrain = Terrain(
        _border(h).astype(np.float32), CELL, kind=f"world:{family}", params=params, seed=seed
    )
    return Scenario(
        name=f"{family}-{index:03d}",
        seed=seed,
        terrain=terrain,
        start=(float(start[0]), float(start[1]), float(start_yaw)),
        goal=(float(goal[0]), float(goal[1])),
        routes=(Route(name="route", points=route),),
        temperature=0.3,
    )


# --- the families ------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _Draw:
    """What a family's builder draws."""

    heights: NDArray[np.float64]
    """(rows, cols) the tile, metres (its border added later)."""
    route: NDArray[np.float64]
    """(K, 2) the route in the tile's local frame, metres, from the start to the goal."""
    params: dict[str, float]
    """What was drawn (the terrain's ``params``)."""
    frame: _Frame
    """The tile's local frame."""
    start_yaw: float | None = None
    """The start's yaw, radians (None: facing the goal)."""


def _stairs_ramp(
    rng: np.random.Generator,
) -> _Draw:
    u0 = -8.0  # the start, local
    while True:
        n = int(rng.integers(3, 7))
        rise = float(rng.uniform(0.10, 0.18))
        run = float(rng.uniform(0.30, 0.40))
        d_start = float(rng.uniform(4.0, 10.0))
        slope = float(rng.uniform(0.08, 0.15))
        top = n * rise
        foot = u0 + d_start  # the first riser
        up = foot + (n - 1) * run  # the terrace's edge
        room = up - u0 - 1.5  # the ramp's foot stays 1.5 m ahead of the start
        slope = max(slope, top / room) if room > 0 else math.inf
        if slope <= 0.15 and up + 2.5 <= REACH_R_M:
            break
    ramp_len = top / slope
    w_s = float(rng.uniform(1.5, 3.0))
    w_r = float(rng.uniform(2.5, 4.0))
    gap = float(rng.uniform(0.5, 3.0))
    mid = float(rng.uniform(-1.5, 1.5))
    sign = 1.0 if rng.integers(2) else -1.0  # the stairs to the left (+v) or the right
    c_s = mid + sign * (gap / 2 + w_s / 2)
    c_r = mid - sign * (gap / 2 + w_r / 2)
    frame = _Frame(float(rng.uniform(-math.pi, math.pi)))
    u, v = frame.grids()
    h = np.where(u >= up, top, 0.0)
    lane = (np.abs(v - c_s) < w_s / 2) & (u >= foot) & (u < up)
    h[lane] = rise * (np.floor((u[lane] - foot) / run) + 1)
    lane = (np.abs(v - c_r) < w_r / 2) & (u >= up - ramp_len) & (u < up)
    h[lane] = (u[lane] - (up - ramp_len)) * slope
    v0 = float(rng.uniform(-1.0, 1.0)) + mid
    goal = (up + 2.0, mid)
    route = np.array(
        [(u0, v0), (up - ramp_len - 1.0, c_r), (up + 0.8, c_r), goal], dtype=np.float64
    )
    params = dict(risers=n, rise=rise, run=run, slope=slope, top=top, angle=frame.angle)
    return _Draw(h, route, params, frame)


def _wall_gap(
    rng: np.random.Generator,
) -> _Draw:
    u_w = float(rng.uniform(-2.0, 2.0))
    u_s = u_w - float(rng.uniform(3.0, 7.0))
    u_g = min(u_w + float(rng.uniform(3.0, 6.0)), REACH_R_M - 0.5)
    thick = float(rng.uniform(0.3, 0.5))
    height = float(rng.uniform(0.6, 1.0))
    phi = math.radians(float(rng.uniform(-30.0, 30.0)))
    n_gaps = int(rng.integers(1, 3))
    gaps: list[tuple[float, float]] = []
    while len(gaps) < n_gaps:
        w = float(rng.uniform(1.2, 3.0))
        t = float(rng.choice([-1.0, 1.0]) * rng.uniform(w / 2 + 0.5, 4.5))
        if all(abs(t - t2) > (w + w2) / 2 + 0.5 for t2, w2 in gaps):
            gaps.append((t, w))
    frame = _Frame(float(rng.uniform(-math.pi, math.pi)))
    u, v = frame.grids()
    n_u = (u - u_w) * math.cos(phi) + v * math.sin(phi)  # across the wall
    t_u = -(u - u_w) * math.sin(phi) + v * math.cos(phi)  # along it
    wall = (n_u >= 0) & (n_u < thick)
    for t, w in gaps:
        wall &= np.abs(t_u - t) >= w / 2
    h = np.where(wall, height, 0.0)
    t, _ = min(gaps, key=lambda g: abs(g[0]))  # the route takes the gap nearest the line
    normal = np.array([math.cos(phi), math.sin(phi)])
    along = np.array([-math.sin(phi), math.cos(phi)])
    at = np.array([u_w, 0.0]) + t * along + 0.5 * thick * normal
    route = np.array(
        [(u_s, 0.0), at - 1.5 * normal, at + 1.5 * normal, (u_g, 0.0)], dtype=np.float64
    )
    params = dict(wall_h=height, thick=thick, angle_deg=math.degrees(phi), gaps=n_gaps)
    return _Draw(h, route, params, frame)


def _route_lane(
    rng: np.random.Generator, u0: float, u1: float, spread: float
) -> NDArray[np.float64]:
    """A random route from (u0, v) to (u1, v') through three random lateral points."""
    vs = rng.uniform(-spread, spread, 3)
    us = np.linspace(u0, u1, 5)[1:-1]
    return np.array(
        [
            (u0, float(rng.uniform(-1, 1))),
            *zip(us, vs, strict=True),
            (u1, float(rng.uniform(-2, 2))),
        ]
    )


def _dist_to_polyline(
    u: NDArray[np.float64], v: NDArray[np.float64], pts: NDArray[np.float64]
) -> NDArray[np.float64]:
    d = np.full(u.shape, np.inf)
    for a, b in itertools.pairwise(pts):
        ab = b - a
        t = np.clip(((u - a[0]) * ab[0] + (v - a[1]) * ab[1]) / max(ab @ ab, 1e-12), 0.0, 1.0)
        d = np.minimum(d, np.hypot(u - a[0] - t * ab[0], v - a[1] - t * ab[1]))
    return d


def _boxes(
    rng: np.random.Generator,
) -> _Draw:
    frame = _Frame(float(rng.uniform(-math.pi, math.pi)))
    u, v = frame.grids()
    route = _route_lane(rng, -8.0, 8.0, 3.0)
    clear = _dist_to_polyline(u, v, route) < 0.9
    h = np.zeros_like(u)
    placed = 0
    for _ in range(60):
        bu, bv = rng.uniform(-6.0, 6.0), rng.uniform(-7.0, 7.0)
        su, sv = rng.uniform(0.3, 1.5, 2)
        z = float(rng.uniform(0.05, 0.40))
        m = (np.abs(u - bu) < su / 2) & (np.abs(v - bv) < sv / 2)
        if (m & clear).any():
            continue
        h[m] = np.maximum(h[m], z)
        placed += 1
    return _Draw(h, route, {"boxes": placed, "angle": frame.angle}, frame)


def _mounds(
    rng: np.random.Generator,
) -> _Draw:
    frame = _Frame(float(rng.uniform(-math.pi, math.pi)))
    u, v = frame.grids()
    h = np.zeros_like(u)
    for _ in range(int(rng.integers(14, 21))):
        cu, cv = rng.uniform(-6.0, 6.0), rng.uniform(-7.0, 7.0)
        r, a = rng.uniform(0.8, 1.6), rng.uniform(0.08, 0.25)
        h += a * np.exp(-((u - cu) ** 2 + (v - cv) ** 2) / (2 * r**2))
    route = np.array([(-8.0, float(rng.uniform(-1, 1))), (8.0, float(rng.uniform(-2, 2)))])
    return _Draw(h, route, {"angle": frame.angle}, frame)


def _corridor(
    rng: np.random.Generator,
) -> _Draw:
    half = float(rng.uniform(0.8, 1.2))
    while True:
        legs = int(rng.integers(3, 5))
        pts = [np.array([-6.5, float(rng.uniform(-3, 3))])]
        heading = float(rng.uniform(-0.3, 0.3))
        for i in range(legs):
            if i:
                heading += float(rng.choice([-1.0, 1.0]) * math.radians(rng.uniform(45, 90)))
            length = float(rng.uniform(3.5, 6.5))
            pts.append(pts[-1] + length * np.array([math.cos(heading), math.sin(heading)]))
        route = np.array(pts)
        far = np.hypot(*route.T).max()
        # Legs that do not come back within a corridor's width of each other.
        near = min(
            (
                _seg_dist(route[i], route[i + 1], route[j], route[j + 1])
                for i in range(legs)
                for j in range(i + 2, legs)
            ),
            default=math.inf,
        )
        if far <= REACH_R_M - half - 0.3 and near > 2 * half + 0.6:
            break
    frame = _Frame(float(rng.uniform(-math.pi, math.pi)))
    u, v = frame.grids()
    h = np.where(_dist_to_polyline(u, v, route) <= half, 0.0, WALL)
    params = dict(half_width=half, legs=legs, angle=frame.angle)
    first = frame.world(route[:2])
    yaw = math.atan2(first[1, 1] - first[0, 1], first[1, 0] - first[0, 0])
    return _Draw(h, route, params, frame, start_yaw=yaw)


def _seg_dist(
    a: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64], d: NDArray[np.float64]
) -> float:
    ps = np.linspace(0, 1, 20)[:, None]
    p = a + ps * (b - a)
    q = c + ps * (d - c)
    return float(np.min(np.hypot(*(p[:, None, :] - q[None, :, :]).transpose(2, 0, 1))))


def _wfc(
    rng: np.random.Generator,
) -> _Draw:
    """A wfc terrain of ``WFC_TILES`` x ``WFC_TILES`` tiles (18 m x 18 m) filling the tile, the
    start and goal 7.5 m from the centre on opposite sides at a random angle, both on it; the
    route planned over the geometry.
    Raises ``_NoRoute`` when the geometry has none."""
    t = generate("wfc", seed=int(rng.integers(2**31)), grid_shape=(WFC_TILES, WFC_TILES))
    h = np.zeros((round(TILE_M / CELL),) * 2)
    r0 = (h.shape[0] - t.shape[0]) // 2
    c0 = (h.shape[1] - t.shape[1]) // 2
    h[r0 : r0 + t.shape[0], c0 : c0 + t.shape[1]] = t.heights
    angle = float(rng.uniform(-math.pi, math.pi))
    frame = _Frame(angle)
    ends = frame.world([(-7.5, float(rng.uniform(-1, 1))), (7.5, float(rng.uniform(-1, 1)))])
    path = _grid_route(_border(h.copy()), ends[0], ends[1])
    if path is None:
        raise _NoRoute
    # The route in the local frame (``_scenario`` maps it back).
    c, s = math.cos(angle), math.sin(angle)
    d = path - frame.centre
    local = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])
    return _Draw(h, local, {"angle": angle, "wfc_seed": float(t.seed or 0)}, frame)


class _NoRoute(Exception):
    """A draw's geometry has no route: draw again."""


def _grid_route(
    h: NDArray[np.float64], start: NDArray[np.float64], goal: NDArray[np.float64]
) -> NDArray[np.float64] | None:
    """The shortest 8-connected path over cells joined by steps of at most ``WFC_STEP_M`` and
    ``WFC_CLEARANCE_M`` from every steeper one, (K, 2) world metres about every 1 m; None if
    none joins the start's cell to the goal's."""
    from scipy import ndimage
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    steep = np.zeros(h.shape, dtype=bool)
    for axis in (0, 1):
        big = np.abs(np.diff(h, axis=axis)) > WFC_STEP_M
        if axis == 0:
            steep[1:] |= big
            steep[:-1] |= big
        else:
            steep[:, 1:] |= big
            steep[:, :-1] |= big
    r = round(WFC_CLEARANCE_M / CELL)
    disk = np.hypot(*np.mgrid[-r : r + 1, -r : r + 1]) <= r
    free = ~ndimage.binary_dilation(steep, structure=disk)
    rows, cols = h.shape
    idx = np.arange(rows * cols).reshape(rows, cols)
    a_list, b_list, w_list = [], [], []
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        r0, r1 = max(0, -dr), rows - max(0, dr)
        c0, c1 = max(0, -dc), cols - max(0, dc)
        ok = free[r0:r1, c0:c1] & free[r0 + dr : r1 + dr, c0 + dc : c1 + dc]
        a_list.append(idx[r0:r1, c0:c1][ok])
        b_list.append(idx[r0 + dr : r1 + dr, c0 + dc : c1 + dc][ok])
        w_list.append(np.full(int(ok.sum()), math.hypot(dr, dc)))
    a, b, w = np.concatenate(a_list), np.concatenate(b_list), np.concatenate(w_list)
    g = coo_matrix((w, (a, b)), shape=(rows * cols, rows * cols)).tocsr()

    def cell(p: NDArray[np.float64]) -> int:
        return int(idx[int(p[1] / CELL), int(p[0] / CELL)])

    s, e = cell(start), cell(goal)
    if not (free.flat[s] and free.flat[e]):
        return None
    dist, pred = dijkstra(g, directed=False, indices=s, return_predecessors=True)
    if not math.isfinite(dist[e]):
        return None
    chain = [e]
    while chain[-1] != s:
        chain.append(int(pred[chain[-1]]))
    cells = np.array(chain[::-1])
    pts = np.column_stack([(cells % cols + 0.5) * CELL, (cells // cols + 0.5) * CELL])
    keep = np.unique(np.concatenate([np.arange(0, len(pts), 20), [len(pts) - 1]]))
    return np.vstack([start, pts[keep][1:-1], goal])


BUILDERS: dict[str, Callable[[np.random.Generator], _Draw]] = {
    "stairs-ramp": _stairs_ramp,
    "wall-gap": _wall_gap,
    "boxes": _boxes,
    "mounds": _mounds,
    "wfc": _wfc,
    "corridor": _corridor,
}
"""Family -> builder(rng) -> one draw (:class:`_Draw`)."""


def draw_world(family: str, world_seed: int, index: int, attempt: int = 0) -> World | None:
    """One draw of world ``index`` of ``family`` (not yet route-checked); None when the draw's
    geometry has no route (``wfc``) or it fails ``check_scenario``."""
    if family not in BUILDERS:
        raise ValueError(f"unknown world family {family!r}; valid: {', '.join(FAMILIES)}")
    rng = world_rng(world_seed, family, index, attempt)
    try:
        d = BUILDERS[family](rng)
    except _NoRoute:
        return None
    key = [int(world_seed), FAMILY_IDS[family], index, attempt]
    seed = int(np.random.SeedSequence(key).generate_state(1)[0])
    sc = _scenario(family, index, seed, d.heights, d.frame, d.route, d.params, d.start_yaw)
    try:
        check_scenario(sc, sc.name)
    except ValueError:
        return None
    return World(family=family, index=index, attempt=attempt, scenario=sc)


# --- tiling and the route check ----------------------------------------------------------------


def sheet(worlds: Sequence[World]) -> tuple[Scenario, list[Scenario]]:
    """The worlds tiled side by side on one terrain: (the sheet, a scenario on it per world, in
    order: its start, goal and route moved to its tile)."""
    n = len(worlds)
    cols = math.ceil(math.sqrt(n))
    rows = math.ceil(n / cols)
    cells = round(TILE_M / CELL)
    h = np.zeros((rows * cells, cols * cells), dtype=np.float32)
    offsets = []
    for i, w in enumerate(worlds):
        r, c = divmod(i, cols)
        h[r * cells : (r + 1) * cells, c * cells : (c + 1) * cells] = w.scenario.terrain.heights
        offsets.append(np.array([c * TILE_M, r * TILE_M]))
    terrain = Terrain(h, CELL, kind="world-sheet", params={"worlds": n}, seed=0)
    tiled = []
    for w, o in zip(worlds, offsets, strict=True):
        sc = w.scenario
        tiled.append(
            replace(
                sc,
                terrain=terrain,
                start=(sc.start[0] + o[0], sc.start[1] + o[1], sc.start[2]),
                goal=(sc.goal[0] + o[0], sc.goal[1] + o[1]),
                routes=tuple(replace(r, points=r.points + o) for r in sc.routes),
                regions={
                    k: (x0 + o[0], x1 + o[0], y0 + o[1], y1 + o[1])
                    for k, (x0, x1, y0, y1) in sc.regions.items()
                },
            )
        )
    first = tiled[0]
    return replace(first, name=f"{worlds[0].family} ({n} worlds)"), tiled


def follow_route(
    tiled: Sequence[Scenario], spacing_m: float = 1.0
) -> Callable[..., NDArray[np.float64]]:
    """A planning decision (``episode.Decide``) that tracks each episode's route: the route's
    points every ``spacing_m`` metres from the one nearest the robot on."""
    dense = []
    for sc in tiled:
        p = np.asarray(sc.routes[0].points, dtype=np.float64)
        seg = np.hypot(*np.diff(p, axis=0).T)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        at = np.arange(0.0, s[-1], spacing_m)[1:]
        dense.append(
            np.vstack(
                [np.column_stack([np.interp(at, s, p[:, 0]), np.interp(at, s, p[:, 1])]), p[-1:]]
            )
        )

    def decide(k: int, t: float, view: object) -> NDArray[np.float64]:
        pose = view.pose  # type: ignore[attr-defined]
        pts = dense[k]
        i = int(np.argmin(np.hypot(pts[:, 0] - pose.x, pts[:, 1] - pose.y)))
        return pts[min(i + 1, len(pts) - 1) :]

    return decide


def check_worlds(
    worlds: Sequence[World], robot: str, *, num_threads: int | None = None
) -> NDArray[np.bool_]:
    """(len(worlds),) whether ``robot``'s own controller drives each world's route to its goal
    (its nav driver tracking the route in physics from the nominal start, no interventions,
    within 20 s plus three times the route's length over its command speed)."""
    from vamos_sim.nav.episode import EpisodeBatch
    from vamos_sim.robots import get_robot

    if not worlds:
        return np.zeros(0, dtype=bool)
    spec = get_robot(robot)
    whole, tiled = sheet(worlds)
    longest = max(w.route_m for w in worlds)
    cfg = EpisodeConfig(
        timeout_s=20.0 + 3.0 * longest / float(spec.command_speed), max_interventions=0
    )
    tiled = [replace(sc, track_m=5) for sc in tiled]
    with EpisodeBatch(whole, spec, cfg, len(tiled), num_threads=num_threads, episodes=tiled) as b:
        b.reset(np.array([sc.start for sc in tiled]))
        res = b.run(follow_route(tiled))
    return np.array([r.success for r in res])


@dataclass(frozen=True, kw_only=True, eq=False)
class WorldSet:
    """The worlds of one seed: per family, its N worlds, route-checked."""

    world_seed: int
    worlds: dict[str, list[World]]
    """Family -> its worlds, index 0..N-1."""
    redrawn: dict[str, int]
    """Family -> draws replaced (no route, or a robot failed its route)."""


def make_worlds(
    n: int,
    world_seed: int,
    families: Sequence[str] = FAMILIES,
    *,
    robots: Sequence[str] = ("hound", "spot"),
    check: bool = True,
    num_threads: int | None = None,
) -> WorldSet:
    """``n`` worlds per family of ``world_seed`` (module docstring), each route checked with
    every robot of ``robots`` when ``check``; a world whose draws all fail is a ``ValueError``."""
    out: dict[str, list[World]] = {}
    redrawn: dict[str, int] = {}
    for family in families:
        if family not in BUILDERS:
            raise ValueError(f"unknown world family {family!r}; valid: {', '.join(FAMILIES)}")
        attempt = [0] * n
        done: list[World | None] = [None] * n
        count = 0
        while any(d is None for d in done):
            todo = [i for i in range(n) if done[i] is None]
            drawn: list[World] = []
            for i in todo:
                while True:
                    if attempt[i] >= MAX_ATTEMPTS:
                        raise ValueError(
                            f"world {i} of {family!r} (world seed {world_seed}): no draw of "
                            f"{MAX_ATTEMPTS} has a route every robot drives"
                        )
                    w = draw_world(family, world_seed, i, attempt[i])
                    if w is not None:
                        break
                    attempt[i] += 1
                    count += 1
                drawn.append(w)
            ok = np.ones(len(drawn), dtype=bool)
            if check:
                for robot in robots:
                    ok &= check_worlds(drawn, robot, num_threads=num_threads)
            for w, good in zip(drawn, ok, strict=True):
                if good:
                    done[w.index] = w
                else:
                    attempt[w.index] += 1
                    count += 1
        out[family] = [d for d in done if d is not None]
        redrawn[family] = count
    return WorldSet(world_seed=world_seed, worlds=out, redrawn=redrawn)
