"""PPO training, checkpoints, the CLI's refusals, export, and the shipped policy."""

from __future__ import annotations

import json
import re
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from vamos_sim.errors import UserError
from vamos_sim.locomotion._cli import TrainPolicyConfig, run_train
from vamos_sim.locomotion.config import (
    CommandConfig,
    CurriculumConfig,
    EnvConfig,
    PPOConfig,
    RandomizationConfig,
    RewardConfig,
)
from vamos_sim.locomotion.policy import export_policy
from vamos_sim.locomotion.train import Trainer, load_checkpoint, write_checkpoint
from vamos_sim.robots import SpotController, get_robot
from vamos_sim.robots.learned import (
    load_policy,
    make_policy_controller,
    policy_dir,
    read_policy_manifest,
)
from vamos_sim.robots.observations import OBS_DIM, layout_manifest
from vamos_sim.sim import build_scene
from vamos_sim.terrain import Terrain

FLAT = CurriculumConfig(
    kinds=("rolling",), num_levels=1, tile_size_m=6.0, border_m=1.0, max_init_level=0
)
#: Flat ground, walking commands, no pushes: the fast end-to-end configuration.
FLAT_ENV = EnvConfig(
    num_envs=16,
    episode_s=2.0,
    num_threads=1,
    curriculum=FLAT,
    commands=CommandConfig(settle_s=0.2, zero_fraction=0.0),
    randomization=RandomizationConfig(num_buckets=1, push_vel=0.0, friction=(1.0, 1.0)),
)


def _flat_terrain() -> Terrain:
    return Terrain(np.zeros((160, 160), np.float32), 0.05)


def test_critic_warmup_keeps_the_actor_then_lets_it_learn() -> None:
    """During the warm-up only the critic moves: the policy stays the trot (zero residual)."""
    torch.set_num_threads(1)
    env = replace(FLAT_ENV, num_envs=8, episode_s=0.4)
    trainer = Trainer(env, PPOConfig(num_steps_per_env=4, critic_warmup_iterations=2))

    def snapshot(module: torch.nn.Module) -> list[torch.Tensor]:
        return [p.detach().clone() for p in module.parameters()]

    def moved(before: list[torch.Tensor], module: torch.nn.Module) -> bool:
        return any(not torch.equal(a, b) for a, b in zip(before, module.parameters(), strict=True))

    try:
        for _ in range(2):
            actor, critic = snapshot(trainer.alg.actor), snapshot(trainer.alg.critic)
            trainer.rollout()
            assert trainer.update()["critic_warmup"] == 1.0
            trainer.progress.iterations += 1
            assert not moved(actor, trainer.alg.actor) and moved(critic, trainer.alg.critic)
        assert all(p.requires_grad for p in trainer.alg.actor.parameters())
        actor = snapshot(trainer.alg.actor)
        trainer.rollout()
        assert trainer.update()["critic_warmup"] == 0.0
        assert moved(actor, trainer.alg.actor)
    finally:
        trainer.env.close()


@pytest.mark.slow
def test_short_ppo_on_flat_ground_raises_the_mean_reward() -> None:
    """From a poor start (a random residual on every joint target, which trips the trot, and a
    residual penalty that makes it costly) PPO pulls the mean reward up."""
    torch.set_num_threads(1)
    # Episodes as long as a rollout, so that every iteration sees the same phase of them.
    # 64 environments: with 16 the batch (256 steps) was too small for the trend to stand out
    # of the noise (measured on the trot that walks down stairs: -3.62 -> -3.63).
    env = replace(
        FLAT_ENV,
        num_envs=64,
        episode_s=0.32,
        commands=CommandConfig(settle_s=0.0, zero_fraction=0.0),
        rewards=RewardConfig(residual=-10.0),
    )
    # A wide trust region (desired_kl 0.1): at 0.01 the mean moves ~0.01 std per iteration.
    ppo = PPOConfig(init_std=0.6, num_steps_per_env=16, desired_kl=0.1)
    trainer = Trainer(env, ppo, seed=1)
    with torch.no_grad():
        trainer.alg.actor.mlp[-1].bias[:12] = 1.0  # 0.2 rad off the trot on every joint
    means = []
    for _ in range(14):
        means.append(trainer.rollout()["mean_reward"])
        trainer.update()
    trainer.env.close()
    # The first iteration acts on unset observation statistics: compare from the second on.
    first, last = np.mean(means[1:4]), np.mean(means[-3:])
    slope = np.polyfit(np.arange(len(means) - 1), means[1:], 1)[0]
    assert last > first and slope > 0, means  # measured: -3.51 -> -3.29 (seed 1)


