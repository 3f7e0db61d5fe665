"""label_rollouts end to end: labels on small hand-built terrains are what the physics says."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from _testbot import UNSTABLE_XML, PuckController, flat, puck_qpos, puck_scene, ramp, step_up

from vamos_sim.data import (
    CAUSES,
    LabelConfig,
    RolloutLabels,
    label_rollouts,
    label_rollouts_batch,
    label_states,
)
from vamos_sim.robots import RobotSpec, get_robot
from vamos_sim.sim import make_scene

PUCK = RobotSpec(
    name="puck",
    mjcf_path=Path("tests/_testbot.py"),
    base_body="base",
    command_speed=1.0,
    rest_height=0.09,
    make_controller=PuckController,
    default_joint_pos=(),
    contact_points=(),
)


def _puck(terrain, starts, headings, horizon_s=3.0) -> RolloutLabels:  # type: ignore[no-untyped-def]
    model = puck_scene(terrain)
    s, h = np.asarray(starts, float), np.asarray(headings, float)
    cmd = np.column_stack([np.cos(h), np.sin(h)])
    return label_states(
        make_scene(terrain, PUCK, model=model),
        puck_qpos(model, terrain, s, h),
        cmd,
        config=LabelConfig(horizon_s=horizon_s),
    )


# --- the test robot on hand-built terrains --------------------------------------------------


def test_puck_labels_follow_the_physics() -> None:
    # x = 0.5 m, driving +x, across: a 0.15 m step at 1.5 m / a 0.15 ramp from 1 m / a 0.6 m drop
    wall = _puck(step_up(0.15, at_x=1.5), [[0.5, 2.0]], [0.0])
    assert wall.cause[0] == "wall" and not wall.success[0]
    # it travelled ~1 m at ~1 m/s, stopped against the step, then the 0.2 s window read < 0.3 m/s
    end = wall.path[0, wall.path_len[0] - 1]
    assert 1.26 < end[0] < 1.37
    assert 1.0 < wall.terminate_time_s[0] < 1.3
    assert wall.returns[0] == pytest.approx(-(0.99 ** (wall.terminate_time_s[0] / 0.02 - 1)))

    up = _puck(ramp(0.15, at_x=1.0), [[0.5, 2.0]], [0.0])
    assert up.cause[0] == "timeout" and up.success[0] and up.returns[0] == 0.0
    assert up.distance_m[0] > 2.4  # ~0.85 m/s average: the ramp slows it by g*sin/KV = 0.15 m/s

    drop = _puck(step_up(-0.6, at_x=1.5), [[0.5, 2.0]], [0.0])
    assert drop.cause[0] == "fall"
    # falls off the edge once the base (feet 0.16 m ahead) is past it, before hitting the ground
    assert 1.0 < drop.terminate_time_s[0] < 1.3

    # the same start driving away from the step (-x) runs off the terrain's edge at x = 0: a fall
    back = _puck(step_up(0.15, at_x=1.5), [[1.0, 2.0]], [np.pi])
    assert back.cause[0] == "fall"


def test_diverged_rollouts_are_labelled_invalid_end_to_end() -> None:
    ter = flat(4.0)
    model = puck_scene(ter, xml=UNSTABLE_XML)
    s, h = np.array([[1.0, 1.0], [2.0, 2.0]]), np.zeros(2)
    cmd = np.column_stack([np.cos(h), np.sin(h)])
    scene = make_scene(ter, PUCK, model=model)
    lab = label_states(scene, puck_qpos(model, ter, s, h), cmd, config=LabelConfig())
    assert (lab.cause == "invalid").all() and not lab.valid.any() and not lab.success.any()
    assert np.isnan(lab.returns).all() and np.isnan(lab.terminate_time_s).all()
    assert (lab.path_len == 1).all()  # only the start is a good state


def test_early_stopping_gives_the_labels_of_a_full_rollout() -> None:
    """Stopped envs are not simulated further; their labels match the full-horizon rollout's."""
    ter = step_up(0.15, at_x=1.5)
    model = puck_scene(ter)
    starts = np.array([[0.5, 2.0], [0.5, 1.0], [2.5, 0.5], [1.0, 3.0]])
    h = np.array([0.0, 0.3, np.pi / 2, np.pi])
    cmd = np.column_stack([np.cos(h), np.sin(h)])
    cfg = LabelConfig(horizon_s=2.5)
    lab = label_states(
        make_scene(ter, PUCK, model=model), puck_qpos(model, ter, starts, h), cmd, config=cfg
    )

    from vamos_sim.data import compute_labels
    from vamos_sim.sim import make_initial_state, simulate

    s0 = make_initial_state(model, puck_qpos(model, ter, starts, h))
    full = simulate(model, s0, PuckController(model), cmd, horizon_s=2.5, base_body="base")
    ref = compute_labels(full, cmd, cfg)
    np.testing.assert_array_equal(lab.cause, ref.cause)
    np.testing.assert_array_equal(lab.returns, ref.returns)
    np.testing.assert_array_equal(lab.duration_s, ref.duration_s)
    assert set(lab.cause) == {"wall", "timeout", "fall"}
    assert lab.env_steps < full.env_steps


