"""Labelled rollouts: the one entry point the data set, the tests and the benchmarks go through.

``label_rollouts(robot, terrain, starts, headings, seed=...)`` places the robot at each start
facing its heading, commands it to travel along the heading at the robot's ``command_speed``
(Spot: the velocity command of its locomotion policy; Hound: a straight line), rolls every start
out in parallel with the engine, and labels each rollout (``vamos_sim.data.labels``).

Reproducibility: the physics and the controllers are deterministic, and the engine's results do
not depend on the thread count or batch composition, so the same inputs give bit-identical labels.
``seed`` drives the only randomness, the optional initial yaw jitter (``yaw_jitter_rad``, default
0: the robot faces exactly along its heading); the command direction is always the heading.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from vamos_sim.data.labels import LabelConfig, compute_labels, make_stop_fn
from vamos_sim.robots import RobotSpec, get_robot, robots
from vamos_sim.sim.engine import BACKENDS, check_num_threads, make_initial_state, simulate
from vamos_sim.sim.scene import build_scene, initial_qpos
from vamos_sim.terrain import Terrain

log = logging.getLogger(__name__)


@dataclass(frozen=True, kw_only=True, eq=False)
class RolloutLabels:
    """Labels and paths of N rollouts. Positions in metres, terrain (= world) frame."""

    robot: str
    """Registry name of the robot."""
    success: NDArray[np.bool_]
    """(N,) timed out without terminating (never True for an invalid rollout)."""
    valid: NDArray[np.bool_]
    """(N,) False where the physics diverged: such rollouts carry no label."""
    cause: NDArray[np.str_]
    """(N,) "timeout", "wall", "fall" or "invalid" (``vamos_sim.data.CAUSES``)."""
    returns: NDArray[np.float64]
    """(N,) discounted return: -gamma**(k-1) for a termination at control step k, 0 on success,
    NaN if invalid."""
    duration_s: NDArray[np.float64]
    """(N,) seconds until termination, the horizon, or the last good state."""
    terminate_time_s: NDArray[np.float64]
    """(N,) time of the termination, seconds; NaN for a timeout or an invalid rollout."""
    path: NDArray[np.float64]
    """(N, T+1, 2) base (x, y) once per control step from the start; NaN after ``path_len``."""
    path_len: NDArray[np.int64]
    """(N,) number of meaningful rows of ``path`` (start included)."""
    starts: NDArray[np.float64]
    """(N, 2) the requested start positions."""
    headings: NDArray[np.float64]
    """(N,) the requested directions of travel, radians (0 = +x, counter-clockwise)."""
    commands: NDArray[np.float64]
    """(N, 2) planar velocity commands, m/s: command_speed * (cos, sin)(heading)."""
    control_dt: float
    """Seconds between path rows."""
    horizon_s: float
    """The rollout horizon, seconds."""
    env_steps: int
    """Physics steps simulated (for throughput figures)."""

    def __len__(self) -> int:
        return len(self.success)

    @property
    def distance_m(self) -> NDArray[np.float64]:
        """(N,) straight-line distance from the start to the last meaningful path point."""
        last = self.path[np.arange(len(self)), self.path_len - 1]
        return np.asarray(np.linalg.norm(last - self.path[:, 0], axis=1))


def _validate(
    robot: str,
    terrain: Terrain,
    starts: ArrayLike,
    headings: ArrayLike,
    backend: str,
    num_threads: int | None,
) -> tuple[RobotSpec, NDArray[np.float64], NDArray[np.float64]]:
    if robot not in robots():
        raise ValueError(f"unknown robot {robot!r}; valid robots: {', '.join(robots())}.")
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; valid backends: {', '.join(BACKENDS)}.")
    check_num_threads(num_threads)
    s = np.asarray(starts, dtype=np.float64)
    if s.ndim != 2 or s.shape[1] != 2 or len(s) == 0:
        raise ValueError(f"starts must be an (N, 2) array of metres with N >= 1, got {s.shape}.")
    h = np.asarray(headings, dtype=np.float64)
    if h.shape != (len(s),):
        raise ValueError(f"headings must be (N={len(s)},) radians, got shape {h.shape}.")
    sx, sy = terrain.size
    outside = ~(np.all(np.isfinite(s), axis=1) & terrain.contains(s))
    if outside.any():
        i = int(np.flatnonzero(outside)[0])
        raise ValueError(
            f"starts[{i}] = ({s[i, 0]:g}, {s[i, 1]:g}) m is outside the terrain: valid range "
            f"x in [0, {sx:g}], y in [0, {sy:g}] m (terrain frame)."
        )
    if not np.all(np.isfinite(h)):
        i = int(np.flatnonzero(~np.isfinite(h))[0])
        raise ValueError(f"headings[{i}] = {h[i]} is not finite; give a finite angle in radians.")
    return get_robot(robot), s, h


def label_rollouts(
    robot: str,
    terrain: Terrain,
    starts: ArrayLike,
    headings: ArrayLike,
    *,
    seed: int,
    horizon_s: float | None = None,
    backend: str = "native",
    num_threads: int | None = None,
    config: LabelConfig | None = None,
    yaw_jitter_rad: float = 0.0,
) -> RolloutLabels:
    """Roll ``robot`` out from every start along its heading on ``terrain`` and label it.

    robot: "spot" or "hound". starts: (N, 2) metres, terrain frame, inside the terrain.
    headings: (N,) radians, direction of travel (0 = +x). seed: drives the yaw jitter (the only
    randomness). horizon_s: rollout length, seconds (default ``config.horizon_s``, 3 s).
    backend: "native" (CPU threads) or "mjx". num_threads: native threads, an integer >= 1
    (default: one per available CPU, capped by N; results do not depend on it; MJX ignores it).
    config: label thresholds (default ``LabelConfig()``). yaw_jitter_rad: the initial yaw is
    heading + U(-j, j); the command stays along the heading.
    """
    spec, s, h = _validate(robot, terrain, starts, headings, backend, num_threads)
    cfg = config or LabelConfig()
    if horizon_s is not None:
        cfg = replace(cfg, horizon_s=float(horizon_s))
    if not (math.isfinite(yaw_jitter_rad) and yaw_jitter_rad >= 0):
        raise ValueError(f"yaw_jitter_rad must be a finite angle >= 0, got {yaw_jitter_rad}.")
    rng = np.random.default_rng(seed)
    yaw = h + rng.uniform(-yaw_jitter_rad, yaw_jitter_rad, size=len(h))
    model = build_scene(terrain, spec)
    qpos = np.asarray(initial_qpos(model, terrain, spec, s[:, 0], s[:, 1], yaw)).reshape(
        len(s), model.nq
    )
    commands = spec.command_speed * np.column_stack([np.cos(h), np.sin(h)])
    return label_states(
        model,
        spec,
        qpos,
        commands,
        config=cfg,
        backend=backend,
        num_threads=num_threads,
        starts=s,
        headings=h,
    )


def label_states(
    model: mujoco.MjModel,
    spec: RobotSpec,
    qpos: NDArray[np.float64],
    commands: NDArray[np.float64],
    *,
    config: LabelConfig,
    backend: str = "native",
    num_threads: int | None = None,
    starts: NDArray[np.float64] | None = None,
    headings: NDArray[np.float64] | None = None,
) -> RolloutLabels:
    """The robot-agnostic core of ``label_rollouts``: roll out given initial positions and label.

    model: a compiled scene holding ``spec``'s robot; qpos: (N, nq) at rest; commands: (N, 2) m/s
    world frame, nonzero. starts/headings default to the base (x, y) of ``qpos`` and the command
    direction.
    """
    commands = np.asarray(commands, dtype=np.float64)
    if np.any(np.linalg.norm(commands, axis=1) <= 0):
        raise ValueError("every velocity command must be nonzero (the wall test divides by it).")
    controller = spec.make_controller(model)
    traj = simulate(
        model,
        make_initial_state(model, qpos),
        controller,
        commands,
        horizon_s=config.horizon_s,
        base_body=spec.base_body,
        backend=backend,
        num_threads=num_threads,
        stop_fn=make_stop_fn(commands, config),
    )
    lab = compute_labels(traj, commands, config)
    n, t1 = traj.base_pos.shape[:2]
    path_len = np.minimum(lab.end_step + 1, t1).astype(np.int64)
    path = traj.base_pos[:, :, :2].copy()
    path[np.arange(t1)[None, :] >= path_len[:, None]] = np.nan
    if starts is None:
        starts = traj.base_pos[:, 0, :2].copy()
    if headings is None:
        headings = np.arctan2(commands[:, 1], commands[:, 0])
    terminated = lab.terminate_step >= 0
    log.debug(
        "%s: %d rollouts, %d success, %d wall, %d fall, %d invalid",
        spec.name,
        n,
        int(lab.success.sum()),
        int((lab.cause == "wall").sum()),
        int((lab.cause == "fall").sum()),
        int((~lab.valid).sum()),
    )
    return RolloutLabels(
        robot=spec.name,
        success=lab.success,
        valid=lab.valid,
        cause=lab.cause,
        returns=lab.returns,
        duration_s=lab.duration_s,
        terminate_time_s=np.where(terminated, lab.terminate_step * traj.control_dt, np.nan),
        path=path,
        path_len=path_len,
        starts=np.asarray(starts, dtype=np.float64),
        headings=np.asarray(headings, dtype=np.float64),
        commands=commands,
        control_dt=traj.control_dt,
        horizon_s=traj.horizon_steps * traj.control_dt,
        env_steps=traj.env_steps,
    )
