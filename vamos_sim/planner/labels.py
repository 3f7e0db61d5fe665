"""Hindsight path labels for fine-tuning the planner (appendix "Dataset Preparation and Mixtures").

From a trajectory the robot actually travelled, every anchor time t gives one training pair: the
image seen from the pose at t, and the path the robot then took over a horizon H, as the robot's
footprints *on the ground* projected into that image (paper: "we use poses of the robot on the
ground for all training data"), subsampled uniformly in time to k = 5 points:
``w^j = footprint(t + j H / k)``, j = 1..k (the current footprint, under the camera, is not one of
them). The prompt is :func:`~vamos_sim.planner.tokens.goal_prompt` of the last point and the
target is :func:`~vamos_sim.planner.tokens.encode_path` of the k points.

Filtering, as the paper describes it:

- curvature ``c = sum_j |w^{j+1} - w^j| / |w^k - w^1|`` over the k label points, measured on the
  ground in metres by default (``curvature_space="pixel"``: in normalised image units);
- within each horizon's pool, rank by c (highest first), drop the top ``drop_top_fraction``
  (3 %, ``floor(0.03 N)`` labels: "odometry noise"), then keep the top n of the rest;
- short and long horizons mixed 50/50: each pool keeps at most ``keep_top_n // 2`` and both are
  cut to the smaller pool's size, so the mix is exactly half and half.

Each label also keeps the dense ground truth: the footprints every ``1 / dense_hz`` seconds
over (t, t + H] and their pixels (the paper evaluates Frechet and DTW against the original
trajectory subsampled at 10 Hz), written to the record as ``dense_pixels`` / ``dense_ground``,
with ``dense_in_image`` (true where the pixel is inside the image: a dense point in front of the
camera may be far outside it, ``null`` pixels are behind the camera).

A label is rejected (and counted) when a point is behind the camera or outside the image
(location tokens cover only the image), when the path barely moves (``|w^k - w^1|`` below
``min_displacement_m``, where c is undefined), or when the trajectory ends before t + H.
"""

from __future__ import annotations

import json
import math
import os
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vamos_sim.errors import check_field
from vamos_sim.outputs import atomic_path
from vamos_sim.planner.camera import CameraRig, RobotPose, pose_on_terrain
from vamos_sim.planner.tokens import encode_path, goal_prompt, to_normalised
from vamos_sim.terrain import Terrain

Horizon = Literal["short", "long"]


@dataclass(frozen=True, kw_only=True)
class HindsightConfig:
    """How trajectories become labels. Horizons are not given by the paper; these suit ~1 m/s."""

    k: int = 5
    """Points per path label (paper: 5)."""
    short_horizon_s: float = 4.0
    """Short horizon H, seconds."""
    long_horizon_s: float = 8.0
    """Long horizon H, seconds."""
    stride_s: float = 0.5
    """Seconds between anchor times along a trajectory."""
    drop_top_fraction: float = 0.03
    """Fraction of each pool with the highest curvature dropped as odometry noise (paper: 3 %)."""
    keep_top_n: int | None = None
    """Total labels kept after the 50/50 mix, highest curvature first (paper: n per data set);
    None keeps every label the mix allows."""
    min_displacement_m: float = 0.3
    """Smallest |w^k - w^1|, metres, for a label (curvature is undefined for a still robot)."""
    curvature_space: Literal["world", "pixel"] = "world"
    """Measure curvature on the ground (metres) or in the image (normalised units)."""
    tilt: bool = True
    """Camera pose pitches and rolls with the terrain under the robot (else level)."""
    dense_hz: float = 10.0
    """Rate of the dense ground-truth path kept with each label for the full-trajectory metrics
    (paper: the original trajectory subsampled at 10 Hz), Hz."""

    def __post_init__(self) -> None:
        check_field(self.k >= 2, "k", "an integer >= 2 (points)", self.k)
        for name in ("short_horizon_s", "long_horizon_s", "stride_s", "dense_hz"):
            v = getattr(self, name)
            unit = "Hz" if name == "dense_hz" else "seconds"
            check_field(math.isfinite(v) and v > 0, name, f"a number > 0 ({unit})", v)
        check_field(
            0.0 <= self.drop_top_fraction < 1.0,
            "drop_top_fraction",
            "a share in [0, 1)",
            self.drop_top_fraction,
        )
        check_field(
            self.keep_top_n is None or self.keep_top_n >= 2,
            "keep_top_n",
            "an integer >= 2 (half short, half long) or None",
            self.keep_top_n,
        )

    def horizon_s(self, which: Horizon) -> float:
        """The horizon length of ``"short"`` or ``"long"``, seconds."""
        return self.short_horizon_s if which == "short" else self.long_horizon_s


