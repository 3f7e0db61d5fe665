"""Spot-proxy controllers: the locomotion-policy interface and the world-command wrapper.

A ``LocomotionPolicy`` maps a body-frame planar velocity command ``(vx, vy, yaw_rate)`` and the
robot's proprioceptive state to 12 joint position targets, batched over N environments. The
joint PD loop itself is MuJoCo's ``position`` actuators (kp, kv in ``assets/spot_proxy.xml``).
``SpotController`` is the engine-facing ``BatchController``: it turns the world-frame data
collection command into the body frame at every control step and calls the policy.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import mujoco
import numpy as np
from numpy.typing import NDArray

from vamos_sim.robots.addresses import actuator_ids, free_joint_addresses, joint_addresses
from vamos_sim.robots.frames import clip, rotate_inverse, stack_last, wrap_angle, yaw_of

#: Joint (and actuator) order of the Spot-proxy: front-left, front-right, hind-left, hind-right;
#: per leg hip abduction (hx), hip flexion (hy), knee (kn).
SPOT_JOINTS: tuple[str, ...] = tuple(
    f"{leg}_{j}" for leg in ("fl", "fr", "hl", "hr") for j in ("hx", "hy", "kn")
)
#: Nominal standing pose (rad) in ``SPOT_JOINTS`` order.
SPOT_STAND_POSE: tuple[float, ...] = (0.0, 0.8, -1.5) * 4
#: Where the joints settle (rad, ``SPOT_JOINTS`` order) when ``DefaultPosePD`` holds
#: ``SPOT_STAND_POSE`` on flat ground under the robot's weight (measured; the knees give about
#: 0.045 rad to the position-actuator stiffness). Episodes start here, so nothing jumps at t = 0.
SPOT_REST_POSE: tuple[float, ...] = (
    *(0.015, 0.787, -1.544),
    *(-0.015, 0.787, -1.544),
    *(0.019, 0.800, -1.547),
    *(-0.019, 0.800, -1.547),
)


#: Hip-flexion axis -> knee, and knee -> foot-sphere centre, metres (``assets/spot_proxy.xml``).
THIGH_LENGTH = 0.33
SHANK_LENGTH = 0.35


def _foot_xz(hy: NDArray[np.float64], kn: NDArray[np.float64]) -> NDArray[np.float64]:
    """Sagittal-plane foot centre relative to the hip-flexion axis, (..., 2) (x, z) metres."""
    a, b = hy, hy + kn
    return np.stack(
        [
            -THIGH_LENGTH * np.sin(a) - SHANK_LENGTH * np.sin(b),
            -THIGH_LENGTH * np.cos(a) - SHANK_LENGTH * np.cos(b),
        ],
        axis=-1,
    )


def spot_leg_ik(extension: NDArray[np.float64]) -> NDArray[np.float64]:
    """Joint positions that move each foot straight down by ``extension`` from the rest pose.

    extension: (..., 4) metres, legs in FL, FR, HL, HR order (negative = foot raised), down
    along the base z axis. Each leg is solved in its sagittal plane as a two-link chain, keeping
    the foot's fore-aft position and the abduction angle of ``SPOT_REST_POSE``; the reach is
    clipped to what the leg can do. Returns (..., 12) rad in ``SPOT_JOINTS`` order.
    """
    ext = np.asarray(extension, dtype=np.float64)
    rest = np.asarray(SPOT_REST_POSE).reshape(4, 3)
    foot = _foot_xz(rest[:, 1], rest[:, 2])
    fx = np.broadcast_to(foot[:, 0], ext.shape)
    fz = foot[:, 1] - ext
    l1, l2 = THIGH_LENGTH, SHANK_LENGTH
    reach = clip(np.hypot(fx, fz), 0.25, 0.97 * (l1 + l2))
    cos_kn = clip((reach**2 - l1**2 - l2**2) / (2 * l1 * l2), -1.0, 1.0)
    kn = -np.arccos(cos_kn)
    phi = np.arctan2(-fx, -fz)  # direction of the foot from straight down, toward -x positive
    hy = phi - np.arctan2(l2 * np.sin(kn), l1 + l2 * np.cos(kn))
    out = np.broadcast_to(rest, (*ext.shape, 3)).copy()
    out[..., 1], out[..., 2] = hy, kn
    return out.reshape(*ext.shape[:-1], 12)


#: Hip-abduction axis origins in the base frame, metres, FL, FR, HL, HR (``assets/spot_proxy.xml``).
HIP_POSITIONS: tuple[tuple[float, float, float], ...] = (
    (0.29785, 0.055, 0.0),
    (0.29785, -0.055, 0.0),
    (-0.29785, 0.055, 0.0),
    (-0.29785, -0.055, 0.0),
)
#: Lateral offset of the hip-flexion axis from the abduction axis (+left, -right legs), metres.
HIP_OFFSETS: tuple[float, ...] = (0.1108, -0.1108, 0.1108, -0.1108)


def spot_foot_fk(joints: NDArray[np.float64]) -> NDArray[np.float64]:
    """Foot-sphere centres in the base frame for joint positions, batched.

    joints: (..., 12) rad, ``SPOT_JOINTS`` order. Returns (..., 4, 3) metres, base frame.
    """
    q = np.asarray(joints, dtype=np.float64).reshape(*np.shape(joints)[:-1], 4, 3)
    hx = q[..., 0]
    sag = _foot_xz(q[..., 1], q[..., 2])
    fx, fz = sag[..., 0], sag[..., 1]
    d = np.asarray(HIP_OFFSETS)
    c, s = np.cos(hx), np.sin(hx)
    out = stack_last([fx, c * d - s * fz, s * d + c * fz])
    return np.asarray(out + np.asarray(HIP_POSITIONS))


def spot_foot_ik(feet: NDArray[np.float64]) -> NDArray[np.float64]:
    """Joint positions that put the foot-sphere centres at ``feet``, batched (inverse of
    ``spot_foot_fk``).

    feet: (..., 4, 3) metres, base frame, FL, FR, HL, HR. Each leg is solved in closed form:
    abduction from the foot's (y, z) about the hip's x axis, then the hip-flexion / knee pair as a
    two-link chain in the leg plane (knee bent backwards, as Spot's). Unreachable targets are
    clipped to the nearest reach (0.25 m to 97 % of the stretched leg). Returns (..., 12) rad in
    ``SPOT_JOINTS`` order.
    """
    p = np.asarray(feet, dtype=np.float64) - np.asarray(HIP_POSITIONS)
    px, py, pz = p[..., 0], p[..., 1], p[..., 2]
    d = np.asarray(HIP_OFFSETS)
    # (d, fz) rotated by hx about x gives (py, pz): |fz| from the (y, z) distance, foot below.
    fz = -np.sqrt(np.maximum(py**2 + pz**2 - d**2, 1e-6))
    hx = np.arctan2(pz, py) - np.arctan2(fz, d)
    hx = (hx + np.pi) % (2.0 * np.pi) - np.pi
    l1, l2 = THIGH_LENGTH, SHANK_LENGTH
    reach = clip(np.hypot(px, fz), 0.25, 0.97 * (l1 + l2))
    cos_kn = clip((reach**2 - l1**2 - l2**2) / (2 * l1 * l2), -1.0, 1.0)
    kn = -np.arccos(cos_kn)
    hy = np.arctan2(-px, -fz) - np.arctan2(l2 * np.sin(kn), l1 + l2 * np.cos(kn))
    out = stack_last([hx, hy, kn])
    return out.reshape(*out.shape[:-2], 12)


@dataclass(frozen=True, kw_only=True)
class LocomotionState:
    """Proprioceptive state of N Spot-proxies, as a policy sees it."""

    base_pos: NDArray[np.float64]
    """(N, 3) base origin, metres, world frame."""
    base_quat: NDArray[np.float64]
    """(N, 4) base orientation (w, x, y, z), body -> world."""
    lin_vel_body: NDArray[np.float64]
    """(N, 3) base linear velocity, m/s, body frame."""
    ang_vel_body: NDArray[np.float64]
    """(N, 3) base angular velocity, rad/s, body frame."""
    projected_gravity: NDArray[np.float64]
    """(N, 3) unit gravity direction in the body frame ((0, 0, -1) when level)."""
    joint_pos: NDArray[np.float64]
    """(N, 12) joint angles, rad, ``SPOT_JOINTS`` order."""
    joint_vel: NDArray[np.float64]
    """(N, 12) joint velocities, rad/s, ``SPOT_JOINTS`` order."""
    time_s: float
    """Seconds since the episode started."""


class LocomotionPolicy(Protocol):
    """Body-frame velocity command -> joint position targets, batched."""

    @property
    def control_dt(self) -> float:
        """Seconds between policy evaluations (a multiple of the model timestep)."""
        ...

    def reset(self, num_envs: int) -> None:
        """Clear any per-episode memory (last action, history) for ``num_envs`` new episodes."""
        ...

    def __call__(self, state: LocomotionState, command: NDArray[np.float64]) -> NDArray[np.float64]:
        """command: (N, 3) body-frame (vx m/s, vy m/s, yaw rate rad/s) -> (N, 12) targets, rad."""
        ...


@dataclass(frozen=True, kw_only=True)
class DefaultPosePD:
    """Holds the nominal standing pose whatever the command (for tests and as a baseline)."""

    control_dt: float = 0.02
    """Seconds between evaluations (50 Hz, 4 physics steps of 5 ms)."""
    pose: tuple[float, ...] = SPOT_STAND_POSE
    """(12,) joint targets, rad, ``SPOT_JOINTS`` order."""

    def reset(self, num_envs: int) -> None:
        """Nothing to reset: the policy is memoryless."""

    def __call__(self, state: LocomotionState, command: NDArray[np.float64]) -> NDArray[np.float64]:
        """(N, 12) copies of ``pose``."""
        return np.broadcast_to(np.asarray(self.pose), (state.joint_pos.shape[0], 12)).copy()


class SpotController:
    """``BatchController`` for the Spot-proxy: world-frame command -> body frame -> policy.

    The planar command of ``reset`` is held in the world frame; each step it is rotated into the
    base's heading frame (yaw only, as velocity-command locomotion policies are trained). The yaw
    rate command holds the heading the robot had at reset: ``clip(heading_gain * (yaw0 - yaw))``.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        policy: LocomotionPolicy,
        *,
        base_body: str = "base",
        heading_gain: float = 1.0,
        max_yaw_rate: float = 1.0,
    ) -> None:
        """model: a compiled scene holding the Spot-proxy; policy: the locomotion policy;
        heading_gain: 1/s; max_yaw_rate: rad/s."""
        self.policy = policy
        self.control_dt = float(policy.control_dt)
        self._q0, self._v0 = free_joint_addresses(model, base_body)
        self._jq, self._jv = joint_addresses(model, SPOT_JOINTS)
        self._act = actuator_ids(model, SPOT_JOINTS)
        self._nu = int(model.nu)
        self._lo = model.actuator_ctrlrange[self._act, 0].copy()
        self._hi = model.actuator_ctrlrange[self._act, 1].copy()
        self._gain = float(heading_gain)
        self._max_yaw_rate = float(max_yaw_rate)
        self._cmd = np.zeros((0, 2))
        self._yaw0 = np.zeros(0)

    def reset(self, qpos: NDArray[np.float64], commands: NDArray[np.float64]) -> None:
        """qpos: (N, nq); commands: (N, 2) world-frame planar velocity, m/s."""
        qpos = np.asarray(qpos, dtype=np.float64)
        cmd = np.asarray(commands, dtype=np.float64)
        if cmd.ndim != 2 or cmd.shape != (qpos.shape[0], 2):
            raise ValueError(
                f"commands must have shape (N, 2) = ({qpos.shape[0]}, 2), got {cmd.shape}"
            )
        self._cmd = cmd.copy()
        self._yaw0 = yaw_of(qpos[:, self._q0 + 3 : self._q0 + 7])
        self.policy.reset(qpos.shape[0])

    def state(
        self, qpos: NDArray[np.float64], qvel: NDArray[np.float64], time_s: float
    ) -> LocomotionState:
        """The policy's view of (N, nq) qpos and (N, nv) qvel."""
        quat = qpos[:, self._q0 + 3 : self._q0 + 7]
        norm = np.linalg.norm(quat, axis=1, keepdims=True)
        quat = quat / np.where(norm > 0, norm, 1.0)
        down = np.broadcast_to(np.array([0.0, 0.0, -1.0]), (qpos.shape[0], 3))
        return LocomotionState(
            base_pos=qpos[:, self._q0 : self._q0 + 3],
            base_quat=quat,
            # Free joint: linear velocity in the world frame, angular velocity in the body frame.
            lin_vel_body=rotate_inverse(quat, qvel[:, self._v0 : self._v0 + 3]),
            ang_vel_body=qvel[:, self._v0 + 3 : self._v0 + 6],
            projected_gravity=rotate_inverse(quat, np.ascontiguousarray(down)),
            joint_pos=qpos[:, self._jq],
            joint_vel=qvel[:, self._jv],
            time_s=float(time_s),
        )

    def body_command(self, qpos: NDArray[np.float64]) -> NDArray[np.float64]:
        """(N, 3) body-frame (vx, vy, yaw rate) for the current base yaw."""
        yaw = yaw_of(qpos[:, self._q0 + 3 : self._q0 + 7])
        c, s = np.cos(yaw), np.sin(yaw)
        vx = c * self._cmd[:, 0] + s * self._cmd[:, 1]
        vy = -s * self._cmd[:, 0] + c * self._cmd[:, 1]
        wz = clip(
            self._gain * wrap_angle(self._yaw0 - yaw), -self._max_yaw_rate, self._max_yaw_rate
        )
        return stack_last([vx, vy, wz])

    def __call__(
        self, qpos: NDArray[np.float64], qvel: NDArray[np.float64], time_s: float
    ) -> NDArray[np.float64]:
        """(N, nq), (N, nv), seconds -> (N, nu) controls (joint position targets, rad)."""
        targets = self.policy(self.state(qpos, qvel, time_s), self.body_command(qpos))
        ctrl = np.zeros((qpos.shape[0], self._nu))
        ctrl[:, self._act] = clip(targets, self._lo, self._hi)
        return ctrl


def make_spot_controller(
    model: mujoco.MjModel, policy: LocomotionPolicy | None = None
) -> SpotController:
    """A Spot controller around ``policy`` (default ``DefaultPosePD``: the robot stands still).
    The registry's default is ``vamos_sim.robots.learned.make_policy_controller`` (the learned
    policy on the perceptive trot); ``vamos_sim.robots.gait.make_trot_controller`` is the trot."""
    return SpotController(model, DefaultPosePD() if policy is None else policy)
