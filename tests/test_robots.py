"""Robot models and their controllers: proportions, standing, straight driving, pure pursuit."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from _robot_sim import drive

from vamos_sim.robots import (
    SPOT_JOINTS,
    SPOT_REST_POSE,
    DefaultPosePD,
    PurePursuitController,
    SpotController,
    get_robot,
    robots,
    spot_leg_ik,
)
from vamos_sim.robots.frames import rotate_inverse, yaw_of
from vamos_sim.sim import build_scene, initial_qpos
from vamos_sim.terrain import Terrain


def _flat(size_m: float = 12.0, cell: float = 0.1) -> Terrain:
    n = round(size_m / cell)
    return Terrain(np.zeros((n, n), dtype=np.float32), cell)


def _alone(name: str) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(get_robot(name).mjcf_path))


def _collision_extent(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """(3,) world-axis extent of the robot's collision geoms, metres."""
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for g in range(model.ngeom):
        if model.geom_bodyid[g] == 0 or model.geom_contype[g] == 0:
            continue
        half = np.abs(data.geom_xmat[g].reshape(3, 3)) @ model.geom_aabb[g, 3:]
        centre = data.geom_xpos[g] + data.geom_xmat[g].reshape(3, 3) @ model.geom_aabb[g, :3]
        lo, hi = np.minimum(lo, centre - half), np.maximum(hi, centre + half)
    return hi - lo


# --- registry --------------------------------------------------------------------------------
def test_registry_names_and_unknown_robot() -> None:
    assert robots()[:2] == ("spot", "hound")  # then any installed plugin's
    for name in robots():
        spec = get_robot(name)
        assert spec.name == name
        assert spec.mjcf_path.is_file()
    with pytest.raises(ValueError, match=r"unknown robot 'anymal'.*spot, hound"):
        get_robot("anymal")


@pytest.mark.parametrize("name", ["spot", "hound"])
def test_model_options_and_contract(name: str) -> None:
    spec = get_robot(name)
    m = _alone(name)
    assert m.opt.timestep == pytest.approx(0.005)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, spec.base_body)
    assert m.jnt_type[m.body_jntadr[bid]] == mujoco.mjtJoint.mjJNT_FREE
    assert len(spec.default_joint_pos) == m.nq - 7
    # Robot geoms touch the terrain (contype 1, conaffinity 1) but never each other.
    coll = m.geom_contype > 0
    assert np.all(m.geom_contype[coll] & m.geom_conaffinity[coll] == 0)
    assert np.all(m.geom_conaffinity[coll] & 1)
    # No cylinders: MJX has no cylinder-heightfield collision.
    assert not np.any(m.geom_type[coll] == mujoco.mjtGeom.mjGEOM_CYLINDER)


def test_spot_mass_and_proportions() -> None:
    m = _alone("spot")
    assert m.body_subtreemass[1] == pytest.approx(32.0, abs=1.0)
    assert m.nu == 12 and tuple(m.actuator(i).name for i in range(12)) == SPOT_JOINTS
    d = mujoco.MjData(m)
    d.qpos[7:] = SPOT_REST_POSE
    mujoco.mj_kinematics(m, d)
    length, width, _ = _collision_extent(m, d)
    assert length == pytest.approx(1.1, abs=0.05)
    assert 0.4 <= width <= 0.5
    # Segments: hip -> knee and knee -> foot centre about 0.35 m each.
    thigh = np.linalg.norm(m.body("fl_lleg").pos)
    shank = np.linalg.norm(m.geom("fl_foot").pos)
    assert thigh == pytest.approx(0.35, abs=0.03) and shank == pytest.approx(0.35, abs=0.03)
    # Spot's published joint torque limits: 45 N m at the hips, 115 N m at the knees.
    assert np.allclose(np.abs(m.actuator_forcerange[:, 1]), [45, 45, 115] * 4)


def test_hound_mass_and_proportions() -> None:
    m = _alone("hound")
    assert 3.0 <= m.body_subtreemass[1] <= 5.0
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    length, width, _ = _collision_extent(m, d)
    assert 0.45 <= length <= 0.6 and 0.35 <= width <= 0.45
    ctrl = PurePursuitController(build_scene(_flat(), "hound"))
    assert ctrl.wheelbase == pytest.approx(0.33)
    assert 2 * ctrl.wheel_radius == pytest.approx(0.12)