@dataclass(frozen=True, kw_only=True, eq=False)
class PathLabel:
    """One hindsight label: the path the robot took from ``time_s``, seen from its pose then."""

    trajectory: int
    """Index of the source trajectory."""
    time_s: float
    """Anchor time, seconds (the image is taken from the pose at this time)."""
    horizon: Horizon
    """Which horizon pool this label belongs to."""
    horizon_s: float
    """Horizon H, seconds."""
    pose: RobotPose
    """Robot pose at the anchor, world frame."""
    ground: NDArray[np.float64]
    """(k, 3) footprints at t + j H / k, metres, world frame."""
    pixels: NDArray[np.float64]
    """(k, 2) their pixels (u, v) in the anchor image."""
    normalised: NDArray[np.float64]
    """(k, 2) the same in normalised image coordinates, in [0, 1]."""
    curvature: float
    """Path length / straight-line distance of the k points (see ``curvature_space``)."""
    dense_ground: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    """(M, 3) footprints at t + j / dense_hz, j = 1..round(H * dense_hz), metres, world frame:
    the dense ground truth for the full-trajectory metrics (its last row is ``ground[-1]``)."""
    dense_pixels: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))
    """(M, 2) their pixels in the anchor image; NaN behind the camera. Points in front of the
    camera may lie outside the image, far outside near the horizon or to the side (a path that
    leaves the view and comes back): ``dense_in_image`` says which are in it."""
    dense_in_image: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    """(M,) whether each dense point is in front of the camera and inside the image
    (``PinholeCamera.in_image``: ``0 <= u <= width``, ``0 <= v <= height``); the record's
    ``dense_in_image``."""

    @property
    def prompt(self) -> str:
        """The goal prompt: the last point of the path."""
        x, y = self.normalised[-1]
        return goal_prompt(float(x), float(y))

    @property
    def target(self) -> str:
        """The target token string, x then y per point."""
        return encode_path(self.normalised)

    def record(self, image: str | None) -> dict[str, Any]:
        """The JSONL record: image file (relative to the data set, or None), prompt, target and
        the geometry behind them."""
        p = self.pose
        return {
            "image": image,
            "prompt": self.prompt,
            "target": self.target,
            "trajectory": self.trajectory,
            "time_s": round(self.time_s, 6),
            "horizon": self.horizon,
            "horizon_s": self.horizon_s,
            "curvature": round(self.curvature, 6),
            "pose": [round(v, 6) for v in (p.x, p.y, p.z, p.yaw, p.pitch, p.roll)],
            "pixels": np.round(self.pixels, 3).tolist(),
            "ground": np.round(self.ground, 4).tolist(),
            "dense_pixels": [
                None if not np.isfinite(p).all() else np.round(p, 3).tolist()
                for p in self.dense_pixels
            ],
            "dense_in_image": [bool(b) for b in self.dense_in_image],
            "dense_ground": np.round(self.dense_ground, 4).tolist(),
        }


def curvature(points: ArrayLike) -> NDArray[np.float64]:
    """(..., k, D) -> (...): ``sum |w^{j+1} - w^j| / |w^k - w^1|`` (>= 1; inf for a closed or
    still path)."""
    p = np.asarray(points, dtype=np.float64)
    length = np.linalg.norm(np.diff(p, axis=-2), axis=-1).sum(axis=-1)
    chord = np.linalg.norm(p[..., -1, :] - p[..., 0, :], axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        c = np.where(chord > 0, length / np.where(chord > 0, chord, 1.0), np.inf)
    return np.asarray(c, dtype=np.float64)


def select_by_curvature(
    curvatures: ArrayLike, *, drop_top_fraction: float = 0.03, keep_top_n: int | None = None
) -> NDArray[np.int64]:
    """Indices kept from a pool: rank by curvature (highest first; ties keep input order), drop
    the first ``floor(drop_top_fraction * N)``, keep the next ``keep_top_n`` (None: all)."""
    c = np.asarray(curvatures, dtype=np.float64)
    order = np.argsort(-c, kind="stable")
    n_drop = math.floor(drop_top_fraction * len(c) + 1e-9)
    kept = order[n_drop:]
    if keep_top_n is not None:
        kept = kept[:keep_top_n]
    return kept.astype(np.int64)


def _check_trajectory(
    times: ArrayLike, poses: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    t = np.asarray(times, dtype=np.float64)
    p = np.asarray(poses, dtype=np.float64)
    if t.ndim != 1 or len(t) < 2:
        raise ValueError(f"times must be (T,) seconds with T >= 2, got shape {t.shape}.")
    if p.shape not in ((len(t), 3), (len(t), 4), (len(t), 6)):
        raise ValueError(
            f"poses must be (T={len(t)}, 3) x, y, yaw, (T, 4) x, y, yaw, z or (T, 6) x, y, yaw, "
            f"z, pitch, roll; got {p.shape}."
        )
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p))):
        raise ValueError("times and poses must be finite; cut the trajectory at the first NaN.")
    if np.any(np.diff(t) <= 0):
        i = int(np.flatnonzero(np.diff(t) <= 0)[0])
        raise ValueError(f"times must increase strictly; times[{i + 1}] = {t[i + 1]} <= {t[i]}.")
    return t, p


