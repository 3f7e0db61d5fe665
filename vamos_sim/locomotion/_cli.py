"""``vamos-sim train-policy`` and ``vamos-sim eval-policy``: configs and one ``run`` each."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import logging
import math
import os
import shutil
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import torch

from vamos_sim.errors import UserError
from vamos_sim.locomotion.clock import ActiveClock
from vamos_sim.locomotion.config import EnvConfig, PPOConfig
from vamos_sim.logs import progress
from vamos_sim.outputs import prepare_output, write_json, write_manifest

log = logging.getLogger(__name__)

#: Where the committed, resumable training state lives (small: actor, critic, optimiser).
DEFAULT_STATE_DIR = Path("policies/spot_proxy/train_state")


@dataclass(frozen=True, kw_only=True)
class TrainPolicyConfig:
    """Train the Spot-proxy's residual-trot policy with PPO (rsl-rl-lib) on the curriculum."""

    robot: Literal["spot"] = "spot"
    """Robot to train (only the Spot-proxy walks on a learned policy)."""
    out: Path
    """Run directory: checkpoint.pt, progress.json, train.log (git-ignored under runs/)."""
    iterations: int = 2000
    """PPO iterations to run in this invocation (on top of a resumed run's)."""
    num_envs: int = 128
    """Parallel environments."""
    resume: bool = False
    """Continue from OUT/checkpoint.pt, else from STATE_DIR/checkpoint.pt."""
    seed: int = 0
    """Seed of the environments and the networks."""
    num_threads: int = 2
    """Native physics threads (torch always gets one)."""
    checkpoint_minutes: float = 10.0
    """Write the checkpoint (and copy it to STATE_DIR) this often, wall-clock minutes."""
    state_dir: Path | None = DEFAULT_STATE_DIR
    """Where a copy of the latest checkpoint and progress.json go (committed to the repository so
    that the next session resumes); None: nowhere. A run that does not continue the checkpoint
    already there (a fresh run, or one resumed below its iteration count) leaves it alone."""
    max_active_hours: float | None = None
    """Stop once the run's total active training time (all resumed runs) reaches this."""
    env: EnvConfig = field(default_factory=EnvConfig)
    """Environment settings (num_envs, num_threads and seed above override theirs)."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    """PPO settings."""


#: The run directory's manifest format.
RUN_FORMAT, RUN_VERSION = "vamos-sim policy training run", 1
#: Files a training run writes in OUT.
RUN_FILES = ("checkpoint.pt", "progress.json", "train.log")


def run_train(cfg: TrainPolicyConfig) -> int:
    """Train; returns an exit code (2 for a user error, one line on stderr)."""
    if cfg.iterations < 0 or cfg.num_envs < 1:
        raise UserError(
            f"--iterations must be >= 0 and --num-envs >= 1, got {cfg.iterations} and "
            f"{cfg.num_envs}."
        )
    out = cfg.out
    ckpt = out / "checkpoint.pt"
    source = None
    if cfg.resume:
        looked = [ckpt] + ([cfg.state_dir / "checkpoint.pt"] if cfg.state_dir else [])
        source = next((p for p in looked if p.is_file()), None)
        if source is None:
            raise UserError(
                f"--resume: no checkpoint at {' or '.join(str(p) for p in looked)}; train "
                "without --resume first."
            )
    elif ckpt.exists():
        raise UserError(f"{ckpt} exists: pass --resume to continue it, or choose another --out.")
    prepare_output(out, RUN_FORMAT, force=False, owned=RUN_FILES, changes=lambda m: None)
    write_manifest(out, RUN_FORMAT, RUN_VERSION, robot=cfg.robot, seed=cfg.seed)
    handler = logging.FileHandler(out / "train.log")
    handler.setFormatter(logging.Formatter("%(asctime)s %(message)s"))
    logging.getLogger("vamos_sim").addHandler(handler)
    # rsl-rl prints its configuration (observation sets, actor, critic: ~30 lines) to stdout:
    # those lines go to train.log alone, so the command's stdout holds only what it prints.
    library = logging.getLogger(RSL_RL_LOGGER)
    library.propagate = False
    library.setLevel(logging.INFO)
    library.addHandler(handler)
    stream = _LinesToLog(library)
    try:
        with contextlib.redirect_stdout(stream):
            return _train(cfg, source)
    finally:
        stream.flush()
        logging.getLogger("vamos_sim").removeHandler(handler)
        library.removeHandler(handler)
        handler.close()


#: The logger rsl-rl's own prints go to (only train.log's handler is on it).
RSL_RL_LOGGER = "vamos_sim.locomotion.rsl_rl"


class _LinesToLog(io.TextIOBase):
    """A text stream whose complete lines become INFO records of ``logger`` (blank ones
    dropped): where ``print`` goes while rsl-rl runs."""

    def __init__(self, logger: logging.Logger) -> None:
        self.logger, self.pending = logger, ""

    def writable(self) -> bool:
        return True

    def write(self, text: str) -> int:
        *lines, self.pending = (self.pending + text).split("\n")
        for line in lines:
            if line.strip():
                self.logger.info("rsl-rl: %s", line.rstrip())
        return len(text)

    def flush(self) -> None:
        if self.pending.strip():
            self.logger.info("rsl-rl: %s", self.pending.rstrip())
        self.pending = ""


def _train(cfg: TrainPolicyConfig, source: Path | None) -> int:
    """The training run of :func:`run_train` (``OUT`` prepared, ``source`` the checkpoint to
    resume or None)."""
    from vamos_sim.locomotion.train import Trainer

    out = cfg.out
    # One torch thread: on 2 shared cores, 2 OpenMP threads made a PPO update 35x slower
    # (12 s against 0.33 s; the threads spin-wait while the other engineers' jobs hold the cores).
    torch.set_num_threads(1)
    env_cfg = dataclasses.replace(
        cfg.env, num_envs=cfg.num_envs, num_threads=cfg.num_threads, seed=cfg.seed
    )
    trainer = Trainer(env_cfg, cfg.ppo, seed=cfg.seed)
    changes: dict[str, object] = {}
    if source is not None:
        changes = trainer.load(source)  # a mismatched checkpoint is a ValueError naming it
        log.info("resumed from %s at iteration %d", source, trainer.progress.iterations)
        if not trainer.history:  # a checkpoint from before runs kept their history
            one_run = trainer.progress.runs <= 1  # else progress.json names only the last run
            trainer.history.append(
                {
                    "command": _recorded_command(source) if one_run else "unknown",
                    "from_iteration": 0,
                }
            )
    trainer.progress.runs += 1
    mirror = _mirrors_state(cfg.state_dir, trainer.progress.iterations if source else None)
    command = " ".join(["vamos-sim", *sys.argv[1:]]) if sys.argv else "vamos-sim train-policy"
    trainer.history.append(
        {"command": command, "from_iteration": trainer.progress.iterations, "changed": changes}
    )
    clock = ActiveClock(offset_s=trainer.progress.active_s)
    stop = {"now": False}

    def _graceful(signum: int, frame: object) -> None:
        stop["now"] = True

    signal.signal(signal.SIGTERM, _graceful)
    signal.signal(signal.SIGINT, _graceful)
    last_save = time.monotonic()
    bar = progress(cfg.iterations, desc="train-policy", unit="iteration")
    try:
        for _ in range(cfg.iterations):
            info = trainer.iteration(clock)
            bar.update()
            p = trainer.progress
            log.info(
                "it %d  steps %d  active %.0f s  return %.3f  len %.0f  level %.2f  falls %.4f  "
                "sps %.0f  std %.3f  vloss %.4f",
                p.iterations,
                p.env_steps,
                clock.active_s,
                info["mean_episode_return"],
                info["mean_episode_length"],
                info.get("Curriculum/mean_level", 0.0),
                info.get("Episode/fall_rate", 0.0),
                info["steps_per_s"],
                info["action_std"],
                info.get("value_function", info.get("value", 0.0)),
            )
            if p.iterations % 10 == 0:
                log.info(
                    "  per kind (level / falls per 1000 steps): %s",
                    "  ".join(
                        f"{k}: {info.get(f'Curriculum/level_{k}', 0.0):.2f} / "
                        f"{1000 * info.get(f'Episode/fall_rate_{k}', 0.0):.1f}"
                        for k in dict.fromkeys(trainer.env.grid.kinds)
                    ),
                )
            due = time.monotonic() - last_save > 60 * cfg.checkpoint_minutes
            over = (
                cfg.max_active_hours is not None and clock.active_s >= 3600 * cfg.max_active_hours
            )
            if due or over or stop["now"]:
                _save(trainer, clock, out, mirror, command, info)
                last_save = time.monotonic()
            if over or stop["now"]:
                break
        else:
            _save(trainer, clock, out, mirror, command, {})
    finally:
        bar.close()
        clock.close()
        trainer.env.close()
    return 0


def _mirrors_state(state_dir: Path | None, resumed_at: int | None) -> Path | None:
    """Where this run's checkpoints are copied: ``state_dir`` when the run continues what is
    there (it is empty, or the run resumed at or beyond its iteration count), else nowhere, with
    one warning. A fresh or short run never overwrites another run's committed state."""
    if state_dir is None or not (state_dir / "checkpoint.pt").exists():
        return state_dir
    try:
        held = int(json.loads((state_dir / "progress.json").read_text())["iterations"])
    except (OSError, ValueError, KeyError, TypeError):
        held = None
    if resumed_at is not None and held is not None and resumed_at >= held:
        return state_dir
    log.warning(
        "%s holds another run's checkpoint (iteration %s): this run does not copy its "
        "checkpoints there; resume that run with --resume, or pass --state-dir.",
        state_dir,
        held,
    )
    return None


