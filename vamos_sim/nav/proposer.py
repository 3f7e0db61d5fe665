"""Candidate proposers: the planner's part of the loop, pixel paths toward the goal.

A proposer sees what the planner sees, a :class:`PlannerView` (the camera, the robot's pose, the
goal in pixels, the scene), and returns pixel paths of 5 points each. It never sees the robot's
identity or an affordance model, so one proposer serves every robot.

:class:`ScriptedProposer` stands in for the trained VAMOS planner (its weights are not
available): from the routes the scene makes visible (:class:`~vamos_sim.nav.scenarios.Route`),
it draws candidates the way a sampled VLM spreads them: a route drawn per candidate from the
routes' weights sharpened or flattened by the temperature, the path along it from the robot
over a short horizon, pixel noise scaled by the temperature, in mirrored pairs (the paper's
horizontal-flip augmentation makes a planner's errors symmetric), and with probability
``mistake_rate`` a planner mistake: the straight line at the goal, through whatever stands on
it. Only what the camera sees is proposed: a path is cut where it leaves the image or disappears
behind something (its pixel no longer lands back on it).

:class:`PaliGemmaProposer` wraps :class:`vamos_sim.planner.paligemma.PaliGemmaPlanner` in the same
interface (an image rendered offscreen where OpenGL works, else a grey image).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from vamos_sim.nav.scenarios import Route
from vamos_sim.planner import CameraRig, RobotPose
from vamos_sim.terrain import Terrain

PATH_POINTS = 5
"""Points per candidate (the paper's k = 5)."""


@dataclass(frozen=True, kw_only=True, eq=False)
class PlannerView:
    """What the planner is given at one planning step."""

    rig: CameraRig
    """The robot's camera."""
    pose: RobotPose
    """The robot's pose (footprint, world frame)."""
    goal_world: tuple[float, float]
    """The current goal (x, y), metres, world frame (the course waypoint being sought)."""
    goal_pixel: NDArray[np.float64]
    """(2,) the goal in pixels (u, v) of the image (inside it: the loop rotates until it is)."""
    terrain: Terrain
    """The scene (for the scripted proposer's visibility test and for rendering)."""
    routes: tuple[Route, ...]
    """The routes the scene makes visible."""


@dataclass(frozen=True, kw_only=True, eq=False)
class Proposal:
    """Candidates of one planning step, in the planner's order (the first: its most likely)."""

    pixel_paths: list[NDArray[np.float64]]
    """Per candidate, (k, 2) pixels (u, v), k <= 5."""
    labels: list[str]
    """Per candidate, the route it follows (scripted) or ``"vlm"``; ``"mistake"`` for a planner
    mistake."""


class Proposer(Protocol):
    """The planner interface of the closed loop."""

    def propose(self, view: PlannerView, rng: np.random.Generator) -> Proposal:
        """Candidate pixel paths toward ``view.goal_pixel``."""
        ...


@dataclass(frozen=True, kw_only=True)
class ScriptedProposerConfig:
    """How the scripted planner samples."""

    num_candidates: int = 6
    """Candidates per planning step (an even number gives whole mirrored pairs)."""
    horizon_m: float = 8.0
    """Length of each candidate along its route, metres (cut where the camera stops seeing
    it): long enough to reach past the obstacle or the stairs ahead, as the paper's long-horizon
    labels do."""
    temperature: float = 0.3
    """Spread, dimensionless: route weights are raised to ``1 / temperature`` and the pixel
    noise is ``pixel_noise * temperature / 0.3`` (the paper: 0.1 navigation, 0.3
    embodiment, 1.0 obstacle experiments)."""
    pixel_noise: float = 2.0
    """Std of the per-point pixel noise at temperature 0.3, pixels (224 x 224 image)."""
    mistake_rate: float | None = None
    """Probability of a mistake per candidate (None: the scenario's ``mistake_rate``)."""
    min_length_m: float = 0.8
    """Shortest visible candidate kept (from the robot to its last point), metres; near the goal
    half the distance to it."""

    def __post_init__(self) -> None:
        if int(self.num_candidates) != self.num_candidates or self.num_candidates < 1:
            raise ValueError(f"num_candidates must be >= 1, got {self.num_candidates!r}.")
        for name in ("horizon_m", "temperature", "min_length_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number, got {v!r}.")
        if not (math.isfinite(self.pixel_noise) and self.pixel_noise >= 0):
            raise ValueError(f"pixel_noise must be >= 0 pixels, got {self.pixel_noise!r}.")
        if self.mistake_rate is not None and not 0.0 <= self.mistake_rate <= 1.0:
            raise ValueError(f"mistake_rate must be in [0, 1], got {self.mistake_rate!r}.")


def _arc(points: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(points, axis=0).T))])