def hindsight_labels(
    times: ArrayLike,
    poses: ArrayLike,
    rig: CameraRig,
    terrain: Terrain,
    *,
    horizon: Horizon,
    config: HindsightConfig,
    trajectory: int = 0,
) -> tuple[list[PathLabel], Counter[str]]:
    """Every label of one trajectory for one horizon, before curvature filtering.

    times: (T,) seconds, strictly increasing. poses: (T, 3) ``x, y, yaw`` (metres, radians; the
    footprint is on the terrain surface), (T, 4) ``x, y, yaw, z``, or (T, 6) ``x, y, yaw, z,
    pitch, roll`` (the robot's own attitude, e.g. from simulation, :class:`RobotPose`
    conventions). Without pitch and roll the camera tilts with the terrain under the robot
    (``config.tilt``). Returns the labels and a count of rejections by reason
    (``behind_camera``, ``outside_image``, ``stationary``).
    """
    t, p = _check_trajectory(times, poses)
    h = config.horizon_s(horizon)
    k = config.k
    rejected: Counter[str] = Counter()
    labels: list[PathLabel] = []
    z = p[:, 3] if p.shape[1] >= 4 else terrain.height_at(p[:, :2])
    yaw = np.unwrap(p[:, 2])
    pitch_roll = np.unwrap(p[:, 4:6], axis=0) if p.shape[1] == 6 else None
    anchors = np.arange(t[0], t[-1] - h + 1e-9, config.stride_s)
    for ta in anchors:
        xa, ya, yawa = (float(np.interp(ta, t, v)) for v in (p[:, 0], p[:, 1], yaw))
        if pitch_roll is not None:
            pitch, roll = (float(np.interp(ta, t, v)) for v in pitch_roll.T)
        else:
            tilted = pose_on_terrain(terrain, xa, ya, yawa, tilt=config.tilt)
            pitch, roll = tilted.pitch, tilted.roll
        za = float(np.interp(ta, t, z))
        pose = RobotPose(x=xa, y=ya, z=za, yaw=yawa, pitch=pitch, roll=roll)
        tj = ta + h * np.arange(1, k + 1) / k
        ground = np.column_stack([np.interp(tj, t, v) for v in (p[:, 0], p[:, 1], z)])
        if np.linalg.norm(ground[-1, :2] - ground[0, :2]) < config.min_displacement_m:
            rejected["stationary"] += 1
            continue
        uv, front = rig.project(ground, pose)
        if not front.all():
            rejected["behind_camera"] += 1
            continue
        if not rig.camera.in_image(uv).all():
            rejected["outside_image"] += 1
            continue
        norm = np.clip(to_normalised(uv, rig.camera.width, rig.camera.height), 0.0, 1.0)
        c = curvature(ground[:, :2] if config.curvature_space == "world" else norm)
        td = ta + np.arange(1, max(1, round(h * config.dense_hz)) + 1) / config.dense_hz
        td[-1] = tj[-1]  # end exactly at the horizon, whatever the rounding
        dense = np.column_stack([np.interp(td, t, v) for v in (p[:, 0], p[:, 1], z)])
        dense_uv, dense_front = rig.project(dense, pose)
        labels.append(
            PathLabel(
                trajectory=trajectory,
                time_s=float(ta),
                horizon=horizon,
                horizon_s=h,
                pose=pose,
                ground=ground,
                pixels=uv,
                normalised=norm,
                curvature=float(c),
                dense_ground=dense,
                dense_pixels=dense_uv,
                dense_in_image=dense_front & rig.camera.in_image(dense_uv),
            )
        )
    return labels, rejected


def mix_horizons(
    short: Sequence[PathLabel], long: Sequence[PathLabel], config: HindsightConfig
) -> list[PathLabel]:
    """Curvature-filter each pool, then keep equally many of each (highest curvature first).

    Returns the kept labels sorted by (trajectory, time, horizon).
    """
    half = None if config.keep_top_n is None else config.keep_top_n // 2
    pools = []
    for pool in (short, long):
        idx = select_by_curvature(
            [lab.curvature for lab in pool],
            drop_top_fraction=config.drop_top_fraction,
            keep_top_n=half,
        )
        pools.append([pool[i] for i in idx])
    m = min(len(pools[0]), len(pools[1]))
    kept = pools[0][:m] + pools[1][:m]
    return sorted(kept, key=lambda lab: (lab.trajectory, lab.time_s, lab.horizon))


def write_jsonl(path: str | os.PathLike[str], records: Iterable[dict[str, Any]]) -> int:
    """Write records, one JSON object a line, atomically (temporary file, then ``os.replace``).

    Strict JSON: a NaN or infinity in a record is an error (ValueError), not a non-standard
    ``NaN`` token that other readers reject.

    Returns the number of records written.
    """
    dest = Path(path)
    dest.parent.mkdir(parents=True, exist_ok=True)
    n = 0
    with atomic_path(dest) as tmp, open(tmp, "w", encoding="utf-8") as f:
        for rec in records:
            f.write(json.dumps(rec, sort_keys=False, allow_nan=False) + "\n")
            n += 1
    return n
