"""What the robot senses in the loop: its pose, the local elevation map and its camera.

The elevation map is the simulator's terrain cropped to ``map_size_m`` (16 m) square around the
robot, on the terrain's cells, with optional Gaussian height noise and unknown (NaN) patches, as
a real mapping stack delivers (the paper's "Compute and Sensors"); cells beyond the terrain
are unknown. Map frame = the world frame shifted by the map's origin (its corner of cell (0, 0)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vamos_sim.data.labels import roll_pitch
from vamos_sim.errors import UserError
from vamos_sim.planner import CameraMount, CameraRig, PinholeCamera, RobotPose
from vamos_sim.robots import get_robot
from vamos_sim.robots.frames import yaw_of
from vamos_sim.terrain import Terrain


@dataclass(frozen=True, kw_only=True)
class SensingConfig:
    """The robot's sensors in the loop."""

    map_size_m: float = 16.0
    """Side of the square elevation map around the robot, metres (the paper's 16 m)."""
    noise_std_m: float = 0.0
    """Std of Gaussian noise added to every known height, metres (0: exact)."""
    unknown_fraction: float = 0.0
    """Expected fraction of the map hidden as unknown (NaN), in 0.5 m patches, in [0, 1)."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.map_size_m) and self.map_size_m > 0):
            raise ValueError(
                f"map_size_m must be a positive number of metres, got {self.map_size_m!r}."
            )
        if not (math.isfinite(self.noise_std_m) and self.noise_std_m >= 0):
            raise ValueError(f"noise_std_m must be >= 0 metres, got {self.noise_std_m!r}.")
        if not 0.0 <= self.unknown_fraction < 1.0:
            raise ValueError(f"unknown_fraction must be in [0, 1), got {self.unknown_fraction!r}.")


def elevation_map(
    terrain: Terrain,
    centre: NDArray[np.float64],
    cfg: SensingConfig,
    rng: np.random.Generator | None = None,
) -> tuple[NDArray[np.float32], NDArray[np.float64]]:
    """(heights (n, n) float32 metres, NaN = unknown; origin (2,) world metres of its corner).

    centre: (2,) world metres. n = map_size_m / cell_size; the map is aligned with the terrain's
    cells, so known cells equal the terrain's exactly (before noise)."""
    cs = terrain.cell_size
    n = round(cfg.map_size_m / cs)
    c0 = _corner_cell(terrain, centre, cfg)  # (col, row)
    out = np.full((n, n), np.nan, dtype=np.float32)
    rows, cols = terrain.shape
    r_lo, r_hi = max(0, c0[1]), min(rows, c0[1] + n)
    k_lo, k_hi = max(0, c0[0]), min(cols, c0[0] + n)
    if r_lo < r_hi and k_lo < k_hi:
        out[r_lo - c0[1] : r_hi - c0[1], k_lo - c0[0] : k_hi - c0[0]] = terrain.heights[
            r_lo:r_hi, k_lo:k_hi
        ]
    if rng is not None and cfg.noise_std_m > 0:
        out += rng.normal(0.0, cfg.noise_std_m, out.shape).astype(np.float32)
    if rng is not None and cfg.unknown_fraction > 0:
        patch = max(1, round(0.5 / cs))
        m = -(-n // patch)
        hide = rng.random((m, m)) < cfg.unknown_fraction
        out[np.kron(hide, np.ones((patch, patch), dtype=bool))[:n, :n]] = np.nan
    return out, c0.astype(np.float64) * cs


def map_origin(
    terrain: Terrain, centre: NDArray[np.float64], cfg: SensingConfig
) -> NDArray[np.float64]:
    """(2,) world metres of the corner of the elevation map around ``centre`` (what
    :func:`elevation_map` returns beside the heights, without building them)."""
    return _corner_cell(terrain, centre, cfg).astype(np.float64) * terrain.cell_size


def _corner_cell(
    terrain: Terrain, centre: NDArray[np.float64], cfg: SensingConfig
) -> NDArray[np.int64]:
    """(col, row) of the map's cell (0, 0) on the terrain's grid: the map centred on
    ``centre``'s cell."""
    cs = terrain.cell_size
    n = round(cfg.map_size_m / cs)
    return np.floor(np.asarray(centre, dtype=np.float64) / cs).astype(np.int64) - n // 2


def camera_mount(robot: str) -> CameraMount:
    """The robot's front camera mount (its ``RobotSpec.camera``; robot frame: origin at the
    footprint, x forward, z up)."""
    spec = get_robot(robot)
    if spec.camera is None:
        raise UserError(f"robot {robot!r} has no camera (RobotSpec.camera); give it a RobotCamera.")
    return CameraMount(position=spec.camera.position, pitch=spec.camera.pitch)


def camera_rig(
    robot: str, *, width: int = 224, height: int = 224, fovy_deg: float = 80.0
) -> CameraRig:
    """The robot's camera: the planner's 224 x 224 pinhole image with an 80 deg field of view
    (``vlm-data`` renders 70 deg; the wider lens keeps both routes of the cross-embodiment
    scene in view from its start), on the robot's mount."""
    cam = PinholeCamera.from_fov(width=width, height=height, fovy_deg=fovy_deg)
    return CameraRig(camera=cam, mount=camera_mount(robot))


def euler(qpos: NDArray[np.float64]) -> tuple[float, float, float]:
    """(yaw, pitch, roll) radians of the base of a free-joint ``qpos`` (quaternion w x y z at
    3:7), ``Rz(yaw) Ry(pitch) Rx(roll)``: the :class:`~vamos_sim.planner.RobotPose` convention."""
    quat = np.asarray(qpos[3:7], dtype=np.float64)
    roll, pitch = roll_pitch(quat)
    return float(yaw_of(quat)), float(pitch), float(roll)


def robot_pose(terrain: Terrain, qpos: NDArray[np.float64]) -> RobotPose:
    """The camera's robot frame from a free-joint ``qpos`` (position, quaternion w x y z first):
    footprint on the terrain under the base, the base's yaw, pitch and roll."""
    yaw, pitch, roll = euler(qpos)
    px = min(max(float(qpos[0]), 0.0), terrain.size[0] - 1e-6)
    py = min(max(float(qpos[1]), 0.0), terrain.size[1] - 1e-6)
    ground = float(terrain.height_at(np.array([px, py])))
    return RobotPose(x=float(qpos[0]), y=float(qpos[1]), z=ground, yaw=yaw, pitch=pitch, roll=roll)
