"""What PPO's exploration noise costs the residual-trot policy, measured in the training env.

    .venv/bin/python scripts/policy_noise_check.py [--policy DIR] [--level 4] [--noise 0]
        [--joint-scale 1] [--command-scale 1] [--action-scale 0.2] [--offset-when-walking]

Runs ``SpotVecEnv`` on its two stairs kinds (pyramid: walking out goes down; inverted: up) at
one curriculum level (level 4 of 6: 0.152 m rise), with label-shaped episodes (0.5 s settle,
then 1 m/s along the start heading with heading hold, 3 s) and no randomisation (friction 1, no
payload, no pushes, no observation noise), for ``--steps`` policy steps of ``--envs``
environments. The actions are the policy's (``--policy``: an exported folder; default none, the
zero residual: the perceptive trot itself) plus Gaussian noise of std ``--noise`` (in action
units, as the PPO actor's std), scaled by ``--joint-scale`` on the 12 joint offsets and by
``--command-scale`` on the 3 command offsets. Prints, per kind, the episodes that ended and the
share of them ended by a fall or a stall (the labels' failures) rather than the time-out.
"""

from __future__ import annotations

import platform
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import tyro

from vamos_sim.locomotion.config import (
    CommandConfig,
    CurriculumConfig,
    EnvConfig,
    RandomizationConfig,
)
from vamos_sim.locomotion.env import SpotVecEnv
from vamos_sim.robots.learned import load_actor


@dataclass(frozen=True, kw_only=True)
class Args:
    """Noise-sensitivity check of a residual-trot policy (see the module docstring)."""

    policy: Path | None = None
    """Exported policy folder (policy.npz + manifest.json); None: the zero residual, the trot."""
    level: int = 4
    """Curriculum level of the stairs tiles (rise 0.04 + 0.14 * level / 5 m)."""
    noise: float = 0.0
    """Std of the Gaussian noise added to every action, action units."""
    joint_scale: float = 1.0
    """Factor on the noise of the 12 joint offsets."""
    command_scale: float = 1.0
    """Factor on the noise of the 3 command offsets."""
    action_scale: float = 0.2
    """EnvConfig.action_scale, rad per action unit (the policy's manifest says which)."""
    offset_when_walking: bool = False
    """EnvConfig.offset_when_walking (the policy's manifest says which)."""
    envs: int = 96
    """Environments."""
    steps: int = 525
    """Policy steps (3 episodes of 3.5 s)."""
    seed: int = 0
    """Seed of the starts, commands and noise."""


def main(a: Args) -> None:
    """Run and print."""
    cfg = EnvConfig(
        num_envs=a.envs,
        episode_s=3.5,
        num_threads=1,
        seed=a.seed,
        action_scale=a.action_scale,
        offset_when_walking=a.offset_when_walking,
        curriculum=CurriculumConfig(
            kinds=("stairs_pyramid", "stairs_inverted"), adaptive=False, min_level=a.level
        ),
        commands=CommandConfig(
            nominal_fraction=1.0,
            zero_fraction=0.0,
            heading_fraction=1.0,
            resample_s=10.0,
            forward_fraction=1.0,
        ),
        randomization=RandomizationConfig(
            friction=(1.0, 1.0), payload_kg=(0.0, 0.0), push_vel=0.0, obs_noise=0.0
        ),
    )
    torch.manual_seed(a.seed)
    actor = load_actor(a.policy)[0] if a.policy else None
    scale = torch.tensor([a.joint_scale] * 12 + [a.command_scale] * 3) * a.noise
    env = SpotVecEnv(cfg)
    ended, failed = np.zeros(2), np.zeros(2)
    t0 = time.perf_counter()
    try:
        obs = env.get_observations()
        for _ in range(a.steps):
            with torch.inference_mode():
                act = actor(obs["policy"]) if actor is not None else torch.zeros(a.envs, 15)
                act = act + scale * torch.randn(a.envs, 15)
            obs, _, done, extras = env.step(act)
            timeout = extras["time_outs"].numpy()  # type: ignore[attr-defined]
            for i in np.flatnonzero(done.numpy()):
                k = env.curriculum.kinds[i]
                ended[k] += 1
                failed[k] += not timeout[i]
    finally:
        env.close()
    print(
        f"policy {a.policy or 'trot (zero residual)'}, level {a.level}, noise {a.noise} "
        f"(joints x{a.joint_scale}, command x{a.command_scale}), action scale {a.action_scale}, "
        f"offset when walking {a.offset_when_walking}; {platform.node()}, "
        f"{time.perf_counter() - t0:.0f} s"
    )
    for k, name in enumerate(("stairs_pyramid", "stairs_inverted")):
        share = failed[k] / max(ended[k], 1)
        print(f"  {name}: {int(ended[k])} episodes, fall or stall {share:.3f}")


if __name__ == "__main__":
    main(tyro.cli(Args))
