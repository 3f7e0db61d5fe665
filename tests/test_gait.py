"""The Spot-proxy trot (``vamos_sim.robots.gait``): kinematics by hand, walking by the numbers."""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np
import pytest

from vamos_sim.data import label_rollouts
from vamos_sim.data.labels import LabelConfig
from vamos_sim.data.rollouts import label_states
from vamos_sim.robots import SPOT_REST_POSE, SPOT_STAND_POSE, get_robot
from vamos_sim.robots.frames import rotate_inverse
from vamos_sim.robots.gait import (
    TrotGait,
    TrotGaitConfig,
    _descent_limit,
    leg_phase,
    make_blind_trot_controller,
    make_trot_controller,
    roll_pitch,
    swing_profile,
    terrain_from_model,
    tilt_matrix,
)
from vamos_sim.robots.gait_terrain import HeightMap
from vamos_sim.robots.spot import LocomotionState, spot_foot_fk, spot_foot_ik
from vamos_sim.sim import build_scene, initial_qpos, make_scene
from vamos_sim.sim.engine import make_initial_state, simulate
from vamos_sim.terrain import Terrain, generate

CELL = 0.05  # the data set's cell size: foot-hfield contacts differ with it (0.1 m is easier)


def _flat(size: float) -> Terrain:
    n = round(size / CELL)
    return Terrain(np.zeros((n, n), np.float32), CELL)


def _wall(height: float, at_x: float = 2.5, size: float = 6.0) -> Terrain:
    n = round(size / CELL)
    xs = (np.arange(n) + 0.5) * CELL
    return Terrain(np.tile(np.where(xs >= at_x, height, 0.0).astype(np.float32), (n, 1)), CELL)


# --- kinematics and phase, by hand ------------------------------------------------------------


def test_foot_fk_matches_mujoco_and_ik_inverts_it() -> None:
    m = mujoco.MjModel.from_xml_path(str(get_robot("spot").mjcf_path))
    d = mujoco.MjData(m)
    feet = [m.geom(f"{leg}_foot").id for leg in ("fl", "fr", "hl", "hr")]
    rng = np.random.default_rng(0)
    q = np.asarray(SPOT_REST_POSE) + rng.uniform(-0.4, 0.4, (6, 12))
    for row in q:
        d.qpos[:7] = [0, 0, 0, 1, 0, 0, 0]
        d.qpos[7:] = row
        mujoco.mj_kinematics(m, d)
        np.testing.assert_allclose(spot_foot_fk(row), d.geom_xpos[feet], atol=1e-12)
    np.testing.assert_allclose(spot_foot_ik(spot_foot_fk(q)), q, atol=1e-9)


def test_foot_ik_hand_worked() -> None:
    # Straight leg, zero angles: the foot is 0.33 + 0.35 m below the hip-flexion axis, which sits
    # 0.1108 m outboard of the abduction axis at (+-0.29785, +-0.055, 0).
    np.testing.assert_allclose(
        spot_foot_fk(np.zeros(12))[0], [0.29785, 0.055 + 0.1108, -0.68], atol=1e-12
    )
    # Foot 0.5 m straight below the FL hip-flexion axis: no abduction; law of cosines for the
    # knee, cos(kn) = (0.5^2 - 0.33^2 - 0.35^2) / (2 0.33 0.35) = 0.0186 / 0.231; the hip
    # flexes forward by the thigh's angle to the hip-foot line: atan2(0.35 sin|kn|, 0.33 +
    # 0.35 cos kn).
    kn = -np.arccos(0.0186 / 0.231)
    hy = np.arctan2(0.35 * np.sin(-kn), 0.33 + 0.35 * np.cos(kn))
    feet = spot_foot_fk(np.asarray(SPOT_REST_POSE))
    feet[0] = [0.29785, 0.055 + 0.1108, -0.5]
    np.testing.assert_allclose(spot_foot_ik(feet)[:3], [0.0, hy, kn], atol=1e-12)
    assert (kn, hy) == pytest.approx((-1.49019, 0.77222), abs=1e-5)


