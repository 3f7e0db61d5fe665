"""Configs of the Spot-proxy locomotion training: one frozen dataclass per component.

Units are SI (metres, seconds, radians) throughout. Defaults follow Rudin et al. 2022 ("Learning
to walk in minutes", legged_gym's rough-terrain task) where a value carries over, and say why
where it does not (a 2-core CPU budget, a residual action around the perceptive trot).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

from vamos_sim.data.labels import LabelConfig

#: Columns of the curriculum grid, one terrain kind each (``tiles.TILE_KINDS`` builds them).
TileKind = Literal[
    "rolling", "slope_pyramid", "stairs_pyramid", "stairs_inverted", "mounds", "irregular_stairs"
]


def _check(owner: str, checks: dict[str, bool], obj: object) -> None:
    """Raise a ``ValueError`` naming the first field of ``obj`` whose check failed."""
    for name, ok in checks.items():
        if not ok:
            raise ValueError(
                f"{owner}.{name}={getattr(obj, name)!r} is out of range; see the field's docstring."
            )


@dataclass(frozen=True, kw_only=True)
class CurriculumConfig:
    """The terrain grid: rows = difficulty levels, columns = kinds (legged_gym's layout)."""

    kinds: tuple[TileKind, ...] = (
        "rolling",
        "slope_pyramid",
        "stairs_pyramid",
        "stairs_inverted",
        "mounds",
        "irregular_stairs",
    )
    """One column per entry. Pyramid stairs have the top in the tile centre (walking out goes
    down), inverted ones the bottom (walking out goes up), as legged_gym's pyramid stairs. A kind
    may repeat: each entry is a column of its own terrains, and environments are dealt to columns
    in turn, so a kind named twice gets twice the share of environments."""
    num_levels: int = 6
    """Rows of the grid; row ``r`` has difficulty ``r / (num_levels - 1)``."""
    tile_size_m: float = 8.0
    """Edge of one square tile, metres."""
    border_m: float = 3.0
    """Flat border around the grid, metres (episodes end when the base leaves the grid)."""
    cell_size_m: float = 0.05
    """Heightfield cell, metres: the data set's (the trot was tuned on 0.05 m cells)."""
    max_init_level: int = 2
    """New environments start on a uniformly random level in ``[0, max_init_level]``."""
    min_level: int = 0
    """With ``adaptive`` off, levels are drawn uniformly in ``[min_level, num_levels)``: the
    easy rows leave the draw (the acceptance scenes' 0.15 m stairs are level 4 of 6). Above 0
    only with ``adaptive`` off (the adaptive rule moves levels by distance walked)."""
    promote_fraction: float = 0.5
    """Promote when the episode walked farther than this fraction of the tile edge."""
    demote_fraction: float = 0.5
    """Demote when the episode walked less than this fraction of the commanded distance."""
    adaptive: bool = True
    """Promote and demote by distance walked (legged_gym's ``curriculum=True``); False: every
    episode starts on a uniformly random level (legged_gym's ``curriculum=False``). A residual
    that starts as the trot already walks most of the grid, and the adaptive rule kept it on the
    stairs tiles' levels 1-2 (rise <= 0.10 m) where it never met the 0.15 m steps it fails on."""
    seed: int = 0
    """Seed of the grid's terrains."""

    def __post_init__(self) -> None:
        _check(
            "CurriculumConfig",
            {
                "kinds": len(self.kinds) >= 1,
                "num_levels": self.num_levels >= 1,
                "tile_size_m": 2.0 <= self.tile_size_m <= 20.0,
                "border_m": self.border_m >= 0.0,
                "cell_size_m": 0.01 <= self.cell_size_m <= 0.2,
                "max_init_level": 0 <= self.max_init_level < self.num_levels,
                "min_level": 0 <= self.min_level < self.num_levels
                and (self.min_level == 0 or not self.adaptive),
                "promote_fraction": 0.0 < self.promote_fraction <= 1.0,
                "demote_fraction": 0.0 <= self.demote_fraction < 1.0,
                "seed": self.seed >= 0,
            },
            self,
        )


@dataclass(frozen=True, kw_only=True)
class CommandConfig:
    """Velocity commands. The planar command is held in the world frame and turned into the
    body frame every step, exactly as ``SpotController`` does for the data set."""

    nominal_speed: float = 1.0
    """The data set's command speed, m/s (a unit vector at 1 m/s)."""
    nominal_fraction: float = 0.6
    """Share of commands at exactly ``nominal_speed`` (direction: ``forward_fraction``)."""
    zero_fraction: float = 0.1
    """Share of episodes commanded to stand still throughout."""
    forward_fraction: float = 0.0
    """Share of moving commands along the heading the robot had at its reset (the labels'
    rule: ``label_rollouts`` commands the start heading); the rest point in a uniformly random
    direction (the closed loop also walks sideways)."""
    max_speed: float = 1.2
    """Other commands: speed uniform in [0, max_speed], m/s (direction: ``forward_fraction``)."""
    settle_s: float = 0.5
    """Every episode begins with a zero command for this long (the data set's settle phase)."""
    heading_fraction: float = 0.7
    """Share of commands whose yaw rate holds the start heading (``SpotController``'s rule);
    the rest command a constant yaw rate uniform in +-``max_yaw_rate``."""
    max_yaw_rate: float = 1.0
    """rad/s; also the clip of the heading-hold yaw rate."""
    heading_gain: float = 1.0
    """Heading hold: yaw rate = clip(gain * (heading - yaw)), 1/s (``SpotController``'s)."""
    resample_s: float = 4.0
    """A new command is drawn after this long (and at every reset), seconds."""

    def __post_init__(self) -> None:
        _check(
            "CommandConfig",
            {
                "nominal_speed": self.nominal_speed > 0,
                "nominal_fraction": 0 <= self.nominal_fraction <= 1,
                "zero_fraction": 0 <= self.zero_fraction <= 1,
                "forward_fraction": 0 <= self.forward_fraction <= 1,
                "max_speed": self.max_speed > 0,
                "settle_s": self.settle_s >= 0,
                "heading_fraction": 0 <= self.heading_fraction <= 1,
                "max_yaw_rate": self.max_yaw_rate >= 0,
                "heading_gain": self.heading_gain >= 0,
                "resample_s": self.resample_s > 0,
            },
            self,
        )


@dataclass(frozen=True, kw_only=True)
class RandomizationConfig:
    """Domain randomisation. Friction and payload are per model bucket (environments are split
    into ``num_buckets`` groups, each with its own ``MjModel`` copy), redrawn every iteration."""

    num_buckets: int = 4
    """Model copies with their own friction and payload."""
    friction: tuple[float, float] = (0.5, 1.25)
    """Terrain sliding friction range (legged_gym rough: 0.5-1.25)."""
    payload_kg: tuple[float, float] = (-2.0, 5.0)
    """Mass added to the torso, kg (legged_gym: -1..1 kg on ANYmal's 35 kg; Spot carries
    payloads)."""
    push_interval_s: float = 6.0
    """Seconds between pushes of an environment (legged_gym: 15 s on 20 s episodes)."""
    push_vel: float = 0.5
    """Largest planar velocity kick of a push, m/s (legged_gym: 1 m/s)."""
    obs_noise: float = 1.0
    """Scale of the observation noise (0 disables it); per-term levels in ``observations``."""

    def __post_init__(self) -> None:
        _check(
            "RandomizationConfig",
            {
                "num_buckets": self.num_buckets >= 1,
                "friction": 0 < self.friction[0] <= self.friction[1],
                "payload_kg": self.payload_kg[0] <= self.payload_kg[1],
                "push_interval_s": self.push_interval_s > 0,
                "push_vel": self.push_vel >= 0,
                "obs_noise": self.obs_noise >= 0,
            },
            self,
        )


@dataclass(frozen=True, kw_only=True)
class RewardConfig:
    """Reward scales (each term is multiplied by its scale and the policy step ``dt``, as in
    legged_gym). Names match ``rewards.REWARD_TERMS``."""

    tracking_lin_vel: float = 1.0
    """exp(-|v_cmd - v_xy|^2 / sigma) (legged_gym 1.0)."""
    tracking_ang_vel: float = 0.5
    """exp(-(w_cmd - w_z)^2 / sigma) (legged_gym 0.5)."""
    tracking_sigma: float = 0.25
    """(m/s)^2 of the tracking kernels (legged_gym 0.25)."""
    progress: float = 0.0
    """Speed along the command as a fraction of ``min(|command|, progress_cap_mps)``, clipped to
    [0, 1] (``rewards.progress_term``; not in legged_gym). The labels score survival and
    progress, not pace: a tracking kernel pays for every m/s up to the command, and the
    residual bought the pace back down stairs where the trot slows for a reason."""
    progress_cap_mps: float = 0.7
    """Speed past which ``progress`` pays no more, m/s (the labels ask for half the command's
    displacement, 0.5 m/s over 3 s, and 0.3 m/s at every step)."""
    lin_vel_z: float = -2.0
    """Vertical base velocity squared (legged_gym -2)."""
    ang_vel_xy: float = -0.05
    """Roll / pitch rate squared (legged_gym -0.05)."""
    orientation: float = -1.0
    """|projected gravity_xy|^2 (legged_gym rough: 0; the labels count tilt past 45 deg as a
    fall, so tilt is discouraged)."""
    torques: float = -1e-5
    """|tau|^2 of the position actuators, N^2 m^2 (legged_gym -1e-5)."""
    dof_acc: float = -2.5e-7
    """|qdd|^2 (legged_gym -2.5e-7)."""
    action_rate: float = -0.01
    """|a_t - a_{t-1}|^2 (legged_gym -0.01)."""
    residual: float = -0.02
    """|a|^2: keep the residual small unless it pays (not in legged_gym)."""
    alive: float = 0.0
    """Paid every step the robot has not fallen (not in legged_gym's rough task; walk-these-ways
    pays survival). The labels score survival, not tracking: three runs that paid tracking every
    step and charged a fall once (even at -100) bought tracking with falls."""
    termination: float = -10.0
    """Once, on a fall (legged_gym 0; here falls end the labels' rollouts)."""

    def __post_init__(self) -> None:
        _check(
            "RewardConfig",
            {
                "tracking_sigma": self.tracking_sigma > 0,
                "progress_cap_mps": self.progress_cap_mps > 0,
            },
            self,
        )


#: The labels' rules (``vamos_sim.data.labels``) as the training env applies them: the labels'
#: thresholds (tilt 45 deg, vz -1 m/s, progress 0.3 m/s after 0.5 s) with an instantaneous
#: velocity (no 0.2 s window: episodes reset at once), a 0.5 m margin to the grid's edge (a time-
#: out, not a failure) and the stall tested only for commands over 0.5 m/s (slow and zero
#: commands are trained too). The values the shipped policy was trained with.
TRAINING_TERMINATIONS = LabelConfig(
    wall_window_s=0.0, off_map_margin_m=0.5, wall_min_command_mps=0.5
)


@dataclass(frozen=True, kw_only=True)
class EnvConfig:
    """The training environment."""

    num_envs: int = 128
    """Environments stepped together (a persistent batch on the native engine)."""
    episode_s: float = 8.0
    """Time-out, seconds (legged_gym 20 s; shorter here, so that more episodes start from the
    standing, settle-phase states the data set starts from)."""
    policy_dt: float = 0.02
    """Seconds between policy actions (50 Hz; the trot runs at 100 Hz under it)."""
    action_scale: float = 0.2
    """Joint-target residual per unit action, rad (legged_gym: 0.25 on absolute targets)."""
    command_scale: tuple[float, float, float] = (0.5, 0.3, 0.5)
    """Trot-command residual per unit action: vx, vy (m/s), yaw rate (rad/s)."""
    action_clip: float = 5.0
    """Actions are clipped to +-this before scaling."""
    offset_when_walking: bool = False
    """The command offsets apply only while the command walks (``residual.offset_command``):
    a standing robot (the settle phase) is not made to step by them."""
    stand_with_trot: bool = False
    """The joint offsets apply only while the command walks too (``residual.joint_offsets``):
    the trot alone holds a stand. The shipped policy runs with it (its manifest's
    ``action.stand_with_trot``) but was trained without it."""
    num_threads: int = 2
    """Native physics threads."""
    terminations: LabelConfig = field(default_factory=lambda: TRAINING_TERMINATIONS)
    """The labels' termination rules as training applies them (``TRAINING_TERMINATIONS``)."""
    fall_vz_grace_s: float = 0.3
    """The fall's vertical-speed test starts this many seconds into an episode (a placed robot
    settles onto the ground first); the tilt test applies at once."""
    min_base_height_m: float = 0.18
    """Terminate when the base is this close to the ground under it (body contact), metres."""
    seed: int = 0
    """Seed of commands, resets, randomisation and noise."""
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    """The terrain grid."""
    commands: CommandConfig = field(default_factory=CommandConfig)
    """Velocity commands."""
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)
    """Domain randomisation."""
    rewards: RewardConfig = field(default_factory=RewardConfig)
    """Reward scales."""

    def __post_init__(self) -> None:
        _check(
            "EnvConfig",
            {
                "num_envs": self.num_envs >= 1,
                "episode_s": self.episode_s > self.policy_dt,
                "policy_dt": self.policy_dt > 0,
                "action_scale": self.action_scale > 0,
                "action_clip": self.action_clip > 0,
                "num_threads": self.num_threads >= 1,
                "seed": self.seed >= 0,
                # A standing command offset into a walk would walk the trot without the joint
                # offsets: the two rules go together.
                "stand_with_trot": not self.stand_with_trot or self.offset_when_walking,
            },
            self,
        )

    @property
    def max_episode_length(self) -> int:
        """Policy steps per episode."""
        return round(self.episode_s / self.policy_dt)


