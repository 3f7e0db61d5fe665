"""Observations of the residual-trot policy (Rudin et al. 2022 layout plus the trot's clock).

One function, ``policy_observation``, serves training (``vamos_sim.locomotion.env.SpotVecEnv``)
and deployment (``learned.ResidualTrotPolicy``), so the two cannot drift apart; ``OBS_LAYOUT``
names each slice and goes into the shipped policy's manifest. Scales and noise levels are
legged_gym's.
"""

from __future__ import annotations

import hashlib
import json

import numpy as np
from numpy.typing import NDArray

from vamos_sim.robots.frames import clip, stack_last, yaw_of
from vamos_sim.robots.gait_terrain import Bilinear
from vamos_sim.robots.spot import SPOT_REST_POSE, LocomotionState
from vamos_sim.terrain import Terrain

#: Height-sample grid in the base's yaw frame: 17 points fore-aft x 11 sideways at 0.1 m.
SCAN_X: tuple[float, ...] = tuple(np.round(np.linspace(-0.8, 0.8, 17), 3).tolist())
SCAN_Y: tuple[float, ...] = tuple(np.round(np.linspace(-0.5, 0.5, 11), 3).tolist())
#: legged_gym: heights = clip(base_z - 0.5 - h, -1, 1) * 5.
HEIGHT_OFFSET_M = 0.5
HEIGHT_SCALE = 5.0

#: (name, size, scale, noise std in the scaled units' source units) in observation order.
OBS_LAYOUT: tuple[tuple[str, int, float, float], ...] = (
    ("base_lin_vel", 3, 2.0, 0.1),
    ("base_ang_vel", 3, 0.25, 0.2),
    ("projected_gravity", 3, 1.0, 0.05),
    ("command", 3, 1.0, 0.0),
    ("joint_pos", 12, 1.0, 0.01),
    ("joint_vel", 12, 0.05, 1.5),
    ("last_action", 15, 1.0, 0.0),
    ("gait_phase", 2, 1.0, 0.0),
    ("height_scan", len(SCAN_X) * len(SCAN_Y), HEIGHT_SCALE, 0.1),
)
#: Command scales (vx, vy, yaw rate), legged_gym's.
COMMAND_SCALE = np.array([2.0, 2.0, 0.25])
#: Size of the actor observation.
OBS_DIM = sum(n for _, n, _, _ in OBS_LAYOUT)
#: Privileged critic extras after the noiseless actor observation: friction, payload / 5 kg.
CRITIC_EXTRA = 2


def layout_manifest() -> list[dict[str, object]]:
    """``OBS_LAYOUT`` as JSON-ready records with start offsets."""
    out, start = [], 0
    for name, n, scale, noise in OBS_LAYOUT:
        out.append({"name": name, "start": start, "size": n, "scale": scale, "noise": noise})
        start += n
    return out


def layout_hash() -> str:
    """Short hash of the observation layout: a checkpoint or policy from another layout is
    refused."""
    blob = json.dumps(layout_manifest(), sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def check_layout(source: object, record: dict[str, object]) -> None:
    """Refuse (``ValueError`` naming both layouts) a checkpoint or policy ``record`` whose
    ``obs_dim`` / ``obs_layout_hash`` are not this code's; ``source`` names it."""
    if record.get("obs_dim") != OBS_DIM or record.get("obs_layout_hash") != layout_hash():
        raise ValueError(
            f"{source} has observation layout {record.get('obs_layout_hash')} "
            f"({record.get('obs_dim')} values); this code's is {layout_hash()} ({OBS_DIM}): "
            "retrain or check out the code it was trained with."
        )


def scan_points() -> NDArray[np.float64]:
    """(P, 2) height-sample offsets in the yaw frame, metres (x fore-aft, y left)."""
    gx, gy = np.meshgrid(np.asarray(SCAN_X), np.asarray(SCAN_Y), indexing="ij")
    return np.column_stack([gx.ravel(), gy.ravel()])


def height_scan(
    terrain: Terrain | Bilinear,
    origin: tuple[float, float],
    base_pos: NDArray[np.float64],
    yaw: NDArray[np.float64],
) -> NDArray[np.float64]:
    """(N, P) ground heights, world z, metres, under the scan points of N bases (``terrain``:
    the ground, or its ``Bilinear`` sampler, the same heights at less cost per call)."""
    pts = scan_points()
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    wx = base_pos[:, 0:1] - origin[0] + c * pts[:, 0] - s * pts[:, 1]
    wy = base_pos[:, 1:2] - origin[1] + s * pts[:, 0] + c * pts[:, 1]
    return terrain.height_at(stack_last([wx, wy]))


def policy_observation(
    state: LocomotionState,
    command: NDArray[np.float64],
    last_action: NDArray[np.float64],
    phase: float,
    ground: NDArray[np.float64],
    *,
    noise_scale: float = 0.0,
    rng: np.random.Generator | None = None,
) -> NDArray[np.float32]:
    """(N, OBS_DIM) float32 actor observations.

    command: (N, 3) body-frame (vx, vy, yaw rate); last_action: (N, 15) the policy's previous
    output; phase: the trot's clock at the coming step, fraction of its period; ground: (N, P)
    ``height_scan``. noise_scale > 0 adds uniform noise of +-noise_scale x the layout's
    level to each term (legged_gym's noise), drawn from ``rng``.
    """
    n = len(command)
    rest = np.asarray(SPOT_REST_POSE)
    heights = clip(state.base_pos[:, 2:3] - HEIGHT_OFFSET_M - ground, -1.0, 1.0)
    terms = {
        "base_lin_vel": state.lin_vel_body,
        "base_ang_vel": state.ang_vel_body,
        "projected_gravity": state.projected_gravity,
        "command": command * COMMAND_SCALE,
        "joint_pos": state.joint_pos - rest,
        "joint_vel": state.joint_vel,
        "last_action": last_action,
        "gait_phase": np.broadcast_to(
            [np.sin(2 * np.pi * phase), np.cos(2 * np.pi * phase)], (n, 2)
        ),
        "height_scan": heights,
    }
    parts = []
    for name, _size, scale, noise in OBS_LAYOUT:
        x = np.asarray(terms[name], dtype=np.float64)
        if noise_scale > 0 and noise > 0:
            assert rng is not None, "noise needs an rng"
            x = x + rng.uniform(-1.0, 1.0, size=x.shape) * noise * noise_scale
        parts.append(x * scale)
    return np.concatenate(parts, axis=1).astype(np.float32)


def base_yaw(state: LocomotionState) -> NDArray[np.float64]:
    """(N,) base yaw, rad."""
    return yaw_of(state.base_quat)