def test_train_cli_checkpoint_resume_and_refusals(tmp_path: Path) -> None:
    out = tmp_path / "run"
    tiny = replace(FLAT_ENV, num_envs=4, episode_s=0.4)
    cfg = TrainPolicyConfig(
        out=out,
        iterations=1,
        num_envs=4,
        num_threads=1,
        env=tiny,
        ppo=PPOConfig(num_steps_per_env=4),
        state_dir=tmp_path / "state",
    )
    with pytest.raises(UserError, match="no checkpoint at"):
        run_train(replace(cfg, resume=True))
    assert run_train(cfg) == 0
    prog = json.loads((out / "progress.json").read_text())
    assert prog["iterations"] == 1 and prog["env_steps"] == 16 and prog["physics_steps"] == 64
    assert (tmp_path / "state" / "checkpoint.pt").is_file()
    with pytest.raises(UserError, match="--resume"):
        run_train(cfg)
    assert run_train(replace(cfg, resume=True)) == 0
    prog = json.loads((out / "progress.json").read_text())
    assert prog["iterations"] == 2 and prog["runs"] == 2
    assert json.loads((tmp_path / "state" / "progress.json").read_text())["iterations"] == 2
    assert [h["from_iteration"] for h in prog["history"]] == [0, 1]
    # What the actor's outputs mean may not change on resume: refused, naming the flag back.
    with pytest.raises(ValueError, match=re.escape("resume with --env.action-scale 0.2 ")):
        run_train(replace(cfg, resume=True, env=replace(tiny, action_scale=0.1)))
    with pytest.raises(ValueError, match=re.escape("--env.no-offset-when-walking")):
        run_train(replace(cfg, resume=True, env=replace(tiny, offset_when_walking=True)))
    # Anything else is a fine-tune, kept in the history (and so in an exported manifest).
    two_columns = replace(tiny, curriculum=replace(FLAT, kinds=("rolling", "rolling")))
    assert run_train(replace(cfg, resume=True, env=two_columns)) == 0
    prog = json.loads((out / "progress.json").read_text())
    assert prog["iterations"] == 3 and len(prog["history"]) == 3
    assert prog["history"][-1]["changed"] == {
        "env.curriculum.kinds": [["rolling"], ["rolling", "rolling"]]
    }
    manifest = export_policy(out / "checkpoint.pt", tmp_path / "exported", command="c")
    assert [h["from_iteration"] for h in manifest["training_history"]] == [0, 1, 2]
    # Another, fresh run leaves the state it does not continue alone (here: the 2-iteration one).
    held = (tmp_path / "state" / "checkpoint.pt").read_bytes()
    assert run_train(replace(cfg, out=tmp_path / "other")) == 0
    assert (tmp_path / "state" / "checkpoint.pt").read_bytes() == held
    # A checkpoint of another observation layout is refused, naming the layouts.
    state = load_checkpoint(out / "checkpoint.pt")
    state["obs_layout_hash"], state["obs_dim"] = "0123456789abcdef", OBS_DIM - 1
    write_checkpoint(out / "checkpoint.pt", state)
    with pytest.raises(ValueError, match="observation layout 0123456789abcdef"):
        run_train(replace(cfg, resume=True))
    state["obs_layout_hash"], state["obs_dim"], state["robot"] = "x", OBS_DIM, "hound"
    write_checkpoint(out / "checkpoint.pt", state)
    with pytest.raises(ValueError, match="robot 'hound'"):
        run_train(replace(cfg, resume=True))


