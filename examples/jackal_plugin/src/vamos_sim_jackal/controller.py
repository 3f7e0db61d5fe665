"""The Jackal's own controllers: batched unicycle pure pursuit, and the closed-loop driver.

A skid-steer robot is a unicycle: forward speed ``v`` and yaw rate ``w`` are set by the left and
right wheel speeds, ``v_l, v_r = v -/+ w * B_eff / 2``. ``B_eff`` is the track widened by a
skid factor (the wheels slip sideways while the robot turns, so it yaws slower than a
differential drive on the same wheel speeds); the heading loop of pure pursuit absorbs the rest.

Pure pursuit (Coulter 1992) on a unicycle: the curvature to the look-ahead point is
``kappa = 2 sin(alpha) / L_d`` (``alpha`` its bearing from the heading), ``w = v * kappa``. Unlike
a car, the Jackal turns in place: with the look-ahead point more than ``turn_in_place_rad`` off
its heading it stops and turns toward it first.

Paths are (N, W, 2) world-frame waypoints, one polyline per robot (pad shorter ones by repeating
their last waypoint); the robot's position at reset is prepended. Nothing here imports
vamos-sim's private modules: a plugin needs only ``vamos_sim.robots``' public contract.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from vamos_sim.robots.frames import yaw_of

#: Wheel actuators: left pair, then right pair.
LEFT = ("front_left_motor", "rear_left_motor")
RIGHT = ("front_right_motor", "rear_right_motor")

#: Length of the straight line driven in straight-line mode, metres (past any rollout horizon).
_STRAIGHT_LINE_M = 1000.0


@dataclass(frozen=True, kw_only=True)
class UnicycleConfig:
    """Gains of the Jackal's pure pursuit. Geometry (track, wheel radius) comes from the model."""

    control_dt: float = 0.02
    """Seconds between controller evaluations (50 Hz; 4 physics steps of 5 ms)."""
    lookahead_m: float = 0.5
    """Look-ahead distance, metres."""
    max_yaw_rate: float = 2.0
    """Yaw-rate limit, rad/s (the Jackal's published ~4 rad/s halved for a loaded robot)."""
    turn_in_place_rad: float = math.radians(60.0)
    """Bearing of the look-ahead point past which the robot stops and turns in place, rad."""
    skid_factor: float = 3.0
    """Effective track / geometric track for the wheel-speed split (skid-steer slip)."""
    decel: float = 1.5
    """Deceleration used to stop at the end of a path, m/s^2."""
    goal_tolerance: float = 0.1
    """Distance to the last waypoint under which the robot holds still, metres."""


def _ids(model: mujoco.MjModel, kind: Any, names: tuple[str, ...]) -> NDArray[np.intp]:
    out = [mujoco.mj_name2id(model, kind, n) for n in names]
    missing = [n for n, i in zip(names, out, strict=True) if i < 0]
    if missing:
        raise ValueError(f"model has no {', '.join(missing)}; is the Jackal in this scene?")
    return np.asarray(out, dtype=np.intp)