@pytest.mark.parametrize("name", ["spot", "hound"])
def test_contact_points_match_kinematics(name: str) -> None:
    """RobotSpec.contact_points are the foot/wheel bottoms at default_joint_pos, level base."""
    spec = get_robot(name)
    m = _alone(name)
    d = mujoco.MjData(m)
    d.qpos[:3] = 0.0
    d.qpos[3:7] = [1, 0, 0, 0]
    d.qpos[7:] = spec.default_joint_pos
    mujoco.mj_kinematics(m, d)
    feet = [g for g in range(m.ngeom) if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE]
    feet = [g for g in feet if m.geom_contype[g] > 0]
    bottoms = d.geom_xpos[feet] - np.array([0, 0, 1.0]) * m.geom_size[feet, :1]
    np.testing.assert_allclose(
        np.sort(bottoms, axis=0), np.sort(spec.contact_points, axis=0), atol=1e-3
    )


# --- Spot ------------------------------------------------------------------------------------
def test_spot_stands_ten_seconds_with_default_pose_pd() -> None:
    spec = get_robot("spot")
    t = _flat()
    m = build_scene(t, "spot")
    q0 = initial_qpos(m, t, "spot", [4.0, 6.0], [5.0, 6.5], [0.0, 2.0])
    ctrl = SpotController(m, DefaultPosePD())  # the registry's default is the walking trot
    ctrl.reset(q0, np.zeros((2, 2)))
    times, qs, _ = drive(m, ctrl, q0, 10.0)
    settled = times >= 1.0
    z = qs[settled, :, 2]
    assert np.all(np.abs(z - spec.rest_height) < 0.02)
    quat = qs[settled, :, 3:7].reshape(-1, 4)
    up = rotate_inverse(quat, np.tile([0.0, 0.0, 1.0], (len(quat), 1)))
    tilt = np.degrees(np.arccos(np.clip(up[:, 2], -1, 1)))
    assert tilt.max() < 2.0
    # No foot slip and no base drift after the first second.
    drift = np.linalg.norm(qs[-1, :, :2] - qs[settled][0, :, :2], axis=1)
    assert drift.max() < 0.01
    d = mujoco.MjData(m)
    feet = [m.geom(f"{leg}_foot").id for leg in ("fl", "fr", "hl", "hr")]
    pos = []
    for q in (qs[settled][0, 0], qs[-1, 0]):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        pos.append(d.geom_xpos[feet].copy())
    assert np.abs(pos[1] - pos[0]).max() < 0.005


