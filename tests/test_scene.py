"""Scenes (terrain + robot through MjSpec) and placement of a robot at rest on the terrain."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from _robot_sim import drive

from vamos_sim.robots import get_robot
from vamos_sim.sim import (
    SceneBuilder,
    build_scene,
    initial_qpos,
    make_scene,
    place_robot,
    standable,
    state_layout,
)
from vamos_sim.terrain import Terrain, heights_from_model

ROBOTS = ("spot", "hound")


def _flat(z: float = 0.0) -> Terrain:
    return Terrain(np.full((80, 80), z, dtype=np.float32), 0.1)


def _slope(grade: float) -> Terrain:
    """A plane rising ``grade`` metres per metre along +x (8 m x 8 m, 0.05 m cells)."""
    xs = (np.arange(160) + 0.5) * 0.05
    return Terrain(np.tile(grade * xs, (160, 1)).astype(np.float32), 0.05)


def _step(rise: float, at_x: float = 4.0) -> Terrain:
    xs = (np.arange(160) + 0.5) * 0.05
    return Terrain(np.tile(np.where(xs >= at_x, rise, 0.0), (160, 1)).astype(np.float32), 0.05)


def _contacts_bottom(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """(K, 3) lowest points of the robot's sphere colliders (feet / wheels)."""
    g = [
        i
        for i in range(model.ngeom)
        if model.geom_type[i] == mujoco.mjtGeom.mjGEOM_SPHERE and model.geom_contype[i] > 0
    ]
    return data.geom_xpos[g] - np.outer(model.geom_size[g, 0], [0, 0, 1])


@pytest.mark.parametrize("name", ROBOTS)
def test_build_scene_keeps_robot_and_terrain(name: str) -> None:
    rng = np.random.default_rng(1)
    t = Terrain(rng.uniform(0.0, 0.4, size=(30, 40)).astype(np.float32), 0.1)
    m = build_scene(t, name)
    np.testing.assert_allclose(heights_from_model(m), t.heights, atol=1e-5)
    alone = mujoco.MjModel.from_xml_path(str(get_robot(name).mjcf_path))
    assert m.opt.timestep == alone.opt.timestep
    assert m.opt.integrator == alone.opt.integrator and m.opt.cone == alone.opt.cone
    assert (m.nq, m.nv, m.nu) == (alone.nq, alone.nv, alone.nu)
    assert m.body(get_robot(name).base_body).id > 0
    assert build_scene(t, get_robot(name)).nq == m.nq


def test_scene_builder_matches_fresh_build() -> None:
    rng = np.random.default_rng(2)
    builder = SceneBuilder("hound")
    for shape in [(30, 40), (30, 40), (25, 25)]:
        t = Terrain(rng.uniform(-1.0, 1.0, size=shape).astype(np.float32), 0.1)
        reused, fresh = builder.build(t), build_scene(t, "hound")
        np.testing.assert_array_equal(reused.hfield_data, fresh.hfield_data)
        np.testing.assert_array_equal(reused.hfield_size, fresh.hfield_size)
        np.testing.assert_array_equal(reused.geom_pos, fresh.geom_pos)
        np.testing.assert_allclose(heights_from_model(reused), t.heights, atol=1e-5)


@pytest.mark.parametrize("name", ROBOTS)
def test_initial_qpos_on_flat_ground_hand_worked(name: str) -> None:
    spec = get_robot(name)
    t = _flat(0.3)
    m = build_scene(t, name)
    q = initial_qpos(m, t, name, 4.0, 3.0, np.pi / 2)
    assert q.shape == (m.nq,)
    assert q[2] == pytest.approx(0.3 + spec.rest_height, abs=0.005)
    d = mujoco.MjData(m)
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    # Every foot / wheel 2 mm (the placement clearance) above the ground.
    np.testing.assert_allclose(_contacts_bottom(m, d)[:, 2], 0.302, atol=1e-3)
    np.testing.assert_allclose(q[:2], [4.0, 3.0])
    np.testing.assert_allclose(q[3:7], [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)], atol=1e-9)
    np.testing.assert_allclose(q[7:], spec.default_joint_pos, atol=0.01)
    batch = initial_qpos(m, t, name, [1.0, 2.0, 3.0], 4.0, 0.0)
    assert batch.shape == (3, m.nq)
    np.testing.assert_allclose(batch[:, 0], [1.0, 2.0, 3.0])