def _recorded_command(checkpoint: Path) -> str:
    """The command in the ``progress.json`` beside ``checkpoint`` ("unknown" without one)."""
    try:
        return str(json.loads((checkpoint.parent / "progress.json").read_text())["command"])
    except (OSError, ValueError, KeyError):
        return "unknown"


def _save(
    trainer: object,
    clock: ActiveClock,
    out: Path,
    state_dir: Path | None,
    command: str,
    info: dict[str, float],
) -> None:
    from vamos_sim.locomotion.train import Trainer

    assert isinstance(trainer, Trainer)
    progress = trainer.save(out / "checkpoint.pt", clock)
    record = {
        "format": "vamos-sim/locomotion-progress",
        "format_version": 1,
        "command": command,
        "history": trainer.history,
        "updated_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        **progress,
        "last_iteration_log": {k: v for k, v in info.items() if math.isfinite(v)},
        "mean_level": float(trainer.env.curriculum.levels.mean()),
    }
    write_json(out / "progress.json", record)
    if state_dir is not None:
        state_dir.mkdir(parents=True, exist_ok=True)
        for name in ("checkpoint.pt", "progress.json"):
            shutil.copyfile(out / name, state_dir / f"{name}.tmp")
            os.replace(state_dir / f"{name}.tmp", state_dir / name)
    log.info(
        "checkpoint: iteration %d, %d env steps, %.0f active s",
        progress["iterations"],
        progress["env_steps"],
        progress["active_s"],
    )


