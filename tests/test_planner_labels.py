"""Hindsight labels: curvature, the 3 % drop, top n, the 50/50 mix, geometry and JSONL output."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from vamos_sim.planner import HALF_BIN, parse_paths
from vamos_sim.planner.camera import CameraMount, CameraRig, PinholeCamera, RobotPose
from vamos_sim.planner.labels import (
    HindsightConfig,
    PathLabel,
    curvature,
    hindsight_labels,
    mix_horizons,
    select_by_curvature,
    write_jsonl,
)
from vamos_sim.terrain import Terrain

FLAT = Terrain(heights=np.zeros((200, 200), np.float32), cell_size=0.1)  # 20 m x 20 m
RIG = CameraRig(
    camera=PinholeCamera.from_fov(width=224, height=224, fovy_deg=70.0),
    mount=CameraMount(position=(0.3, 0.0, 0.5), pitch=math.radians(30.0)),
)


def test_curvature_hand_worked() -> None:
    assert curvature([[0, 0], [1, 0], [3, 0]]) == 1.0
    assert curvature([[0, 0], [1, 0], [1, 1]]) == pytest.approx(2 / math.sqrt(2))
    assert curvature([[0, 0], [1, 0], [0, 0]]) == math.inf
    batch = curvature(np.array([[[0, 0], [1, 0], [3, 0]], [[0, 0], [0, 1], [1, 1]]]))
    np.testing.assert_allclose(batch, [1.0, math.sqrt(2)])


def test_select_drops_the_top_three_percent_then_keeps_top_n() -> None:
    rng = np.random.default_rng(0)
    c = rng.permutation(np.arange(1.0, 101.0))  # curvatures 1..100, shuffled
    kept = select_by_curvature(c, drop_top_fraction=0.03, keep_top_n=10)
    assert c[kept].tolist() == [97.0 - i for i in range(10)]  # 100, 99, 98 dropped
    assert len(select_by_curvature(c)) == 97
    assert len(select_by_curvature(np.ones(33))) == 33  # floor(0.99) = 0 dropped
    assert len(select_by_curvature(np.ones(34))) == 33  # floor(1.02) = 1 dropped
    assert select_by_curvature([2.0, 3.0, 3.0, 1.0], drop_top_fraction=0.0).tolist() == [1, 2, 0, 3]


def _fake(curv: float, horizon: str, i: int) -> PathLabel:
    z = np.zeros((5, 2))
    return PathLabel(
        trajectory=i,
        time_s=0.0,
        horizon=horizon,  # type: ignore[arg-type]
        horizon_s=1.0,
        pose=RobotPose(x=0.0, y=0.0, z=0.0, yaw=0.0),
        ground=np.zeros((5, 3)),
        pixels=z,
        normalised=z + 0.5,
        curvature=curv,
    )


def test_mix_is_half_short_half_long() -> None:
    short = [_fake(1.0 + i, "short", i) for i in range(40)]  # 1..40
    long = [_fake(1.0 + i / 10, "long", 100 + i) for i in range(30)]
    mixed = mix_horizons(short, long, HindsightConfig())
    # short: 40 -> floor(1.2) = 1 dropped -> 39; long: 30 -> none dropped; both cut to 30.
    assert sum(m.horizon == "short" for m in mixed) == 30
    assert sum(m.horizon == "long" for m in mixed) == 30
    assert max(m.curvature for m in mixed if m.horizon == "short") == 39.0
    assert min(m.curvature for m in mixed if m.horizon == "short") == 10.0
    top = mix_horizons(short, long, HindsightConfig(keep_top_n=10))
    assert sorted(m.curvature for m in top if m.horizon == "short") == [35, 36, 37, 38, 39]
    assert sorted(m.trajectory for m in top if m.horizon == "long") == [125, 126, 127, 128, 129]
    assert mix_horizons(short, [], HindsightConfig()) == []


def _straight(speed: float = 1.0, duration: float = 12.0, yaw: float = 0.0) -> tuple:
    t = np.arange(0.0, duration + 1e-9, 0.1)
    poses = np.column_stack(
        [2.0 + speed * t * math.cos(yaw), 10.0 + speed * t * math.sin(yaw), np.full_like(t, yaw)]
    )
    return t, poses


def test_straight_line_labels_hand_worked() -> None:
    cfg = HindsightConfig(short_horizon_s=4.0, stride_s=0.5)
    t, poses = _straight()
    labels, rejected = hindsight_labels(t, poses, RIG, FLAT, horizon="short", config=cfg)
    # anchors 0, 0.5, ..., 8.0 s: 17, none rejected (the first point is 0.8 m ahead: in view).
    assert len(labels) == 17 and sum(rejected.values()) == 0
    lab = labels[2]
    assert lab.time_s == 1.0
    np.testing.assert_allclose(lab.ground[:, 0], 2.0 + 1.0 + 0.8 * np.arange(1, 6), atol=1e-9)
    np.testing.assert_allclose(lab.ground[:, 1:], [[10.0, 0.0]] * 5, atol=1e-9)
    assert lab.curvature == pytest.approx(1.0)
    np.testing.assert_allclose(lab.pixels[:, 0], 112.0, atol=1e-9)  # straight ahead: u = cx
    # v from the pinhole by hand: a ground point d metres ahead of the camera, h below it.
    d = lab.ground[:, 0] - (lab.pose.x + 0.3)
    v = 112.0 + RIG.camera.fy * np.tan(np.arctan2(0.5, d) - math.radians(30.0))
    np.testing.assert_allclose(lab.pixels[:, 1], v, atol=1e-9)
    # Dense ground truth at 10 Hz over (t, t + 4 s]: 40 footprints 0.1 m apart, ending at w^5.
    assert lab.dense_ground.shape == (40, 3)
    np.testing.assert_allclose(lab.dense_ground[:, 0], 3.0 + 0.1 * np.arange(1, 41), atol=1e-9)
    np.testing.assert_allclose(lab.dense_ground[7::8], lab.ground, atol=1e-9)
    np.testing.assert_allclose(lab.dense_pixels[7::8], lab.pixels, atol=1e-9)
    rec = lab.record(None)
    assert len(rec["dense_pixels"]) == 40 and rec["dense_pixels"][-1] == rec["pixels"][-1]
    parsed = parse_paths(lab.target)
    assert len(parsed.paths) == 1
    assert np.max(np.abs(parsed.paths[0] - lab.normalised)) <= HALF_BIN
    x, y = lab.normalised[-1]
    assert lab.prompt == (
        f"Navigate to x=<loc{math.floor(x * 1024):04d}>, y=<loc{math.floor(y * 1024):04d}>"
    )


def test_the_robots_own_attitude_places_the_camera() -> None:
    """(T, 6) poses: the camera takes the given pitch and roll, not the (flat) terrain's."""
    cfg = HindsightConfig(short_horizon_s=4.0, stride_s=2.0)
    t, poses = _straight()
    att = np.column_stack([poses, np.full(len(t), 0.2), 0.05 * t / t[-1], np.full(len(t), -0.03)])
    labels, _ = hindsight_labels(t, att, RIG, FLAT, horizon="short", config=cfg)
    level, _ = hindsight_labels(t, poses, RIG, FLAT, horizon="short", config=cfg)
    assert len(labels) == len(level) == 5
    for lab, ref in zip(labels, level, strict=True):
        assert lab.pose.z == 0.2 and lab.pose.roll == -0.03
        assert lab.pose.pitch == pytest.approx(0.05 * lab.time_s / 12.0, abs=1e-12)
        np.testing.assert_allclose(lab.ground[:, :2], ref.ground[:, :2])  # the same path...
        np.testing.assert_array_equal(lab.ground[:, 2], 0.2)  # ...at the given footprint z...
        uv, _ = RIG.project(lab.ground, lab.pose)
        np.testing.assert_allclose(lab.pixels, uv)  # ...seen from the tilted camera
    assert np.abs(labels[-1].pixels - level[-1].pixels).max() > 5.0