@pytest.mark.parametrize("name", ROBOTS)
@pytest.mark.parametrize("terrain", ["slope", "step"])
def test_placement_rests_without_penetration_or_drop(name: str, terrain: str) -> None:
    """On a 0.2 grade and across a 0.1 m step, the robot starts touching, not inside, the
    ground, and after 1 s of holding still it has moved by no more than a few centimetres.

    Holding still is checked facing along the slope / across the step (yaw 0, 0.6, pi): the
    Spot-proxy's fixed-pose PD cannot balance side-on across a step (the learned policy must)."""
    t = _slope(0.2) if terrain == "slope" else _step(0.1)
    m = build_scene(t, name)
    yaws = np.array([0.0, 0.6, np.pi, -np.pi / 2])
    q0 = initial_qpos(m, t, name, [4.0, 4.0, 4.0, 4.0], [2.0, 3.3, 4.6, 6.0], yaws)
    d = mujoco.MjData(m)
    for q in q0:
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        bottoms = _contacts_bottom(m, d)
        gap = bottoms[:, 2] - t.height_at(bottoms[:, :2])
        assert gap.min() > -0.005  # no foot/wheel starts inside the terrain
        assert gap.min() < 0.01  # and the lowest one touches it
        limit = 0.03 if terrain == "slope" else 0.1 + 0.01
        assert gap.max() < limit
    ctrl = get_robot(name).make_controller(m)
    q0 = q0[:3]
    heading = np.stack([np.cos(yaws[:3]), np.sin(yaws[:3])], axis=1)
    ctrl.reset(q0, heading * 1e-6)  # hold still (Hound: near-zero speed; Spot: stands)
    _, qs, _ = drive(m, ctrl, q0, 1.0)
    # Spot is placed level at its rest height (0.52 m above the ground under its middle) and
    # stands at the trot's 0.48 m above the mean ground under its feet: the body sinks by up
    # to 0.07 m on the grade, the feet stay put.
    slid = np.linalg.norm(qs[-1, :, :2] - q0[:, :2], axis=1)
    sank = np.abs(qs[-1, :, 2] - q0[:, 2])
    assert slid.max() < 0.06
    assert sank.max() < 0.08


def test_place_robot_into_data_and_array() -> None:
    t = _slope(0.2)
    m = build_scene(t, "spot")
    d = mujoco.MjData(m)
    d.qvel[:] = 1.0
    place_robot(m, d, t, 3.0, 3.0, 0.5, robot="spot")
    np.testing.assert_array_equal(d.qvel, 0.0)
    q = np.zeros(m.nq)
    place_robot(m, q, t, 3.0, 3.0, 0.5, robot="spot")
    np.testing.assert_allclose(d.qpos, q)
    # Spot is placed level (RobotSpec.placement_tilt = 0), its legs fitted to the slope.
    mat = d.xmat[m.body("base").id].reshape(3, 3)
    assert np.degrees(np.arccos(min(1.0, mat[2, 2]))) == pytest.approx(0.0, abs=0.1)
    # Hound rests tilted with the slope: pitch = atan(0.2) about the body's y axis.
    mh = build_scene(t, "hound")
    dh = mujoco.MjData(mh)
    place_robot(mh, dh, t, 3.0, 3.0, 0.5, robot=get_robot("hound"))
    up = dh.xmat[mh.body("base").id].reshape(3, 3)[:, 2]
    assert np.degrees(np.arccos(up[2])) == pytest.approx(np.degrees(np.arctan(0.2)), abs=0.5)