def test_trot_phase_and_swing_profile_hand_worked() -> None:
    cfg = TrotGaitConfig(period_s=0.4, duty_factor=0.5)
    # Diagonal pairs (FL, HR) and (FR, HL) half a period apart.
    np.testing.assert_allclose(leg_phase(0.0, cfg), [0.0, 0.5, 0.5, 0.0], atol=1e-8)
    np.testing.assert_allclose(leg_phase(0.1, cfg), [0.25, 0.75, 0.75, 0.25], atol=1e-8)
    np.testing.assert_allclose(leg_phase(0.4, cfg), [0.0, 0.5, 0.5, 0.0], atol=1e-8)
    horiz, height = swing_profile(np.array([0.0, 0.25, 0.5, 1.0]))
    np.testing.assert_allclose(horiz, [0.0, 0.25 - 1 / (2 * np.pi), 0.5, 1.0], atol=1e-12)
    np.testing.assert_allclose(height, [0.0, 0.5, 1.0, 0.0], atol=1e-12)


def test_roll_pitch_from_gravity_and_tilt_matrix() -> None:
    rng = np.random.default_rng(1)
    roll, pitch = rng.uniform(-0.6, 0.6, 5), rng.uniform(-0.6, 0.6, 5)
    quat, qy, qx = np.zeros((5, 4)), np.zeros(4), np.zeros(4)
    for i in range(5):  # R = R_y(pitch) R_x(roll), as MuJoCo composes quaternions
        mujoco.mju_axisAngle2Quat(qy, [0, 1, 0], pitch[i])
        mujoco.mju_axisAngle2Quat(qx, [1, 0, 0], roll[i])
        mujoco.mju_mulQuat(quat[i], qy, qx)
    g = rotate_inverse(quat, np.tile([0.0, 0.0, -1.0], (5, 1)))
    np.testing.assert_allclose(roll_pitch(g), np.column_stack([roll, pitch]), atol=1e-12)
    # tilt_matrix is the base -> level rotation: it maps the body-frame gravity back to -z.
    lev = np.einsum("nij,nj->ni", tilt_matrix(roll, pitch), g)
    np.testing.assert_allclose(lev, np.tile([0.0, 0.0, -1.0], (5, 1)), atol=1e-12)
    # Hand-worked: pitch 90 deg nose down puts gravity along +x in the body frame.
    assert roll_pitch(np.array([[1.0, 0.0, 0.0]]))[0, 1] == pytest.approx(np.pi / 2)


def test_config_validation_names_the_field() -> None:
    with pytest.raises(ValueError, match=r"TrotGaitConfig.duty_factor=0.95 is out of range"):
        TrotGaitConfig(duty_factor=0.95)
    with pytest.raises(ValueError, match=r"TrotGaitConfig.period_s=nan"):
        TrotGaitConfig(period_s=float("nan"))


def _static_state(n: int, time_s: float) -> LocomotionState:
    """N level, motionless robots in the rest pose."""
    return LocomotionState(
        base_pos=np.zeros((n, 3)),
        base_quat=np.tile([1.0, 0, 0, 0], (n, 1)),
        lin_vel_body=np.zeros((n, 3)),
        ang_vel_body=np.zeros((n, 3)),
        projected_gravity=np.tile([0.0, 0, -1], (n, 1)),
        joint_pos=np.tile(SPOT_REST_POSE, (n, 1)),
        joint_vel=np.zeros((n, 12)),
        time_s=time_s,
    )


