"""Where ``vamos-sim vlm-data`` gets its travelled paths: three trajectory sources.

- :func:`pursuit_trajectories` (``source="pursuit"``, physics): Hound's own pure-pursuit
  controller (:class:`vamos_sim.robots.PurePursuitController`, ``reset_path``) follows random
  smooth waypoint paths (:func:`smooth_random_paths`, continuous curvature, turning radius
  >= 1 / ``max_curvature``) in MuJoCo through the engine's
  :func:`vamos_sim.sim.simulate`. The recorded base pose is the trajectory: (x, y) of the base
  body, and yaw, pitch and roll from its quaternion, so the camera of each label sits where the
  simulated body put it (on rough ground the body's pitch differs from the terrain slope by
  several degrees, ~10 px at 224 px). Curved *and* physical: the car slows on slopes, slides,
  stalls against walls, and the labels say what it really did. Cut where the base leaves the
  map or tilts past ``max_tilt_rad`` (rolled over); diverged physics is dropped.
- :func:`rollout_trajectories` (``source="rollouts"``, physics): the robot's controller driving
  *straight lines* along random headings through :func:`vamos_sim.data.label_rollouts` (Hound
  or Spot, the affordance data recipe). The rollout paths carry (x, y) only: yaw is taken from
  the path tangent. Straight lines have curvature ~1, so the curvature ranking mostly sorts
  small deviations.
- :func:`unicycle_trajectories` (``source="unicycle"``, **not physical**): a kinematic unicycle
  with a yaw rate redrawn every second, integrated over the heightfield without physics: it
  goes anywhere, including up walls. It exists to give curved paths cheaply, not traversable
  ones.

Every source returns :class:`Trajectory` objects (times, x/y/yaw poses, world frame); the
footprint height comes later from the terrain (:func:`vamos_sim.planner.labels.hindsight_labels`).
All randomness comes from the ``rng`` passed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vamos_sim.robots.frames import yaw_of
from vamos_sim.terrain import Terrain


@dataclass(frozen=True, kw_only=True, eq=False)
class Trajectory:
    """One travelled path, world frame."""

    terrain: int
    """Index of the terrain it was driven on."""
    times: NDArray[np.float64]
    """(T,) seconds from the start, strictly increasing."""
    poses: NDArray[np.float64]
    """(T, 3) x, y (metres), yaw (radians, unwrapped); or (T, 6) x, y, yaw, z, pitch, roll
    (footprint height in metres, the body's attitude in radians: the ``poses`` of
    :func:`vamos_sim.planner.labels.hindsight_labels`)."""


def tangent_yaw(
    xy: NDArray[np.float64], initial_yaw: float, *, window: int = 5, min_step: float = 1e-3
) -> NDArray[np.float64]:
    """(T, 2) path -> (T,) yaw from the displacement over ``window`` rows either side; where the
    robot moved less than ``min_step`` metres, the previous yaw (the first: ``initial_yaw``)."""
    n = len(xy)
    lo = np.maximum(np.arange(n) - window, 0)
    hi = np.minimum(np.arange(n) + window, n - 1)
    d = xy[hi] - xy[lo]
    yaw = np.arctan2(d[:, 1], d[:, 0])
    moved = np.hypot(d[:, 0], d[:, 1]) >= min_step
    out = np.empty(n)
    last = initial_yaw
    for i in range(n):  # forward fill; T is a few hundred
        last = float(yaw[i]) if moved[i] else last
        out[i] = last
    return np.unwrap(out)


def random_starts(
    terrain: Terrain, n: int, rng: np.random.Generator, margin: float = 1.0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(n, 2) uniform starts ``margin`` metres inside the map and (n,) headings within 45 deg of
    the direction to the map centre (so that most paths stay on the map for a long horizon)."""
    sx, sy = terrain.size
    m = min(margin, 0.25 * sx, 0.25 * sy)
    starts = np.column_stack([rng.uniform(m, sx - m, n), rng.uniform(m, sy - m, n)])
    to_centre = np.arctan2(0.5 * sy - starts[:, 1], 0.5 * sx - starts[:, 0])
    return starts, to_centre + rng.uniform(-math.pi / 4, math.pi / 4, n)