def test_placement_bad_input() -> None:
    t = _flat()
    m = build_scene(t, "hound")
    with pytest.raises(ValueError, match=r"outside the terrain \[0, 8\] x \[0, 8\]"):
        initial_qpos(m, t, "hound", 9.0, 1.0, 0.0)
    with pytest.raises(ValueError, match="finite"):
        initial_qpos(m, t, "hound", 1.0, 1.0, np.nan)
    with pytest.raises(ValueError, match="unknown robot"):
        build_scene(t, "tank")


@pytest.mark.parametrize("name", ROBOTS)
def test_make_scene_holds_the_robot_and_what_is_read_off_its_model(name: str) -> None:
    t = _slope(0.1)
    scene = make_scene(t, name)
    m = scene.model
    assert scene.spec.name == name and scene.terrain is t
    assert scene.layout == state_layout(m)
    joint = m.body(get_robot(name).base_body).jntadr[0]
    assert m.jnt_type[joint] == mujoco.mjtJoint.mjJNT_FREE
    assert (scene.base_qpos, scene.base_qvel) == (m.jnt_qposadr[joint], m.jnt_dofadr[joint])
    np.testing.assert_array_equal(heights_from_model(m), heights_from_model(build_scene(t, name)))
    q = scene.initial_qpos([2.0, 5.0], [3.0, 4.0], [0.0, 1.0])
    np.testing.assert_array_equal(q, initial_qpos(m, t, name, [2.0, 5.0], [3.0, 4.0], [0.0, 1.0]))
    np.testing.assert_array_equal(scene.standable(q), standable(m, t, q, robot=name))
    # A model built elsewhere is taken as it is, its pieces read off it.
    again = make_scene(t, get_robot(name), model=m)
    assert again.model is m and again.base_qpos == scene.base_qpos


def test_a_model_does_not_say_which_robot_it_holds() -> None:
    t = _flat()
    m = build_scene(t, "spot")
    q = initial_qpos(m, t, "spot", 3.0, 3.0, 0.0)
    with pytest.raises(ValueError, match="standable needs the robot the model holds"):
        standable(m, t, q[None])
    with pytest.raises(ValueError, match="place_robot needs the robot"):
        place_robot(m, q, t, 3.0, 3.0, 0.0)
    with pytest.raises(ValueError, match="initial_qpos needs the robot"):
        initial_qpos(m, t, None, 3.0, 3.0, 0.0)  # type: ignore[arg-type]
    foreign = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
    with pytest.raises(ValueError, match="no body named 'base'"):
        make_scene(t, "spot", model=foreign)


@pytest.mark.parametrize("name", ROBOTS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_placement_on_random_rough_terrain(name: str, seed: int) -> None:
    """Property over random bumpy terrains: batched placement equals one-at-a-time placement,
    and every start has its deepest foot / wheel just above the surface, none inside."""
    rng = np.random.default_rng(seed)
    coarse = rng.uniform(0.0, 0.3, size=(9, 9))
    fine = np.kron(coarse, np.ones((10, 10)))[:80, :80]  # 0.5 m plateaus: steps up to 0.3 m
    t = Terrain(fine.astype(np.float32), 0.05)
    m = build_scene(t, name)
    n = 6
    xs, ys, yaws = rng.uniform(1, 3, n), rng.uniform(1, 3, n), rng.uniform(-np.pi, np.pi, n)
    batch = initial_qpos(m, t, name, xs, ys, yaws)
    for i in range(n):
        np.testing.assert_allclose(batch[i], initial_qpos(m, t, name, xs[i], ys[i], yaws[i]))
    d = mujoco.MjData(m)
    for q in batch:
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        bottoms = _contacts_bottom(m, d)
        gap = bottoms[:, 2] - t.height_at(bottoms[:, :2])
        assert gap.min() == pytest.approx(0.002, abs=1e-6)