def test_swing_apex_zero_command_stands_and_batches_are_independent() -> None:
    cmd = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.5, 0.3]])
    cfg = TrotGaitConfig(
        control_dt=0.01,
        period_s=0.4,
        duty_factor=0.5,
        step_height_m=0.08,
        body_height_m=0.5,
        target_lead_s=0.01,
    )
    gait = TrotGait(cfg)
    gait.reset(3)
    assert not gait.started  # the first call takes the feet where the joints put them
    with pytest.raises(RuntimeError, match="restart_rows before the first call"):
        gait.restart_rows(_static_state(3, 0.0), np.array([0]))
    steps = 10  # 0.09 s: FR / HL are at mid-swing (phase 0.725, swing progress 0.5 + dt/0.2)
    outs = [gait(_static_state(3, k * 0.01), cmd) for k in range(steps)]
    assert gait.started
    np.testing.assert_array_equal(outs[-1][0], SPOT_STAND_POSE)
    z = spot_foot_fk(outs[-1][1])[:, 2]
    # Stance feet (FL, HR) stay at the height they started at (rest pose, level base).
    rest_z = spot_foot_fk(np.asarray(SPOT_REST_POSE))[:, 2]
    np.testing.assert_allclose(z[[0, 3]], rest_z[[0, 3]], atol=1e-9)

    # Swing apex: nominal foot height (0.035 - 0.5 m) + step height 0.08 m x the height profile
    # + what is left of the lift-off offset from nominal (1 - the cycloid's progress); the
    # 10 ms target lead (one control step) adds the change since the previous step (s = 0.45).
    def plan(s: float) -> np.ndarray:
        horiz, height = swing_profile(np.array(s))
        return -0.465 + 0.08 * height + (1 - horiz) * (rest_z[[1, 2]] + 0.465)

    np.testing.assert_allclose(z[[1, 2]], 2 * plan(0.5) - plan(0.45), atol=1e-9)
    assert z[[1, 2]] == pytest.approx(-0.3913, abs=1e-3)  # about 9.4 cm above the stance feet
    # Each row is what that environment gets alone.
    for i in (1, 2):
        alone = TrotGait(cfg)
        alone.reset(1)
        for k in range(steps):
            st = _static_state(1, k * 0.01)
            np.testing.assert_array_equal(alone(st, cmd[i : i + 1]), outs[k][i : i + 1])


# --- walking in MuJoCo ------------------------------------------------------------------------


def _walk(speed: float, yaw: np.ndarray, body_dir: np.ndarray, seconds: float):  # type: ignore[no-untyped-def]
    spec = get_robot("spot")
    ter = _flat(26.0)
    m = build_scene(ter, spec)
    n = len(yaw)
    q = initial_qpos(m, ter, spec, np.full(n, 13.0), np.full(n, 13.0), yaw)
    h = yaw + body_dir
    cmd = speed * np.column_stack([np.cos(h), np.sin(h)])
    tr = simulate(
        m,
        make_initial_state(m, q),
        spec.make_controller(m),
        cmd,
        horizon_s=seconds,
        base_body="base",
    )
    return tr, cmd


def _tilt_deg(quat: np.ndarray) -> np.ndarray:
    g = rotate_inverse(quat.reshape(-1, 4), np.tile([0.0, 0.0, -1.0], (quat[..., 0].size, 1)))
    rp = np.degrees(np.abs(roll_pitch(g))).max(axis=1)
    return rp.reshape(quat.shape[:-1])


@pytest.mark.parametrize("speed", [0.5, 1.0])
def test_walks_at_the_commanded_speed_for_ten_seconds_without_falling(speed: float) -> None:
    """Registry controller on flat ground (0.05 m cells), 10 s: forward at random headings and
    two sideways / diagonal commands; the mean speed along the command over 1..10 s is within
    10 % (forward) / 20 % (side) of it, the drift across it small, roll and pitch < 20 deg."""
    rng = np.random.default_rng(7)
    yaw = rng.uniform(-np.pi, np.pi, 6)
    body_dir = np.array([0.0, 0.0, 0.0, 0.0, np.pi / 2, -np.pi / 4])
    tr, cmd = _walk(speed, yaw, body_dir, 10.0)
    assert tr.valid.all()
    k1 = round(1.0 / tr.control_dt)
    d = tr.base_pos[:, -1, :2] - tr.base_pos[:, k1, :2]
    along = np.einsum("ni,ni->n", d, cmd) / speed / 9.0 / speed
    across = np.abs(d[:, 0] * cmd[:, 1] - d[:, 1] * cmd[:, 0]) / speed / 9.0
    assert np.all(np.abs(along[:4] - 1.0) < 0.1), along
    assert np.all(np.abs(along[4:] - 1.0) < 0.2), along
    assert np.all(across < 0.1 * speed), across
    assert _tilt_deg(tr.base_quat).max() < 20.0
    assert tr.base_pos[:, :, 2].min() > 0.4  # the base never sags toward the ground


