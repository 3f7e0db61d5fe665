"""The built-in robots' closed-loop drivers (``RobotSpec.make_driver``, ``NavDriver``).

- **Hound**: :class:`~vamos_sim.robots.PurePursuitController` (``reset_path``) on the waypoints
  ahead; a car cannot turn in place, so "rotate" is its tightest turn at ``rotate_speed``;
  "hold" is a zero command (braked).
- **Spot**: the default :class:`~vamos_sim.robots.SpotController`'s locomotion policy (the
  perceptive trot until a learned policy ships) given a body-frame (vx, vy, yaw rate)
  command: toward the next waypoint at the robot's command speed, slowed while the heading is
  off, and past ``turn_first_rad`` it turns first; "rotate" is a yaw rate. The trot stands
  still (feet planted, no turning) under a 0.05 m/s planar command, so turning walks forward at
  ``turn_speed`` (0.1 m/s) while it turns.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from numpy.typing import NDArray

from vamos_sim.robots.base import DriveMode, RobotSpec
from vamos_sim.robots.frames import wrap_angle, yaw_of
from vamos_sim.robots.hound import PurePursuitController
from vamos_sim.robots.spot import SPOT_JOINTS, SpotController


class HoundDriver:
    """Pure pursuit on the waypoints (module docstring)."""

    def __init__(self, model: mujoco.MjModel, spec: RobotSpec, *, rotate_speed: float = 0.5):
        ctrl = spec.make_controller(model)
        if not isinstance(ctrl, PurePursuitController):
            raise TypeError(
                f"Hound's default controller is {type(ctrl).__name__}, not pure pursuit"
            )
        self.pp = ctrl
        self.control_dt = float(ctrl.control_dt)
        self.speed = float(spec.command_speed)
        self.rotate_speed = float(rotate_speed)
        tan_m = math.tan(ctrl.max_steer)
        self._max_k = tan_m / (ctrl.wheelbase + ctrl.half_track * tan_m)
        self._mode: DriveMode = "hold"
        self._wp: NDArray[np.float64] | None = None
        self._turn = 0.0
        self._t = 0.0

    def reset(self, qpos: NDArray[np.float64]) -> None:
        """Braked, steering straight."""
        self._t = 0.0
        self._wp = None
        self._mode = "hold"
        self.pp.reset(qpos[None], np.zeros((1, 2)))

    def command(
        self,
        qpos: NDArray[np.float64],
        mode: DriveMode,
        *,
        waypoints: NDArray[np.float64] | None = None,
        turn: float = 0.0,
    ) -> None:
        """Re-targets pure pursuit only when the plan changes (its progress carries on)."""
        if mode == "track":
            assert waypoints is not None
            if self._mode != "track" or self._wp is None or self._wp.shape != waypoints.shape:
                self.pp.reset_path(qpos[None], waypoints[None], self.speed)
            elif not np.array_equal(self._wp, waypoints):
                self.pp.reset_path(qpos[None], waypoints[None], self.speed)
            self._wp = waypoints.copy()
        elif mode == "hold" and self._mode != "hold":
            self.pp.reset(qpos[None], np.zeros((1, 2)))
        self._mode, self._turn = mode, float(turn)

    def __call__(self, qpos: NDArray[np.float64], qvel: NDArray[np.float64]) -> NDArray[np.float64]:
        if self._mode == "rotate":
            k = math.copysign(self._max_k, self._turn)
            out = self.pp.wheel_controls(np.array([k]), np.array([self.rotate_speed]))[0]
        else:
            out = self.pp(qpos[None], qvel[None], self._t)[0]
        self._t += self.control_dt
        return np.asarray(out)


class SpotDriver:
    """The default Spot controller's policy on body-frame commands (module docstring)."""

    def __init__(
        self,
        model: mujoco.MjModel,
        spec: RobotSpec,
        *,
        yaw_gain: float = 2.0,
        max_yaw_rate: float = 1.0,
        turn_first_rad: float = math.radians(60.0),
        lookahead_m: float = 0.6,
        turn_speed: float = 0.1,
    ):
        sc = spec.make_controller(model)
        if not isinstance(sc, SpotController):
            raise TypeError(f"Spot's default controller is {type(sc).__name__}, not SpotController")
        self.sc = sc
        self.policy = sc.policy
        self.control_dt = float(self.sc.control_dt)
        self.speed = float(spec.command_speed)
        self.yaw_gain, self.max_yaw_rate = float(yaw_gain), float(max_yaw_rate)
        self.turn_first_rad, self.lookahead_m = float(turn_first_rad), float(lookahead_m)
        # The trot stands still under TrotGaitConfig.stand_speed (0.05 m/s) whatever the yaw
        # rate: turning in place walks forward this slowly, m/s.
        self.turn_speed = float(turn_speed)
        self._act = np.array(
            [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, j) for j in SPOT_JOINTS]
        )
        self._lo = model.actuator_ctrlrange[self._act, 0].copy()
        self._hi = model.actuator_ctrlrange[self._act, 1].copy()
        self._nu = int(model.nu)
        self._mode: DriveMode = "hold"
        self._wp: NDArray[np.float64] | None = None
        self._turn = 0.0
        self._t = 0.0

    def reset(self, qpos: NDArray[np.float64]) -> None:
        """New gait episode (its phase clock restarts), standing."""
        self.sc.reset(qpos[None], np.zeros((1, 2)))
        self._t, self._mode, self._wp = 0.0, "hold", None

    def command(
        self,
        qpos: NDArray[np.float64],
        mode: DriveMode,
        *,
        waypoints: NDArray[np.float64] | None = None,
        turn: float = 0.0,
    ) -> None:
        self._mode, self._wp, self._turn = mode, waypoints, float(turn)

    def body_command(self, qpos: NDArray[np.float64]) -> NDArray[np.float64]:
        """(3,) body-frame (vx m/s, vy m/s, yaw rate rad/s) for the current mode."""
        yaw = float(yaw_of(qpos[3:7]))
        if self._mode == "rotate":
            wz = math.copysign(0.8 * self.max_yaw_rate, self._turn)
            return np.array([self.turn_speed, 0.0, wz])
        if self._mode != "track" or self._wp is None:
            return np.zeros(3)
        xy = qpos[:2]
        d = self._wp - xy
        far = np.flatnonzero(np.hypot(d[:, 0], d[:, 1]) > self.lookahead_m)
        target = self._wp[far[0]] if len(far) else self._wp[-1]
        to = target - xy
        e = float(wrap_angle(np.array(math.atan2(to[1], to[0]) - yaw)))
        v = self.turn_speed if abs(e) > self.turn_first_rad else self.speed * math.cos(e) ** 2
        v = min(v, 1.5 * float(np.hypot(*to)))  # ease in on the last waypoint
        wz = max(-self.max_yaw_rate, min(self.max_yaw_rate, self.yaw_gain * e))
        # The travel direction in the body frame (the trot walks sideways too).
        return np.array([v * math.cos(e), v * math.sin(e), wz])

    def __call__(self, qpos: NDArray[np.float64], qvel: NDArray[np.float64]) -> NDArray[np.float64]:
        state = self.sc.state(qpos[None], qvel[None], self._t)
        targets = self.policy(state, self.body_command(qpos)[None])
        ctrl = np.zeros(self._nu)
        ctrl[self._act] = np.clip(targets[0], self._lo, self._hi)
        self._t += self.control_dt
        return ctrl


def make_hound_driver(model: mujoco.MjModel, spec: RobotSpec) -> HoundDriver:
    """Hound's ``RobotSpec.make_driver``."""
    return HoundDriver(model, spec)


def make_spot_driver(model: mujoco.MjModel, spec: RobotSpec) -> SpotDriver:
    """Spot's ``RobotSpec.make_driver``."""
    return SpotDriver(model, spec)