# --- Hound -----------------------------------------------------------------------------------

HOUND_STARTS = [[1.0, 2.5], [1.0, 1.5]]


def _hound(terrain, **kw) -> RolloutLabels:  # type: ignore[no-untyped-def]
    return label_rollouts("hound", terrain, HOUND_STARTS, [0.0, 0.0], seed=0, horizon_s=3.0, **kw)


def test_hound_drives_on_flat_ground_until_the_horizon() -> None:
    lab = _hound(flat(5.0))
    assert (lab.cause == "timeout").all() and lab.success.all() and lab.valid.all()
    np.testing.assert_array_equal(lab.returns, 0.0)
    assert lab.duration_s == pytest.approx([3.0, 3.0])
    speed = get_robot("hound").command_speed
    # 3 s at the command speed less the spin-up: within 10% of speed * horizon
    np.testing.assert_allclose(lab.distance_m, speed * 3.0, rtol=0.1)
    # straight: lateral drift under 5 cm
    assert np.nanmax(np.abs(lab.path[:, :, 1] - np.array(HOUND_STARTS)[:, 1:2])) < 0.05


def test_hound_is_stopped_by_a_015_m_step() -> None:
    lab = _hound(step_up(0.15, at_x=2.0, size=5.0))
    assert (lab.cause == "wall").all() and not lab.success.any()
    ends = lab.path[np.arange(2), lab.path_len - 1]
    assert (ends[:, 0] < 2.0).all()  # never got onto the step
    assert (lab.terminate_time_s < 1.5).all()


def test_hound_climbs_a_ramp_of_slope_015() -> None:
    ter = ramp(0.15, at_x=1.5, size=5.0)
    lab = _hound(ter)
    assert (lab.cause == "timeout").all() and lab.success.all()
    ends = lab.path[np.arange(2), lab.path_len - 1]
    assert (ends[:, 0] > 3.5).all()  # 2 m up the ramp: 0.3 m higher
    assert (ter.height_at(ends) > 0.3).all()


def test_a_06_m_wall_stops_hound() -> None:
    lab = _hound(step_up(0.6, at_x=2.0, size=5.0))
    assert (lab.cause == "wall").all()
    ends = lab.path[np.arange(2), lab.path_len - 1]
    assert (ends[:, 0] < 2.0).all()


def test_hound_falls_off_a_05_m_drop_but_not_off_a_01_m_one() -> None:
    drop = _hound(step_up(-0.5, at_x=2.0, size=5.0))
    assert (drop.cause == "fall").all()
    ends = drop.path[np.arange(2), drop.path_len - 1]
    assert (np.abs(ends[:, 0] - 2.0) < 0.3).all()  # terminated at the edge, not later
    small = _hound(step_up(-0.1, at_x=2.0, size=5.0))
    assert (small.cause == "timeout").all()