def test_label_rollouts_walking_spot_times_out_on_flat_and_is_stopped_by_a_wall() -> None:
    """Through the public API: on flat ground every rollout succeeds (3 s timeout, ~2.5 m
    walked); with a 0.6 m wall across the way at x = 2.5 m every one is a wall termination after
    walking up to it, never a fall."""
    # y from 2 to 4 m: none comes within the off_map margin (0.6 m) of the 6 m map's edge.
    starts = np.column_stack([np.full(6, 1.0), np.linspace(2.0, 4.0, 6)])
    headings = np.linspace(-0.4, 0.4, 6)
    free = label_rollouts("spot", _flat(6.0), starts, headings, seed=0)
    assert free.success.all() and (free.cause == "timeout").all()
    assert np.all(free.distance_m > 2.2)
    wall = label_rollouts("spot", _wall(0.6), starts, headings, seed=0)
    assert wall.valid.all() and (wall.cause == "wall").all()
    assert np.all(wall.terminate_time_s > 0.9)  # it walked first
    x_end = wall.path[np.arange(6), wall.path_len - 1, 0]
    assert np.all((x_end > 1.6) & (x_end < 2.5 - 0.3))  # up against the wall, nose first
    again = label_rollouts("spot", _wall(0.6), starts, headings, seed=0)
    np.testing.assert_array_equal(again.path, wall.path)  # deterministic, bit for bit


def test_make_trot_controller_takes_a_config() -> None:
    m = build_scene(_flat(4.0), "spot")
    slow = make_trot_controller(m, TrotGaitConfig(control_dt=0.02))
    assert slow.control_dt == 0.02
    assert isinstance(slow.policy, TrotGait)
    assert replace(slow.policy.config, control_dt=0.01) == TrotGaitConfig()
    assert slow.policy.terrain is not None  # the scene's hfield: perceptive
    assert make_blind_trot_controller(m).policy.terrain is None
    # A model with no "terrain" hfield (the bare asset) gets the blind trot.
    bare = mujoco.MjModel.from_xml_path(str(get_robot("spot").mjcf_path))
    assert make_trot_controller(bare).policy.terrain is None


def test_terrain_from_model_reads_back_the_height_map() -> None:
    """The hfield of a built scene, as a Terrain: the same heights (float32 round trip), the
    same cell size, origin at the world origin; so height_at at a cell centre is that cell."""
    rng = np.random.default_rng(3)
    heights = rng.uniform(-0.2, 0.4, (30, 40)).astype(np.float32)
    ter = Terrain(heights, 0.05)
    got, origin = terrain_from_model(build_scene(ter, "spot"))
    assert got.shape == (30, 40) and got.cell_size == pytest.approx(0.05)
    assert origin == pytest.approx((0.0, 0.0), abs=1e-12)
    np.testing.assert_allclose(got.heights, heights, atol=1e-6)
    # Cell (row 7, col 11) has its centre at (11.5, 7.5) * 0.05 m.
    assert got.height_at([0.575, 0.375]) == pytest.approx(float(heights[7, 11]), abs=1e-6)


def _spot_labels(terrain: Terrain, starts: np.ndarray, headings: np.ndarray, factory):  # type: ignore[no-untyped-def]
    """label_rollouts("spot", ...) (seed 0, no jitter) with the controller ``factory``."""
    spec = replace(get_robot("spot"), make_controller=factory)
    scene = make_scene(terrain, spec)
    q = np.asarray(scene.initial_qpos(starts[:, 0], starts[:, 1], headings))
    cmd = spec.command_speed * np.column_stack([np.cos(headings), np.sin(headings)])
    return label_states(scene, q.reshape(len(starts), -1), cmd, config=LabelConfig())


def test_perceptive_trot_climbs_a_0_15_m_step_the_blind_one_does_not() -> None:
    """A 0.15 m step across the way at x = 2.5 m, 8 starts at x = 1 m within +-0.3 rad of +x,
    1 m/s, 3 s. scripts/gait_check.py measured (64 rollouts, +-0.5 rad) 0.00 blind and about 0.9
    perceptive; here the perceptive (registry) trot must climb at least 6 of 8 and stand on top
    (x > 2.8 m, ground 0.15 m), the blind one at most 2."""
    ter = _wall(0.15)
    starts = np.column_stack([np.full(8, 1.0), np.linspace(1.5, 4.5, 8)])
    headings = np.linspace(-0.3, 0.3, 8)
    lab = label_rollouts("spot", ter, starts, headings, seed=0)
    assert lab.success.sum() >= 6, lab.cause
    end = lab.path[np.arange(8), lab.path_len - 1]
    assert np.all(end[lab.success, 0] > 2.8)
    np.testing.assert_allclose(ter.height_at(end[lab.success]), 0.15, atol=1e-6)
    blind = _spot_labels(ter, starts, headings, make_blind_trot_controller)
    assert blind.success.sum() <= 2, blind.cause


