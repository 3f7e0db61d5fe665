"""Reward terms (legged_gym's rough-terrain set, plus a residual-size penalty), pure numpy.

Each term is an (N,) array before scaling; ``total_reward`` multiplies every term by its
``RewardConfig`` scale and the policy step ``dt`` (legged_gym's convention) and sums them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vamos_sim.locomotion.config import RewardConfig

#: Terms in ``RewardConfig`` order (the field names).
REWARD_TERMS: tuple[str, ...] = (
    "tracking_lin_vel",
    "tracking_ang_vel",
    "progress",
    "lin_vel_z",
    "ang_vel_xy",
    "orientation",
    "torques",
    "dof_acc",
    "action_rate",
    "residual",
    "alive",
    "termination",
)


@dataclass(frozen=True, kw_only=True, eq=False)
class RewardInputs:
    """What the reward terms read, N environments. Velocities in the base's yaw (heading) frame
    for tracking, base frame otherwise."""

    command: NDArray[np.float64]
    """(N, 3) commanded (vx, vy, yaw rate), heading frame, m/s and rad/s."""
    lin_vel: NDArray[np.float64]
    """(N, 3) base linear velocity, base frame, m/s."""
    ang_vel: NDArray[np.float64]
    """(N, 3) base angular velocity, base frame, rad/s."""
    projected_gravity: NDArray[np.float64]
    """(N, 3) gravity direction, base frame."""
    torques: NDArray[np.float64]
    """(N, 12) actuator torques, N m."""
    joint_acc: NDArray[np.float64]
    """(N, 12) joint accelerations, rad/s^2."""
    action: NDArray[np.float64]
    """(N, 12) this step's action."""
    last_action: NDArray[np.float64]
    """(N, 12) the previous step's action."""
    fell: NDArray[np.bool_]
    """(N,) terminated by a fall this step."""


def progress_term(
    command: NDArray[np.float64], lin_vel: NDArray[np.float64], cap: float, sigma: float
) -> NDArray[np.float64]:
    """(N,) speed along the planar command as a fraction of ``min(|command|, cap)``, clipped to
    [0, 1]: walking faster than ``cap`` earns nothing more (the labels ask for progress, not
    pace). A zero command (|command| < 0.05 m/s) earns exp(-|v_xy|^2 / sigma), standing still."""
    speed = np.linalg.norm(command[:, :2], axis=1)
    moving = speed >= 0.05
    along = np.sum(command[:, :2] * lin_vel[:, :2], axis=1) / np.maximum(speed, 1e-9)
    frac = np.clip(along / np.maximum(np.minimum(speed, cap), 1e-9), 0.0, 1.0)
    still = np.exp(-np.sum(lin_vel[:, :2] ** 2, axis=1) / sigma)
    return np.where(moving, frac, still)


def reward_terms(
    x: RewardInputs, sigma: float, progress_cap: float = 0.7
) -> dict[str, NDArray[np.float64]]:
    """The unscaled (N,) terms, keyed by ``REWARD_TERMS``."""
    lin_err = np.sum((x.command[:, :2] - x.lin_vel[:, :2]) ** 2, axis=1)
    ang_err = (x.command[:, 2] - x.ang_vel[:, 2]) ** 2
    return {
        "tracking_lin_vel": np.exp(-lin_err / sigma),
        "tracking_ang_vel": np.exp(-ang_err / sigma),
        "progress": progress_term(x.command, x.lin_vel, progress_cap, sigma),
        "lin_vel_z": x.lin_vel[:, 2] ** 2,
        "ang_vel_xy": np.sum(x.ang_vel[:, :2] ** 2, axis=1),
        "orientation": np.sum(x.projected_gravity[:, :2] ** 2, axis=1),
        "torques": np.sum(x.torques**2, axis=1),
        "dof_acc": np.sum(x.joint_acc**2, axis=1),
        "action_rate": np.sum((x.action - x.last_action) ** 2, axis=1),
        "residual": np.sum(x.action**2, axis=1),
        "alive": (~x.fell).astype(np.float64),
        "termination": x.fell.astype(np.float64),
    }


def total_reward(
    terms: dict[str, NDArray[np.float64]], cfg: RewardConfig, dt: float
) -> tuple[NDArray[np.float64], dict[str, NDArray[np.float64]]]:
    """(N,) summed reward and the scaled terms (scale x dt x term)."""
    scaled = {k: getattr(cfg, k) * dt * v for k, v in terms.items()}
    return np.sum(list(scaled.values()), axis=0), scaled