def smooth_random_paths(
    terrain: Terrain,
    starts: NDArray[np.float64],
    headings: NDArray[np.float64],
    rng: np.random.Generator,
    *,
    length_m: float,
    max_curvature: float = 0.4,
    knot_m: float = 2.0,
    spacing_m: float = 0.2,
    margin_m: float = 0.3,
) -> NDArray[np.float64]:
    """Random smooth waypoint paths, one per start: (N, W, 2) metres, world frame.

    Path i leaves ``starts[i]`` along ``headings[i]``; its curvature is drawn uniformly from
    ``[-max_curvature, max_curvature]`` (1/m) every ``knot_m`` metres of arc length and
    interpolated linearly in between (continuous curvature, so the heading is C1), then
    integrated to waypoints every ``spacing_m`` metres up to ``length_m``. A path is cut at its
    first waypoint within ``margin_m`` of the map edge; shorter paths are padded with their last
    waypoint to the common length W (what ``PurePursuitController.reset_path`` expects).
    """
    for name, v in (("length_m", length_m), ("knot_m", knot_m), ("spacing_m", spacing_m)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a positive number of metres, got {v!r}.")
    if not (math.isfinite(max_curvature) and max_curvature >= 0):
        raise ValueError(f"max_curvature must be >= 0 (1/m), got {max_curvature!r}.")
    n = len(starts)
    s = np.arange(0.0, length_m + 1e-9, spacing_m)  # (W,) arc length of each waypoint
    knots = np.arange(0.0, length_m + knot_m, knot_m)
    kappa_knots = rng.uniform(-max_curvature, max_curvature, (n, len(knots)))
    kappa = np.stack([np.interp(s, knots, kk) for kk in kappa_knots])  # (N, W)
    # Heading by the trapezoid rule on kappa, positions by the midpoint heading of each step.
    dtheta = 0.5 * (kappa[:, 1:] + kappa[:, :-1]) * spacing_m
    theta = headings[:, None] + np.concatenate([np.zeros((n, 1)), np.cumsum(dtheta, 1)], 1)
    mid = 0.5 * (theta[:, 1:] + theta[:, :-1])
    step = spacing_m * np.stack([np.cos(mid), np.sin(mid)], axis=-1)
    xy = starts[:, None, :] + np.concatenate([np.zeros((n, 1, 2)), np.cumsum(step, 1)], 1)
    sx, sy = terrain.size
    inside = (
        (xy[..., 0] >= margin_m)
        & (xy[..., 0] <= sx - margin_m)
        & (xy[..., 1] >= margin_m)
        & (xy[..., 1] <= sy - margin_m)
    )
    for i in range(n):
        if not inside[i].all():
            cut = max(int(np.argmin(inside[i])), 1)
            xy[i, cut:] = xy[i, cut - 1]
    return xy


class _PathFollowing:
    """Adapts ``PurePursuitController`` to ``simulate``: ``reset`` follows fixed waypoints."""

    def __init__(self, controller: Any, waypoints: NDArray[np.float64], speed: float) -> None:
        self._c = controller
        self._waypoints = waypoints
        self._speed = speed
        self.control_dt = float(controller.control_dt)

    def reset(self, qpos: NDArray[np.float64], commands: NDArray[np.float64]) -> None:
        self._c.reset_path(qpos, self._waypoints, self._speed)

    def __call__(
        self, qpos: NDArray[np.float64], qvel: NDArray[np.float64], time_s: float
    ) -> NDArray[np.float64]:
        return np.asarray(self._c(qpos, qvel, time_s), dtype=np.float64)


def pursuit_trajectories(
    terrain: Terrain,
    index: int,
    n: int,
    horizon_s: float,
    rng: np.random.Generator,
    *,
    max_curvature: float = 0.4,
    max_tilt_rad: float = 1.0,
    num_threads: int | None = None,
) -> list[Trajectory]:
    """Hound following random smooth paths in MuJoCo for ``horizon_s`` seconds (physics).

    n: number of paths; the waypoint paths are ``1.5 * speed * horizon_s`` long so the car does
    not reach their end early (unless the map edge cuts them). Returns the valid trajectories
    (poses (T, 6): x, y, yaw, footprint z, pitch, roll), each cut at the first row where the
    base leaves the map or its roll or pitch exceeds ``max_tilt_rad``; trajectories shorter
    than two rows are dropped.
    """
    from vamos_sim.data import roll_pitch
    from vamos_sim.robots import PurePursuitController, get_robot
    from vamos_sim.sim import build_scene, initial_qpos, make_initial_state, simulate

    spec = get_robot("hound")
    model = build_scene(terrain, spec)
    controller = spec.make_controller(model)
    if not isinstance(controller, PurePursuitController):  # pragma: no cover - registry contract
        raise TypeError(f"hound's controller is {type(controller).__name__}, not pure pursuit.")
    speed = float(spec.command_speed)
    starts, headings = random_starts(terrain, n, rng)
    waypoints = smooth_random_paths(
        terrain,
        starts,
        headings,
        rng,
        length_m=1.5 * speed * horizon_s,
        max_curvature=max_curvature,
    )
    qpos = np.asarray(
        initial_qpos(model, terrain, spec, starts[:, 0], starts[:, 1], headings)
    ).reshape(n, model.nq)
    commands = speed * np.column_stack([np.cos(headings), np.sin(headings)])  # unused by reset
    traj = simulate(
        model,
        make_initial_state(model, qpos),
        _PathFollowing(controller, waypoints, speed),
        commands,
        horizon_s=horizon_s,
        base_body=spec.base_body,
        num_threads=num_threads,
    )
    out = []
    for i in range(n):
        if not traj.valid[i]:
            continue
        rows = int(traj.num_steps[i]) + 1
        pos, quat = traj.base_pos[i, :rows], traj.base_quat[i, :rows]
        roll, pitch = roll_pitch(quat)
        ok = terrain.contains(pos[:, :2]) & (np.abs(roll) <= max_tilt_rad)
        ok &= np.abs(pitch) <= max_tilt_rad
        end = rows if ok.all() else int(np.argmin(ok))
        if end < 2:
            continue
        yaw = np.unwrap(yaw_of(quat[:end]))
        z = terrain.height_at(pos[:end, :2])  # the footprint: the ground under the base
        out.append(
            Trajectory(
                terrain=index,
                times=np.arange(end, dtype=np.float64) * traj.control_dt,
                poses=np.column_stack([pos[:end, :2], yaw, z, pitch[:end], roll[:end]]),
            )
        )
    return out


def rollout_trajectories(
    robot: str, terrain: Terrain, index: int, n: int, horizon_s: float, rng: np.random.Generator
) -> list[Trajectory]:
    """Straight-line rollouts of ``robot``'s controller (physics, via ``label_rollouts``)."""
    from vamos_sim.data import label_rollouts

    starts, headings = random_starts(terrain, n, rng)
    lab = label_rollouts(
        robot, terrain, starts, headings, seed=int(rng.integers(2**31)), horizon_s=horizon_s
    )
    out = []
    for i in range(len(lab)):
        rows = int(lab.path_len[i])
        if not lab.valid[i] or rows < 2:
            continue
        xy = lab.path[i, :rows]
        yaw = tangent_yaw(xy, float(lab.headings[i]))
        times = np.arange(rows, dtype=np.float64) * lab.control_dt
        out.append(Trajectory(terrain=index, times=times, poses=np.column_stack([xy, yaw])))
    return out


def unicycle_trajectories(
    terrain: Terrain,
    index: int,
    n: int,
    horizon_s: float,
    rng: np.random.Generator,
    *,
    speed_mps: float = 1.0,
    max_yaw_rate: float = 0.6,
    dt: float = 0.05,
) -> list[Trajectory]:
    """Kinematic unicycle paths over the terrain, cut where they leave it (**no physics**)."""
    starts, headings = random_starts(terrain, n, rng)
    steps = math.ceil(horizon_s / dt)
    per_turn = max(1, round(1.0 / dt))
    out = []
    for (x0, y0), h0 in zip(starts, headings, strict=True):
        rates = rng.uniform(-max_yaw_rate, max_yaw_rate, steps)
        rates = np.repeat(rates[::per_turn], per_turn)[:steps]
        yaw = h0 + np.concatenate([[0.0], np.cumsum(rates[:-1] * dt)])
        v = speed_mps * dt
        xy = np.column_stack(
            [
                x0 + np.concatenate([[0.0], np.cumsum(v * np.cos(yaw[:-1]))]),
                y0 + np.concatenate([[0.0], np.cumsum(v * np.sin(yaw[:-1]))]),
            ]
        )
        inside = terrain.contains(xy)
        rows = int(np.argmin(inside)) if not inside.all() else len(xy)
        if rows >= 2:
            out.append(
                Trajectory(
                    terrain=index,
                    times=np.arange(rows, dtype=np.float64) * dt,
                    poses=np.column_stack([xy[:rows], yaw[:rows]]),
                )
            )
    return out