def test_perceptive_trot_climbs_stairs_of_0_15_m_rise() -> None:
    """The ``stairs`` generator at rise 0.15 m (0.4 m treads from x = 2 m), 16 starts on the
    bottom flat at x = 1 m heading +x, 1 m/s, 3 s after the settle phase: at least 13 of 16
    (80%) time out having climbed at least 3 steps (ground >= 0.45 m under the end point); the
    blind trot climbs none."""
    ter = generate("stairs", seed=0, step_rise=(0.15, 0.15), direction="+x")
    starts = np.column_stack([np.full(16, 1.0), np.linspace(2.0, 8.0, 16)])
    headings = np.zeros(16)
    lab = label_rollouts("spot", ter, starts, headings, seed=0)
    assert lab.success.sum() >= 13, lab.cause
    end = lab.path[np.arange(16), lab.path_len - 1]
    assert np.all(ter.height_at(end[lab.success]) >= 0.45 - 1e-6)
    blind = _spot_labels(ter, starts, headings, make_blind_trot_controller)
    assert not blind.success.any(), blind.cause


def test_perceptive_trot_walks_down_stairs_of_0_15_m_rise() -> None:
    """The same staircase walked down: 32 starts on the top flat (x in 8.8-9.2 m, heading -x
    +-0.3 rad), 1 m/s, 3 s: at least half time out at least 3 steps down (ground <= top -
    0.45 m). The trot before touchdown points were fixed late in a swing walked down 0.28 of
    the acceptance scene's 100 rollouts (BENCHMARKS.md), 0.78 now; these 32 gave 18 when this
    was written. (This test used to start all its rollouts at x = 9 m facing exactly -x: on a
    staircase uniform along y they were one trajectory 16 times, which passed or failed whole.)"""
    ter = generate("stairs", seed=0, step_rise=(0.15, 0.15), direction="+x")
    rng = np.random.default_rng(0)
    starts = np.column_stack([rng.uniform(8.8, 9.2, 32), np.linspace(2.0, 8.0, 32)])
    lab = label_rollouts("spot", ter, starts, np.pi + rng.uniform(-0.3, 0.3, 32), seed=0)
    assert lab.success.sum() >= 16, lab.cause
    end = lab.path[np.arange(32), lab.path_len - 1]
    top = ter.height_at(starts[:1])[0]
    assert np.all(ter.height_at(end[lab.success]) <= top - 0.45 + 1e-6)


def test_descent_limit_caps_the_speed_only_down_the_slope() -> None:
    """The speed limit down ground that falls away along the command, by hand: ``ground_rp``
    holds (roll, pitch) = (atan(slope_y), -atan(slope_x)) of the ground under the feet."""
    cfg = TrotGaitConfig()
    v = np.array([[1.0, 0.0]] * 5)
    slope_x = np.array([0.0, -0.375, 0.375, -0.15, 0.0])  # flat, down, up, half-way, flat
    slope_y = np.array([0.0, 0.0, 0.0, 0.0, -0.375])  # last: a side slope, walked across
    rp = np.column_stack([np.arctan(slope_y), -np.arctan(slope_x)])
    speed = np.linalg.norm(_descent_limit(v, rp, cfg), axis=1)
    half = cfg.max_speed_mps + 0.5 * (cfg.descent_speed_mps - cfg.max_speed_mps)
    np.testing.assert_allclose(speed, [1.0, cfg.descent_speed_mps, 1.0, min(1.0, half), 1.0])
    # Walking down the side slope (the ground falls towards +y) is a descent too.
    down_side = _descent_limit(np.array([[0.0, 1.0]]), rp[4:], cfg)
    np.testing.assert_allclose(np.linalg.norm(down_side, axis=1), cfg.descent_speed_mps)


