"""The locomotion training environment: the rsl-rl VecEnv contract, and its pieces by hand."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from dataclasses import replace

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from vamos_sim.locomotion.commands import Commands
from vamos_sim.locomotion.config import (
    CommandConfig,
    CurriculumConfig,
    EnvConfig,
    PPOConfig,
    RandomizationConfig,
    RewardConfig,
)
from vamos_sim.locomotion.curriculum import Curriculum
from vamos_sim.locomotion.env import SpotVecEnv
from vamos_sim.locomotion.rewards import (
    REWARD_TERMS,
    RewardInputs,
    progress_term,
    reward_terms,
    total_reward,
)
from vamos_sim.locomotion.tiles import BLEND_M, STEP_RUN_M, build_grid
from vamos_sim.robots.observations import CRITIC_EXTRA, OBS_DIM, OBS_LAYOUT, layout_manifest
from vamos_sim.robots.residual import TrotDriver, joint_offsets, offset_command

#: A small grid: two kinds, two levels, 4 m tiles.
SMALL_GRID = CurriculumConfig(
    kinds=("rolling", "stairs_pyramid"), num_levels=2, tile_size_m=4.0, border_m=1.0,
    max_init_level=1,
)  # fmt: skip


def small_env(n: int = 4, episode_s: float = 0.2, **kw: object) -> SpotVecEnv:
    """A few environments with short episodes on the small grid."""
    cfg = EnvConfig(
        num_envs=n,
        episode_s=episode_s,
        num_threads=1,
        curriculum=SMALL_GRID,
        randomization=RandomizationConfig(num_buckets=2),
        **kw,  # type: ignore[arg-type]
    )
    return SpotVecEnv(cfg)


def test_vecenv_contract_shapes_dtypes_timeouts() -> None:
    env = small_env()
    try:
        assert env.num_envs == 4 and env.num_actions == 15
        assert env.max_episode_length == 10
        obs = env.get_observations()
        assert isinstance(obs, TensorDict)
        assert obs["policy"].shape == (4, OBS_DIM) and obs["policy"].dtype == torch.float32
        assert obs["critic"].shape == (4, OBS_DIM + CRITIC_EXTRA)
        saw_timeout = False
        for k in range(12):
            obs, rew, done, extras = env.step(torch.zeros(4, 15))
            assert rew.shape == (4,) and rew.dtype == torch.float32
            assert done.shape == (4,) and done.dtype == torch.bool
            assert extras["time_outs"].shape == (4,) and extras["time_outs"].dtype == torch.bool
            assert isinstance(extras["log"], dict)
            assert torch.isfinite(obs["policy"]).all() and torch.isfinite(rew).all()
            # A time-out is a done; done environments restart their episode counters.
            assert not (extras["time_outs"] & ~done).any()
            assert (env.episode_length_buf[done] == 0).all()
            if k == 9:
                assert done.all() and extras["time_outs"].all(), "every episode times out at 10"
                saw_timeout = True
        assert saw_timeout
        assert (env.episode_length_buf == 2).all()
    finally:
        env.close()


def test_reset_rows_match_a_fresh_trot() -> None:
    """Rows re-initialised mid-batch get the targets a freshly reset gait gives them."""
    env = small_env(n=6)
    try:
        for _ in range(7):
            env.step(torch.zeros(6, 15))
        st = env._state()
        cmd = np.tile([0.8, 0.1, 0.2], (6, 1))
        rows = np.array([1, 4])
        driver = env.trot
        driver.reset_rows(rows)
        t = driver.time_s
        got = driver.targets(st, cmd)[rows]
        fresh = TrotDriver(env.terrain, env.origin, len(rows))
        fresh.time_s = t
        sub = type(st)(
            base_pos=st.base_pos[rows],
            base_quat=st.base_quat[rows],
            lin_vel_body=st.lin_vel_body[rows],
            ang_vel_body=st.ang_vel_body[rows],
            projected_gravity=st.projected_gravity[rows],
            joint_pos=st.joint_pos[rows],
            joint_vel=st.joint_vel[rows],
            time_s=t,
        )
        np.testing.assert_allclose(got, fresh.targets(sub, cmd[rows]), atol=1e-12)
    finally:
        env.close()


def test_observation_layout_adds_up() -> None:
    assert sum(n for _, n, _, _ in OBS_LAYOUT) == OBS_DIM
    rows = layout_manifest()
    assert rows[0]["start"] == 0 and rows[-1]["name"] == "height_scan"
    assert rows[-1]["size"] == 17 * 11
    assert int(rows[-1]["start"]) + 187 == OBS_DIM  # type: ignore[call-overload]


def test_commands_settle_then_heading_hold_by_hand() -> None:
    cfg = CommandConfig(nominal_fraction=1.0, zero_fraction=0.0, heading_fraction=1.0, settle_s=0.5)
    cmds = Commands(cfg, 3, np.random.default_rng(0))
    cmds.reset(np.arange(3), np.zeros(3))
    assert np.all(cmds.world == 0.0)  # settle phase
    for _ in range(50):
        cmds.advance(0.01)
    speed = np.linalg.norm(cmds.world, axis=1)
    np.testing.assert_allclose(speed, 1.0)
    np.testing.assert_allclose(cmds.since_onset, 0.0, atol=1e-9)  # the stall clock restarts
    # A base turned 0.3 rad away from its start heading is turned back at gain x error.
    body = cmds.body_command(np.full(3, 0.3))
    np.testing.assert_allclose(body[:, 2], -0.3)
    c, s = np.cos(0.3), np.sin(0.3)
    np.testing.assert_allclose(body[:, 0], c * cmds.world[:, 0] + s * cmds.world[:, 1])


def test_forward_commands_follow_each_start_heading() -> None:
    headings = np.array([0.0, 1.0, -2.5, 3.0])
    for fraction, forward in ((1.0, 4), (0.0, 0)):
        cfg = CommandConfig(
            nominal_fraction=1.0, zero_fraction=0.0, forward_fraction=fraction, settle_s=0.0
        )
        cmds = Commands(cfg, 4, np.random.default_rng(3))
        cmds.reset(np.arange(4), headings)
        along = cmds.body_command(headings)  # body frame of bases still facing their headings
        np.testing.assert_allclose(np.linalg.norm(along[:, :2], axis=1), 1.0)
        assert int(np.sum(np.isclose(along[:, 0], 1.0))) == forward
    # Over many draws the share walking forward is the fraction (the rest any direction).
    cfg = CommandConfig(nominal_fraction=1.0, zero_fraction=0.0, forward_fraction=0.7, settle_s=0.0)
    cmds = Commands(cfg, 2000, np.random.default_rng(4))
    cmds.reset(np.arange(2000), np.full(2000, 0.4))
    share = np.mean(np.isclose(cmds.body_command(np.full(2000, 0.4))[:, 0], 1.0))
    assert 0.66 < share < 0.74


def test_command_offsets_only_move_a_walking_command() -> None:
    cmd = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.03, 0.03, 0.2], [0.0, -0.06, 0.0]])
    off = np.array([[-0.2, 0.1, 0.3], [0.1, 0.1, 0.1], [0.1, 0.0, 0.0], [0.0, 0.0, 0.5]])
    got = offset_command(cmd, off, 0.05)
    np.testing.assert_allclose(got[0], [0.8, 0.1, 0.3])
    np.testing.assert_allclose(got[1], 0.0)  # standing (the settle phase) stays standing
    np.testing.assert_allclose(got[2], cmd[2])  # 0.042 m/s < stand_speed
    np.testing.assert_allclose(got[3], [0.0, -0.06, 0.5])


def test_joint_offsets_leave_a_standing_trot_to_the_trot() -> None:
    cmd = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.5], [0.03, 0.03, 0.0]])
    dq = np.arange(36, dtype=float).reshape(3, 12)
    got = joint_offsets(dq, cmd, 0.05)
    np.testing.assert_array_equal(got[0], dq[0])
    np.testing.assert_array_equal(got[1:], 0.0)  # a turn on the spot and 0.042 m/s stand
    np.testing.assert_array_equal(joint_offsets(dq, cmd, 0.0), dq)  # the rule off
    with pytest.raises(ValueError, match="stand_with_trot"):  # a stand offset into a walk
        EnvConfig(stand_with_trot=True)
    assert EnvConfig(stand_with_trot=True, offset_when_walking=True).stand_with_trot


def test_tiles_reproducible_rims_flat_and_stairs_rise() -> None:
    a, b = build_grid(SMALL_GRID), build_grid(SMALL_GRID)
    np.testing.assert_array_equal(a.terrain.heights, b.terrain.heights)
    assert a.origins.shape == (2, 2, 2)
    h = a.terrain.heights
    n = round(SMALL_GRID.tile_size_m / SMALL_GRID.cell_size_m)
    border = round(SMALL_GRID.border_m / SMALL_GRID.cell_size_m)
    hard_stairs = h[border + n : border + 2 * n, border + n : border + 2 * n]
    assert np.all(hard_stairs[[0, -1], :] == 0.0) and np.all(hard_stairs[:, [0, -1]] == 0.0)
    # Level 1 of 2 = difficulty 1: rise 0.18 m per 0.4 m tread, up to the top.
    steps = np.unique(np.round(hard_stairs[n // 2, round(BLEND_M / 0.05) : n // 2], 3))
    assert np.allclose(np.diff(steps), 0.18, atol=1e-3)
    assert STEP_RUN_M == 0.4


def test_curriculum_promotes_demotes_by_distance() -> None:
    grid = build_grid(SMALL_GRID)
    cur = Curriculum(grid, SMALL_GRID, 4, np.random.default_rng(0))
    cur.levels[:] = [0, 1, 1, 0]
    rows = np.arange(4)
    walked = np.array([3.0, 0.5, 2.5, 1.0])  # tile 4 m: promote beyond 2 m
    commanded = np.array([4.0, 4.0, 4.0, 1.0])
    cur.update(rows, walked, commanded, np.array([False, False, False, True]))
    # 0 -> 1 (walked far); 1 -> 0 (under half the command); 1 -> top+1 -> random; fell -> 0.
    assert cur.levels[0] == 1 and cur.levels[1] == 0 and cur.levels[3] == 0
    assert 0 <= cur.levels[2] < 2
    xy, _ = cur.sample_starts(rows)
    lv, kind = grid.tile_of(xy)
    np.testing.assert_array_equal(lv, cur.levels)
    np.testing.assert_array_equal(kind, cur.kinds)


def test_curriculum_off_draws_every_level_whatever_was_walked() -> None:
    cfg = replace(SMALL_GRID, adaptive=False)
    grid = build_grid(cfg)
    cur = Curriculum(grid, cfg, 400, np.random.default_rng(0))
    top = grid.num_levels
    assert set(np.unique(cur.levels)) == set(range(top))  # not capped by max_init_level
    rows = np.arange(400)
    for walked, fell in (
        (np.zeros(400), np.ones(400, bool)),
        (np.full(400, 9.0), np.zeros(400, bool)),
    ):
        cur.update(rows, walked, np.full(400, 4.0), fell)
        counts = np.bincount(cur.levels, minlength=top)
        assert counts.min() > 400 / top * 0.6  # falls do not demote, distance does not promote
    # min_level takes the easy rows out of the draw, at the start and after every episode.
    hard = replace(cfg, min_level=1)
    cur = Curriculum(grid, hard, 400, np.random.default_rng(1))
    assert np.all(cur.levels == 1)
    cur.update(rows, np.zeros(400), np.full(400, 4.0), np.ones(400, bool))
    assert np.all(cur.levels == 1)
    cur.set_levels(np.zeros(400, np.int64))  # a checkpoint from a run without the floor
    assert np.all(cur.levels == 1)
    with pytest.raises(ValueError, match="min_level"):
        replace(SMALL_GRID, adaptive=True, min_level=1)


def test_the_robot_layer_runs_a_policy_without_the_training_layer() -> None:
    """robots (where the learned policy runs) imports neither locomotion nor, until a policy
    loads, torch."""
    code = textwrap.dedent(
        """
        import sys
        import vamos_sim.robots, vamos_sim.robots.learned
        assert "torch" not in sys.modules, "torch imported"
        assert not [m for m in sys.modules if m.startswith("vamos_sim.locomotion")]
        """
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_reward_terms_by_hand() -> None:
    n = 2
    z = np.zeros((n, 3))
    x = RewardInputs(
        command=np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.5]]),
        lin_vel=np.array([[1.0, 0.0, 0.0], [0.5, 0.0, 0.1]]),
        ang_vel=z,
        projected_gravity=np.tile([0.0, 0.0, -1.0], (n, 1)),
        torques=np.zeros((n, 12)),
        joint_acc=np.zeros((n, 12)),
        action=np.ones((n, 12)),
        last_action=np.ones((n, 12)),
        fell=np.array([False, True]),
    )
    t = reward_terms(x, 0.25)
    assert set(t) == set(REWARD_TERMS)
    np.testing.assert_allclose(t["tracking_lin_vel"], [1.0, np.exp(-1.0)])
    np.testing.assert_allclose(t["tracking_ang_vel"], [1.0, np.exp(-1.0)])
    np.testing.assert_allclose(t["lin_vel_z"], [0.0, 0.01])
    np.testing.assert_allclose(t["residual"], [12.0, 12.0])
    np.testing.assert_allclose(t["action_rate"], 0.0)
    np.testing.assert_allclose(t["alive"], [1.0, 0.0])  # paid only while standing
    # Progress: 1 m/s along a 1 m/s command is past the 0.7 cap; 0.5 m/s is 0.5 / 0.7.
    np.testing.assert_allclose(t["progress"], [1.0, 0.5 / 0.7])
    cmd = np.array([[0.4, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    vel = np.array([[0.2, 0.3, 0.0], [0.5, -0.5, 0.0], [0.5, 0.0, 0.0], [3.0, 0.0, 0.0]])
    np.testing.assert_allclose(
        progress_term(cmd, vel, 0.7, 0.25), [0.5, 0.0, np.exp(-1.0), 1.0]
    )  # below the cap the command's speed counts; backwards is 0; standing still is a kernel
    total, scaled = total_reward(t, RewardConfig(alive=2.0), 0.02)
    np.testing.assert_allclose(scaled["termination"], [0.0, -10.0 * 0.02])
    np.testing.assert_allclose(scaled["alive"], [2.0 * 0.02, 0.0])
    np.testing.assert_allclose(total, np.sum(list(scaled.values()), axis=0))


def test_runner_cfg_is_complete_and_checked() -> None:
    cfg = PPOConfig().runner_cfg()
    assert cfg["obs_groups"] == {"actor": ["policy"], "critic": ["critic"]}
    assert cfg["actor"]["distribution_cfg"]["class_name"] == "GaussianDistribution"
    from vamos_sim.locomotion.config import check_runner_cfg

    cfg["actor"]["class_name"] = "NoSuchModel"
    with pytest.raises(ValueError, match="NoSuchModel"):
        check_runner_cfg(cfg)
    with pytest.raises(ValueError, match="gamma"):
        PPOConfig(gamma=1.5)


def test_active_clock_does_not_count_a_sigstop_pause() -> None:
    """A process stopped for 4 s books the stop as paused, not as training time."""
    code = textwrap.dedent(
        """
        import sys, time
        from vamos_sim.locomotion.clock import ActiveClock
        c = ActiveClock(tick_s=0.05, gap_s=1.0)
        print("ready", flush=True)
        sys.stdin.readline()
        time.sleep(0.3)
        print(f"{c.wall_s:.2f} {c.paused_s:.2f} {c.active_s:.2f}", flush=True)
        """
    )
    p = subprocess.Popen(
        [sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    try:
        assert p.stdout is not None and p.stdin is not None
        assert p.stdout.readline().strip() == "ready"
        os.kill(p.pid, signal.SIGSTOP)
        subprocess.run(["sleep", "4"], check=True)
        os.kill(p.pid, signal.SIGCONT)
        p.stdin.write("\n")
        p.stdin.flush()
        wall, paused, active = map(float, p.stdout.readline().split())
    finally:
        p.kill()
        p.wait()
    assert wall >= 4.0
    assert paused >= 3.5
    assert active < 1.5


# --- the terms of a step, one by one -------------------------------------------------------------


def test_actions_term_clips_and_zeroes_nan() -> None:
    env = small_env(n=2)
    try:
        a = torch.full((2, 15), 99.0)
        a[1, 3] = float("nan")
        got = env._actions(a)
        assert got.max() == env.cfg.action_clip and got[1, 3] == 0.0
        assert np.array_equal(env.actions, got)
    finally:
        env.close()


def _standing(env: SpotVecEnv) -> None:
    """Every env at rest, upright, mid-tile, 1.0 s into its episode, commanded 0.8 m/s along x
    for 1.0 s; its base velocity set to move along at that speed."""
    lay = env._lay
    env.episode_length_buf[:] = round(1.0 / env.cfg.policy_dt)
    env.commands.world[:] = [0.8, 0.0]
    env.commands.since_onset[:] = 1.0
    env.states[:, lay.qvel] = 0.0
    env.states[:, lay.qvel.start] = 0.8


def test_terminations_term_applies_the_labels_rules_by_hand() -> None:
    """Tilt, drop speed (after its grace), stall (gated by command speed), the grid's edge and a
    diverged step, each on one env whose state was set by hand; the others stay alive."""
    env = small_env(n=7, episode_s=5.0)
    lay, q0 = env._lay, env._lay.qpos.start
    try:
        _standing(env)
        ok = np.ones(7, dtype=bool)
        base = env._terminations(env._state(), ok)
        assert not base.fell.any() and not base.time_out.any()
        # 0: rolled 60 degrees about x (a fall at once).
        half = np.radians(60.0) / 2
        env.states[0, q0 + 3 : q0 + 7] = [np.cos(half), np.sin(half), 0.0, 0.0]
        # 1: dropping at 2 m/s; 2: the same within the first 0.3 s of its episode (no fall).
        env.states[[1, 2], lay.qvel.start + 2] = -2.0
        env.episode_length_buf[2] = 5
        # 3: no progress on a 0.8 m/s command (a stall); 4: the same on a 0.3 m/s one (none).
        env.states[[3, 4], lay.qvel.start] = 0.0
        env.commands.world[4] = [0.3, 0.0]
        # 5: beyond the grid's edge less the 0.5 m margin (a time-out, not a failure).
        env.states[5, q0] = env.origin[0] + 0.2
        # 6: the physics diverged.
        ok[6] = False
        t = env._terminations(env._state(), ok)
        assert t.fell.tolist() == [True, True, False, True, False, False, False]
        assert t.stalled.tolist() == [False, False, False, True, False, False, False]
        assert t.off_map.tolist() == [False] * 5 + [True, False]
        assert t.time_out.tolist() == [False] * 5 + [True, True]
    finally:
        env.close()


def test_rewards_term_charges_a_fall_and_log_term_counts_it() -> None:
    env = small_env(n=2, episode_s=5.0)
    try:
        _standing(env)
        st = env._state()
        ctrl = np.zeros((2, env.model.nu))
        a = np.zeros((2, 15))
        reward, scaled = env._rewards(st, ctrl, a, np.array([True, False]))
        assert reward[0] < reward[1] and scaled["termination"][0] < 0 == scaled["termination"][1]
        t = env._terminations(st, np.ones(2, dtype=bool))
        log = env._log(scaled, t)
        assert log["Episode/fall_rate"] == 0.0 and "Curriculum/mean_level" in log
    finally:
        env.close()
