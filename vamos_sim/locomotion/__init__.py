"""Learned locomotion for the Spot-proxy: PPO (rsl-rl-lib) on a terrain curriculum.

Public API::

    SpotVecEnv, EnvConfig          the rsl-rl VecEnv on the native engine (env.py, config.py)
    PPOConfig                      the OnPolicyRunner config, built and checked from one dataclass
    Trainer                        rollout / update / checkpoints (train.py)
    export_policy                  a checkpoint -> policies/spot_proxy (policy.py); the robot layer
                                   runs it (``vamos_sim.robots.learned``)

The policy is a residual on the perceptive trot (``vamos_sim.robots.residual``): a zero
residual is the trot itself, so training starts at the trot's level instead of from scratch.
Heavy imports (torch, rsl-rl) happen in the submodules, not here.
"""
