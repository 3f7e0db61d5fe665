"""Pinhole camera on a robot: world points <-> pixels, and pixels -> points on the heightfield.

Frames (right-handed, metres, radians):

- **world** = the terrain frame of :class:`vamos_sim.terrain.Terrain`: origin at the outer
  corner of cell (0, 0), x along columns, y along rows, z up.
- **robot**: x forward, y left, z up; origin at the robot's *footprint* (the point on the ground
  below the base), so "the robot on the ground" is the robot-frame origin. Its pose in the world
  is :class:`RobotPose` ``(x, y, z, yaw, pitch, roll)``, rotation ``Rz(yaw) Ry(pitch) Rx(roll)``.
- **camera body**: same axis convention as the robot (x forward, y left, z up), placed on the
  robot by :class:`CameraMount` (position + roll/pitch/yaw, same rotation order). Positive pitch
  tilts the camera down.
- **camera optical**: z forward (along the viewing axis), x right, y down (OpenCV). Pixels
  ``(u, v)`` are continuous, ``(0, 0)`` at the top-left corner of the image, u right, v down:
  ``u = fx * X / Z + cx``, ``v = fy * Y / Z + cy``.

:meth:`CameraRig.unproject_to_ground` intersects each pixel's ray with the heightfield itself
(the released VAMOS code intersects a flat plane at the feet, :meth:`CameraRig.unproject_to_plane`
here, which puts points too far away on an upward slope and too near on a downward one).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vamos_sim.terrain import Terrain

# Columns: the optical axes (x right, y down, z forward) written in the camera body frame.
_BODY_FROM_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def rpy_matrix(roll: float, pitch: float, yaw: float) -> NDArray[np.float64]:
    """(3, 3) rotation ``Rz(yaw) @ Ry(pitch) @ Rx(roll)`` (extrinsic x, y, z), radians."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


def _check_finite(owner: str, **values: float) -> None:
    for name, v in values.items():
        if not math.isfinite(float(v)):
            raise ValueError(f"{owner}.{name} must be finite, got {v!r}.")


@dataclass(frozen=True, kw_only=True)
class PinholeCamera:
    """Intrinsics of an undistorted pinhole camera, pixels."""

    fx: float
    """Focal length along u, pixels (> 0)."""
    fy: float
    """Focal length along v, pixels (> 0)."""
    cx: float
    """Principal point u, pixels (``width / 2`` for a centred camera)."""
    cy: float
    """Principal point v, pixels (``height / 2`` for a centred camera)."""
    width: int
    """Image width, pixels (> 0). The paper's planner sees 224 x 224."""
    height: int
    """Image height, pixels (> 0)."""

    def __post_init__(self) -> None:
        _check_finite("PinholeCamera", fx=self.fx, fy=self.fy, cx=self.cx, cy=self.cy)
        for name in ("fx", "fy"):
            if getattr(self, name) <= 0:
                raise ValueError(
                    f"PinholeCamera.{name} must be a positive focal length in pixels, got "
                    f"{getattr(self, name)!r}; for a field of view use PinholeCamera.from_fov."
                )
        for name in ("width", "height"):
            if int(getattr(self, name)) != getattr(self, name) or getattr(self, name) <= 0:
                raise ValueError(
                    f"PinholeCamera.{name} must be a positive whole number of pixels, got "
                    f"{getattr(self, name)!r}."
                )

    @classmethod
    def from_fov(cls, *, width: int, height: int, fovy_deg: float) -> PinholeCamera:
        """Square pixels, centred principal point, vertical field of view ``fovy_deg`` (MuJoCo's
        ``fovy``)."""
        if not 0.0 < fovy_deg < 180.0:
            raise ValueError(f"fovy_deg must be in (0, 180) degrees, got {fovy_deg!r}.")
        f = 0.5 * height / math.tan(math.radians(fovy_deg) / 2.0)
        return cls(fx=f, fy=f, cx=width / 2.0, cy=height / 2.0, width=width, height=height)

    @property
    def fovy_deg(self) -> float:
        """Vertical field of view, degrees (exact for a centred principal point)."""
        return math.degrees(2.0 * math.atan(0.5 * self.height / self.fy))

    def in_image(self, pixels: ArrayLike) -> NDArray[np.bool_]:
        """(N, 2) pixels -> (N,) bool: finite and inside ``[0, width] x [0, height]``."""
        p = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
        with np.errstate(invalid="ignore"):
            return (
                np.isfinite(p).all(axis=1)
                & (p[:, 0] >= 0)
                & (p[:, 0] <= self.width)
                & (p[:, 1] >= 0)
                & (p[:, 1] <= self.height)
            )


