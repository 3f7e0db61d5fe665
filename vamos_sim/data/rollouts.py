"""Labelled rollouts: the one entry point the data set, the tests and the benchmarks go through.

``label_rollouts(robot, terrain, starts, headings, seed=...)`` places the robot at each start
facing its heading, lets it settle, commands it to travel along the heading at the robot's
``command_speed`` (Spot: the velocity command of its locomotion policy; Hound: a straight line),
rolls every start out in parallel with the engine, and labels each rollout
(``vamos_sim.data.labels``).

**Settle phase.** A start must be a place the robot stands on, as after a reset in Isaac Lab or
legged_gym: placed on the terrain under each foot or wheel, the robot is first held by its own
controller with a zero command for ``RobotSpec.settle_s`` seconds (0.5 s for both robots). That
time is not part of the label's clock: the wall grace period and the horizon start after it.
A robot that falls (the label's fall test), slides more than ``LabelConfig.settle_max_drift_m``
or diverges while settling is ``start_fall``: kept, counted, and not rolled out.

**The map's edge.** With ``off_map=True`` (default) a base that comes within
``LabelConfig.off_map_margin_m`` of the terrain's edge ends its rollout as ``off_map``: no label.

Reproducibility: the physics and the controllers are deterministic, and the engine's results do
not depend on the thread count or batch composition, so the same inputs give bit-identical labels.
``seed`` drives the only randomness, the optional initial yaw jitter (``yaw_jitter_rad``, default
0: the robot faces exactly along its heading); the command direction is always the heading.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vamos_sim.data.labels import (
    LABEL_CAUSES,
    Bounds,
    Cause,
    LabelConfig,
    compute_labels,
    fell,
    make_stop_fn,
    map_bounds,
    roll_pitch,
)
from vamos_sim.robots import RobotSpec, get_robot, robots
from vamos_sim.sim.engine import (
    BACKENDS,
    PhysicsBackend,
    StopFn,
    Trajectory,
    check_num_threads,
    make_backend,
    make_initial_state,
    simulate,
)
from vamos_sim.sim.scene import Scene, make_scene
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
    """(N,) "timeout", "wall", "fall", "invalid", "start_fall" or "off_map"
    (``vamos_sim.data.CAUSES``)."""
    returns: NDArray[np.float64]
    """(N,) discounted return: -gamma**(k-1) for a termination at control step k, 0 on success,
    NaN where there is no label (invalid, start_fall, off_map)."""
    duration_s: NDArray[np.float64]
    """(N,) seconds until termination, the horizon, or the last good state, from the end of
    the settle phase (0 for start_fall)."""
    terminate_time_s: NDArray[np.float64]
    """(N,) time of the termination, seconds; NaN for a timeout or an invalid rollout."""
    path: NDArray[np.float64]
    """(N, T+1, 2) base (x, y) once per control step from the end of the settle phase; NaN
    after ``path_len``."""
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
    settle_s: float
    """The settle phase before each rollout, seconds (not part of ``horizon_s``)."""
    settle_drift_m: NDArray[np.float64]
    """(N,) horizontal distance the base moved while settling, metres (NaN if it diverged)."""
    env_steps: int
    """Physics steps simulated, settle phases included (for throughput figures)."""

    def __len__(self) -> int:
        return len(self.success)

    @property
    def labelled(self) -> NDArray[np.bool_]:
        """(N,) rows that are traversability labels: cause timeout, wall or fall."""
        return np.isin(self.cause, LABEL_CAUSES)

    @property
    def distance_m(self) -> NDArray[np.float64]:
        """(N,) straight-line distance from the start to the last meaningful path point."""
        last = self.path[np.arange(len(self)), self.path_len - 1]
        return np.asarray(np.linalg.norm(last - self.path[:, 0], axis=1))


def _settings(
    spec: RobotSpec,
    config: LabelConfig | None,
    horizon_s: float | None,
    yaw_jitter_rad: float,
    settle_s: float | None,
) -> tuple[LabelConfig, float]:
    """The label thresholds (``horizon_s`` overriding the config's) and the settle seconds
    (default ``spec.settle_s``) of a labelling call; bad values are a ``ValueError``."""
    cfg = config or LabelConfig()
    if horizon_s is not None:
        cfg = replace(cfg, horizon_s=float(horizon_s))
    if not (math.isfinite(yaw_jitter_rad) and yaw_jitter_rad >= 0):
        raise ValueError(f"yaw_jitter_rad must be a finite angle >= 0, got {yaw_jitter_rad}.")
    settle = spec.settle_s if settle_s is None else float(settle_s)
    if not (math.isfinite(settle) and settle >= 0):
        raise ValueError(f"settle_s must be a finite number of seconds >= 0, got {settle_s!r}.")
    return cfg, settle


def _spec(robot: str | RobotSpec) -> RobotSpec:
    """The spec of a registry name, or ``robot`` itself: another controller of a registered
    robot is ``dataclasses.replace(get_robot(name), make_controller=...)``."""
    if isinstance(robot, RobotSpec):
        return robot
    if robot not in robots():
        raise ValueError(f"unknown robot {robot!r}; valid robots: {', '.join(robots())}.")
    return get_robot(robot)


def _validate(
    robot: str | RobotSpec,
    terrain: Terrain,
    starts: ArrayLike,
    headings: ArrayLike,
    backend: str,
    num_threads: int | None,
) -> tuple[RobotSpec, NDArray[np.float64], NDArray[np.float64]]:
    spec = _spec(robot)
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
    return spec, s, h


def label_rollouts(
    robot: str | RobotSpec,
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
    settle_s: float | None = None,
    off_map: bool = True,
) -> RolloutLabels:
    """Roll ``robot`` out from every start along its heading on ``terrain`` and label it.

    robot: a registered robot's name ("spot", "hound"), or a ``RobotSpec`` (e.g. another
    controller: ``dataclasses.replace(get_robot("spot"), make_controller=make_trot_controller)``).
    starts: (N, 2) metres, terrain frame, inside the terrain.
    headings: (N,) radians, direction of travel (0 = +x). seed: drives the yaw jitter (the only
    randomness). horizon_s: rollout length after the settle phase, seconds (default
    ``config.horizon_s``, 3 s). backend: "native" (CPU threads) or "mjx". num_threads: native
    threads, an integer >= 1 (default: one per available CPU, capped by N; results do not
    depend on it; MJX ignores it). config: label thresholds (default ``LabelConfig()``).
    yaw_jitter_rad: the initial yaw is heading + U(-j, j); the command stays along the heading.
    settle_s: seconds of zero command before the rollout (default ``RobotSpec.settle_s``; 0
    skips the settle phase). off_map: end rollouts that reach the terrain's edge as
    ``off_map`` (``LabelConfig.off_map_margin_m``).
    """
    spec, s, h = _validate(robot, terrain, starts, headings, backend, num_threads)
    cfg, settle = _settings(spec, config, horizon_s, yaw_jitter_rad, settle_s)
    yaw = _jittered(h, seed, yaw_jitter_rad)
    bounds = map_bounds(terrain.size, cfg) if off_map else None
    return _roll(spec, terrain, s, h, yaw, None, cfg, settle, bounds, backend, num_threads)


def label_rollouts_batch(
    robot: str | RobotSpec,
    terrains: Sequence[Terrain],
    starts: Sequence[ArrayLike],
    headings: Sequence[ArrayLike],
    *,
    seed: int,
    horizon_s: float | None = None,
    num_threads: int | None = None,
    config: LabelConfig | None = None,
    yaw_jitter_rad: float = 0.0,
    settle_s: float | None = None,
    off_map: bool = True,
) -> RolloutLabels:
    """``label_rollouts`` on several terrains in one batch (native backend): the rows of
    ``terrains[k]`` from ``starts[k]`` (n_k, 2) along ``headings[k]`` (n_k,), concatenated in
    that order, each in its own terrain's frame; arguments as ``label_rollouts``.

    The terrains are laid side by side along x in one scene (one heightfield, each terrain a
    tile at its own x offset, every robot off the map ``LabelConfig.off_map_margin_m`` inside
    its own tile), so that the controller is evaluated once per control step for all rows (the
    perceptive trot's numpy costs less per robot in a larger batch). Labels equal
    ``label_rollouts`` on each terrain up to floating-point rounding (world coordinates carry
    the tile's offset; the heightfield is normalised over all tiles), which a chaotic rollout
    can amplify; both measured in BENCHMARKS.md, "A shard's terrains in one batch". Terrains of
    different cell sizes, and several terrains without ``off_map``, are labelled one by one."""
    if not (len(terrains) == len(starts) == len(headings)) or not len(terrains):
        raise ValueError(
            f"give one starts and one headings array per terrain: got {len(terrains)} terrains, "
            f"{len(starts)} starts, {len(headings)} headings."
        )
    cfg = config or LabelConfig()
    if horizon_s is not None:
        cfg = replace(cfg, horizon_s=float(horizon_s))
    # Without off_map nothing would keep a robot on its own tile: one call per terrain then.
    if len({t.cell_size for t in terrains}) > 1 or (not off_map and len(terrains) > 1):
        parts = [
            label_rollouts(
                robot,
                t,
                s,
                h,
                seed=seed,
                num_threads=num_threads,
                config=cfg,
                yaw_jitter_rad=yaw_jitter_rad,
                settle_s=settle_s,
                off_map=off_map,
            )
            for t, s, h in zip(terrains, starts, headings, strict=True)
        ]
        return concat_labels(parts)
    checked = [
        _validate(robot, t, s, h, "native", num_threads)
        for t, s, h in zip(terrains, starts, headings, strict=True)
    ]
    spec = checked[0][0]
    cfg, settle = _settings(spec, cfg, None, yaw_jitter_rad, settle_s)
    ground, x0 = _side_by_side(terrains)
    s = np.concatenate([c[1] for c in checked])
    h = np.concatenate([c[2] for c in checked])
    offset = np.repeat(x0, [len(c[1]) for c in checked])
    # The same yaw jitter as one label_rollouts call per terrain (each draws from seed).
    yaw = np.concatenate([_jittered(c[2], seed, yaw_jitter_rad) for c in checked])
    bounds = None
    if off_map:
        own = np.array([map_bounds(t.size, cfg) for t in terrains])  # (K, 4) in own frames
        bounds = np.repeat(own, [len(c[1]) for c in checked], axis=0)
        bounds[:, [0, 2]] += offset[:, None]
    lab = _roll(spec, ground, s, h, yaw, offset, cfg, settle, bounds, "native", num_threads)
    path = lab.path.copy()
    path[..., 0] -= offset[:, None]
    return replace(lab, path=path)


def _jittered(headings: NDArray[np.float64], seed: int, jitter_rad: float) -> NDArray[np.float64]:
    """The initial yaws: ``headings`` + U(-jitter, jitter), drawn from ``seed``."""
    return headings + np.random.default_rng(seed).uniform(-jitter_rad, jitter_rad, len(headings))


def _roll(
    spec: RobotSpec,
    ground: Terrain,
    s: NDArray[np.float64],
    h: NDArray[np.float64],
    yaw: NDArray[np.float64],
    x_offset: NDArray[np.float64] | None,
    cfg: LabelConfig,
    settle: float,
    bounds: Bounds | None,
    backend: str,
    num_threads: int | None,
) -> RolloutLabels:
    """Place ``spec`` at rest on ``ground`` at starts ``s`` (N, 2) (world x shifted by
    ``x_offset`` (N,) metres, if given) with initial ``yaw`` (N,), and label its rollouts along
    ``h`` (N,) at the robot's command speed."""
    scene = make_scene(ground, spec)
    x = s[:, 0] if x_offset is None else s[:, 0] + x_offset
    qpos = np.asarray(scene.initial_qpos(x, s[:, 1], yaw)).reshape(len(s), scene.model.nq)
    return label_states(
        scene,
        qpos,
        spec.command_speed * np.column_stack([np.cos(h), np.sin(h)]),
        config=cfg,
        backend=backend,
        num_threads=num_threads,
        starts=s,
        headings=h,
        settle_s=settle,
        bounds=bounds,
    )


def _side_by_side(terrains: Sequence[Terrain]) -> tuple[Terrain, NDArray[np.float64]]:
    """One terrain holding ``terrains`` (one cell size) side by side along x, rows padded with
    each terrain's own edge; returns it and each terrain's x offset, metres."""
    rows = max(t.shape[0] for t in terrains)
    tiles = [np.pad(t.heights, ((0, rows - t.shape[0]), (0, 0)), mode="edge") for t in terrains]
    cols = np.cumsum([0] + [t.shape[1] for t in terrains[:-1]])
    cell = terrains[0].cell_size
    return Terrain(np.concatenate(tiles, axis=1), cell), cols * cell


def concat_labels(parts: Sequence[RolloutLabels]) -> RolloutLabels:
    """The rows of several ``RolloutLabels`` of one robot and horizon, in order."""
    first = parts[0]
    cat: dict[str, Any] = {
        f: np.concatenate([getattr(p, f) for p in parts])
        for f in (
            "success",
            "valid",
            "cause",
            "returns",
            "duration_s",
            "terminate_time_s",
            "path",
            "path_len",
            "starts",
            "headings",
            "commands",
            "settle_drift_m",
        )
    }
    return replace(first, env_steps=sum(p.env_steps for p in parts), **cat)


def label_states(
    scene: Scene,
    qpos: NDArray[np.float64],
    commands: NDArray[np.float64],
    *,
    config: LabelConfig,
    backend: str | PhysicsBackend = "native",
    num_threads: int | None = None,
    starts: NDArray[np.float64] | None = None,
    headings: NDArray[np.float64] | None = None,
    settle_s: float = 0.0,
    bounds: Bounds | None = None,
) -> RolloutLabels:
    """The robot-agnostic core of ``label_rollouts``: settle, roll out and label.

    scene: the robot on its terrain (``sim.make_scene``); qpos: (N, nq) at rest; commands: (N, 2)
    m/s world frame, nonzero. starts/headings default to the base (x, y) of ``qpos`` and the command
    direction. settle_s: seconds of zero command first (0: none). bounds: where the base may
    go (``map_bounds``; None: no off_map test). backend: a name or an open backend (reused).
    """
    commands = np.asarray(commands, dtype=np.float64)
    if np.any(np.linalg.norm(commands, axis=1) <= 0):
        raise ValueError("every velocity command must be nonzero (the wall test divides by it).")
    model, spec = scene.model, scene.spec
    n = len(qpos)
    controller = spec.make_controller(model)
    own = isinstance(backend, str)
    phys = (
        make_backend(backend, model, num_threads=num_threads, max_batch=n)
        if isinstance(backend, str)
        else backend
    )
    if starts is None:
        starts = np.asarray(qpos[:, :2], dtype=np.float64)
    if headings is None:
        headings = np.arctan2(commands[:, 1], commands[:, 0])
    try:
        states = make_initial_state(model, qpos)
        env_steps = 0
        drift = np.zeros(n)
        stood = np.ones(n, dtype=bool)
        if settle_s > 0:
            settled = simulate(
                model,
                states,
                controller,
                np.zeros((n, 2)),
                horizon_s=settle_s,
                base_body=spec.base_body,
                backend=phys,
                stop_fn=_settle_stop_fn(config),
            )
            env_steps += settled.env_steps
            stood = settled.valid & (settled.num_steps == settled.horizon_steps)
            drift = _settle_drift(settled)
            states = settled.final_state.copy()
            states[:, scene.layout.TIME] = 0.0  # the label's clock starts here
        rows = np.flatnonzero(stood)
        if bounds is not None and np.ndim(bounds) == 2:
            bounds = np.asarray(bounds)[rows]  # per-rollout bounds of the rows rolled out
        traj = None
        if len(rows):
            traj = simulate(
                model,
                states[rows],
                controller,
                commands[rows],
                horizon_s=config.horizon_s,
                base_body=spec.base_body,
                backend=phys,
                stop_fn=make_stop_fn(commands[rows], config, bounds=bounds),
            )
            env_steps += traj.env_steps
    finally:
        if own:
            phys.close()
    control_dt = float(controller.control_dt)
    horizon = config.horizon_steps(control_dt)
    # Every row starts as start_fall (nothing rolled out); rolled-out rows are filled in.
    cause = np.full(n, Cause.START_FALL.value, dtype="<U10")
    success = np.zeros(n, dtype=bool)
    valid = np.ones(n, dtype=bool)
    returns = np.full(n, np.nan)
    duration = np.zeros(n)
    terminate = np.full(n, np.nan)
    path = np.full((n, horizon + 1, 2), np.nan)
    q0 = scene.base_qpos
    path[:, 0] = states[:, scene.layout.qpos][:, q0 : q0 + 2]  # where each rollout starts
    path_len = np.ones(n, dtype=np.int64)
    if traj is not None:
        lab = compute_labels(traj, commands[rows], config, bounds=bounds)
        t1 = traj.base_pos.shape[1]
        plen = np.minimum(lab.end_step + 1, t1).astype(np.int64)
        p = traj.base_pos[:, :, :2].copy()
        p[np.arange(t1)[None, :] >= plen[:, None]] = np.nan
        path[rows] = p
        path_len[rows] = plen
        cause[rows] = lab.cause
        success[rows] = lab.success
        valid[rows] = lab.valid
        returns[rows] = lab.returns
        duration[rows] = lab.duration_s
        terminated = lab.terminate_step >= 0
        terminate[rows] = np.where(terminated, lab.terminate_step * control_dt, np.nan)
    log.debug(
        "%s: %d rollouts: %s",
        spec.name,
        n,
        {c: int((cause == c).sum()) for c in np.unique(cause)},
    )
    return RolloutLabels(
        robot=spec.name,
        success=success,
        valid=valid,
        cause=cause,
        returns=returns,
        duration_s=duration,
        terminate_time_s=terminate,
        path=path,
        path_len=path_len,
        starts=np.asarray(starts, dtype=np.float64),
        headings=np.asarray(headings, dtype=np.float64),
        commands=commands,
        control_dt=control_dt,
        horizon_s=horizon * control_dt,
        settle_s=float(settle_s),
        settle_drift_m=drift,
        env_steps=env_steps,
    )


def _settle_stop_fn(cfg: LabelConfig) -> StopFn:
    """Stop (fail) a settling robot that falls (the label's fall test) or slides too far."""

    def stop(k: int, rows: NDArray[np.int64], traj: Trajectory) -> NDArray[np.bool_]:
        roll, pitch = roll_pitch(traj.base_quat[rows, k])
        down = fell(traj.base_linvel[rows, k, 2], roll, pitch, cfg)
        slid = np.linalg.norm(traj.base_pos[rows, k, :2] - traj.base_pos[rows, 0, :2], axis=1)
        return np.asarray(down | (slid > cfg.settle_max_drift_m))

    return stop


def _settle_drift(traj: Trajectory) -> NDArray[np.float64]:
    """(N,) horizontal distance from the first to the last simulated row, metres."""
    last = traj.base_pos[np.arange(len(traj.num_steps)), traj.num_steps, :2]
    return np.asarray(np.linalg.norm(last - traj.base_pos[:, 0, :2], axis=1))