def test_walks_off_from_a_stand_facing_down_a_ramp_and_a_staircase() -> None:
    """Starts in the middle of a 0.3 ramp and of a 0.15 m staircase, facing straight down
    (24 starts each, x in 3.9-6.1 m): before the soft start (``cruise_accel``) and the descent
    limit (``descent_speed_mps``) 4 of 24 succeeded on each; 24 and 16 when this was written."""
    xs = np.column_stack([np.linspace(3.9, 6.1, 24), np.full(24, 5.0)])
    ramp = generate("ramp", seed=0, slope=(0.3, 0.3))
    lab = label_rollouts("spot", ramp, xs, np.full(24, np.pi), seed=0)
    assert lab.success.sum() >= 21, lab.cause
    stairs = generate("stairs", seed=0, step_rise=(0.15, 0.15))
    lab = label_rollouts("spot", stairs, xs, np.full(24, np.pi), seed=0)
    assert lab.success.sum() >= 12, lab.cause


def test_climbs_a_ramp_of_slope_0_2_mostly() -> None:
    """The roll / pitch integral levels the body on a slope. scripts/gait_check.py measured 32 of
    32 successes on a 0.2 ramp (18 of 32 without the integral); here 8 starts, of which at least
    6 must climb and none may fall. Ramp from x = 2.5 m, starts at x = 1 m."""
    n = round(6.0 / CELL)
    xs = (np.arange(n) + 0.5) * CELL
    ter = Terrain(np.tile((0.2 * np.clip(xs - 2.5, 0, None)).astype(np.float32), (n, 1)), CELL)
    starts = np.column_stack([np.full(8, 1.0), np.linspace(1.5, 4.5, 8)])
    lab = label_rollouts("spot", ter, starts, np.linspace(-0.3, 0.3, 8), seed=0)
    assert lab.success.sum() >= 6 and not (lab.cause == "fall").any()
    end = lab.path[np.arange(8), lab.path_len - 1]
    assert np.all(end[lab.success, 0] > 3.0)  # on the ramp, 0.1 m and more above the flat


def test_height_map_samples_and_moves_touchdowns_off_riser_edges() -> None:
    """Hand-worked on a 0.15 m step at x = 2.5 m (0.05 m cells: centres 2.475 at 0, 2.525 at
    0.15): with the edge window of +-1 cell, cells 2.45..2.55 are not flat; a touchdown point
    at x = 2.50 (robot at x = 2.0 facing +x, point 0.5 m ahead) moves by the smallest shift
    that reaches a flat cell, -0.06 m (to 2.44: the -0.04 m shift lands on cell 2.45..2.50), a
    point on flat ground stays (a tie goes to the shorter step). Facing -x (yaw pi) the same
    world point is 0.5 m ahead too."""
    ter = _wall(0.15)
    hm = HeightMap(terrain=ter, edge_margin_m=0.06, edge_drop_m=0.03)
    base = np.array([[2.0, 3.0, 0.5], [3.0, 3.0, 0.6]])
    yaw = np.array([0.0, np.pi])
    pts = np.array([[[0.5, 0.0], [-0.5, 0.1]], [[0.5, 0.0], [1.5, 0.0]]])  # (N=2, L=2, 2)
    np.testing.assert_allclose(hm.world(base, yaw, pts)[0], [[2.5, 3.0], [1.5, 3.1]], atol=1e-12)
    np.testing.assert_allclose(hm.world(base, yaw, pts)[1], [[2.5, 3.0], [1.5, 3.0]], atol=1e-12)
    moved = hm.avoid_edges(base, yaw, pts)
    np.testing.assert_allclose(moved[0], [[0.44, 0.0], [-0.5, 0.1]], atol=1e-12)
    # Facing -x the same -0.06 m shift along the heading (ties go short, toward the body) is
    # +0.06 m in the world: to 2.56, on the step.
    np.testing.assert_allclose(moved[1], [[0.44, 0.0], [1.5, 0.0]], atol=1e-12)
    # level() inverts world() at any pose.
    rng = np.random.default_rng(1)
    poses, yaws = rng.uniform(0, 6, (5, 3)), rng.uniform(-np.pi, np.pi, 5)
    lv = rng.uniform(-1, 1, (5, 4, 2))
    np.testing.assert_allclose(hm.level(poses, yaws, hm.world(poses, yaws, lv)), lv, atol=1e-12)
    # Heights: bilinear between the cell centres; the dilated map is the step a cell early.
    h = hm.height(base[:1], yaw[:1], np.array([[[0.49, 0.0], [0.0, 0.0]]]))
    np.testing.assert_allclose(h, [[0.15 * 0.3, 0.0]], atol=1e-6)
    hd = hm.height(base[:1], yaw[:1], np.array([[[0.45, 0.0], [0.40, 0.0]]]), dilated=True)
    np.testing.assert_allclose(hd, [[0.075, 0.0]], atol=1e-6)