class UnicycleController:
    """``BatchController`` for the Jackal: pure pursuit on per-robot paths, skid-steer wheels.

    ``reset(qpos, commands)`` is the data-collection mode: each robot drives the ray from its
    start along its (N, 2) world-frame velocity command at the command's speed (a zero command
    brakes: the settle phase). ``reset_path(qpos, waypoints, speed)`` follows arbitrary paths.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        config: UnicycleConfig | None = None,
        *,
        base_body: str = "base",
    ) -> None:
        self.config = config if config is not None else UnicycleConfig()
        self.control_dt = float(self.config.control_dt)
        bid = _ids(model, mujoco.mjtObj.mjOBJ_BODY, (base_body,))[0]
        self._q0 = int(model.jnt_qposadr[model.body_jntadr[bid]])
        self._left = _ids(model, mujoco.mjtObj.mjOBJ_ACTUATOR, LEFT)
        self._right = _ids(model, mujoco.mjtObj.mjOBJ_ACTUATOR, RIGHT)
        self._nu = int(model.nu)
        wheel = _ids(model, mujoco.mjtObj.mjOBJ_GEOM, ("front_left_wheel",))[0]
        hub = _ids(model, mujoco.mjtObj.mjOBJ_BODY, ("front_left_wheel",))[0]
        self.wheel_radius = float(model.geom_size[wheel, 0])
        self.half_track = float(abs(model.body_pos[hub, 1]))
        self.max_wheel_rate = float(np.min(np.abs(model.actuator_ctrlrange[self._left])))
        self._path = np.zeros((0, 2, 2))
        self._s = np.zeros((0, 2))
        self._progress = np.zeros(0)
        self._speed = np.zeros(0)

    # --- episode set-up -----------------------------------------------------------------
    def reset(self, qpos: NDArray[np.float64], commands: NDArray[np.float64]) -> None:
        """Straight-line mode. qpos: (N, nq); commands: (N, 2) world-frame velocity, m/s."""
        qpos = np.asarray(qpos, dtype=np.float64)
        cmd = np.asarray(commands, dtype=np.float64)
        if cmd.shape != (qpos.shape[0], 2) or not np.all(np.isfinite(cmd)):
            raise ValueError(f"commands must be finite, shape ({len(qpos)}, 2), got {cmd.shape}")
        speed = np.linalg.norm(cmd, axis=1)
        yaw = yaw_of(qpos[:, self._q0 + 3 : self._q0 + 7])
        ahead = np.stack([np.cos(yaw), np.sin(yaw)], axis=1)
        moving = speed > 0
        direction = np.where(moving[:, None], cmd / np.where(moving, speed, 1.0)[:, None], ahead)
        start = qpos[:, self._q0 : self._q0 + 2]
        self.reset_path(qpos, (start + direction * _STRAIGHT_LINE_M)[:, None, :], speed)

    def reset_path(
        self,
        qpos: NDArray[np.float64],
        waypoints: NDArray[np.float64],
        speed: float | NDArray[np.float64] = 1.0,
    ) -> None:
        """Path mode. qpos: (N, nq); waypoints: (N, W, 2) world frame, metres; speed: m/s,
        scalar or (N,), >= 0."""
        qpos = np.asarray(qpos, dtype=np.float64)
        wp = np.asarray(waypoints, dtype=np.float64)
        n = qpos.shape[0]
        if wp.ndim != 3 or wp.shape[0] != n or wp.shape[2] != 2 or wp.shape[1] < 1:
            raise ValueError(f"waypoints must have shape (N={n}, W>=1, 2), got {wp.shape}")
        self._speed = np.broadcast_to(np.asarray(speed, dtype=np.float64), (n,)).copy()
        if np.any(self._speed < 0) or not np.all(np.isfinite(self._speed)):
            raise ValueError(f"speed must be finite and >= 0 m/s, got {speed!r}")
        self._path = np.concatenate([qpos[:, None, self._q0 : self._q0 + 2], wp], axis=1)
        seg = np.linalg.norm(np.diff(self._path, axis=1), axis=2)
        self._s = np.concatenate([np.zeros((n, 1)), np.cumsum(seg, axis=1)], axis=1)
        self._progress = np.zeros(n)

    # --- control ------------------------------------------------------------------------
    def _advance(self, p: NDArray[np.float64]) -> None:
        """Move each robot's progress to the closest point of its path ahead of it."""
        a, b = self._path[:, :-1], self._path[:, 1:]
        ab = b - a
        len2 = np.maximum(np.einsum("nwk,nwk->nw", ab, ab), 1e-12)
        t = np.clip(np.einsum("nwk,nwk->nw", p[:, None, :] - a, ab) / len2, 0.0, 1.0)
        d2 = np.sum((a + t[..., None] * ab - p[:, None, :]) ** 2, axis=2)
        s_c = self._s[:, :-1] + t * np.sqrt(len2)
        d2 = np.where(s_c >= self._progress[:, None] - 0.25, d2, np.inf)
        best = np.argmin(d2, axis=1)
        rows = np.arange(len(p))
        self._progress = np.maximum(self._progress, s_c[rows, best])

    def _point_at(self, s: NDArray[np.float64]) -> NDArray[np.float64]:
        """(N,) arc lengths -> (N, 2) points on the paths (clamped to their ends)."""
        s = np.clip(s, 0.0, self._s[:, -1])
        idx = np.sum(self._s[:, 1:-1] <= s[:, None], axis=1)
        rows = np.arange(len(s))
        s0, s1 = self._s[rows, idx], self._s[rows, idx + 1]
        t = np.where(s1 > s0, (s - s0) / np.maximum(s1 - s0, 1e-12), 1.0)
        a, b = self._path[rows, idx], self._path[rows, idx + 1]
        return a + t[:, None] * (b - a)

    def unicycle(self, qpos: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
        """(forward speed (N,) m/s, yaw rate (N,) rad/s) commanded for each robot."""
        cfg = self.config
        p = qpos[:, self._q0 : self._q0 + 2]
        self._advance(p)
        yaw = yaw_of(qpos[:, self._q0 + 3 : self._q0 + 7])
        to_t = self._point_at(self._progress + cfg.lookahead_m) - p
        alpha = (np.arctan2(to_t[:, 1], to_t[:, 0]) - yaw + np.pi) % (2 * np.pi) - np.pi
        dist = np.maximum(np.linalg.norm(to_t, axis=1), 1e-6)
        left = np.maximum(self._s[:, -1] - self._progress, 0.0)
        v = np.minimum(self._speed, np.sqrt(2.0 * cfg.decel * left))
        w = np.clip(v * 2.0 * np.sin(alpha) / dist, -cfg.max_yaw_rate, cfg.max_yaw_rate)
        spin = np.abs(alpha) > cfg.turn_in_place_rad
        w = np.where(spin & (self._speed > 0), np.sign(alpha) * cfg.max_yaw_rate, w)
        v = np.where(spin, 0.0, v)
        # Near the end of the path (not merely passing over its end point, as on a loop).
        tol = cfg.goal_tolerance
        to_goal = np.linalg.norm(self._path[:, -1] - p, axis=1)
        stop = (left <= tol) | ((to_goal < tol) & (left <= cfg.lookahead_m + tol))
        return np.where(stop, 0.0, v), np.where(stop, 0.0, w)

    def wheel_controls(self, v: NDArray[np.float64], w: NDArray[np.float64]) -> NDArray[np.float64]:
        """(N,) forward speed m/s and (N,) yaw rate rad/s -> (N, nu) wheel spin rates, rad/s.

        Scaled together when a wheel would exceed its limit, so the turn's curvature is kept."""
        b = self.half_track * self.config.skid_factor
        wl, wr = (v - w * b) / self.wheel_radius, (v + w * b) / self.wheel_radius
        peak = np.maximum(np.maximum(np.abs(wl), np.abs(wr)), 1e-12)
        scale = np.minimum(1.0, self.max_wheel_rate / peak)
        ctrl = np.zeros((len(v), self._nu))
        ctrl[:, self._left] = (wl * scale)[:, None]
        ctrl[:, self._right] = (wr * scale)[:, None]
        return ctrl

    def __call__(
        self, qpos: NDArray[np.float64], qvel: NDArray[np.float64], time_s: float
    ) -> NDArray[np.float64]:
        """(N, nq), (N, nv), seconds -> (N, nu) wheel spin rates, rad/s."""
        v, w = self.unicycle(np.asarray(qpos, dtype=np.float64))
        return self.wheel_controls(v, w)


class JackalDriver:
    """``NavDriver`` for the Jackal: pure pursuit on the loop's waypoints; it turns in place."""

    def __init__(self, model: mujoco.MjModel, spec: Any, *, rotate_rate: float = 1.2) -> None:
        ctrl = spec.make_controller(model)
        if not isinstance(ctrl, UnicycleController):
            raise TypeError(f"the Jackal's controller is {type(ctrl).__name__}, not unicycle")
        self.pp = ctrl
        self.control_dt = float(ctrl.control_dt)
        self.speed = float(spec.command_speed)
        self.rotate_rate = float(rotate_rate)
        self._mode = "hold"
        self._wp: NDArray[np.float64] | None = None
        self._turn = 0.0

    def reset(self, qpos: NDArray[np.float64]) -> None:
        """Braked."""
        self._mode, self._wp = "hold", None
        self.pp.reset(qpos[None], np.zeros((1, 2)))

    def command(
        self,
        qpos: NDArray[np.float64],
        mode: str,
        *,
        waypoints: NDArray[np.float64] | None = None,
        turn: float = 0.0,
    ) -> None:
        """Re-targets pure pursuit only when the plan changes (its progress carries on)."""
        if mode == "track":
            if waypoints is None:
                raise ValueError("track needs waypoints")
            if self._mode != "track" or self._wp is None or not np.array_equal(self._wp, waypoints):
                self.pp.reset_path(qpos[None], waypoints[None], self.speed)
            self._wp = np.array(waypoints, dtype=np.float64)
        elif mode == "hold" and self._mode != "hold":
            self.pp.reset(qpos[None], np.zeros((1, 2)))
        self._mode, self._turn = mode, float(turn)

    def __call__(self, qpos: NDArray[np.float64], qvel: NDArray[np.float64]) -> NDArray[np.float64]:
        """(nq,), (nv,) -> (nu,) wheel spin rates."""
        if self._mode == "rotate":
            w = np.array([math.copysign(self.rotate_rate, self._turn)])
            return np.asarray(self.pp.wheel_controls(np.zeros(1), w)[0])
        return np.asarray(self.pp(qpos[None], qvel[None], 0.0)[0])


def make_controller(model: mujoco.MjModel) -> UnicycleController:
    """The Jackal's ``RobotSpec.make_controller``: unicycle pure pursuit, default gains."""
    return UnicycleController(model)


def make_driver(model: mujoco.MjModel, spec: Any) -> JackalDriver:
    """The Jackal's ``RobotSpec.make_driver``."""
    return JackalDriver(model, spec)
