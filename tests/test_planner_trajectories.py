"""Trajectory sources: smooth random paths, Hound pure pursuit in MuJoCo, curvature of labels."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from vamos_sim.cli import main
from vamos_sim.planner.labels import HindsightConfig, hindsight_labels
from vamos_sim.planner.trajectories import (
    pursuit_trajectories,
    random_starts,
    smooth_random_paths,
)
from vamos_sim.planner.vlm_data import VlmDataConfig
from vamos_sim.robots.frames import yaw_of
from vamos_sim.terrain import Terrain

FLAT = Terrain(heights=np.zeros((200, 200), np.float32), cell_size=0.05)  # 10 m x 10 m


def _turn_angles(xy: np.ndarray) -> np.ndarray:
    d = np.diff(xy, axis=0)
    keep = np.linalg.norm(d, axis=1) > 1e-12
    h = np.unwrap(np.arctan2(d[keep, 1], d[keep, 0]))
    return np.abs(np.diff(h))


def test_smooth_paths_bound_curvature_and_stay_on_the_map() -> None:
    rng = np.random.default_rng(0)
    starts, headings = random_starts(FLAT, 50, rng)
    xy = smooth_random_paths(FLAT, starts, headings, rng, length_m=15.0, max_curvature=0.5)
    assert xy.shape == (50, 76, 2)
    np.testing.assert_allclose(xy[:, 0], starts)
    inner = (xy >= 0.3 - 1e-9) & (xy <= 10.0 - 0.3 + 1e-9)
    assert inner.all()
    steps = np.linalg.norm(np.diff(xy, axis=1), axis=2)
    assert np.all((np.abs(steps - 0.2) < 1e-9) | (steps == 0))  # 0 only in the padding
    for path in xy:
        # heading change per 0.2 m step <= kappa_max * 0.2 (trapezoid of a bounded curvature)
        assert _turn_angles(path).max() <= 0.5 * 0.2 + 1e-9
    assert np.mean([_turn_angles(p).sum() for p in xy]) > 0.5  # they do bend
    # No curvature: a straight line along the heading.
    line = smooth_random_paths(
        FLAT, np.array([[1.0, 5.0]]), np.array([0.0]), rng, length_m=4.0, max_curvature=0.0
    )
    np.testing.assert_allclose(line[0], np.column_stack([1 + 0.2 * np.arange(21), np.full(21, 5)]))


def test_yaw_of_a_quaternion() -> None:
    yaw = np.array([0.3, -2.0, 3.0])
    q = np.column_stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)])
    np.testing.assert_allclose(yaw_of(q), yaw, atol=1e-12)


def _distance_to_polyline(p: np.ndarray, poly: np.ndarray) -> np.ndarray:
    a, b = poly[:-1], poly[1:]
    ab = b - a
    t = np.clip(((p[:, None] - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0, 1)
    closest = a + t[..., None] * ab
    return np.linalg.norm(p[:, None] - closest, axis=2).min(axis=1)


def test_hound_follows_curved_paths_in_physics() -> None:
    trajs = pursuit_trajectories(FLAT, 0, 4, 6.0, np.random.default_rng(3), max_curvature=0.4)
    again = pursuit_trajectories(FLAT, 0, 4, 6.0, np.random.default_rng(3), max_curvature=0.4)
    assert len(trajs) == 4
    rng = np.random.default_rng(3)  # the same draws as inside: the waypoint paths it followed
    starts, headings = random_starts(FLAT, 4, rng)
    paths = smooth_random_paths(FLAT, starts, headings, rng, length_m=9.0, max_curvature=0.4)
    labels_curv = []
    for tr, tr2, path in zip(trajs, again, paths, strict=True):
        np.testing.assert_array_equal(tr.poses, tr2.poses)  # same seed, bit-identical physics
        assert tr.times[1] == pytest.approx(0.02) and len(tr.times) == 301
        assert tr.poses.shape == (301, 6)  # x, y, yaw, footprint z, pitch, roll
        np.testing.assert_array_equal(tr.poses[:, 3], 0.0)  # flat ground under the base
        # The body pitches back ~4 deg as it accelerates (physics), then rides level.
        assert np.abs(tr.poses[:50, 4]).max() > 0.02 and np.abs(tr.poses[75:, 4:]).max() < 0.02
        xy = tr.poses[:, :2]
        travelled = np.linalg.norm(np.diff(xy, axis=0), axis=1).sum()
        assert 5.0 < travelled < 6.2  # about 1 m/s for 6 s, from rest (measured 5.9)
        # Pure pursuit keeps the car on the path (measured: under 2 cm after the first second).
        assert _distance_to_polyline(xy[50:], path).max() < 0.1
        # Body yaw (from the quaternion) agrees with the direction of motion.
        d = xy[60:] - xy[50:-10]
        moving = np.linalg.norm(d, axis=1) > 0.1
        motion = np.arctan2(d[moving, 1], d[moving, 0])
        err = np.angle(np.exp(1j * (tr.poses[55:-5, 2][moving] - motion)))
        assert np.abs(err).max() < 0.15
        cfg = HindsightConfig(short_horizon_s=3.0, long_horizon_s=5.0, stride_s=0.5)
        rig = VlmDataConfig(out=Path("unused")).rig()
        labs, _ = hindsight_labels(tr.times, tr.poses, rig, FLAT, horizon="short", config=cfg)
        labels_curv += [lab.curvature for lab in labs]
    assert labels_curv and max(labels_curv) > 1.01  # curved labels, not straight lines


def test_pursuit_is_the_default_source_of_the_cli(tmp_path: Path) -> None:
    out = tmp_path / "p"
    argv = ["vlm-data", "--out", str(out), "--terrains", "1", "--trajectories-per-terrain", "3",
            "--terrain-kinds", "mounds", "--no-images", "--labels.short-horizon-s", "3",
            "--labels.long-horizon-s", "5", "--labels.stride-s", "1"]  # fmt: skip
    assert main(argv) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["source"] == "pursuit" and manifest["physics"] is True
    assert manifest["trajectory_note"].startswith("physics: Hound's pure-pursuit")
    assert manifest["records"] > 0 and manifest["short"] == manifest["long"]
    with pytest.raises(ValueError, match=r"source 'pursuit'.*--source rollouts"):
        VlmDataConfig(out=out, robot="spot")
    with pytest.raises(ValueError, match=r"pursuit_max_curvature .*-0\.1"):
        VlmDataConfig(out=out, pursuit_max_curvature=-0.1)
    with pytest.raises(ValueError, match=r"unicycle_speed_mps .*0"):
        VlmDataConfig(out=out, unicycle_speed_mps=0.0)
    uni = VlmDataConfig(out=out, source="unicycle")
    assert uni.settings()["source"] == "unicycle" and math.isfinite(uni.extra_horizon_s)