def test_bilinear_sampler_equals_terrain_height_at() -> None:
    """``gait_terrain.Bilinear`` (the trot's and the height scan's sampler) gives
    ``Terrain.height_at``'s heights bit for bit, inside the grid and clamped outside it, in
    one pass or in blocks."""
    from vamos_sim.robots.gait_terrain import Bilinear

    rng = np.random.default_rng(3)
    ter = Terrain((rng.normal(size=(37, 53)) * 0.2).astype(np.float32), 0.05)
    pts = rng.uniform(-0.5, 3.2, size=(64, 9, 2))
    pts[0, 0] = [0.0, 0.0]
    pts[0, 1] = [53 * 0.05, 37 * 0.05]
    np.testing.assert_array_equal(Bilinear(ter).height_at(pts), ter.height_at(pts))
    many = rng.uniform(-0.5, 3.2, size=(5, 9000, 2))  # sampled in blocks
    np.testing.assert_array_equal(Bilinear(ter).height_at(many), ter.height_at(many))


def test_edge_avoidance_in_two_rounds_equals_trying_every_shift() -> None:
    """``HeightMap.avoid_edges`` tries the smallest shift for every point first and all 13 only
    for the points it does not suit: the same touchdowns, bit for bit, as trying all shifts
    for every point (the search written out here, as it was before), shank test included, on
    stairs where many points need a shift."""
    from vamos_sim.robots.gait_terrain import SHANK_REACH_M, SHANK_SAMPLES

    ter = generate("stairs", seed=4, step_rise=(0.15, 0.15))
    hm = HeightMap(terrain=ter, edge_margin_m=0.06, edge_drop_m=0.03, shank_slope=1.0)
    rng = np.random.default_rng(5)
    n = 200
    sx, sy = ter.size
    base = np.column_stack([rng.uniform(1, sx - 1, n), rng.uniform(1, sy - 1, n), np.ones(n)])
    yaw = rng.uniform(-np.pi, np.pi, n)
    target = rng.uniform(-0.5, 0.5, (n, 2, 2))

    shifts = np.linspace(-0.12, 0.12, 13)
    shifts = shifts[np.argsort(np.abs(shifts), kind="stable")]
    pts = np.repeat(target[:, :, None, :], len(shifts), axis=2)
    pts[..., 0] += shifts
    w = hm.world(base, yaw, pts)
    rows, cols = hm.flat.shape
    ci = np.clip(np.floor(w[..., 0] / ter.cell_size).astype(np.intp), 0, cols - 1)
    ri = np.clip(np.floor(w[..., 1] / ter.cell_size).astype(np.intp), 0, rows - 1)
    ok = hm.flat[ri, ci]
    back = np.arange(1, SHANK_SAMPLES + 1) * (SHANK_REACH_M / SHANK_SAMPLES)
    behind = np.repeat(pts[..., None, :], len(back), axis=-2)
    behind[..., 0] -= back
    rise = hm.dilated.height_at(hm.world(base, yaw, behind)) - ter.height_at(w)[..., None]
    ok &= np.all(rise <= back, axis=-1)
    want = target.copy()
    want[..., 0] += np.where(ok.any(axis=-1), shifts[np.argmax(ok, axis=-1)], 0.0)

    got = hm.avoid_edges(base, yaw, target)
    assert 20 < (~ok[..., 0]).sum() < 2 * n - 20  # both rounds are exercised
    np.testing.assert_array_equal(got, want)
