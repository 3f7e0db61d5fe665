"""Camera: hand-worked projections; project/unproject round trips on sloped and stepped ground."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vamos_sim.planner.camera import (
    CameraMount,
    CameraRig,
    PinholeCamera,
    RobotPose,
    pose_on_terrain,
    unproject_to_ground,
)
from vamos_sim.terrain import Terrain

CELL = 0.1
N = 120  # 12 m x 12 m


def ramp(slope: float) -> Terrain:
    xs = (np.arange(N) + 0.5) * CELL
    return Terrain(heights=np.tile(slope * xs, (N, 1)).astype(np.float32), cell_size=CELL)


def stairs(rise: float, run: float = 0.4) -> Terrain:
    xs = (np.arange(N) + 0.5) * CELL
    return Terrain(
        heights=np.tile(rise * np.floor(xs / run), (N, 1)).astype(np.float32), cell_size=CELL
    )


RIG = CameraRig(
    camera=PinholeCamera.from_fov(width=224, height=224, fovy_deg=60.0),
    mount=CameraMount(position=(0.3, 0.0, 0.5), pitch=math.radians(25.0)),
)


def test_camera_validation_names_the_value() -> None:
    with pytest.raises(ValueError, match=r"fx .*-5"):
        PinholeCamera(fx=-5.0, fy=100.0, cx=50.0, cy=50.0, width=100, height=100)
    with pytest.raises(ValueError, match=r"fy .*0"):
        PinholeCamera(fx=100.0, fy=0.0, cx=50.0, cy=50.0, width=100, height=100)
    with pytest.raises(ValueError, match="width"):
        PinholeCamera(fx=100.0, fy=100.0, cx=50.0, cy=50.0, width=0, height=100)
    with pytest.raises(ValueError, match=r"RobotPose.yaw .*nan"):
        RobotPose(x=0.0, y=0.0, z=0.0, yaw=math.nan)
    with pytest.raises(ValueError, match=r"RobotPose.x .*inf"):
        RobotPose(x=math.inf, y=0.0, z=0.0, yaw=0.0)
    with pytest.raises(ValueError, match="pitch"):
        CameraMount(pitch=math.inf)


def test_hand_worked_projection() -> None:
    cam = PinholeCamera(fx=200.0, fy=200.0, cx=112.0, cy=112.0, width=224, height=224)
    rig = CameraRig(camera=cam, mount=CameraMount(position=(0.3, 0.0, 0.5), pitch=0.0))
    pose = RobotPose(x=1.0, y=2.0, z=0.0, yaw=0.0)
    pts = np.array(
        [
            [1.3 + 4.0, 2.0, 0.5],  # on the optical axis
            [1.3 + 4.0, 3.0, 0.5],  # 1 m to the left -> u = cx - fx / 4
            [1.3 + 4.0, 2.0, 0.0],  # on the ground -> v = cy + fy * 0.5 / 4
            [1.3 - 1.0, 2.0, 0.5],  # behind
        ]
    )
    uv, front = rig.project(pts, pose)
    assert front.tolist() == [True, True, True, False]
    np.testing.assert_allclose(uv[:3], [[112, 112], [62, 112], [112, 137]], atol=1e-9)
    assert np.isnan(uv[3]).all()
    # Yaw by +90 deg: the robot now looks along world +y.
    uv2, _ = rig.project([[1.0, 2.3 + 4.0, 0.0]], RobotPose(x=1.0, y=2.0, z=0.0, yaw=math.pi / 2))
    np.testing.assert_allclose(uv2, [[112, 137]], atol=1e-9)
    # MuJoCo's fovy: 60 deg over 224 px.
    assert RIG.camera.fy == pytest.approx(112 / math.tan(math.radians(30)))
    assert RIG.camera.fovy_deg == pytest.approx(60.0)


def test_pose_on_terrain_follows_the_slope() -> None:
    t = ramp(0.2)
    up = pose_on_terrain(t, 5.0, 6.0, 0.0)
    assert up.z == pytest.approx(1.0, abs=1e-6)
    assert up.pitch == pytest.approx(-math.atan(0.2), abs=1e-6) and up.roll == pytest.approx(0)
    side = pose_on_terrain(t, 5.0, 6.0, math.pi / 2)  # facing +y, uphill on the right
    assert side.roll == pytest.approx(-math.atan(0.2), abs=1e-6)
    assert side.pitch == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize(
    ("terrain", "yaw"),
    [
        (ramp(0.25), 0.0),  # looking uphill
        (ramp(0.12), math.pi),  # looking downhill
        (ramp(0.25), math.pi / 2),  # across the slope
        (stairs(0.15), 0.0),  # up a staircase
        (stairs(0.12), 0.3),
    ],
)
def test_surface_points_round_trip(terrain: Terrain, yaw: float) -> None:
    pose = pose_on_terrain(terrain, 6.0, 6.0, yaw)
    rng = np.random.default_rng(1)
    # Points on the surface: cast random in-image pixels, keep the hits, then go back and forth.
    uv0 = np.column_stack([rng.uniform(5, 219, 300), rng.uniform(125, 219, 300)])
    ground, ok = RIG.unproject_to_ground(uv0, terrain, pose)
    assert ok.mean() > 0.9
    ground = ground[ok]
    np.testing.assert_allclose(ground[:, 2], terrain.height_at(ground[:, :2]), atol=1e-9)
    uv, front = RIG.project(ground, pose)
    assert front.all()
    np.testing.assert_allclose(uv, uv0[ok], atol=1e-6)
    back, ok2 = unproject_to_ground(RIG, uv, terrain, pose)
    assert ok2.all()
    np.testing.assert_allclose(back, ground, atol=1e-6)


def test_surface_points_from_the_world_side() -> None:
    """World points on an upward ramp ahead (none occluded) -> pixels -> the same points."""
    t = ramp(0.25)
    pose = pose_on_terrain(t, 3.0, 6.0, 0.0)
    rng = np.random.default_rng(2)
    xy = np.column_stack([rng.uniform(5.0, 9.0, 100), rng.uniform(5.5, 6.5, 100)])
    pts = np.column_stack([xy, t.height_at(xy)])
    uv, front = RIG.project(pts, pose)
    assert front.all() and RIG.camera.in_image(uv).all()
    back, ok = RIG.unproject_to_ground(uv, t, pose)
    assert ok.all()
    np.testing.assert_allclose(back, pts, atol=1e-6)
    # The flat plane at the feet (the release) is wrong on the same pixels: the ground ahead is
    # at least 0.5 m above the feet, so the plane hit lies well beyond it, or never comes.
    flat, flat_ok = RIG.unproject_to_plane(uv, pose)
    cam_xy = RIG.world_from_optical(pose)[1][:2]
    true_range = np.linalg.norm(xy - cam_xy, axis=1)
    flat_range = np.linalg.norm(flat[:, :2] - cam_xy, axis=1)
    assert np.all(~flat_ok | (flat_range > true_range + 1.0))
    # On flat ground the two agree.
    flat_t = ramp(0.0)
    pose0 = pose_on_terrain(flat_t, 3.0, 6.0, 0.0)
    a, _ = RIG.unproject_to_ground(uv, flat_t, pose0)
    b, _ = RIG.unproject_to_plane(uv, pose0)
    np.testing.assert_allclose(a, b, atol=1e-6)


def test_horizon_and_off_map_are_invalid() -> None:
    t = ramp(0.0)
    pose = pose_on_terrain(t, 6.0, 6.0, 0.0)
    # With 25 deg down-tilt and 30 deg half-fov, the horizon is at v = cy - fy * tan(25 deg).
    v_h = 112 - RIG.camera.fy * math.tan(math.radians(25.0))
    _, ok = RIG.unproject_to_ground([[112, v_h - 2], [112, 0], [112, v_h + 30]], t, pose)
    assert ok.tolist() == [False, False, True]
    # Near the east edge looking east: far rays land past x = 12 m (off the map).
    edge = pose_on_terrain(t, 11.0, 6.0, 0.0)
    pts, ok = RIG.unproject_to_ground([[112, 223], [112, v_h + 3]], t, edge)
    assert ok.tolist() == [True, False]
    assert np.isnan(pts[1]).all()
    # Non-finite pixels (say, a point behind the camera projected) are invalid, not an error;
    # they do not disturb the other rays.
    pts, ok = RIG.unproject_to_ground([[math.nan, 150], [112, v_h + 30], [112, math.inf]], t, pose)
    assert ok.tolist() == [False, True, False] and np.isnan(pts[[0, 2]]).all()
    np.testing.assert_allclose(pts[1], RIG.unproject_to_ground([[112, v_h + 30]], t, pose)[0][0])
    assert RIG.unproject_to_plane([[math.nan, 150]], pose)[1].tolist() == [False]
    # A camera below the surface sees nothing.
    sunk = RobotPose(x=6.0, y=6.0, z=-2.0, yaw=0.0)
    assert not RIG.unproject_to_ground([[112, 200]], t, sunk)[1].any()


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    pitch_deg=st.floats(5.0, 45.0),
    yaw=st.floats(-math.pi, math.pi),
    height=st.floats(0.2, 1.5),
)
def test_round_trip_property_on_smooth_hills(
    seed: int, pitch_deg: float, yaw: float, height: float
) -> None:
    """Any valid ground hit lies on the surface, projects back to its pixel, and no point of the
    ray before it is (by more than 1 cm) under the ground."""
    rng = np.random.default_rng(seed)
    xs = (np.arange(N) + 0.5) * CELL
    gx, gy = np.meshgrid(xs, xs)
    h = sum(
        rng.uniform(0.1, 0.6) * np.sin(gx * rng.uniform(0.3, 1.5) + rng.uniform(0, 6))
        * np.cos(gy * rng.uniform(0.3, 1.5) + rng.uniform(0, 6))
        for _ in range(3)
    )  # fmt: skip
    terrain = Terrain(heights=h.astype(np.float32), cell_size=CELL)
    rig = CameraRig(
        camera=RIG.camera,
        mount=CameraMount(position=(0.3, 0.0, height), pitch=math.radians(pitch_deg)),
    )
    pose = pose_on_terrain(terrain, 6.0, 6.0, yaw)
    uv0 = np.column_stack([rng.uniform(0, 224, 64), rng.uniform(0, 224, 64)])
    pts, ok = rig.unproject_to_ground(uv0, terrain, pose)
    assert np.isnan(pts[~ok]).all()
    if not ok.any():
        return
    p = pts[ok]
    np.testing.assert_allclose(p[:, 2], terrain.height_at(p[:, :2]), atol=1e-6)
    assert terrain.contains(p[:, :2]).all()
    uv, front = rig.project(p, pose)
    assert front.all()
    np.testing.assert_allclose(uv, uv0[ok], atol=1e-6)
    origin, _ = rig.rays(uv0[ok], pose)
    s = np.linspace(0.0, 1.0, 400)[:, None, None]
    along = origin + s * (p - origin)  # (400, n, 3) from the camera to the hit
    gap = along[..., 2] - terrain.height_at(along[..., :2])
    assert gap.min() > -0.01


@pytest.mark.parametrize("kind", ["stairs", "mounds"])
def test_ground_hits_match_mujocos_own_ray_cast(kind: str) -> None:
    """The bilinear surface the rays are intersected with is the one MuJoCo simulates and
    renders: ``mj_ray`` on the compiled hfield hits the same points."""
    import mujoco

    from vamos_sim.terrain import generate, to_mjspec

    terrain = generate(kind, seed=3)
    model = to_mjspec(terrain).compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    rng = np.random.default_rng(0)
    gaps = []
    for _ in range(4):
        pose = pose_on_terrain(terrain, *rng.uniform(2, 8, 2), rng.uniform(-3, 3))
        uv = np.column_stack([rng.uniform(0, 224, 60), rng.uniform(100, 224, 60)])
        pts, ok = RIG.unproject_to_ground(uv, terrain, pose)
        origin, dirs = RIG.rays(uv, pose)
        geom = np.zeros(1, np.int32)
        for i in np.flatnonzero(ok):
            dist = mujoco.mj_ray(model, data, origin, dirs[i], None, 1, -1, geom)
            assert dist > 0
            gaps.append(np.linalg.norm(origin + dist * dirs[i] - pts[i]))
    gaps_m = np.array(gaps)
    assert len(gaps_m) > 150
    assert np.median(gaps_m) < 1e-3 and np.mean(gaps_m < 0.02) > 0.98, np.percentile(gaps_m, 99)
