"""PPO training of the residual-trot policy with rsl-rl-lib: rollout, update, checkpoints.

``Trainer`` wraps an ``OnPolicyRunner`` (used for construction, its PPO and its save format) and
drives the loop itself so that checkpoints, the wall-time record and resumption are ours:
``rollout`` collects ``num_steps_per_env`` steps of every environment, ``update`` runs PPO on
them, ``save`` writes a small resumable checkpoint (actor, critic, optimiser, curriculum levels,
counters): tensors only, its other state as JSON, so ``torch.load(..., weights_only=True)``
reads it and a checkpoint someone gave you runs none of their code when resumed. The actor
starts as a zero residual (its output layer zeroed): the perceptive trot itself, which PPO then
improves on the curriculum, after ``critic_warmup_iterations`` in which only the critic learns.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from rsl_rl.runners import OnPolicyRunner

from vamos_sim.locomotion.clock import ActiveClock
from vamos_sim.locomotion.config import EnvConfig, PPOConfig
from vamos_sim.locomotion.env import SpotVecEnv
from vamos_sim.robots.observations import OBS_DIM, check_layout, layout_hash

log = logging.getLogger(__name__)

#: Checkpoint format tag and version (checked on resume). 2: tensors plus JSON (``save``); 1 was
#: a pickled dict, which only an unpickler that runs code can read.
CHECKPOINT_FORMAT = "vamos-sim/locomotion-checkpoint"
CHECKPOINT_VERSION = 2

#: Settings a resumed run must share with its checkpoint: what the actor's outputs mean, the
#: networks' shapes and the environments the curriculum levels belong to. Any other setting
#: (curriculum, rewards, commands, PPO's step sizes) may change on resume, which fine-tunes the
#: policy; the change is logged and kept in the run's history.
FIXED_SETTINGS = (
    "env.policy_dt",
    "env.action_scale",
    "env.command_scale",
    "env.action_clip",
    "env.offset_when_walking",
    "env.stand_with_trot",
    "env.num_envs",
    "ppo.actor_hidden_dims",
    "ppo.critic_hidden_dims",
    "ppo.activation",
    "ppo.obs_normalization",
)


#: Settings a resume does not use: the initial action std (the checkpoint's std is restored) and
#: the physics threads (results do not depend on them). Not reported as changes.
NO_EFFECT = ("ppo.init_std", "env.num_threads")


def _flat(prefix: str, d: Any) -> dict[str, Any]:
    """Dotted keys of a nested dict of settings; sequences as lists (checkpoints hold JSON)."""
    d = json.loads(json.dumps(d))
    if isinstance(d, dict):
        return {k: v for key, sub in d.items() for k, v in _flat(f"{prefix}.{key}", sub).items()}
    return {prefix: list(d) if isinstance(d, (list, tuple)) else d}


def settings_changes(
    state: dict[str, Any], env_cfg: EnvConfig, ppo_cfg: PPOConfig
) -> dict[str, Any]:
    """``{"env.x.y": [checkpoint value, this run's value]}`` for every setting that differs."""
    # A setting newer than the checkpoint had its default in the checkpoint's run.
    old = _flat("env", dataclasses.asdict(EnvConfig())) | _flat(
        "ppo", dataclasses.asdict(PPOConfig())
    )
    old |= _flat("env", state["env_cfg"]) | _flat("ppo", state["ppo_cfg"])
    new = _flat("env", dataclasses.asdict(env_cfg)) | _flat("ppo", dataclasses.asdict(ppo_cfg))
    return {k: [old.get(k), v] for k, v in new.items() if old.get(k) != v and k not in NO_EFFECT}


def restore_flag(key: str, value: Any) -> str:
    """The train-policy flag that sets dotted setting ``key`` to ``value``."""
    flag = "--num-envs" if key == "env.num_envs" else "--" + key.replace("_", "-")
    if isinstance(value, bool):
        head, _, name = flag.rpartition(".")
        return flag if value else f"{head}.no-{name}"
    if isinstance(value, list):
        return f"{flag} {' '.join(str(x) for x in value)}"
    return f"{flag} {value}"


@dataclass
class Progress:
    """Running totals of a training run, carried across resumed runs."""

    iterations: int = 0
    """PPO iterations done."""
    env_steps: int = 0
    """Policy steps collected (environments x steps)."""
    physics_steps: int = 0
    """MuJoCo steps simulated."""
    active_s: float = 0.0
    """Training wall time less detected pauses, seconds."""
    cpu_s: float = 0.0
    """Process CPU time, seconds (all threads)."""
    paused_s: float = 0.0
    """Pauses detected (SIGSTOP or no CPU for over 3 s), seconds."""
    runs: int = 0
    """Training runs (a resume starts a new one)."""


class Trainer:
    """Env + rsl-rl PPO + bookkeeping."""

    def __init__(self, env_cfg: EnvConfig, ppo_cfg: PPOConfig, *, seed: int = 0) -> None:
        torch.manual_seed(seed)
        self.env_cfg, self.ppo_cfg, self.seed = env_cfg, ppo_cfg, seed
        self.env = SpotVecEnv(env_cfg)
        self.runner = OnPolicyRunner(self.env, ppo_cfg.runner_cfg(), log_dir=None, device="cpu")
        self.alg = self.runner.alg
        with torch.no_grad():  # zero residual: the policy starts as the trot
            last = self.alg.actor.mlp[-1]
            last.weight.zero_()
            last.bias.zero_()
        self.progress = Progress()
        self.history: list[dict[str, Any]] = []
        """One record per training run: its command, first iteration and changed settings."""
        self._physics0 = 0
        self._cpu0 = 0.0
        self._paused0 = 0.0
        self._ep_return = np.zeros(env_cfg.num_envs)
        self._ep_len = np.zeros(env_cfg.num_envs)
        self._finished: list[tuple[float, float]] = []
        self.obs = self.env.get_observations()

    def rollout(self) -> dict[str, float]:
        """Collect one iteration of experience; returns mean logs over its steps."""
        logs: dict[str, list[float]] = {"mean_reward": []}
        self.alg.train_mode()
        with torch.inference_mode():
            for _ in range(self.ppo_cfg.num_steps_per_env):
                actions = self.alg.act(self.obs)
                self.obs, rew, dones, extras = self.env.step(actions)
                self.alg.process_env_step(self.obs, rew, dones, extras)
                r, d = rew.numpy(), dones.numpy()
                logs["mean_reward"].append(float(r.mean()))
                self._ep_return += r
                self._ep_len += 1
                for i in np.flatnonzero(d):
                    self._finished.append((float(self._ep_return[i]), float(self._ep_len[i])))
                self._ep_return[d] = 0.0
                self._ep_len[d] = 0
                step_log: dict[str, float] = extras["log"]  # type: ignore[assignment]
                for k, v in step_log.items():
                    logs.setdefault(k, []).append(float(v))
            self.alg.compute_returns(self.obs)
        return {k: float(np.mean(v)) for k, v in logs.items()}

    def update(self) -> dict[str, float]:
        """One PPO update on the collected rollout (the critic's alone during the warm-up)."""
        warmup = self.progress.iterations < self.ppo_cfg.critic_warmup_iterations
        actor = [p for p in self.alg.actor.parameters() if p.requires_grad]
        if warmup:
            for p in actor:
                p.requires_grad_(False)
        try:
            out = {k: float(v) for k, v in self.alg.update().items() if v is not None}
        finally:
            for p in actor:
                p.requires_grad_(True)
        out["critic_warmup"] = float(warmup)
        return out

    def iteration(self, clock: ActiveClock) -> dict[str, float]:
        """Rollout + update + randomisation; updates ``progress``; returns the log line's values."""
        t0 = time.monotonic()
        info = self.rollout()
        t1 = time.monotonic()
        info.update(self.update())
        self.env.randomize()
        p = self.progress
        p.iterations += 1
        p.env_steps += self.env_cfg.num_envs * self.ppo_cfg.num_steps_per_env
        p.physics_steps = getattr(self.env, "total_physics_steps", 0) + self._physics0
        recent = self._finished[-200:]
        info["mean_episode_return"] = float(np.mean([r for r, _ in recent])) if recent else 0.0
        info["mean_episode_length"] = float(np.mean([n for _, n in recent])) if recent else 0.0
        info["collect_s"], info["learn_s"] = t1 - t0, time.monotonic() - t1
        info["steps_per_s"] = self.env_cfg.num_envs * self.ppo_cfg.num_steps_per_env / (t1 - t0)
        info["action_std"] = float(self.alg.get_policy().output_std.detach().mean())
        return info

    # --- checkpoints ---------------------------------------------------------------------------

    def state_dict(self, clock: ActiveClock) -> dict[str, Any]:
        """Everything a resumed run needs: ``model`` (rsl-rl's state dicts: tensors), ``levels``
        (the curriculum's, an array) and JSON-ready records."""
        p = dataclasses.replace(
            self.progress,
            active_s=clock.active_s,
            cpu_s=self._cpu0 + clock.cpu_s,
            paused_s=self._paused0 + clock.paused_s,
        )
        return {
            "format": CHECKPOINT_FORMAT,
            "format_version": CHECKPOINT_VERSION,
            "robot": "spot",
            "obs_dim": OBS_DIM,
            "obs_layout_hash": layout_hash(),
            "model": self.alg.save(),
            "levels": self.env.curriculum.levels.copy(),
            "progress": dataclasses.asdict(p),
            "seed": self.seed,
            "env_cfg": dataclasses.asdict(self.env_cfg),
            "ppo_cfg": dataclasses.asdict(self.ppo_cfg),
            "history": list(self.history),
        }

    def save(self, path: Path, clock: ActiveClock) -> dict[str, Any]:
        """Write the checkpoint atomically (``write_checkpoint``); returns its progress record."""
        state = self.state_dict(clock)
        write_checkpoint(path, state)
        return dict(state["progress"])

    def load(self, path: Path) -> dict[str, Any]:
        """Restore a checkpoint; returns the settings this run changes (``settings_changes``).

        Refused with a ``ValueError`` naming the setting and the flag that restores it when a
        ``FIXED_SETTINGS`` entry differs; other changes are logged (a fine-tune)."""
        state = load_checkpoint(path)
        changes = settings_changes(state, self.env_cfg, self.ppo_cfg)
        fixed = [k for k in FIXED_SETTINGS if k in changes]
        if fixed:
            raise ValueError(
                f"{path} was trained with "
                + ", ".join(f"{k}={changes[k][0]!r} (this run: {changes[k][1]!r})" for k in fixed)
                + "; resume with "
                + " ".join(restore_flag(k, changes[k][0]) for k in fixed)
                + " (these fix what the actor's outputs and weights mean)."
            )
        for k, (was, now) in changes.items():
            log.warning("resuming %s with %s = %r (the checkpoint's run: %r)", path, k, now, was)
        self.alg.load(state["model"], None, strict=True)
        if {"env.curriculum.kinds", "env.curriculum.num_levels"} & changes.keys():
            # Environments are dealt to columns in turn: the saved levels belong to other kinds.
            log.warning("the curriculum's grid changed: levels are drawn afresh, not restored")
        else:
            self.env.curriculum.set_levels(state["levels"])
        self.progress = Progress(**state["progress"])
        self._physics0 = self.progress.physics_steps
        self._cpu0 = self.progress.cpu_s
        self._paused0 = self.progress.paused_s
        self.history = list(state.get("history", []))
        return changes


def write_checkpoint(path: Path, state: dict[str, Any]) -> None:
    """Write ``state`` (``Trainer.state_dict``'s keys) atomically as a file that
    ``torch.load(..., weights_only=True)`` reads: ``{"model": tensors, "levels": tensor,
    "state_json": the rest as JSON}``."""
    rest = {k: v for k, v in state.items() if k not in ("model", "levels")}
    blob = {
        "model": state["model"],
        "levels": torch.from_numpy(np.ascontiguousarray(state["levels"])),
        "state_json": json.dumps(rest, sort_keys=True),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    torch.save(blob, tmp)
    os.replace(tmp, path)


def load_checkpoint(path: Path) -> dict[str, Any]:
    """A checkpoint's dict (``Trainer.state_dict``'s keys), read with ``weights_only=True``
    (no code runs); refused with a message naming the mismatch when it is not a checkpoint of
    this format, or was written for another robot or observation layout."""
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise
    except Exception:  # torch raises many kinds for a file it refuses
        # weights_only refuses anything but tensors and plain containers (format 1's pickled
        # numpy arrays, a crafted object) before it runs any of it.
        raise ValueError(
            f"{path} cannot be read as a vamos-sim locomotion checkpoint of format "
            f"{CHECKPOINT_VERSION} (tensors and JSON, read without running code): it is "
            "damaged, a format-1 pickle, or not a checkpoint."
        ) from None
    try:
        state = json.loads(blob["state_json"])
        state["model"], state["levels"] = blob["model"], blob["levels"].numpy()
    except (KeyError, TypeError, ValueError, AttributeError):
        raise ValueError(
            f"{path} is not a vamos-sim locomotion checkpoint ({CHECKPOINT_FORMAT})."
        ) from None
    if state.get("format") != CHECKPOINT_FORMAT or state.get("format_version") != (
        CHECKPOINT_VERSION
    ):
        raise ValueError(
            f"{path} is not a vamos-sim locomotion checkpoint ({CHECKPOINT_FORMAT}, "
            f"version {CHECKPOINT_VERSION})."
        )
    if state.get("robot") != "spot":
        raise ValueError(f"{path} was trained for robot {state.get('robot')!r}, not 'spot'.")
    check_layout(path, state)
    return state