def test_spot_controller_body_command_hand_worked() -> None:
    t = _flat()
    m = build_scene(t, "spot")
    ctrl = SpotController(m, DefaultPosePD(), heading_gain=2.0, max_yaw_rate=0.5)
    q = initial_qpos(m, t, "spot", [5.0, 5.0], [5.0, 5.0], [np.pi / 2, 0.0])
    ctrl.reset(q, np.array([[1.0, 0.0], [0.3, 0.4]]))
    cmd = ctrl.body_command(q)
    # Facing +y, a +x world command is to the robot's right: (0, -1).
    np.testing.assert_allclose(cmd[0], [0.0, -1.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(cmd[1], [0.3, 0.4, 0.0], atol=1e-9)
    # Heading hold: 0.1 rad left of the start heading -> 2.0 * -0.1 = -0.2 rad/s; 1 rad -> clip.
    q2 = initial_qpos(m, t, "spot", [5.0, 5.0], [5.0, 5.0], [np.pi / 2 + 0.1, 1.0])
    np.testing.assert_allclose(ctrl.body_command(q2)[:, 2], [-0.2, -0.5], atol=1e-9)
    state = ctrl.state(q, np.zeros((2, m.nv)), 0.0)
    np.testing.assert_allclose(state.projected_gravity, [[0, 0, -1]] * 2, atol=1e-9)
    np.testing.assert_allclose(state.joint_pos, [SPOT_REST_POSE] * 2, atol=0.01)
    np.testing.assert_allclose(ctrl(q, np.zeros((2, m.nv)), 0.0), [DefaultPosePD().pose] * 2)


def test_rotate_inverse_matches_mujoco() -> None:
    rng = np.random.default_rng(3)
    q = rng.normal(size=(20, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    v = rng.normal(size=(20, 3))
    want = np.empty_like(v)
    for i in range(20):
        mat = np.empty(9)
        mujoco.mju_quat2Mat(mat, q[i])
        want[i] = mat.reshape(3, 3).T @ v[i]
    np.testing.assert_allclose(rotate_inverse(q, v), want, atol=1e-12)


# --- Hound -----------------------------------------------------------------------------------
def test_hound_drives_straight_at_commanded_speed() -> None:
    t = _flat(16.0)
    m = build_scene(t, "hound")
    speeds = np.array([0.5, 1.0, 2.0])
    headings = np.array([0.0, 0.7, -2.5])
    starts = np.array([[3.0, 8.0], [4.0, 4.0], [12.0, 12.0]])
    q0 = initial_qpos(m, t, "hound", starts[:, 0], starts[:, 1], headings)
    ctrl = get_robot("hound").make_controller(m)
    direction = np.stack([np.cos(headings), np.sin(headings)], axis=1)
    ctrl.reset(q0, direction * speeds[:, None])
    times, qs, vs = drive(m, ctrl, q0, 5.0)
    steady = times >= 2.0
    v_along = np.einsum("tnk,nk->tn", vs[steady][:, :, :2], direction).mean(axis=0)
    np.testing.assert_allclose(v_along, speeds, rtol=0.10)
    # And straight: the base stays on the commanded line.
    rel = qs[:, :, :2] - starts
    lateral = rel[..., 0] * -direction[:, 1] + rel[..., 1] * direction[:, 0]
    assert np.abs(lateral).max() < 0.05


def test_pure_pursuit_follows_2m_circle() -> None:
    t = _flat()
    m = build_scene(t, "hound")
    centre, radius = np.array([6.0, 6.0]), 2.0
    q0 = initial_qpos(m, t, "hound", [8.0, 4.0], [6.0, 6.0], [np.pi / 2, np.pi / 2])
    ang = np.linspace(0.0, 3 * np.pi, 300)
    ccw = centre + radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    cw = centre + radius * np.stack([np.cos(np.pi + ang), -np.sin(np.pi + ang)], axis=1)
    ctrl = PurePursuitController(m)
    ctrl.reset_path(q0, np.stack([ccw, cw]), 1.0)
    _, qs, vs = drive(m, ctrl, q0, 12.0)
    xte = np.abs(np.linalg.norm(qs[:, :, :2] - centre, axis=2) - radius)
    assert xte.max() < 0.15
    assert np.all(np.linalg.norm(vs[-1, :, :2], axis=1) > 0.9)  # still driving
    # Went round: 12 m of arc at 1 m/s is ~1 lap; the polar angle swept covers it.
    swept = np.unwrap(np.arctan2(qs[:, :, 1] - 6.0, qs[:, :, 0] - 6.0), axis=0)
    assert np.abs(swept[-1] - swept[0]).min() > 5.0


def test_pure_pursuit_stops_at_path_end() -> None:
    t = _flat()
    m = build_scene(t, "hound")
    q0 = initial_qpos(m, t, "hound", [3.0], [3.0], [0.0])
    ctrl = PurePursuitController(m)
    goal = np.array([[6.0, 4.0]])
    ctrl.reset_path(q0, np.array([[[4.5, 3.0], [6.0, 4.0]]]), 1.0)
    _, qs, vs = drive(m, ctrl, q0, 8.0)
    rear = ctrl.rear_axle(qs[-1])
    assert np.linalg.norm(rear - goal) < 0.25
    assert np.linalg.norm(vs[-1, 0, :2]) < 0.02


def test_wheel_controls_hand_worked() -> None:
    m = build_scene(_flat(), "hound")
    ctrl = PurePursuitController(m)
    lw, y, r = ctrl.wheelbase, ctrl.half_track, ctrl.wheel_radius
    out = ctrl.wheel_controls(np.array([0.0, 0.5]), np.array([1.0, 2.0]))
    steer = [m.actuator(n).id for n in ("fl_steer", "fr_steer")]
    drive_ids = [m.actuator(n).id for n in ("fl_drive", "fr_drive", "rl_drive", "rr_drive")]
    np.testing.assert_allclose(out[0, steer], 0.0)
    np.testing.assert_allclose(out[0, drive_ids], 1.0 / r)
    # Turning radius R = 2 m to the left: inner (left) wheels are 2 - y from the turning centre.
    big_r = 2.0
    np.testing.assert_allclose(
        out[1, steer], [np.arctan(lw / (big_r - y)), np.arctan(lw / (big_r + y))]
    )
    yaw_rate = 2.0 / big_r
    np.testing.assert_allclose(
        out[1, drive_ids],
        np.array([np.hypot(lw, big_r - y), np.hypot(lw, big_r + y), big_r - y, big_r + y])
        * yaw_rate
        / r,
    )


def test_hound_zero_command_holds_still_and_bad_commands_are_refused() -> None:
    t = _flat()
    m = build_scene(t, "hound")
    ctrl = PurePursuitController(m)
    q0 = initial_qpos(m, t, "hound", [3.0], [3.0], [0.7])
    ctrl.reset(q0, np.zeros((1, 2)))  # the settle phase: wheels braked, steering straight
    u = ctrl(q0, np.zeros((1, m.nv)), 0.0)
    np.testing.assert_allclose(u, 0.0, atol=1e-12)
    _, qs, _ = drive(m, ctrl, q0, 1.0)
    assert np.linalg.norm(qs[-1, 0, :2] - q0[0, :2]) < 0.01
    with pytest.raises(ValueError, match="finite"):
        ctrl.reset(q0, np.full((1, 2), np.nan))
    with pytest.raises(ValueError, match=r"shape \(1, 2\)"):
        ctrl.reset(q0, np.zeros((2, 2)))
    with pytest.raises(ValueError, match="waypoints"):
        ctrl.reset_path(q0, np.zeros((1, 3)))


def test_yaw_of_hand_worked() -> None:
    half = np.array([[np.cos(0.3), 0, 0, np.sin(0.3)], [1.0, 0, 0, 0]])
    np.testing.assert_allclose(yaw_of(half), [0.6, 0.0])


def _profile(kind: str, value: float) -> Terrain:
    """12 m x 3 m, 0.05 m cells: flat to x = 5 m, then a step of ``value`` m or a ramp of grade
    ``value`` rising over 4 m."""
    xs = (np.arange(240) + 0.5) * 0.05
    if kind == "step":
        h = np.where(xs >= 5.0, value, 0.0)
    else:
        h = np.clip((xs - 5.0) * value, 0.0, 4.0 * value)
    return Terrain(np.tile(h, (60, 1)).astype(np.float32), 0.05)


@pytest.mark.parametrize(
    ("kind", "value", "passes"),
    [("step", 0.15, False), ("step", 0.6, False), ("ramp", 0.15, True), ("ramp", 0.3, True)],
)
def test_hound_stopped_by_step_climbs_ramp(kind: str, value: float, passes: bool) -> None:
    """Straight-line mode at the data-collection speed from 1.5 m before the feature: a 0.15 m
    step (or a wall) stops the car at the bumper; a ramp of grade 0.15 (or 0.3) is climbed."""
    spec = get_robot("hound")
    t = _profile(kind, value)
    m = build_scene(t, "hound")
    q0 = initial_qpos(m, t, "hound", [3.5], [1.5], [0.0])
    ctrl = spec.make_controller(m)
    ctrl.reset(q0, np.array([[spec.command_speed, 0.0]]))
    times, qs, vs = drive(m, ctrl, q0, 8.0)
    progress = vs[times >= 0.5, 0, 0] / spec.command_speed  # the wall-termination ratio
    if passes:
        assert progress.min() > 0.3
        assert qs[-1, 0, 0] > 10.0 and qs[-1, 0, 2] > 4 * value
    else:
        assert progress.min() < 0.3
        assert qs[-1, 0, 0] < 5.0  # stopped at the foot of the step


def test_spot_leg_ik_moves_feet_straight_down() -> None:
    """Oracle: MuJoCo forward kinematics of the IK joints puts each foot ``extension`` lower."""
    m = _alone("spot")
    d = mujoco.MjData(m)
    feet = [m.geom(f"{leg}_foot").id for leg in ("fl", "fr", "hl", "hr")]

    def foot_positions(joints: np.ndarray) -> np.ndarray:
        d.qpos[:7] = [0, 0, 0, 1, 0, 0, 0]
        d.qpos[7:] = joints
        mujoco.mj_kinematics(m, d)
        return d.geom_xpos[feet].copy()

    rest = foot_positions(np.asarray(SPOT_REST_POSE))
    ext = np.array([0.12, -0.1, 0.05, -0.15])
    moved = foot_positions(spot_leg_ik(ext))
    np.testing.assert_allclose(moved[:, 2], rest[:, 2] - ext, atol=2e-3)
    np.testing.assert_allclose(moved[:, 0], rest[:, 0], atol=1e-6)
    np.testing.assert_allclose(spot_leg_ik(np.zeros(4)), SPOT_REST_POSE, atol=1e-12)


def test_hound_rollout_is_reproducible() -> None:
    t = _flat()
    m = build_scene(t, "hound")
    q0 = initial_qpos(m, t, "hound", [3.0, 5.0], [3.0, 6.0], [0.3, -1.0])
    runs = []
    for _ in range(2):
        ctrl = PurePursuitController(m)
        ctrl.reset(q0, np.array([[1.0, 0.2], [0.0, -1.5]]))
        runs.append(drive(m, ctrl, q0, 1.0)[1])
    np.testing.assert_array_equal(runs[0], runs[1])