def test_arc_curvature_and_rejections() -> None:
    cfg = HindsightConfig(short_horizon_s=3.0, stride_s=1.0)
    r, w = 10.0, 0.1  # 10 m radius at 1 m/s
    t = np.arange(0.0, 10.0 + 1e-9, 0.05)
    poses = np.column_stack([5 + r * np.sin(w * t), 10 + r * (1 - np.cos(w * t)), w * t])
    labels, _ = hindsight_labels(t, poses, RIG, FLAT, horizon="short", config=cfg)
    step = w * 3.0 / 5  # angle between consecutive label points
    expected = 4 * math.sin(step / 2) / math.sin(2 * step)
    assert labels and all(lab.curvature == pytest.approx(expected) for lab in labels)
    # Backwards driving (the camera faces +x, the robot moves to -x): behind the camera.
    back = np.column_stack([10 - t, np.full_like(t, 10.0), np.zeros_like(t)])
    labels, rejected = hindsight_labels(t, back, RIG, FLAT, horizon="short", config=cfg)
    assert labels == [] and rejected["behind_camera"] == 8
    still = np.column_stack([np.full_like(t, 5.0), np.full_like(t, 5.0), np.zeros_like(t)])
    labels, rejected = hindsight_labels(t, still, RIG, FLAT, horizon="short", config=cfg)
    assert labels == [] and rejected["stationary"] == 8
    # A sharp turn leaves the field of view.
    turn = np.column_stack([5 + 2 * np.sin(t), 10 + 2 * (1 - np.cos(t)), t])
    labels, rejected = hindsight_labels(t, turn, RIG, FLAT, horizon="short", config=cfg)
    assert rejected["outside_image"] + rejected["behind_camera"] == 8


