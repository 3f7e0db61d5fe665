"""Rollout labels, in one place for every robot and backend (paper, appendix "Dataset Generation").

Pure numpy on base trajectories sampled once per control step (``vamos_sim.sim.Trajectory``).
The termination rules are the vectorised predicates ``fell``, ``stalled`` (with
``along_command``) and ``off_map``, each with a ``LabelConfig``: the labels here, the settle
phase (``rollouts``), the PPO training env (``locomotion.env``, its own ``LabelConfig``: an
instantaneous stall, a 0.5 m margin, a speed gate) and the closed loop call them, so no
threshold is written twice.
Control step ``k`` (``k = 1 .. T``) is the state after ``k`` control intervals, at time
``t_k = k * control_dt``; row 0 is the initial state, which never terminates.

Terminations, checked at every control step:

- **wall**: ``dot(v_robot, v_cmd) / |v_cmd| < tau`` (tau = 0.3 m/s), only once ``t_k >= 0.5 s``.
  ``v_robot`` is the planar (x, y) base velocity in the world frame. The paper does not say how
  the velocity is sampled; we average it over a short trailing window (``wall_window_s``, the base
  displacement over the window divided by its duration) so that a legged gait's in-stride speed
  dips do not read as a wall. ``wall_window_s = 0`` uses the instantaneous velocity.
- **fall**: vertical base velocity ``< -1 m/s``, or ``|roll| > 45 deg`` or ``|pitch| > 45 deg``
  (Z-Y-X Euler angles of the base orientation in the world frame).

- **off_map** (when the labeller is given the terrain's extent): the base comes within
  ``off_map_margin_m`` of the terrain's edge. Beyond the edge there is no ground, and a robot
  that drives off it would read as a fall that the terrain did not cause; such a rollout is
  kept and marked, and carries no label (like ``invalid``). Fall, then wall, win over it at the
  same step.

Every rollout starts with a settle phase (``vamos_sim.data.label_rollouts``): a robot that falls
or diverges while its own controller holds it still is ``start_fall``, and is not rolled out.

A rollout that reaches the horizon without terminating times out: that is a success. Reward is
``-1`` on the terminating step and 0 otherwise, so the discounted return is
``G = -gamma**(k - 1)`` for a termination at step ``k`` and ``0`` for a success; ``gamma`` is per
control step. A rollout whose physics diverged (``valid`` False) is labelled ``"invalid"``: never
success, never failure, return NaN.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vamos_sim.sim.engine import Trajectory


class Cause(StrEnum):
    """Why a rollout ended."""

    TIMEOUT = "timeout"
    """Reached the horizon without terminating: the success label."""
    WALL = "wall"
    """Progress along the command fell below ``wall_tau`` after the grace period."""
    FALL = "fall"
    """Fast downward motion, or roll or pitch beyond ``fall_tilt_deg``."""
    INVALID = "invalid"
    """The physics diverged (non-finite state or a MuJoCo instability warning): no label."""
    START_FALL = "start_fall"
    """The robot fell, slid or diverged in the settle phase, before the label's clock started:
    it cannot stand at the start. Not a traversal label; kept and counted."""
    OFF_MAP = "off_map"
    """The robot reached the terrain's edge before its horizon: no label."""


#: Every cause, in the order used by integer codes (``CAUSES.index(cause)``).
CAUSES: tuple[str, ...] = tuple(c.value for c in Cause)
#: The causes that are traversability labels (success = timeout, failure = wall or fall).
LABEL_CAUSES: tuple[str, ...] = (Cause.TIMEOUT.value, Cause.WALL.value, Cause.FALL.value)