def _at(points: NDArray[np.float64], s: NDArray[np.float64]) -> NDArray[np.float64]:
    """Points at arc lengths s along a polyline (clamped to its ends)."""
    a = _arc(points)
    return np.column_stack([np.interp(s, a, points[:, 0]), np.interp(s, a, points[:, 1])])


def _project_onto(points: NDArray[np.float64], p: NDArray[np.float64]) -> float:
    """Arc length of the point of a polyline closest to p."""
    a, b = points[:-1], points[1:]
    ab = b - a
    t = np.clip(
        np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0, 1
    )
    d = np.hypot(*(a + t[:, None] * ab - p).T)
    i = int(np.argmin(d))
    return float(_arc(points)[i] + t[i] * math.hypot(*ab[i]))


DENSE = 24
"""Samples of a route over the horizon before the visible part is cut out."""


def route_samples(
    route: NDArray[np.float64], position: NDArray[np.float64], horizon_m: float, n: int = DENSE
) -> NDArray[np.float64]:
    """(n, 2) world points from near ``position`` along ``route`` over ``horizon_m`` metres.

    The path starts at the robot and joins the route: within the first 1.2 m the points are
    blends of the robot's position and the route point ahead (weight of the robot 0.5 at the
    robot, falling linearly to 0), so a robot beside its route is led back onto it."""
    pts = np.vstack([route, route[-1:]])
    s0 = _project_onto(pts, position)
    left = _arc(pts)[-1] - s0
    d = min(horizon_m, left) * (np.arange(1, n + 1) / n)
    ahead = _at(pts, s0 + d)
    w = np.clip(0.5 * (1.0 - d / 1.2), 0.0, None)[:, None]
    out: NDArray[np.float64] = w * position[None, :] + (1.0 - w) * ahead
    return out


def route_candidate(
    route: NDArray[np.float64], position: NDArray[np.float64], horizon_m: float
) -> NDArray[np.float64]:
    """(5, 2): :func:`route_samples` resampled to 5 points evenly spaced along them."""
    return _resample(route_samples(route, position, horizon_m))


