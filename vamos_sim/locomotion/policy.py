"""Export a training checkpoint as the shipped policy (``policies/spot_proxy``).

``export_policy`` writes the actor's weights as plain arrays (``policy.npz``, the layout of
``vamos_sim.robots.actor``) and its ``manifest.json``; ``vamos_sim.robots.learned`` builds the
network in code, loads and runs it (the robot layer owns the controller, this layer its
training).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from tensordict import TensorDict

from vamos_sim.robots.actor import NETWORK_KIND, weights_sha256
from vamos_sim.robots.learned import POLICY_FORMAT, POLICY_VERSION
from vamos_sim.robots.observations import CRITIC_EXTRA, OBS_DIM, layout_hash, layout_manifest
from vamos_sim.robots.residual import NUM_ACTIONS

#: The weights' file in a policy folder.
POLICY_FILE = "policy.npz"


def actor_arrays(actor: Any, activation: str) -> tuple[dict[str, NDArray[Any]], dict[str, Any]]:
    """(arrays, network block) of an rsl-rl ``MLPModel`` actor: its normaliser's mean and std
    and its Linear layers, in ``vamos_sim.robots.actor``'s names. Refused (``ValueError``) for
    an actor of another structure, which ``actor.build_actor`` would not rebuild."""
    linears = [m for m in actor.mlp if isinstance(m, torch.nn.Linear)]
    others = {type(m).__name__ for m in actor.mlp if not isinstance(m, torch.nn.Linear)}
    norm = actor.obs_normalizer
    if activation != "elu" or others - {"ELU"} or not hasattr(norm, "_std"):
        raise ValueError(
            f"the actor ({activation}, layers {sorted(others)}) is not a normalised ELU MLP: "
            "vamos_sim.robots.actor builds only that network."
        )

    def f32(t: torch.Tensor) -> NDArray[np.float32]:
        return t.detach().to(torch.float32).reshape(-1).numpy().copy()

    arrays: dict[str, NDArray[Any]] = {"obs_mean": f32(norm._mean), "obs_std": f32(norm._std)}
    for i, lin in enumerate(linears):
        arrays[f"layer{i}.weight"] = lin.weight.detach().to(torch.float32).numpy().copy()
        arrays[f"layer{i}.bias"] = f32(lin.bias)
    network = {
        "kind": NETWORK_KIND,
        "activation": activation,
        "layers": [linears[0].in_features] + [lin.out_features for lin in linears],
        "normalizer_eps": float(norm.eps),
    }
    return arrays, network


def export_policy(
    checkpoint: Path,
    out_dir: Path,
    *,
    command: str,
    evaluation: Any = None,
    stand_with_trot: bool | None = None,
) -> dict[str, Any]:
    """Write ``out_dir/policy.npz`` (the actor's arrays) and ``manifest.json`` from a training
    checkpoint; returns the manifest. stand_with_trot: run it with the trot alone holding a
    stand (``residual.joint_offsets``); None: as it was trained (``EnvConfig.stand_with_trot``).
    The manifest records both."""
    import rsl_rl
    from rsl_rl.utils import resolve_callable

    from vamos_sim.locomotion.config import PPOConfig
    from vamos_sim.locomotion.train import load_checkpoint
    from vamos_sim.outputs import write_manifest, write_npz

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
    arrays, network = actor_arrays(actor, kwargs.get("activation", "elu"))
    out_dir.mkdir(parents=True, exist_ok=True)
    write_npz(out_dir / POLICY_FILE, arrays, level=6)
    (out_dir / "policy.pt").unlink(missing_ok=True)  # format 1's TorchScript archive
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
        policy_file=POLICY_FILE,
        network=network,
        weights_sha256=weights_sha256(arrays),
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