@dataclass(frozen=True, kw_only=True)
class LabelConfig:
    """Termination thresholds and return discount (defaults: the paper's values where stated)."""

    wall_tau: float = 0.3
    """Wall threshold tau on the velocity along the command, m/s (paper: 0.3)."""
    wall_grace_s: float = 0.5
    """The wall check starts once this many seconds have passed (paper: 0.5 s)."""
    wall_window_s: float = 0.2
    """Trailing window over which the planar velocity is averaged for the wall check, seconds
    (0 = instantaneous). The paper does not state one; 0.2 s smooths gait oscillation."""
    fall_vz: float = -1.0
    """Fall when the vertical base velocity is below this, m/s (paper: -1)."""
    fall_tilt_deg: float = 45.0
    """Fall when |roll| or |pitch| exceeds this, degrees (paper: 45)."""
    gamma: float = 0.99
    """Discount per control step for the return (the paper does not state one)."""
    horizon_s: float = 3.0
    """Rollout length, seconds: a rollout alive at the horizon is a success. The paper only says
    "a short horizon"; 3 s is a few robot lengths at the command speeds."""
    off_map_margin_m: float = 0.6
    """A base closer than this to the terrain's edge is ``off_map``, metres: Spot-proxy's half
    length (0.55 m) and a cell, so no foot or wheel reaches the edge first."""
    settle_max_drift_m: float = 0.25
    """A robot whose base slides further than this (horizontal, metres) during the settle phase
    did not stand: ``start_fall``."""
    wall_min_command_mps: float = 0.0
    """The wall test applies only to commands faster than this, m/s (0: every command; the
    labels always command the robot's travel speed). The PPO env's commands include slow and
    zero ones, for which making no progress is no stall."""

    def __post_init__(self) -> None:
        checks = {
            "wall_tau": math.isfinite(self.wall_tau),
            "wall_grace_s": math.isfinite(self.wall_grace_s) and self.wall_grace_s >= 0,
            "wall_window_s": math.isfinite(self.wall_window_s) and self.wall_window_s >= 0,
            "fall_vz": math.isfinite(self.fall_vz),
            "fall_tilt_deg": 0 < self.fall_tilt_deg <= 180,
            "gamma": 0 < self.gamma <= 1,
            "horizon_s": math.isfinite(self.horizon_s) and self.horizon_s > 0,
            "off_map_margin_m": math.isfinite(self.off_map_margin_m) and self.off_map_margin_m >= 0,
            "settle_max_drift_m": self.settle_max_drift_m > 0,
            "wall_min_command_mps": math.isfinite(self.wall_min_command_mps)
            and self.wall_min_command_mps >= 0,
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(
                    f"LabelConfig.{name}={getattr(self, name)!r} is out of range (finite; "
                    "grace/window/margin/min command >= 0; 0 < fall_tilt_deg <= 180; "
                    "0 < gamma <= 1; horizon_s > 0; settle_max_drift_m > 0)."
                )

    def window_steps(self, control_dt: float) -> int:
        """The wall-check velocity window in control steps (0 = instantaneous velocity)."""
        return round(self.wall_window_s / control_dt)

    def horizon_steps(self, control_dt: float) -> int:
        """The horizon in control steps (at least 1)."""
        return max(1, round(self.horizon_s / control_dt))


Bounds = tuple[float, float, float, float] | NDArray[np.float64]
"""``(x_min, y_min, x_max, y_max)`` metres, world frame: where the base may be without being
``off_map``; or an (N, 4) array of such rows, one per rollout (robots on several terrains in
one scene, ``label_rollouts_batch``)."""


def map_bounds(size: tuple[float, float], cfg: LabelConfig) -> Bounds:
    """The ``Bounds`` of a terrain of ``size`` = (x, y) metres with its origin at (0, 0):
    the terrain less ``cfg.off_map_margin_m`` on every side."""
    m = cfg.off_map_margin_m
    return (m, m, float(size[0]) - m, float(size[1]) - m)


def off_map(
    xy: NDArray[np.float64], bounds: Bounds | None, rows: NDArray[np.int64] | None = None
) -> NDArray[np.bool_]:
    """The off-map rule: (n, ..., 2) base positions -> (n, ...) True where outside ``bounds``
    (never for None or NaN); per-rollout bounds are taken at ``rows`` (default all), aligned
    with the first axis of ``xy``."""
    if bounds is None:
        return np.zeros(xy.shape[:-1], dtype=bool)
    b = np.asarray(bounds, dtype=np.float64)
    if b.ndim == 2:
        b = (b if rows is None else b[rows]).reshape(-1, *([1] * (xy.ndim - 2)), 4)
    x0, y0, x1, y1 = (b[..., j] for j in range(4))
    x, y = xy[..., 0], xy[..., 1]
    return np.asarray((x < x0) | (x > x1) | (y < y0) | (y > y1))


def fell(
    vz: NDArray[np.float64],
    roll: NDArray[np.float64],
    pitch: NDArray[np.float64],
    cfg: LabelConfig,
) -> NDArray[np.bool_]:
    """The fall rule, elementwise: vertical base velocity ``vz`` (m/s) below ``cfg.fall_vz``, or
    ``|roll|`` or ``|pitch|`` (radians) beyond ``cfg.fall_tilt_deg``. NaN -> False."""
    tilt = math.radians(cfg.fall_tilt_deg)
    return np.asarray((vz < cfg.fall_vz) | (np.abs(roll) > tilt) | (np.abs(pitch) > tilt))


def along_command(v_planar: NDArray[np.float64], commands: NDArray[np.float64]) -> NDArray[Any]:
    """(..., 2) planar velocities and commands (m/s, one frame) -> (...) the velocity's
    component along the command, m/s (0 command: 0 / 1e-9, i.e. 0)."""
    speed = np.maximum(np.linalg.norm(commands, axis=-1), 1e-9)
    return np.asarray(np.einsum("...i,...i->...", v_planar, commands) / speed)


def stalled(
    along: NDArray[np.float64],
    t: NDArray[np.float64],
    cfg: LabelConfig,
    command_speed: NDArray[np.float64] | None = None,
) -> NDArray[np.bool_]:
    """The wall (stall) rule, elementwise: progress ``along`` the command (m/s,
    ``along_command``) below ``cfg.wall_tau`` once ``t`` (seconds since the command began)
    reaches ``cfg.wall_grace_s``; with ``command_speed`` (m/s), only where it exceeds
    ``cfg.wall_min_command_mps``. NaN -> False."""
    out = (t >= cfg.wall_grace_s - 1e-9) & (along < cfg.wall_tau)
    if command_speed is not None:
        out &= command_speed > cfg.wall_min_command_mps
    return np.asarray(out)


@dataclass(frozen=True, kw_only=True, eq=False)
class Labels:
    """Per-rollout labels. All arrays (N,)."""

    success: NDArray[np.bool_]
    """True iff the rollout is valid and timed out without terminating."""
    valid: NDArray[np.bool_]
    """False where the physics diverged."""
    cause: NDArray[np.str_]
    """One of ``CAUSES``: "timeout", "wall", "fall", "invalid", "off_map" (this module never
    gives "start_fall": the settle phase does)."""
    terminate_step: NDArray[np.int64]
    """Control step of the termination (1-based; off_map included), -1 if none."""
    returns: NDArray[np.float64]
    """Discounted return: ``-gamma**(terminate_step - 1)``, 0 on success, NaN if invalid or
    off_map."""
    duration_s: NDArray[np.float64]
    """Seconds until termination, the horizon, or the last good state before divergence."""
    end_step: NDArray[np.int64]
    """Index of the last trajectory row that belongs to the rollout (termination, horizon, or
    last valid state)."""


def roll_pitch(quat: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(..., 4) unit quaternions (w, x, y, z), body -> world -> (roll, pitch), each (...) radians.

    Z-Y-X (yaw-pitch-roll) Euler angles; pitch is in [-pi/2, pi/2].
    """
    w, x, y, z = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    return roll, pitch


def _terminations(
    *,
    v_planar: NDArray[np.float64],
    vz: NDArray[np.float64],
    quat: NDArray[np.float64],
    t: NDArray[np.float64],
    commands: NDArray[np.float64],
    cfg: LabelConfig,
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Elementwise wall and fall tests; every argument broadcasts to one leading shape.

    v_planar, commands: (..., 2) m/s world frame; vz, t: (...); quat: (..., 4). NaN -> False.
    """
    wall = stalled(along_command(v_planar, commands), t, cfg)
    roll, pitch = roll_pitch(quat)
    return wall, fell(vz, roll, pitch, cfg)


def _planar_velocity(traj: Trajectory, steps: NDArray[np.int64], w: int) -> NDArray[np.float64]:
    """(N, len(steps), 2) planar velocity at each step: windowed mean over ``w`` steps, or raw."""
    if w == 0:
        return traj.base_linvel[:, steps, :2]
    prev = np.maximum(steps - w, 0)
    span = (steps - prev) * traj.control_dt
    disp = traj.base_pos[:, steps, :2] - traj.base_pos[:, prev, :2]
    return disp / span[None, :, None]


def termination_flags(
    traj: Trajectory, commands: NDArray[np.float64], cfg: LabelConfig
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """(wall, fall), each (N, T+1) bool: which control steps meet each termination condition.

    commands: (N, 2) m/s world frame. Row 0 (the initial state) and rows past ``num_steps`` are
    False.
    """
    n, t1 = traj.base_pos.shape[:2]
    steps = np.arange(1, t1, dtype=np.int64)
    v = _planar_velocity(traj, steps, cfg.window_steps(traj.control_dt))
    wall, fall = _terminations(
        v_planar=v,
        vz=traj.base_linvel[:, 1:, 2],
        quat=traj.base_quat[:, 1:],
        t=np.asarray(steps[None, :] * traj.control_dt, dtype=np.float64),
        commands=commands[:, None, :],
        cfg=cfg,
    )
    inside = steps[None, :] <= traj.num_steps[:, None]
    pad = np.zeros((n, 1), dtype=bool)
    return np.hstack([pad, wall & inside]), np.hstack([pad, fall & inside])


def off_map_flags(traj: Trajectory, bounds: Bounds | None) -> NDArray[np.bool_]:
    """(N, T+1) bool: which control steps have the base outside ``bounds`` (``map_bounds``).
    Row 0 and rows past ``num_steps`` are False; all False for ``bounds=None``."""
    t1 = traj.base_pos.shape[1]
    off = off_map(traj.base_pos[:, :, :2], bounds)
    steps = np.arange(t1)
    off &= (steps[None, :] >= 1) & (steps[None, :] <= traj.num_steps[:, None])
    return off


def make_stop_fn(
    commands: NDArray[np.float64], cfg: LabelConfig, *, bounds: Bounds | None = None
) -> Callable[[int, NDArray[np.int64], Trajectory], NDArray[np.bool_]]:
    """The engine's early-stop test for these labels: ``(k, rows, traj) -> (len(rows),) bool``.

    Evaluates the same conditions as ``termination_flags`` (and ``off_map_flags`` with
    ``bounds``) at step ``k`` for the given rows only (O(1) per step, so early stopping costs
    nothing against the physics).
    """

    def stop(k: int, rows: NDArray[np.int64], traj: Trajectory) -> NDArray[np.bool_]:
        w = cfg.window_steps(traj.control_dt)
        if w == 0:
            v = traj.base_linvel[rows, k, :2]
        else:
            prev = max(k - w, 0)
            span = (k - prev) * traj.control_dt
            v = (traj.base_pos[rows, k, :2] - traj.base_pos[rows, prev, :2]) / span
        wall, fall = _terminations(
            v_planar=v,
            vz=traj.base_linvel[rows, k, 2],
            quat=traj.base_quat[rows, k],
            t=np.full(len(rows), k * traj.control_dt),
            commands=commands[rows],
            cfg=cfg,
        )
        return np.asarray(wall | fall | off_map(traj.base_pos[rows, k, :2], bounds, rows))

    return stop


def compute_labels(
    traj: Trajectory,
    commands: NDArray[np.float64],
    cfg: LabelConfig,
    *,
    bounds: Bounds | None = None,
) -> Labels:
    """Label every rollout of ``traj``; commands: (N, 2) m/s world frame (nonzero); bounds:
    where the base may go (``map_bounds``), None for no ``off_map`` test.

    Fall wins over wall, and wall over off_map, when several hold at the terminating step.
    Raises ``ValueError`` for a valid rollout that ended before the horizon without meeting a
    termination (it was stopped by a different rule than ``cfg``).
    """
    commands = np.asarray(commands, dtype=np.float64)
    n, t1 = traj.base_pos.shape[:2]
    horizon = t1 - 1
    wall, fall = termination_flags(traj, commands, cfg)
    off = off_map_flags(traj, bounds)
    term = wall | fall | off
    has_term = term.any(axis=1)
    k = np.where(has_term, np.argmax(term, axis=1), -1).astype(np.int64)
    rows = np.arange(n)
    fallen = has_term & fall[rows, np.maximum(k, 0)]
    walled = has_term & ~fallen & wall[rows, np.maximum(k, 0)]
    left = has_term & ~fallen & ~walled
    valid = np.asarray(traj.valid, dtype=bool)
    timed_out = valid & ~has_term & (traj.num_steps == horizon)
    cut = valid & ~has_term & ~timed_out
    if cut.any():
        i = int(np.flatnonzero(cut)[0])
        raise ValueError(
            f"rollout {i} stopped at control step {int(traj.num_steps[i])} of {horizon} without "
            "a termination under this LabelConfig; label with the config the engine stopped on."
        )
    cause = np.select(
        [~valid, fallen, walled, left],
        [Cause.INVALID.value, Cause.FALL.value, Cause.WALL.value, Cause.OFF_MAP.value],
        Cause.TIMEOUT.value,
    ).astype("<U10")
    terminated = valid & has_term
    terminate_step = np.where(terminated, k, -1).astype(np.int64)
    end_step = np.where(terminated, k, traj.num_steps).astype(np.int64)
    returns = np.where(
        valid & ~left, np.where(terminated, -(cfg.gamma ** (k - 1.0)), 0.0), np.nan
    ).astype(np.float64)
    return Labels(
        success=timed_out,
        valid=valid,
        cause=cause,
        terminate_step=terminate_step,
        returns=returns,
        duration_s=np.asarray(end_step * traj.control_dt, dtype=np.float64),
        end_step=end_step,
    )
