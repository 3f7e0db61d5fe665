"""Batched rigid-body frame helpers (numpy, quaternions in MuJoCo's (w, x, y, z) order).

The one place for the geometry every layer needs (yaw of a quaternion, body-frame vectors,
angle wrapping): the bottom layer, public, so no layer above writes it again."""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray


def yaw_of(quat: NDArray[np.float64]) -> NDArray[np.float64]:
    """(..., 4) unit quaternions (w, x, y, z) -> (...) yaw about world z, radians in (-pi, pi]."""
    w, x, y, z = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def rotate_inverse(quat: NDArray[np.float64], vec: NDArray[np.float64]) -> NDArray[np.float64]:
    """Express world-frame vectors in the body frame: R(quat)^T v.

    quat: (N, 4) (w, x, y, z); vec: (N, 3) world frame. Returns (N, 3) body frame.
    """
    w = quat[:, :1]
    u = -quat[:, 1:]  # the conjugate rotates world -> body
    t = 2.0 * _cross(u, vec)
    return vec + w * t + _cross(u, t)


def _cross(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """(N, 3) row-wise cross products: ``np.cross``'s arithmetic, in the same order, without its
    per-call overhead (the controllers call it every control step)."""
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=1)


def wrap_angle(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """Angles (radians) wrapped into [-pi, pi)."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def quat_from_matrix(rot: NDArray[np.float64]) -> NDArray[np.float64]:
    """(3, 3) rotation matrix -> (4,) unit quaternion (w, x, y, z) with w >= 0."""
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(rot, dtype=np.float64).ravel())
    return q if q[0] >= 0 else -q


def clip(a: NDArray[np.float64], lo: object, hi: object) -> NDArray[np.float64]:
    """``np.clip(a, lo, hi)``, the same values (NaN stays NaN), without its per-call overhead
    (a few microseconds, which the controllers pay dozens of times per control step)."""
    return np.minimum(np.maximum(a, lo), hi)  # type: ignore[call-overload]


def stack_last(arrays: list[NDArray[np.float64]]) -> NDArray[np.float64]:
    """``np.stack(arrays, axis=-1)`` of same-shaped float arrays, without its overhead."""
    out = np.empty((*np.shape(arrays[0]), len(arrays)))
    for i, a in enumerate(arrays):
        out[..., i] = a
    return out