def test_export_load_and_zero_residual_is_the_trot(tmp_path: Path) -> None:
    """A fresh (zero-residual) actor exported and loaded gives exactly the trot's targets."""
    trainer = Trainer(replace(FLAT_ENV, num_envs=2, offset_when_walking=True), PPOConfig(), seed=0)
    from vamos_sim.locomotion.clock import ActiveClock

    clock = ActiveClock()
    trainer.save(tmp_path / "checkpoint.pt", clock)
    clock.close()
    trainer.env.close()
    man = export_policy(tmp_path / "checkpoint.pt", tmp_path / "policy", command="test")
    assert man["algorithm"] == "PPO" and man["library"] == "rsl-rl-lib"
    assert man["obs_layout"] == layout_manifest()
    assert read_policy_manifest(tmp_path / "policy")["weights_sha256"] == man["weights_sha256"]
    assert sorted(p.name for p in (tmp_path / "policy").iterdir()) == [
        "manifest.json",
        "policy.npz",
    ]
    model = build_scene(_flat_terrain(), "spot")
    policy = load_policy(model, tmp_path / "policy")
    assert man["action"]["offset_when_walking"] and policy.offset_when_walking
    assert not man["action"]["stand_with_trot"] and not policy.stand_with_trot
    ruled = export_policy(
        tmp_path / "checkpoint.pt", tmp_path / "ruled", command="test", stand_with_trot=True
    )
    assert ruled["action"]["stand_with_trot"] and not ruled["action"]["stand_with_trot_in_training"]
    assert load_policy(model, tmp_path / "ruled").stand_with_trot
    ctrl = make_policy_controller(model, tmp_path / "policy")
    assert isinstance(ctrl, SpotController)
    from vamos_sim.robots import make_trot_controller
    from vamos_sim.sim.engine import make_initial_state
    from vamos_sim.sim.scene import initial_qpos

    qpos = np.asarray(initial_qpos(model, _flat_terrain(), "spot", [3.0, 4.0], [3.0, 4.0], [0, 1]))
    trot = make_trot_controller(model)
    ctrl2 = SpotController(model, policy)
    cmds = np.array([[1.0, 0.0], [0.0, 1.0]])
    for c in (trot, ctrl2):
        c.reset(qpos, cmds)
    st = make_initial_state(model, qpos)
    nq = model.nq
    for k in range(3):
        q, v = st[:, 1 : 1 + nq], st[:, 1 + nq : 1 + nq + model.nv]
        np.testing.assert_allclose(ctrl2(q, v, 0.01 * k), trot(q, v, 0.01 * k), atol=1e-6)


def test_missing_policy_falls_back_to_the_trot_with_a_warning(tmp_path: Path) -> None:
    model = build_scene(_flat_terrain(), "spot")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ctrl = make_policy_controller(model, tmp_path / "nothing_here")
    assert isinstance(ctrl, SpotController)
    assert type(ctrl.policy).__name__ == "TrotGait"
    assert len(caught) == 1 and "perceptive trot" in str(caught[0].message)


SHIPPED = policy_dir() / "manifest.json"


@pytest.mark.skipif(not SHIPPED.is_file(), reason="no policy shipped in policies/spot_proxy yet")
def test_shipped_policy_loads_matches_layout_and_walks_2m_on_flat() -> None:
    from vamos_sim.data import label_rollouts

    man = read_policy_manifest(policy_dir())
    assert man["obs_layout"] == layout_manifest() and man["obs_dim"] == OBS_DIM
    for key in ("iterations", "env_steps", "wall_time_s", "seed", "training_command"):
        assert key in man
    starts = np.array([[2.0, 5.0], [2.0, 4.0], [2.0, 6.0], [2.5, 5.0]])
    spot = replace(get_robot("spot"), make_controller=make_policy_controller)
    lab = label_rollouts(spot, _flat_terrain(), starts, np.zeros(4), seed=0)
    assert lab.success.all(), lab.cause
    assert np.all(lab.distance_m >= 2.0), lab.distance_m


def test_eval_policy_cli_runs_and_refuses_unknown_scenes(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from vamos_sim.locomotion._cli import EvalPolicyConfig, run_eval

    with pytest.raises(UserError, match="unknown scene 'moon'"):
        run_eval(EvalPolicyConfig(scenes=("moon",)))
    cfg = EvalPolicyConfig(episodes=2, controllers=("trot",), scenes=("flat",), json=True)
    assert run_eval(cfg) == 0
    (result,) = json.loads(capsys.readouterr().out)
    (row,) = result["scenes"]
    assert row["scene"] == "flat" and row["episodes"] == 2 and row["success"] == 1.0


def test_evaluate_runs_the_policy_folder_it_is_given(tmp_path: Path) -> None:
    """``evaluate(policy=DIR)`` rolls out the policy in DIR, not the shipped one (the export
    script evaluates the folder it exported to): a folder without a policy falls back to the
    trot with the warning that names that folder."""
    from vamos_sim.locomotion.evaluate import evaluate

    with pytest.warns(UserWarning, match=f"no learned policy at {tmp_path}"):
        result = evaluate("policy", episodes=1, scenes=("flat",), policy=tmp_path)
    assert result["scenes"][0]["success"] == 1.0