@dataclass(frozen=True, kw_only=True)
class PPOConfig:
    """rsl-rl-lib 5.x ``OnPolicyRunner`` settings (legged_gym's PPO values unless noted)."""

    num_steps_per_env: int = 24
    """Rollout length per iteration (legged_gym 24)."""
    actor_hidden_dims: tuple[int, ...] = (256, 128, 64)
    """Actor MLP (legged_gym rough: 512, 256, 128; smaller for the CPU and a small checkpoint)."""
    critic_hidden_dims: tuple[int, ...] = (256, 128, 64)
    """Critic MLP."""
    activation: str = "elu"
    """Hidden activation (legged_gym elu)."""
    init_std: float = 0.15
    """Initial action std (legged_gym 1.0 on absolute targets). The residual starts at the trot,
    and white joint-target noise trips the trot: measured on level-0 tiles, 6 s, 96 robots,
    std 0.3 (0.06 rad) fell 4-8x more often than no noise; 0.15 (0.03 rad) as often."""
    learning_rate: float = 1e-3
    """Adam step size, adapted to ``desired_kl`` (legged_gym 1e-3)."""
    num_learning_epochs: int = 5
    """Epochs per iteration (legged_gym 5)."""
    num_mini_batches: int = 4
    """Mini-batches per epoch (legged_gym 4)."""
    clip_param: float = 0.2
    """PPO ratio clip (legged_gym 0.2)."""
    gamma: float = 0.99
    """Discount per policy step (legged_gym 0.99)."""
    lam: float = 0.95
    """GAE lambda (legged_gym 0.95)."""
    entropy_coef: float = 0.001
    """Entropy bonus (legged_gym 0.01). Smaller: exploration noise trips the trot, and at 0.005
    the action std grew 0.150 -> 0.166 in 100 iterations of the first run."""
    desired_kl: float = 0.01
    """Target KL of the adaptive schedule (legged_gym 0.01)."""
    max_grad_norm: float = 1.0
    """Gradient clip (legged_gym 1.0)."""
    obs_normalization: bool = True
    """Empirical observation normalisation in actor and critic."""
    critic_warmup_iterations: int = 0
    """Iterations of a fresh run in which only the critic learns (the actor stays the trot): a
    random critic's advantages otherwise move a warm-started actor at random before they mean
    anything."""

    def __post_init__(self) -> None:
        _check(
            "PPOConfig",
            {
                "num_steps_per_env": self.num_steps_per_env >= 2,
                "actor_hidden_dims": len(self.actor_hidden_dims) >= 1,
                "critic_hidden_dims": len(self.critic_hidden_dims) >= 1,
                "activation": self.activation in ("elu", "relu", "tanh", "selu", "lrelu"),
                "init_std": self.init_std > 0,
                "learning_rate": self.learning_rate > 0,
                "num_learning_epochs": self.num_learning_epochs >= 1,
                "num_mini_batches": self.num_mini_batches >= 1,
                "clip_param": self.clip_param > 0,
                "gamma": 0 < self.gamma <= 1,
                "lam": 0 < self.lam <= 1,
                "entropy_coef": self.entropy_coef >= 0,
                "desired_kl": self.desired_kl > 0,
                "max_grad_norm": self.max_grad_norm > 0,
                "critic_warmup_iterations": self.critic_warmup_iterations >= 0,
            },
            self,
        )

    def runner_cfg(self) -> dict[str, Any]:
        """The ``OnPolicyRunner`` train_cfg dict, complete (rsl-rl's ``class_name`` strings are
        checked here, not late inside the runner)."""
        cfg: dict[str, Any] = {
            "num_steps_per_env": self.num_steps_per_env,
            "save_interval": 1_000_000,  # checkpoints are written by vamos_sim.locomotion.train
            "obs_groups": {"actor": ["policy"], "critic": ["critic"]},
            "algorithm": {
                "class_name": "PPO",
                "num_learning_epochs": self.num_learning_epochs,
                "num_mini_batches": self.num_mini_batches,
                "clip_param": self.clip_param,
                "gamma": self.gamma,
                "lam": self.lam,
                "value_loss_coef": 1.0,
                "entropy_coef": self.entropy_coef,
                "learning_rate": self.learning_rate,
                "max_grad_norm": self.max_grad_norm,
                "use_clipped_value_loss": True,
                "schedule": "adaptive",
                "desired_kl": self.desired_kl,
            },
            "actor": {
                "class_name": "MLPModel",
                "hidden_dims": list(self.actor_hidden_dims),
                "activation": self.activation,
                "obs_normalization": self.obs_normalization,
                "distribution_cfg": {
                    "class_name": "GaussianDistribution",
                    "init_std": self.init_std,
                },
            },
            "critic": {
                "class_name": "MLPModel",
                "hidden_dims": list(self.critic_hidden_dims),
                "activation": self.activation,
                "obs_normalization": self.obs_normalization,
            },
            "multi_gpu": None,
        }
        check_runner_cfg(cfg)
        return cfg


def check_runner_cfg(cfg: dict[str, Any]) -> None:
    """Resolve every ``class_name`` of an rsl-rl train_cfg now, with an error naming it."""
    from rsl_rl.utils import resolve_callable

    for key in ("algorithm", "actor", "critic"):
        name = cfg[key]["class_name"]
        try:
            resolve_callable(name)
        except (ImportError, AttributeError, ValueError) as exc:
            raise ValueError(f"rsl-rl {key} class_name {name!r} does not resolve: {exc}") from None
    dist = cfg["actor"].get("distribution_cfg")
    if not dist:
        raise ValueError("the actor needs a distribution_cfg (rsl-rl fails late without one).")
    resolve_callable(dist["class_name"])
    for key in ("num_steps_per_env", "save_interval", "obs_groups"):
        if key not in cfg:
            raise ValueError(f"rsl-rl train_cfg lacks {key!r}.")
