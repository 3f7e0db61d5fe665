"""Hound controller: pure pursuit on a kinematic bicycle, batched over N cars.

Pure pursuit (Coulter 1992) steers the rear-axle midpoint onto an arc through a look-ahead point
on the path: curvature ``kappa = 2 sin(alpha) / L_d``, where ``alpha`` is the bearing of the
look-ahead point from the car's heading and ``L_d`` the look-ahead distance. The bicycle steering
angle is ``atan(kappa * wheelbase)``; each front wheel gets its Ackermann angle and each wheel the
spin rate that rolls it without slip about the common turning centre (an electronic
differential), at the target speed of the rear-axle midpoint.

Paths are (N, W, 2) world-frame waypoints, one polyline per car; pad shorter paths by repeating
their last waypoint. The car's position at ``reset`` is prepended, so the first waypoint need not
be where the car stands. At the end of the path the car slows (constant deceleration) and holds
still within ``goal_tolerance`` of the last waypoint.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from vamos_sim.robots.addresses import actuator_ids, free_joint_addresses
from vamos_sim.robots.frames import yaw_of

#: Hound's actuators: two steering servos, then the four wheel motors.
HOUND_STEER: tuple[str, ...] = ("fl_steer", "fr_steer")
HOUND_DRIVE: tuple[str, ...] = ("fl_drive", "fr_drive", "rl_drive", "rr_drive")

#: Length of the straight line driven in straight-line mode, metres (past any rollout horizon).
_STRAIGHT_LINE_M = 1000.0


@dataclass(frozen=True, kw_only=True)
class PurePursuitConfig:
    """Pure-pursuit gains. Vehicle geometry (wheelbase, track, wheel radius, steering limit) is
    read from the compiled model."""

    control_dt: float = 0.02
    """Seconds between controller evaluations (50 Hz; 4 physics steps of 5 ms)."""
    lookahead_m: float = 0.4
    """Constant part of the look-ahead distance, metres."""
    lookahead_gain_s: float = 0.3
    """Speed-proportional part of the look-ahead distance, seconds (L_d = l0 + k * v)."""
    target_speed: float = 1.0
    """Default speed of the rear-axle midpoint in path mode, m/s."""
    decel: float = 1.5
    """Deceleration used to stop at the end of a path, m/s^2."""
    goal_tolerance: float = 0.1
    """Distance to the last waypoint under which the car holds still, metres."""
    search_window_m: float = 1.5
    """How far past the last progress point the closest-point search looks, metres."""


class PurePursuitController:
    """``BatchController`` for Hound: pure pursuit along per-car waypoint paths.

    ``reset(qpos, commands)`` is the straight-line data-collection mode: each car drives along
    the ray from its start in the direction of its (N, 2) world-frame velocity command, at the
    command's speed. ``reset_path(qpos, waypoints, speed)`` follows arbitrary paths.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        config: PurePursuitConfig | None = None,
        *,
        base_body: str = "base",
    ) -> None:
        """model: a compiled scene holding Hound; config: gains (defaults if None)."""
        self.config = config if config is not None else PurePursuitConfig()
        self.control_dt = float(self.config.control_dt)
        self._q0, _ = free_joint_addresses(model, base_body)
        self._steer = actuator_ids(model, HOUND_STEER)
        self._drive = actuator_ids(model, HOUND_DRIVE)
        self._nu = int(model.nu)
        geo = _geometry(model)
        self.wheelbase, self.half_track, self.wheel_radius, self.max_steer, self.rear_x = geo
        self._path = np.zeros((0, 2, 2))
        self._s = np.zeros((0, 2))
        self._progress = np.zeros(0)
        self._speed = np.zeros(0)

    # --- episode set-up -------------------------------------------------------------------
    def reset(self, qpos: NDArray[np.float64], commands: NDArray[np.float64]) -> None:
        """Straight-line mode. qpos: (N, nq); commands: (N, 2) world-frame velocity, m/s. A zero
        command holds the car still (wheels braked, steering straight): the settle phase."""
        qpos = np.asarray(qpos, dtype=np.float64)
        cmd = np.asarray(commands, dtype=np.float64)
        if cmd.shape != (qpos.shape[0], 2):
            raise ValueError(f"commands must have shape ({qpos.shape[0]}, 2), got {cmd.shape}")
        speed = np.linalg.norm(cmd, axis=1)
        if not np.all(np.isfinite(speed)):
            raise ValueError("every command must be a finite velocity (m/s)")
        yaw = yaw_of(qpos[:, self._q0 + 3 : self._q0 + 7])
        ahead = np.stack([np.cos(yaw), np.sin(yaw)], axis=1)
        moving = speed > 0
        direction = np.where(moving[:, None], cmd / np.where(moving, speed, 1.0)[:, None], ahead)
        start = self.rear_axle(qpos)
        end = start + direction * _STRAIGHT_LINE_M
        self.reset_path(qpos, end[:, None, :], speed)

    def reset_path(
        self,
        qpos: NDArray[np.float64],
        waypoints: NDArray[np.float64],
        speed: float | NDArray[np.float64] | None = None,
    ) -> None:
        """Path mode. qpos: (N, nq); waypoints: (N, W, 2) world frame, metres; speed: m/s,
        scalar or (N,) (default ``config.target_speed``)."""
        qpos = np.asarray(qpos, dtype=np.float64)
        wp = np.asarray(waypoints, dtype=np.float64)
        n = qpos.shape[0]
        if wp.ndim != 3 or wp.shape[0] != n or wp.shape[2] != 2 or wp.shape[1] < 1:
            raise ValueError(f"waypoints must have shape (N={n}, W>=1, 2), got {wp.shape}")
        if not np.all(np.isfinite(wp)):
            raise ValueError("waypoints must be finite")
        v = self.config.target_speed if speed is None else speed
        self._speed = np.broadcast_to(np.asarray(v, dtype=np.float64), (n,)).copy()
        if np.any(self._speed < 0) or not np.all(np.isfinite(self._speed)):
            raise ValueError(f"speed must be finite and >= 0 m/s, got {v!r}")
        self._path = np.concatenate([self.rear_axle(qpos)[:, None, :], wp], axis=1)
        seg = np.linalg.norm(np.diff(self._path, axis=1), axis=2)
        self._s = np.concatenate([np.zeros((n, 1)), np.cumsum(seg, axis=1)], axis=1)
        self._progress = np.zeros(n)

    # --- state ----------------------------------------------------------------------------
    def rear_axle(self, qpos: NDArray[np.float64]) -> NDArray[np.float64]:
        """(N, 2) world position of the rear-axle midpoint (the pure-pursuit reference)."""
        yaw = yaw_of(qpos[:, self._q0 + 3 : self._q0 + 7])
        xy = qpos[:, self._q0 : self._q0 + 2]
        return xy + self.rear_x * np.stack([np.cos(yaw), np.sin(yaw)], axis=1)

    @property
    def progress(self) -> NDArray[np.float64]:
        """(N,) arc length travelled along each path so far, metres."""
        return self._progress.copy()

    def remaining(self) -> NDArray[np.float64]:
        """(N,) path length left after the current progress point, metres."""
        return self._s[:, -1] - self._progress

    # --- control --------------------------------------------------------------------------
    def _update_progress(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        """Closest point on the path near the last progress; returns the distance to it."""
        a, b = self._path[:, :-1], self._path[:, 1:]
        ab = b - a
        len2 = np.einsum("nwk,nwk->nw", ab, ab)
        t = np.einsum("nwk,nwk->nw", p[:, None, :] - a, ab) / np.maximum(len2, 1e-12)
        t = np.clip(t, 0.0, 1.0)
        closest = a + t[..., None] * ab
        d2 = np.sum((closest - p[:, None, :]) ** 2, axis=2)
        s_c = self._s[:, :-1] + t * np.sqrt(len2)
        window = (s_c >= self._progress[:, None] - 0.25) & (
            s_c <= self._progress[:, None] + self.config.search_window_m
        )
        d2 = np.where(window, d2, np.inf)
        best = np.argmin(d2, axis=1)
        rows = np.arange(p.shape[0])
        found = np.isfinite(d2[rows, best])
        self._progress = np.where(
            found, np.maximum(self._progress, s_c[rows, best]), self._progress
        )
        return np.sqrt(np.where(found, d2[rows, best], 0.0))

    def _point_at(self, s: NDArray[np.float64]) -> NDArray[np.float64]:
        """(N,) arc lengths -> (N, 2) points on the paths (clamped to the ends)."""
        s = np.clip(s, 0.0, self._s[:, -1])
        idx = np.sum(self._s[:, 1:-1] <= s[:, None], axis=1)  # segment index in [0, W-1]
        rows = np.arange(s.shape[0])
        s0, s1 = self._s[rows, idx], self._s[rows, idx + 1]
        t = np.where(s1 > s0, (s - s0) / np.maximum(s1 - s0, 1e-12), 1.0)
        a, b = self._path[rows, idx], self._path[rows, idx + 1]
        return a + t[:, None] * (b - a)

    def curvature(self, qpos: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
        """(curvature (N,) 1/m, speed (N,) m/s) commanded for the rear-axle midpoint."""
        p = self.rear_axle(qpos)
        self._update_progress(p)
        yaw = yaw_of(qpos[:, self._q0 + 3 : self._q0 + 7])
        v = self._speed
        ld = self.config.lookahead_m + self.config.lookahead_gain_s * v
        target = self._point_at(self._progress + ld)
        to_t = target - p
        dist = np.linalg.norm(to_t, axis=1)
        alpha = np.arctan2(to_t[:, 1], to_t[:, 0]) - yaw
        kappa = 2.0 * np.sin(alpha) / np.maximum(dist, 1e-6)
        goal = self._path[:, -1]
        to_goal = np.linalg.norm(goal - p, axis=1)
        left = np.maximum(self.remaining(), 0.0)
        v_cmd = np.minimum(v, np.sqrt(2.0 * self.config.decel * left))
        # Near the end of the path (not merely passing over its end point, as on a loop).
        tol = self.config.goal_tolerance
        stop = (left <= tol) | ((to_goal < tol) & (left <= ld + tol))
        v_cmd = np.where(stop, 0.0, v_cmd)
        kappa = np.where(stop, 0.0, kappa)
        return kappa, v_cmd

    def __call__(
        self, qpos: NDArray[np.float64], qvel: NDArray[np.float64], time_s: float
    ) -> NDArray[np.float64]:
        """(N, nq), (N, nv), seconds -> (N, nu): steering angles (rad), wheel spin rates (rad/s)."""
        kappa, v = self.curvature(np.asarray(qpos, dtype=np.float64))
        # The inner front wheel turns most: cap curvature so that its Ackermann angle fits.
        tan_m = np.tan(self.max_steer)
        max_k = tan_m / (self.wheelbase + self.half_track * tan_m)
        kappa = np.clip(kappa, -max_k, max_k)
        return self.wheel_controls(kappa, v)

    def wheel_controls(
        self, kappa: NDArray[np.float64], v: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Bicycle (curvature 1/m, rear-axle speed m/s), each (N,) -> (N, nu) controls.

        Ackermann steering for the two front wheels; each wheel's spin rate is its distance to
        the turning centre times the yaw rate, over the wheel radius.
        """
        lw, y = self.wheelbase, self.half_track
        kl = kappa * lw
        left, right = 1.0 - kappa * y, 1.0 + kappa * y  # lateral offsets over turning radius
        ctrl = np.zeros((kappa.shape[0], self._nu))
        ctrl[:, self._steer[0]] = np.arctan2(kl, left)
        ctrl[:, self._steer[1]] = np.arctan2(kl, right)
        w = v / self.wheel_radius
        ctrl[:, self._drive[0]] = w * np.hypot(kl, left)
        ctrl[:, self._drive[1]] = w * np.hypot(kl, right)
        ctrl[:, self._drive[2]] = w * left
        ctrl[:, self._drive[3]] = w * right
        return ctrl


def _geometry(model: mujoco.MjModel) -> tuple[float, float, float, float, float]:
    """(wheelbase, half track, wheel radius, steering limit, rear-axle x) from the model, in
    metres and radians, read from the hub bodies, the wheel geom and the steering ctrlrange."""

    def body_pos(name: str) -> NDArray[np.float64]:
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        if bid < 0:
            raise ValueError(f"model has no body named {name!r}; is Hound in this scene?")
        return np.asarray(model.body_pos[bid], dtype=np.float64)

    front, rear = body_pos("fl_hub"), body_pos("rl_hub")
    gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "rl_wheel")
    radius = float(model.geom_size[gid, 0])
    aid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, HOUND_STEER[0])
    max_steer = float(np.min(np.abs(model.actuator_ctrlrange[aid])))
    return float(front[0] - rear[0]), float(rear[1]), radius, max_steer, float(rear[0])


def make_hound_controller(model: mujoco.MjModel) -> PurePursuitController:
    """The registry's default Hound controller: pure pursuit with default gains."""
    return PurePursuitController(model)