def test_bad_trajectories_name_the_value() -> None:
    cfg = HindsightConfig()
    t, poses = _straight()
    with pytest.raises(ValueError, match="poses must be"):
        hindsight_labels(t, poses[:, :2], RIG, FLAT, horizon="short", config=cfg)
    t2 = t.copy()
    t2[5] = t2[4]
    with pytest.raises(ValueError, match=r"times\[5\]"):
        hindsight_labels(t2, poses, RIG, FLAT, horizon="short", config=cfg)
    p2 = poses.copy()
    p2[3, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        hindsight_labels(t, p2, RIG, FLAT, horizon="short", config=cfg)
    with pytest.raises(ValueError, match="drop_top_fraction"):
        HindsightConfig(drop_top_fraction=1.5)


def test_write_jsonl_is_atomic(tmp_path) -> None:
    t, poses = _straight()
    labels, _ = hindsight_labels(t, poses, RIG, FLAT, horizon="long", config=HindsightConfig())
    dest = tmp_path / "sub" / "data.jsonl"
    assert write_jsonl(dest, (lab.record(None) for lab in labels)) == len(labels)
    lines = [json.loads(s) for s in dest.read_text().splitlines()]
    assert [rec["target"] for rec in lines] == [lab.target for lab in labels]
    assert lines[0]["image"] is None and lines[0]["horizon"] == "long"

    def broken():
        yield {"a": 1}
        raise RuntimeError("disk on fire")

    with pytest.raises(RuntimeError):
        write_jsonl(dest, broken())
    assert [json.loads(s) for s in dest.read_text().splitlines()] == lines  # old file intact
    assert sorted(p.name for p in dest.parent.iterdir()) == ["data.jsonl"]  # no temp left
    with pytest.raises(ValueError, match="JSON"):  # strict JSON: no NaN token in the file
        write_jsonl(dest, [{"x": math.nan}])
    assert [json.loads(s) for s in dest.read_text().splitlines()] == lines


def test_dense_points_off_the_image_are_flagged() -> None:
    """A path that swings far to the side between its label points: the label points are in
    view, dense points between them are in front of the camera but far outside the image."""
    cfg = HindsightConfig(short_horizon_s=4.0, stride_s=4.0)
    t = np.arange(0.0, 8.0 + 1e-9, 0.02)
    # Period 0.8 s = H / k: every label point is straight ahead; the dense ones swing 3 m.
    poses = np.column_stack([2.0 + t, 10.0 + 3.0 * np.sin(2 * np.pi * t / 0.8), 0 * t])
    labels, _ = hindsight_labels(t, poses, RIG, FLAT, horizon="short", config=cfg)
    lab = labels[0]
    assert lab.time_s == 0.0 and RIG.camera.in_image(lab.pixels).all()
    flag, uv = lab.dense_in_image, lab.dense_pixels
    assert flag.shape == (len(uv),) and flag.any() and not flag.all()
    assert RIG.camera.in_image(uv[flag]).all()
    off = ~flag & np.isfinite(uv).all(axis=1)  # in front of the camera, outside the image
    assert off.any() and np.abs(uv[off, 0] - 112.0).max() > 224.0
    rec = json.loads(json.dumps(lab.record(None)))
    assert rec["dense_in_image"] == flag.tolist()
    for p, inside in zip(rec["dense_pixels"], rec["dense_in_image"], strict=True):
        assert inside == (p is not None and 0 <= p[0] <= 224 and 0 <= p[1] <= 224)
