"""Export a training checkpoint as the shipped policy (``policies/spot_proxy``).

``export_policy`` writes the actor as TorchScript (``policy.pt``) and its ``manifest.json``;
``vamos_sim.robots.learned`` loads and runs it (the robot layer owns the controller, this layer
its training).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDict

from vamos_sim.robots.learned import POLICY_FORMAT, POLICY_VERSION, file_sha256
from vamos_sim.robots.observations import CRITIC_EXTRA, OBS_DIM, layout_hash, layout_manifest
from vamos_sim.robots.residual import NUM_ACTIONS


def export_policy(
    checkpoint: Path,
    out_dir: Path,
    *,
    command: str,
    evaluation: Any = None,
    stand_with_trot: bool | None = None,
) -> dict[str, Any]:
    """Write ``out_dir/policy.pt`` (TorchScript actor) and ``manifest.json`` from a training
    checkpoint; returns the manifest. stand_with_trot: run it with the trot alone holding a
    stand (``residual.joint_offsets``); None: as it was trained (``EnvConfig.stand_with_trot``).
    The manifest records both."""
    import rsl_rl
    from rsl_rl.utils import resolve_callable

    from vamos_sim.locomotion.config import PPOConfig
    from vamos_sim.locomotion.train import load_checkpoint
    from vamos_sim.outputs import atomic_path, write_manifest

    state = load_checkpoint(checkpoint)
    fields: dict[str, Any] = {
        k: tuple(v) if isinstance(v, list) else v for k, v in state["ppo_cfg"].items()
    }
    cfg = PPOConfig(**fields).runner_cfg()

    actor_cls = resolve_callable(cfg["actor"]["class_name"])
    kwargs = {k: v for k, v in cfg["actor"].items() if k != "class_name"}
    obs = TensorDict(
        {"policy": torch.zeros(1, OBS_DIM), "critic": torch.zeros(1, OBS_DIM + CRITIC_EXTRA)},
        batch_size=[1],
    )
    actor = actor_cls(obs, cfg["obs_groups"], "actor", NUM_ACTIONS, **kwargs)
    actor.load_state_dict(state["model"]["actor_state_dict"])
    actor.eval()
    jit = torch.jit.script(actor.as_jit())
    out_dir.mkdir(parents=True, exist_ok=True)
    with atomic_path(out_dir / "policy.pt") as tmp:
        jit.save(str(tmp))
    env = state["env_cfg"]
    p = state["progress"]
    return write_manifest(
        out_dir,
        POLICY_FORMAT,
        POLICY_VERSION,
        robot="spot",
        algorithm="PPO",
        library="rsl-rl-lib",
        library_version=getattr(rsl_rl, "__version__", "5.5.1"),
        iterations=p["iterations"],
        env_steps=p["env_steps"],
        physics_steps=p["physics_steps"],
        wall_time_s=round(p["active_s"], 1),
        cpu_time_s=round(p["cpu_s"], 1),
        paused_s=round(p["paused_s"], 1),
        training_runs=p["runs"],
        seed=state["seed"],
        training_command=command,
        training_history=state.get("history") or [{"command": command, "from_iteration": 0}],
        policy_file="policy.pt",
        policy_sha256=file_sha256(out_dir / "policy.pt"),
        obs_dim=OBS_DIM,
        obs_layout=layout_manifest(),
        obs_layout_hash=layout_hash(),
        action={
            "kind": "residual on the perceptive trot (vamos_sim.robots.TrotGait): 12 joint-target "
            "offsets, then (vx, vy, yaw rate) offsets of its command",
            "size": NUM_ACTIONS,
            "scale_rad": env["action_scale"],
            "command_scale": list(env["command_scale"]),
            "clip": env["action_clip"],
            "offset_when_walking": bool(env.get("offset_when_walking", False)),
            "stand_with_trot": bool(
                env.get("stand_with_trot", False) if stand_with_trot is None else stand_with_trot
            ),
            "stand_with_trot_in_training": bool(env.get("stand_with_trot", False)),
            "policy_dt_s": env["policy_dt"],
            "trot_dt_s": 0.01,
        },
        evaluation=evaluation,
    )