def test_hound_threads_and_seeds_are_reproducible() -> None:
    ter = step_up(0.15, at_x=2.0, size=5.0)
    a = _hound(ter, num_threads=1)
    b = _hound(ter, num_threads=2)
    for f in ("success", "valid", "cause", "returns", "duration_s", "path_len"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    np.testing.assert_array_equal(a.path, b.path)
    # the seed drives the initial yaw jitter only: same seed, bit-identical; other seed, other path
    j = {"yaw_jitter_rad": 0.2, "horizon_s": 1.0}
    s0 = label_rollouts("hound", ter, HOUND_STARTS, [0.0, 0.0], seed=5, **j)
    s0b = label_rollouts("hound", ter, HOUND_STARTS, [0.0, 0.0], seed=5, **j)
    s1 = label_rollouts("hound", ter, HOUND_STARTS, [0.0, 0.0], seed=6, **j)
    np.testing.assert_array_equal(s0.path, s0b.path)
    assert not np.array_equal(s0.path, s1.path, equal_nan=True)


def test_a_batch_over_several_terrains_gives_each_terrains_labels() -> None:
    """label_rollouts_batch (all terrains in one scene, side by side) against one label_rollouts
    per terrain: the same causes, paths in each terrain's own frame, and the map's edge is each
    terrain's own (a Hound started 1 m inside its terrain's +x edge and driving out is
    off_map, not carried onto the next terrain)."""
    terrains = [step_up(0.15, at_x=2.0, size=5.0), ramp(0.15, at_x=1.5, size=5.0), flat(5.0)]
    starts = [HOUND_STARTS, HOUND_STARTS, [[4.0, 2.5], [1.0, 2.5]]]
    headings = [[0.0, 0.0], [0.0, 0.0], [0.0, np.pi]]
    one = [
        label_rollouts("hound", t, s, h, seed=0, horizon_s=3.0)
        for t, s, h in zip(terrains, starts, headings, strict=True)
    ]
    batch = label_rollouts_batch("hound", terrains, starts, headings, seed=0, horizon_s=3.0)
    assert list(batch.cause) == ["wall", "wall", "timeout", "timeout", "off_map", "off_map"]
    np.testing.assert_array_equal(batch.cause, np.concatenate([r.cause for r in one]))
    np.testing.assert_array_equal(batch.path_len, np.concatenate([r.path_len for r in one]))
    np.testing.assert_allclose(
        batch.path, np.concatenate([r.path for r in one]), atol=1e-3, equal_nan=True
    )
    np.testing.assert_array_equal(batch.starts, np.concatenate(starts))
    # Terrains of different cell sizes are labelled one by one: exactly label_rollouts.
    mixed = label_rollouts_batch(
        "hound", [terrains[0], flat(5.0, cell=0.1)], starts[:2], headings[:2], seed=0
    )
    alone = label_rollouts("hound", flat(5.0, cell=0.1), starts[1], headings[1], seed=0)
    np.testing.assert_array_equal(mixed.path[2:], alone.path)
    # Without off_map nothing keeps a robot on its own tile: terrain by terrain, so the Hound
    # driving off the flat terrain's +x edge is not carried onto its neighbour's 0.15 m step.
    free = label_rollouts_batch(
        "hound",
        [flat(5.0), step_up(0.15, at_x=0.5, size=5.0)],
        [[[4.0, 2.5]], [[4.0, 2.5]]],
        [[0.0], [np.pi / 2]],
        seed=0,
        horizon_s=3.0,
        off_map=False,
    )
    alone = label_rollouts(
        "hound", flat(5.0), [[4.0, 2.5]], [0.0], seed=0, horizon_s=3.0, off_map=False
    )
    assert free.cause[0] == alone.cause[0]
    np.testing.assert_array_equal(free.path[:1], alone.path)
    with pytest.raises(ValueError, match="one starts and one headings array per terrain"):
        label_rollouts_batch("hound", terrains, starts[:2], headings, seed=0)
    with pytest.raises(ValueError, match="outside the terrain"):
        label_rollouts_batch("hound", terrains[:1], [[[6.0, 1.0]]], [[0.0]], seed=0)


# --- Spot (default-pose PD only) --------------------------------------------------------------


def test_spot_with_the_default_pose_pd_stands_and_is_labelled_wall_at_the_first_check() -> None:
    """With the default-pose PD (no gait) Spot stands, so every command ends as a wall
    termination at the first check (0.5 s), never a fall. Whether a 0.6 m wall stops a *walking*
    Spot depends on the registry's locomotion controller and is not tested here."""
    from dataclasses import replace

    from vamos_sim.robots.spot import DefaultPosePD, make_spot_controller

    spec = replace(
        get_robot("spot"), make_controller=lambda m: make_spot_controller(m, DefaultPosePD())
    )
    ter, h = flat(4.0), np.array([0.0, 2.0])
    scene = make_scene(ter, spec)
    q = np.asarray(scene.initial_qpos([2.0, 1.0], [2.0, 3.0], h)).reshape(2, -1)
    cmd = spec.command_speed * np.column_stack([np.cos(h), np.sin(h)])
    lab = label_states(scene, q, cmd, config=LabelConfig())
    assert lab.valid.all() and (lab.cause == "wall").all()
    assert lab.terminate_time_s == pytest.approx([0.5, 0.5])
    steps = round(0.5 / lab.control_dt)
    assert lab.returns == pytest.approx([-(0.99 ** (steps - 1))] * 2)
    assert (lab.distance_m < 0.1).all()
    # label_rollouts takes the spec itself (no registry swap): the same standing robot, and
    # the registry's Spot left as it was.
    again = label_rollouts(spec, ter, [[2.0, 1.0], [2.0, 3.0]], h, seed=0)
    assert (again.cause == "wall").all() and again.robot == "spot"
    assert get_robot("spot").make_controller is not spec.make_controller


# --- bad input --------------------------------------------------------------------------------


def test_bad_input_names_the_value_and_the_range() -> None:
    ter = flat(4.0)
    with pytest.raises(ValueError, match=r"outside the terrain: valid range x in \[0, 4\]"):
        label_rollouts("hound", ter, [[1.0, 1.0], [4.5, 1.0]], [0.0, 0.0], seed=0)
    with pytest.raises(ValueError, match=r"headings\[1\] = nan is not finite"):
        label_rollouts("hound", ter, [[1.0, 1.0], [2.0, 1.0]], [0.0, np.nan], seed=0)
    with pytest.raises(ValueError, match="unknown robot 'anymal'; valid robots: spot, hound"):
        label_rollouts("anymal", ter, [[1.0, 1.0]], [0.0], seed=0)
    with pytest.raises(ValueError, match="unknown backend 'cuda'; valid backends: native, mjx"):
        label_rollouts("hound", ter, [[1.0, 1.0]], [0.0], seed=0, backend="cuda")
    with pytest.raises(ValueError, match=r"starts must be an \(N, 2\)"):
        label_rollouts("hound", ter, [1.0, 1.0], [0.0], seed=0)
    with pytest.raises(ValueError, match=r"headings must be \(N=1,\)"):
        label_rollouts("hound", ter, [[1.0, 1.0]], [0.0, 1.0], seed=0)
    for bad in (0, -2):
        with pytest.raises(ValueError, match=rf"num_threads={bad} is out of range: .*>= 1"):
            label_rollouts("hound", ter, [[1.0, 1.0]], [0.0], seed=0, num_threads=bad)
    with pytest.raises(ValueError, match=r"num_threads must be None .* got 1.5"):
        label_rollouts("hound", ter, [[1.0, 1.0]], [0.0], seed=0, num_threads=1.5)  # type: ignore[arg-type]


def test_missing_mjx_install_says_how_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "jax", None)  # makes `import jax` raise ImportError
    with pytest.raises(ImportError, match=r"needs jax and mujoco-mjx: pip install -e '\.\[mjx\]'"):
        label_rollouts("hound", flat(4.0), [[1.0, 1.0]], [0.0], seed=0, backend="mjx")
    assert CAUSES == ("timeout", "wall", "fall", "invalid", "start_fall", "off_map")