@dataclass(frozen=True, kw_only=True)
class CameraMount:
    """Where the camera sits on the robot: the camera body frame in the robot frame."""

    position: tuple[float, float, float] = (0.3, 0.0, 0.5)
    """(x forward, y left, z up) of the optical centre, metres, robot frame (origin at the
    footprint). Default: 0.3 m ahead of and 0.5 m above the footprint (about Spot's front)."""
    roll: float = 0.0
    """Rotation about the camera's forward axis, radians."""
    pitch: float = math.radians(20.0)
    """Downward tilt, radians (positive looks down). Default 20 deg."""
    yaw: float = 0.0
    """Rotation to the left, radians."""

    def __post_init__(self) -> None:
        if len(self.position) != 3:
            raise ValueError(f"CameraMount.position must be (x, y, z), got {self.position!r}.")
        object.__setattr__(self, "position", tuple(float(v) for v in self.position))
        x, y, z = self.position
        _check_finite("CameraMount", x=x, y=y, z=z, roll=self.roll, pitch=self.pitch, yaw=self.yaw)

    def robot_from_optical(self) -> NDArray[np.float64]:
        """(3, 3) rotation taking optical-frame vectors to the robot frame."""
        return rpy_matrix(self.roll, self.pitch, self.yaw) @ _BODY_FROM_OPTICAL


@dataclass(frozen=True, kw_only=True)
class RobotPose:
    """The robot frame in the world (terrain) frame."""

    x: float
    """Footprint x, metres, world frame."""
    y: float
    """Footprint y, metres, world frame."""
    z: float
    """Footprint height, metres (the ground height under the robot for a robot on the ground)."""
    yaw: float
    """Heading, radians, counter-clockwise from world +x."""
    pitch: float = 0.0
    """Nose-down pitch, radians (``Ry``; positive = nose down, as when facing down a slope)."""
    roll: float = 0.0
    """Roll about the forward axis, radians."""

    def __post_init__(self) -> None:
        _check_finite("RobotPose", **{f.name: getattr(self, f.name) for f in fields(self)})

    def rotation(self) -> NDArray[np.float64]:
        """(3, 3) world-from-robot rotation."""
        return rpy_matrix(self.roll, self.pitch, self.yaw)

    def translation(self) -> NDArray[np.float64]:
        """(3,) footprint position, world frame."""
        return np.array([self.x, self.y, self.z], dtype=np.float64)


def pose_on_terrain(
    terrain: Terrain, x: float, y: float, yaw: float, *, tilt: bool = True, probe: float = 0.25
) -> RobotPose:
    """A robot standing on ``terrain`` at (x, y) facing ``yaw``.

    z = the surface height there. With ``tilt``, pitch and roll follow the surface slope measured
    by central differences over ``probe`` metres along the robot's forward and left axes (a robot
    about ``2 * probe`` long); without, the robot stands level.
    """
    _check_finite("pose_on_terrain", x=x, y=y, yaw=yaw)
    z = float(terrain.height_at(np.array([x, y])))
    if not tilt:
        return RobotPose(x=x, y=y, z=z, yaw=yaw)
    f = np.array([math.cos(yaw), math.sin(yaw)]) * probe
    left = np.array([-math.sin(yaw), math.cos(yaw)]) * probe
    c = np.array([x, y])
    h = terrain.height_at(np.stack([c + f, c - f, c + left, c - left]))
    pitch = -math.atan2(float(h[0] - h[1]), 2 * probe)  # uphill ahead -> nose up -> pitch < 0
    roll = math.atan2(float(h[2] - h[3]), 2 * probe)  # left side higher -> roll > 0
    return RobotPose(x=x, y=y, z=z, yaw=yaw, pitch=pitch, roll=roll)


