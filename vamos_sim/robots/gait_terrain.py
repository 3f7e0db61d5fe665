"""The perceptive trot's view of the ground: a scene's heightfield as height samples around feet.

``terrain_from_model`` reads the hfield "terrain" of a compiled scene back into a ``Terrain``
(vertices at cell centres, world frame = terrain frame up to an origin shift, as
``vamos_sim.terrain.add_hfield`` lays it out). ``HeightMap`` wraps it with two maps derived once
(the highest ground within a foot radius, and which cells have no riser nearby) and samples
them at level-frame points of N robots, vectorised. ``TrotGait`` uses it when given a terrain.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import maximum_filter, minimum_filter

from vamos_sim.robots.frames import clip, stack_last
from vamos_sim.terrain import Terrain, heights_from_model

#: How far behind a touchdown point the shank test looks, metres, and in how many samples.
SHANK_REACH_M = 0.2
SHANK_SAMPLES = 4


def terrain_from_model(
    model: mujoco.MjModel, *, name: str = "terrain"
) -> tuple[Terrain, tuple[float, float]]:
    """The hfield ``name`` of a compiled scene as a ``Terrain`` plus the world (x, y), metres,
    of its origin (the outer corner of cell (0, 0)). A model without it is an error."""
    heights = heights_from_model(model, name=name)
    hid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_HFIELD, name)
    gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
    cols = heights.shape[1]
    radius_x = float(model.hfield_size[hid, 0])
    cell = 2.0 * radius_x / (cols - 1)
    pos = model.geom_pos[gid] if gid >= 0 else np.zeros(3)
    origin_x = float(pos[0]) - radius_x - 0.5 * cell
    origin_y = float(pos[1]) - float(model.hfield_size[hid, 1]) - 0.5 * cell
    return Terrain(heights.astype(np.float32), cell), (origin_x, origin_y)


#: Points ``Bilinear`` samples at a time (more than twice as many are split into blocks).
BILINEAR_BLOCK = 8192


class Bilinear:
    """``Terrain.height_at`` of one terrain, its arithmetic in the same order (the same
    heights, bit for bit: ``tests/test_gait.py`` checks it), without its per-call checks and
    with the grid flattened once: the perceptive trot and the policy's height scan sample
    several times per control step."""

    def __init__(self, terrain: Terrain) -> None:
        self.rows, self.cols = terrain.shape
        self.cell = float(terrain.cell_size)
        self.flat = np.ascontiguousarray(terrain.heights).ravel()

    def height_at(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """(..., 2) float64 terrain-frame points, metres -> (...) bilinear heights, metres
        (clamped to the edge cells outside the grid). Many points are sampled in blocks of
        ``BILINEAR_BLOCK``: each step's temporaries then stay in the cache (96,000 points:
        2.5x faster), and every point's arithmetic is the same."""
        flat = points.reshape(-1, 2)
        if len(flat) <= 2 * BILINEAR_BLOCK:
            return self._sample(points)
        out = np.empty(len(flat))
        for lo in range(0, len(flat), BILINEAR_BLOCK):
            out[lo : lo + BILINEAR_BLOCK] = self._sample(flat[lo : lo + BILINEAR_BLOCK])
        return out.reshape(points.shape[:-1])

    def _sample(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """``height_at`` in one pass."""
        rows, cols, cell = self.rows, self.cols, self.cell
        u = np.minimum(np.maximum(points[..., 0] / cell - 0.5, 0.0), cols - 1.0)
        v = np.minimum(np.maximum(points[..., 1] / cell - 0.5, 0.0), rows - 1.0)
        c0 = np.minimum(u.astype(np.intp), cols - 2)
        r0 = np.minimum(v.astype(np.intp), rows - 2)
        fu, fv = u - c0, v - r0
        h, i = self.flat, r0 * cols + c0
        h00, h01 = h.take(i), h.take(i + 1)
        h10, h11 = h.take(i + cols), h.take(i + cols + 1)
        gu = 1 - fu
        return np.asarray((h00 * gu + h01 * fu) * (1 - fv) + (h10 * gu + h11 * fu) * fv)


@dataclass(frozen=True, eq=False, kw_only=True)
class HeightMap:
    """A terrain sampled at level-frame points (origin at a robot's base, x along its heading)."""

    terrain: Terrain
    """The ground; heights in metres, world z."""
    origin: tuple[float, float] = (0.0, 0.0)
    """World (x, y) of the terrain frame's origin, metres."""
    foot_radius_m: float = 0.035
    """Radius of the foot sphere, metres: ``dilated`` is the highest ground within it."""
    edge_margin_m: float = 0.06
    """A cell is ``flat`` when no height change of ``edge_drop_m`` lies within this distance
    (a square window, rounded to whole cells, at least one), metres."""
    edge_drop_m: float = 0.03
    """Height change that marks a riser edge, metres."""
    shank_slope: float = 0.0
    """A touchdown point is refused when ground behind it (along -x of the level frame, within
    ``SHANK_REACH_M``) rises above it by more than ``shank_slope`` times the distance: the
    shank, sloping up and back from the foot to the knee, would rest on a riser's edge (a
    foot put down just past the edge of a step it walks down). 0 turns the test off."""
    dilated: Terrain = field(init=False)
    """Highest ground within ``foot_radius_m`` (whole cells, at least one) of each cell."""
    flat: NDArray[np.bool_] = field(init=False)
    """(rows, cols) cells with no riser within ``edge_margin_m``."""
    ground: Bilinear = field(init=False)
    """``terrain``'s heights, sampled."""
    ground_dilated: Bilinear = field(init=False)
    """``dilated``'s heights, sampled."""

    def __post_init__(self) -> None:
        h = self.terrain.heights
        cell = self.terrain.cell_size
        reach = 1 + 2 * math.ceil(self.foot_radius_m / cell - 1e-9)
        object.__setattr__(
            self, "dilated", Terrain(maximum_filter(h, size=reach, mode="nearest"), cell)
        )
        k = 1 + 2 * max(1, round(self.edge_margin_m / cell))
        span = maximum_filter(h, size=k, mode="nearest") - minimum_filter(h, size=k, mode="nearest")
        object.__setattr__(self, "flat", span < self.edge_drop_m)
        object.__setattr__(self, "ground", Bilinear(self.terrain))
        object.__setattr__(self, "ground_dilated", Bilinear(self.dilated))

    def pose(self, base_pos: NDArray[np.float64], yaw: NDArray[np.float64]) -> Pose:
        """The level frames of N robots at ``base_pos`` (N, 3) with ``yaw`` (N,), derived once
        (a control step samples the map several times with the same frames)."""
        return Pose(
            cos=np.cos(yaw),
            sin=np.sin(yaw),
            x=base_pos[:, 0] - self.origin[0],
            y=base_pos[:, 1] - self.origin[1],
        )

    def world(
        self, base_pos: NDArray[np.float64], yaw: NDArray[np.float64], xy: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Level-frame points ``xy`` (N, ..., 2) of robots at ``base_pos`` (N, 3) with ``yaw``
        (N,) -> (N, ..., 2) terrain-frame points, metres."""
        return self.pose(base_pos, yaw).world(xy)

    def level(
        self, base_pos: NDArray[np.float64], yaw: NDArray[np.float64], w: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """The inverse of ``world``: terrain-frame points ``w`` (N, ..., 2) -> (N, ..., 2)
        level-frame points of robots at ``base_pos`` (N, 3) with ``yaw`` (N,), metres."""
        return self.pose(base_pos, yaw).level(w)

    def height(
        self,
        base_pos: NDArray[np.float64],
        yaw: NDArray[np.float64],
        xy: NDArray[np.float64],
        *,
        dilated: bool = False,
    ) -> NDArray[np.float64]:
        """(N, ...) ground height, world z, metres, under level-frame points ``xy`` (N, ..., 2)
        (bilinear; ``dilated``: the highest ground within a foot radius)."""
        return self.height_at(self.pose(base_pos, yaw), xy, dilated=dilated)

    def height_at(
        self, pose: Pose, xy: NDArray[np.float64], *, dilated: bool = False
    ) -> NDArray[np.float64]:
        """``height`` for robots in ``pose`` (``HeightMap.pose``)."""
        ter = self.ground_dilated if dilated else self.ground
        return ter.height_at(pose.world(xy))

    def avoid_edges(
        self, base_pos: NDArray[np.float64], yaw: NDArray[np.float64], target: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """(N, L, 2) level-frame touchdown points, moved along x (the heading) by the smallest
        shift in -0.12..0.12 m (0.02 m steps) that lands on a ``flat`` cell with room for the
        shank (``shank_slope``); a point with no such cell in reach stays where it is."""
        return self.avoid_edges_at(self.pose(base_pos, yaw), target)

    def avoid_edges_at(self, pose: Pose, target: NDArray[np.float64]) -> NDArray[np.float64]:
        """``avoid_edges`` for robots in ``pose``. The shifts are tried in two rounds: the
        smallest for every point, then all of them for the points it does not suit (most
        touchdowns need none: the same points as trying all at once, at a fraction of the
        samples)."""
        shifts = _EDGE_SHIFTS
        out = target.copy()
        first_ok = self._landing_ok(pose, _shifted(target[:, :, None, :], shifts[:1]))[..., 0]
        n_idx, l_idx = np.nonzero(~first_ok)
        shift = np.full(first_ok.shape, shifts[0])
        if len(n_idx):
            pts = _shifted(target[n_idx, l_idx][:, None, :], shifts)
            ok = self._landing_ok(pose.rows(n_idx, 1), pts)  # (M, 13)
            first = np.argmax(ok, axis=-1)  # the smallest shift that is flat (0 if none)
            shift[n_idx, l_idx] = np.where(ok.any(axis=-1), shifts[first], 0.0)
        out[..., 0] += shift
        return out

    def _landing_ok(self, pose: Pose, pts: NDArray[np.float64]) -> NDArray[np.bool_]:
        """(M, ..., K) whether level-frame touchdown points ``pts`` (M, ..., K, 2) of the robots
        in ``pose`` land on a ``flat`` cell with room for the shank."""
        w = pose.world(pts)
        rows, cols = self.flat.shape
        cell = self.terrain.cell_size
        ci = clip(np.floor(w[..., 0] / cell).astype(np.intp), 0, cols - 1)
        ri = clip(np.floor(w[..., 1] / cell).astype(np.intp), 0, rows - 1)
        ok = self.flat[ri, ci]
        if self.shank_slope > 0:
            back = np.arange(1, SHANK_SAMPLES + 1) * (SHANK_REACH_M / SHANK_SAMPLES)
            behind = np.repeat(pts[..., None, :], len(back), axis=-2)
            behind[..., 0] -= back
            rise = self.ground_dilated.height_at(pose.world(behind))
            rise -= self.ground.height_at(w)[..., None]
            ok &= np.all(rise <= self.shank_slope * back, axis=-1)
        return ok


#: Fore-aft shifts ``avoid_edges`` tries, metres, smallest first.
_EDGE_SHIFTS = np.linspace(-0.12, 0.12, 13)
_EDGE_SHIFTS = _EDGE_SHIFTS[np.argsort(np.abs(_EDGE_SHIFTS), kind="stable")]


def _shifted(points: NDArray[np.float64], shifts: NDArray[np.float64]) -> NDArray[np.float64]:
    """(..., K, 2) copies of the (..., 1, 2) ``points`` moved along x by each of ``shifts`` (K,)."""
    out = np.repeat(points, len(shifts), axis=-2)
    out[..., 0] += shifts
    return out


@dataclass(frozen=True, eq=False)
class Pose:
    """The level frames of N robots (``HeightMap.pose``): each robot's yaw and base position,
    terrain frame, as the sampling needs them."""

    cos: NDArray[np.float64]
    """(N,) cosine of the yaw."""
    sin: NDArray[np.float64]
    """(N,) sine of the yaw."""
    x: NDArray[np.float64]
    """(N,) base x, terrain frame, metres."""
    y: NDArray[np.float64]
    """(N,) base y, terrain frame, metres."""

    def rows(self, rows: NDArray[np.intp], extra_dims: int = 0) -> Pose:
        """The frames of robots ``rows`` (M,), with ``extra_dims`` trailing axes of size 1 (a
        pose for points shaped (M, K..., 2) whose robots differ along M)."""
        shape = (-1,) + (1,) * extra_dims
        return Pose(
            cos=self.cos[rows].reshape(shape),
            sin=self.sin[rows].reshape(shape),
            x=self.x[rows].reshape(shape),
            y=self.y[rows].reshape(shape),
        )

    def world(self, xy: NDArray[np.float64]) -> NDArray[np.float64]:
        """Level-frame points ``xy`` (N, ..., 2) -> (N, ..., 2) terrain-frame points, metres."""
        c, s, bx, by = self._shaped(xy.ndim)
        wx = bx + c * xy[..., 0] - s * xy[..., 1]
        wy = by + s * xy[..., 0] + c * xy[..., 1]
        return stack_last([wx, wy])

    def level(self, w: NDArray[np.float64]) -> NDArray[np.float64]:
        """Terrain-frame points ``w`` (N, ..., 2) -> (N, ..., 2) level-frame points, metres."""
        c, s, bx, by = self._shaped(w.ndim)
        dx = w[..., 0] - bx
        dy = w[..., 1] - by
        return stack_last([c * dx + s * dy, -s * dx + c * dy])

    def _shaped(self, ndim: int) -> tuple[NDArray[np.float64], ...]:
        """cos, sin, x, y broadcastable against the (N, ...) coordinates of (N, ..., 2) points
        (of ``ndim`` dimensions)."""
        extra = ndim - 1 - self.cos.ndim
        if extra == 0:
            return self.cos, self.sin, self.x, self.y
        shape = self.cos.shape + (1,) * extra
        return (
            self.cos.reshape(shape),
            self.sin.reshape(shape),
            self.x.reshape(shape),
            self.y.reshape(shape),
        )