def visible_prefix(
    rig: CameraRig, pose: RobotPose, terrain: Terrain, world: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """Pixels of the first run of points of a world path the camera sees: (n, 2), and their
    indices (n,) into ``world`` (points too near to be in the image are skipped; the run ends
    before the first hidden point: a planner draws on what it sees).

    world: (k, 2) metres on the ground. A point counts if it projects into the image and its
    pixel unprojects back onto the ground within ``0.25 m + 5 %`` of its distance from the
    camera (nothing hides it)."""
    z = terrain.height_at(np.clip(world, 0.0, np.asarray(terrain.size) - 1e-6))
    pts3 = np.column_stack([world, z])
    uv, front = rig.project(pts3, pose)
    ok = front & rig.camera.in_image(uv)
    if ok.any():
        back, valid = rig.unproject_to_ground(np.nan_to_num(uv), terrain, pose)
        rng_m = np.hypot(world[:, 0] - pose.x, world[:, 1] - pose.y)
        err = np.hypot(*(back[:, :2] - world).T)
        ok &= valid & (np.nan_to_num(err, nan=np.inf) <= 0.25 + 0.05 * rng_m)
    first = int(np.argmax(ok)) if ok.any() else len(ok)
    rest = ok[first:]
    n = int(np.argmin(rest)) if not rest.all() else len(rest)
    return uv[first : first + n], np.arange(first, first + n)


class ScriptedProposer:
    """Candidates from the scene's routes (module docstring)."""

    def __init__(self, config: ScriptedProposerConfig | None = None, *, mistake_rate: float = 0.0):
        """config: sampling settings; mistake_rate: the scene's rate, used when
        ``config.mistake_rate`` is None."""
        self.config = config or ScriptedProposerConfig()
        rate = self.config.mistake_rate
        self.mistake_rate = float(mistake_rate if rate is None else rate)

    def resampled(self, temperature: float, num_candidates: int) -> ScriptedProposer:
        """The same planner at another temperature and candidate count (sampling again)."""
        cfg = replace(self.config, temperature=temperature, num_candidates=num_candidates)
        return ScriptedProposer(cfg, mistake_rate=self.mistake_rate)

    def propose(self, view: PlannerView, rng: np.random.Generator) -> Proposal:
        """Pixel paths toward the goal (module docstring)."""
        cfg = self.config
        pos = np.array([view.pose.x, view.pose.y])
        goal = np.asarray(view.goal_world, dtype=np.float64)
        routes = [r for r in view.routes if not r.mistake]
        if not routes:
            routes = [Route(name="straight", points=np.vstack([pos, goal]))]
        w = np.array([r.weight for r in routes]) ** (1.0 / cfg.temperature)
        w /= w.sum()
        noise_px = cfg.pixel_noise * cfg.temperature / 0.3
        # Near the goal a path to it is short: accept half the distance to it.
        min_length = min(cfg.min_length_m, 0.5 * float(np.hypot(*(goal - pos))))
        paths: list[NDArray[np.float64]] = []
        labels: list[str] = []
        pair: NDArray[np.float64] | None = None
        for i in range(cfg.num_candidates):
            mistake = rng.random() < self.mistake_rate
            if mistake:
                dense = route_samples(np.vstack([pos, goal]), pos, cfg.horizon_m)
                name = "mistake"
            else:
                r = routes[int(rng.choice(len(routes), p=w))]
                dense = route_samples(_toward(r.points, goal), pos, cfg.horizon_m)
                name = r.name
            uv = seen_pixels(view, dense, min_length)
            if uv is None:
                continue
            # Mirrored pairs: every other candidate takes the previous one's noise, flipped.
            if i % 2 == 0 or pair is None:
                pair = rng.normal(0.0, noise_px, (PATH_POINTS, 2))
                eps = pair
            else:
                eps = pair * np.array([-1.0, 1.0])
            paths.append(_with_noise(view, uv, eps))
            labels.append(name)
        return Proposal(pixel_paths=paths, labels=labels)


@dataclass(frozen=True, kw_only=True)
class SamplerProposerConfig:
    """How the route-free sampler spreads its candidates."""

    num_candidates: int = 6
    """Candidates per planning step (an even number gives whole mirrored pairs)."""
    horizon_m: float = 8.0
    """Longest candidate along its curve, metres (each drawn between ``min_fraction`` and 1 of
    it, then cut where the camera stops seeing the ground)."""
    min_fraction: float = 0.6
    """Shortest drawn length, as a fraction of ``horizon_m`` (lengths are varied)."""
    temperature: float = 0.3
    """Spread, dimensionless: the lateral spread is ``lateral_std * sqrt(temperature / 0.3)``
    and the pixel noise ``pixel_noise * temperature / 0.3``."""
    lateral_std: float = 0.3
    """Std of a candidate's lateral offset from the line to the goal at temperature 0.3, as a
    fraction of min(distance to the goal, ``horizon_m``)."""
    max_lateral: float = 0.6
    """Largest lateral offset drawn, as the same fraction."""
    pixel_noise: float = 2.0
    """Std of the per-point pixel noise at temperature 0.3, pixels (224 x 224 image)."""
    mistake_rate: float = 0.1
    """Probability that a candidate is the straight line at the goal (a planner mistake)."""
    min_length_m: float = 0.8
    """Shortest visible candidate kept, metres; near the goal half the distance to it."""

    def __post_init__(self) -> None:
        if int(self.num_candidates) != self.num_candidates or self.num_candidates < 1:
            raise ValueError(f"num_candidates must be >= 1, got {self.num_candidates!r}.")
        for name in ("horizon_m", "temperature", "min_length_m", "max_lateral"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number, got {v!r}.")
        for name in ("pixel_noise", "lateral_std"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be >= 0, got {v!r}.")
        if not 0.0 < self.min_fraction <= 1.0:
            raise ValueError(f"min_fraction must be in (0, 1], got {self.min_fraction!r}.")
        if not 0.0 <= self.mistake_rate <= 1.0:
            raise ValueError(f"mistake_rate must be in [0, 1], got {self.mistake_rate!r}.")


SAMPLER_DENSE = 48
"""Samples of a sampler candidate's curve before the visible part is cut out."""


class SamplerProposer:
    """Candidates toward the goal told nothing of the scene's routes: a stand-in for a sampled
    VLM that knows where the goal is and what it sees, not what the robot can drive.

    Each candidate leaves the line from the robot to the current goal and comes back to it: in
    the frame of that line (``s`` the fraction of the way along it, ``D`` its length) its
    lateral offset is ``o * rise(s / s1) * (1 - rise((s - s2) / (1 - s2)))``, ``rise`` the
    smoothstep, so it bends out over the first ``s1`` of the way, holds ``o`` metres aside, and
    comes back after ``s2`` (a detour around something, or through a gap to one side). ``o`` is
    drawn from a normal of std ``lateral_std`` x min(``D``, ``horizon_m``) (wider at a higher
    temperature, clipped to ``max_lateral``), ``s1`` from 0.1-0.5 and ``s2`` from ``s1``-1 (1:
    it holds its offset to the end): curvature, offsets and lengths varied (each cut at a
    length drawn between ``min_fraction`` and 1 of ``horizon_m``). Mirrored pairs: every other
    candidate takes the previous one's shape (length, bend, offset) and pixel noise flipped
    about the line. With probability ``mistake_rate`` a candidate is the straight line at the
    goal. What the camera sees of it is kept (:func:`visible_prefix`: cut where it leaves the
    image or goes behind something, the scene's depth), as 5 points with pixel noise. It reads
    the view's camera, pose and goal, and the terrain's surface for visibility only: no heights
    turned into costs, no affordance, no robot.
    """

    def __init__(self, config: SamplerProposerConfig | None = None) -> None:
        self.config = config or SamplerProposerConfig()

    def resampled(self, temperature: float, num_candidates: int) -> SamplerProposer:
        """The same sampler at another temperature and candidate count (sampling again)."""
        return SamplerProposer(
            replace(self.config, temperature=temperature, num_candidates=num_candidates)
        )

    @staticmethod
    def curve(
        pos: NDArray[np.float64],
        goal: NDArray[np.float64],
        offset: float,
        s1: float,
        s2: float,
        length: float,
    ) -> NDArray[np.float64]:
        """(SAMPLER_DENSE, 2) world points of one candidate after ``pos`` (class docstring),
        cut at ``length`` metres of arc."""
        d = goal - pos
        u = d / max(float(np.hypot(*d)), 1e-9)
        s = np.linspace(0.0, 1.0, 8 * SAMPLER_DENSE + 1)
        lateral = offset * _rise(s / s1) * (1.0 - _rise((s - s2) / max(1.0 - s2, 1e-9)))
        pts = pos + s[:, None] * d + lateral[:, None] * np.array([-u[1], u[0]])
        arc = np.linspace(0.0, min(length, float(_arc(pts)[-1])), SAMPLER_DENSE + 1)[1:]
        return _at(pts, arc)

    def propose(self, view: PlannerView, rng: np.random.Generator) -> Proposal:
        """Pixel paths toward the goal (class docstring)."""
        cfg = self.config
        pos = np.array([view.pose.x, view.pose.y])
        goal = np.asarray(view.goal_world, dtype=np.float64)
        dist = float(np.hypot(*(goal - pos)))
        spread = cfg.lateral_std * min(dist, cfg.horizon_m) * math.sqrt(cfg.temperature / 0.3)
        limit = cfg.max_lateral * min(dist, cfg.horizon_m)
        noise_px = cfg.pixel_noise * cfg.temperature / 0.3
        min_length = min(cfg.min_length_m, 0.5 * dist)
        paths: list[NDArray[np.float64]] = []
        labels: list[str] = []
        offset, length, s1, s2 = 0.0, cfg.horizon_m, 0.1, 0.9
        pair = np.zeros((PATH_POINTS, 2))
        for i in range(cfg.num_candidates):
            if i % 2 == 0:
                length = cfg.horizon_m * rng.uniform(cfg.min_fraction, 1.0)
                s1 = rng.uniform(0.1, 0.5)
                s2 = rng.uniform(s1, 1.0)
                offset = float(np.clip(rng.normal(0.0, spread), -limit, limit))
                pair = rng.normal(0.0, noise_px, (PATH_POINTS, 2))
                o, eps = offset, pair
            else:  # the previous candidate mirrored about the line to the goal
                o, eps = -offset, pair * np.array([-1.0, 1.0])
            mistake = rng.random() < cfg.mistake_rate
            dense = self.curve(pos, goal, 0.0 if mistake else o, s1, s2, length)
            uv = seen_pixels(view, dense, min_length)
            if uv is None:
                continue
            paths.append(_with_noise(view, uv, eps))
            labels.append("mistake" if mistake else "sampler")
        return Proposal(pixel_paths=paths, labels=labels)


def _rise(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Smoothstep: 0 below 0, 1 above 1, 3x^2 - 2x^3 between."""
    c = np.clip(x, 0.0, 1.0)
    out: NDArray[np.float64] = c * c * (3.0 - 2.0 * c)
    return out


def seen_pixels(
    view: PlannerView, dense: NDArray[np.float64], min_length: float
) -> NDArray[np.float64] | None:
    """What the camera sees of a dense (n, 2) world path from the robot: the pixels (k, 2), k
    >= 2, of 5 points evenly spaced along its visible prefix (:func:`visible_prefix`), or None
    when that prefix ends within ``min_length`` metres of the robot or holds under 2 points."""
    pos = np.array([view.pose.x, view.pose.y])
    _, idx = visible_prefix(view.rig, view.pose, view.terrain, dense)
    if len(idx) < 2 or np.hypot(*(dense[idx[-1]] - pos)) < min_length:
        return None
    uv, idx = visible_prefix(view.rig, view.pose, view.terrain, _resample(dense[idx]))
    return uv if len(idx) >= 2 else None


def _with_noise(
    view: PlannerView, uv: NDArray[np.float64], eps: NDArray[np.float64]
) -> NDArray[np.float64]:
    """(5, 2): ``uv`` plus the (5, 2) pixel noise ``eps`` (far points spread more), clipped to
    the image, resampled to 5 points."""
    ramp = np.linspace(0.3, 1.0, PATH_POINTS)[:, None]
    cam = view.rig.camera
    return _resample(np.clip(uv + (eps * ramp)[: len(uv)], 0.0, [cam.width, cam.height]))


def _toward(route: NDArray[np.float64], goal: NDArray[np.float64]) -> NDArray[np.float64]:
    """The route, ending at the current goal when the goal lies before the route's end (a
    course waypoint): cut at the route point closest to the goal."""
    pts = np.asarray(route, dtype=np.float64)
    s = _project_onto(pts, goal)
    a = _arc(pts)
    keep = a < s
    return np.vstack([pts[keep], _at(pts, np.array([s])), goal[None, :]])


def _resample(uv: NDArray[np.float64]) -> NDArray[np.float64]:
    """(n, 2) pixel polyline -> (5, 2) points evenly spaced along it (n >= 2)."""
    a = _arc(uv)
    if a[-1] <= 0:
        return np.repeat(uv[:1], PATH_POINTS, axis=0)
    return _at(uv, np.linspace(0.0, a[-1], PATH_POINTS + 1)[1:])


class PaliGemmaProposer:
    """A :class:`vamos_sim.planner.paligemma.PaliGemmaPlanner` as a :class:`Proposer`."""

    def __init__(
        self, planner: Any, *, num_samples: int = 5, temperature: float | str = "embodiment"
    ) -> None:
        """planner: a loaded ``PaliGemmaPlanner``; num_samples and temperature: its sampling."""
        self.planner = planner
        self.num_samples = int(num_samples)
        self.temperature = temperature
        self._renderer: Any = None
        self._tried = False

    def _image(self, view: PlannerView) -> NDArray[np.uint8]:
        if not self._tried:
            from vamos_sim.planner.render import open_renderer

            self._tried = True
            self._renderer, _ = open_renderer(view.terrain, view.rig)
        if self._renderer is not None:
            img: NDArray[np.uint8] = self._renderer.render(view.pose)
            return img
        c = view.rig.camera
        return np.full((c.height, c.width, 3), 128, dtype=np.uint8)

    def propose(self, view: PlannerView, rng: np.random.Generator) -> Proposal:
        """Sample the VLM on the rendered view; its paths are already in pixels."""
        res = self.planner.plan(
            self._image(view),
            view.goal_pixel,
            num_samples=self.num_samples,
            temperature=self.temperature,
            seed=int(rng.integers(2**31)),
        )
        paths = [np.asarray(p, dtype=np.float64) for p in res.pixel_paths]
        return Proposal(pixel_paths=paths, labels=["vlm"] * len(paths))