@dataclass(frozen=True, kw_only=True)
class CameraRig:
    """A camera (intrinsics) on a robot (mount): projects between the world and the image."""

    camera: PinholeCamera
    """Intrinsics."""
    mount: CameraMount = CameraMount()
    """Extrinsics: the camera's pose on the robot."""

    def world_from_optical(
        self, pose: RobotPose
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(R (3, 3), t (3,)): optical-frame point p -> world ``R @ p + t`` for this robot pose."""
        r_wr = pose.rotation()
        rot = r_wr @ self.mount.robot_from_optical()
        t = pose.translation() + r_wr @ np.asarray(self.mount.position)
        return rot, t

    def project(
        self, world_points: ArrayLike, pose: RobotPose, *, min_depth: float = 1e-6
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """World points -> pixels.

        world_points: (N, 3) metres, world frame. Returns pixels (N, 2) ``(u, v)`` and
        ``in_front`` (N,) bool: depth along the optical axis > ``min_depth`` metres. Pixels of
        points behind the camera are NaN. Points in front may still fall outside the image: see
        :meth:`PinholeCamera.in_image`.
        """
        p = _as_points(world_points, 3, "world_points")
        rot, t = self.world_from_optical(pose)
        cam = (p - t) @ rot  # row-wise rot.T @ (p - t)
        in_front = cam[:, 2] > min_depth
        z = np.where(in_front, cam[:, 2], np.nan)
        c = self.camera
        uv = np.stack([c.fx * cam[:, 0] / z + c.cx, c.fy * cam[:, 1] / z + c.cy], axis=1)
        return uv, in_front

    def rays(
        self, pixels: ArrayLike, pose: RobotPose
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Pixels (N, 2) -> (origin (3,), unit directions (N, 3)), world frame."""
        uv = _as_points(pixels, 2, "pixels")
        c = self.camera
        d_opt = np.stack(
            [(uv[:, 0] - c.cx) / c.fx, (uv[:, 1] - c.cy) / c.fy, np.ones(len(uv))], axis=1
        )
        rot, t = self.world_from_optical(pose)
        d = d_opt @ rot.T
        return t, d / np.linalg.norm(d, axis=1, keepdims=True)

    def unproject_to_plane(
        self, pixels: ArrayLike, pose: RobotPose, *, plane_z: float | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Pixels -> points on the horizontal plane ``z = plane_z`` (default: the footprint).

        The released VAMOS projection, kept as a baseline: wrong wherever the ground is not that
        plane. Returns (N, 3) world points (NaN where invalid) and (N,) valid: the ray goes down.
        """
        z0 = pose.z if plane_z is None else float(plane_z)
        with np.errstate(divide="ignore", invalid="ignore"):  # NaN pixels: invalid
            origin, d = self.rays(pixels, pose)
            s = (z0 - origin[2]) / d[:, 2]
        valid = np.isfinite(s) & (s > 0)
        pts = origin + np.where(valid, s, np.nan)[:, None] * d
        return pts, valid

    def unproject_to_ground(
        self,
        pixels: ArrayLike,
        terrain: Terrain,
        pose: RobotPose,
        *,
        max_range: float = 30.0,
        step: float | None = None,
        refine_iters: int = 40,
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Pixels -> the first point where each pixel's ray meets the heightfield.

        pixels: (N, 2). Returns world points (N, 3) metres (NaN where invalid) and valid (N,)
        bool. A ray is marched from the camera in steps of ``step`` metres (default half a
        terrain cell) up to ``max_range`` metres; the first step that ends below the surface
        (``terrain.height_at``, bilinear) is refined by bisection (``refine_iters`` halvings:
        the error is ``step / 2**refine_iters``). Invalid: no hit within ``max_range`` (a pixel
        at or above the horizon), a hit outside the terrain's extent (off the map), a non-finite
        pixel, or a camera below the surface. Pixels outside the image are unprojected like any
        other (check :meth:`PinholeCamera.in_image` first if they should not be). A surface
        feature thinner than ``step`` along the ray can be missed.
        """
        if not math.isfinite(max_range) or max_range <= 0:
            raise ValueError(f"max_range must be a positive number of metres, got {max_range!r}.")
        ds = 0.5 * terrain.cell_size if step is None else float(step)
        if not math.isfinite(ds) or ds <= 0:
            raise ValueError(f"step must be a positive number of metres, got {step!r}.")
        uv = _as_points(pixels, 2, "pixels")
        n = len(uv)
        out = np.full((n, 3), np.nan)
        valid = np.zeros(n, dtype=bool)
        rows = np.flatnonzero(np.isfinite(uv).all(axis=1))  # NaN / inf pixels: invalid
        origin, d = self.rays(uv[rows], pose)
        if len(rows) == 0 or origin[2] < float(terrain.height_at(origin[:2])):
            return out, valid
        ts = np.arange(0.0, max_range + ds, ds)
        # Chunk the rays so the (rays x steps) grid stays around 4 M samples.
        chunk = max(1, 4_000_000 // len(ts))
        for lo in range(0, len(rows), chunk):
            sl = rows[lo : lo + chunk]
            out[sl], valid[sl] = _march(origin, d[lo : lo + chunk], ts, terrain, refine_iters)
        valid &= terrain.contains(np.nan_to_num(out[:, :2], nan=-1.0))
        out[~valid] = np.nan
        return out, valid


def _gap(
    origin: NDArray[np.float64], d: NDArray[np.float64], t: NDArray[np.float64], terrain: Terrain
) -> NDArray[np.float64]:
    """Height of the ray point above the surface at ray parameter t (broadcast over rays)."""
    p = origin + t[..., None] * d
    return p[..., 2] - terrain.height_at(p[..., :2])


def _march(
    origin: NDArray[np.float64],
    d: NDArray[np.float64],
    ts: NDArray[np.float64],
    terrain: Terrain,
    refine_iters: int,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    g = _gap(origin, d[:, None, :], np.broadcast_to(ts, (len(d), len(ts))), terrain)
    below = g <= 0.0
    hit: NDArray[np.bool_] = np.asarray(below.any(axis=1), dtype=bool)
    first = np.argmax(below, axis=1)  # first sample at or below the surface
    hi = ts[first]
    lo = ts[np.maximum(first - 1, 0)]
    for _ in range(refine_iters):
        mid = 0.5 * (lo + hi)
        under = _gap(origin, d, mid, terrain) <= 0.0
        hi = np.where(under, mid, hi)
        lo = np.where(under, lo, mid)
    pts = origin + hi[:, None] * d
    pts[~hit] = np.nan
    return pts, hit


def _as_points(a: ArrayLike, dim: int, name: str) -> NDArray[np.float64]:
    p = np.asarray(a, dtype=np.float64)
    if p.ndim == 1 and p.shape[0] == dim:
        p = p[None]
    if p.ndim != 2 or p.shape[1] != dim:
        raise ValueError(f"{name} must have shape (N, {dim}), got {p.shape}.")
    return p


def project(
    rig: CameraRig, world_points: ArrayLike, pose: RobotPose
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Function form of :meth:`CameraRig.project`."""
    return rig.project(world_points, pose)


def unproject_to_ground(
    rig: CameraRig, pixels: ArrayLike, terrain: Terrain, pose: RobotPose
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Function form of :meth:`CameraRig.unproject_to_ground`."""
    return rig.unproject_to_ground(pixels, terrain, pose)