@dataclass(frozen=True, kw_only=True)
class EvalPolicyConfig:
    """Evaluate Spot controllers per terrain kind and difficulty (up and down), through
    label_rollouts, side by side in one run."""

    robot: Literal["spot"] = "spot"
    """Robot to evaluate."""
    episodes: int = 100
    """Rollouts per scene and controller."""
    controllers: tuple[Literal["policy", "trot"], ...] = ("policy", "trot")
    """The shipped learned policy (policies/spot_proxy) and / or the perceptive trot."""
    scenes: tuple[str, ...] = ()
    """Scene names to run (default: all; see vamos_sim.locomotion.evaluate.SCENES)."""
    json: bool = False
    """Print the figures as JSON instead of a table."""
    seed: int = 0
    """Seed of the terrains and starts (the same for every controller)."""


def run_eval(cfg: EvalPolicyConfig) -> int:
    """Print success and velocity-tracking error per scene and controller."""
    from vamos_sim.locomotion.evaluate import SCENES, evaluate, format_table

    if cfg.episodes < 1:
        raise UserError(f"--episodes must be >= 1, got {cfg.episodes}.")
    known = [s.name for s in SCENES]
    bad = [s for s in cfg.scenes if s not in known]
    if bad:
        raise UserError(f"unknown scene {bad[0]!r}; valid scenes: {', '.join(known)}.")
    scenes = tuple(cfg.scenes) or None
    results = [
        evaluate(c, episodes=cfg.episodes, seed=cfg.seed, scenes=scenes) for c in cfg.controllers
    ]
    if cfg.json:
        print(json.dumps(results, indent=1))
    else:
        print("\n\n".join(format_table(r) for r in results))
    return 0
