"""Ship the Spot-proxy policy: export a training checkpoint to policies/spot_proxy and measure it.

    .venv/bin/python scripts/train_policy_export.py [--checkpoint PATH] [--eval-episodes 100]

Writes ``policies/spot_proxy/policy.npz`` (the actor's arrays) and ``manifest.json`` (training
record from the checkpoint, the training command from its ``progress.json``, the observation
layout) and, with ``--eval-episodes N``, the acceptance scenes of ``vamos_sim.locomotion.evaluate``
for the exported policy and the perceptive trot in the same run, recorded in the manifest.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path

import tyro

from vamos_sim.locomotion.evaluate import evaluate, format_table
from vamos_sim.locomotion.policy import export_policy
from vamos_sim.outputs import write_json

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True, kw_only=True)
class ExportArgs:
    """Export and (optionally) evaluate."""

    checkpoint: Path = ROOT / "policies/spot_proxy/train_state/checkpoint.pt"
    """Training checkpoint (its progress.json beside it names the training command)."""
    out: Path = ROOT / "policies/spot_proxy"
    """Policy folder."""
    eval_episodes: int = 0
    """Rollouts per acceptance scene and controller (0: export only)."""
    seed: int = 0
    """Seed of the evaluation's terrains and starts."""
    stand_with_trot: bool | None = None
    """Run the policy with the trot alone holding a stand (``export_policy``); default: as
    trained."""
    scenes: tuple[str, ...] = ()
    """Scenes to evaluate (default: all of ``vamos_sim.locomotion.evaluate.SCENES``)."""


def main(args: ExportArgs) -> None:
    """Export, evaluate both controllers, record."""
    progress = args.checkpoint.parent / "progress.json"
    command = json.loads(progress.read_text())["command"] if progress.is_file() else "unknown"
    export_policy(args.checkpoint, args.out, command=command, stand_with_trot=args.stand_with_trot)
    if args.eval_episodes <= 0:
        return
    scenes = tuple(args.scenes) or None
    results = [
        evaluate(c, episodes=args.eval_episodes, seed=args.seed, scenes=scenes, policy=args.out)
        for c in ("policy", "trot")
    ]
    for r in results:
        print(format_table(r), "\n")
    # The manifest alone: the weights are as exported (data sets name them by policy_identity).
    manifest = json.loads((args.out / "manifest.json").read_text())
    write_json(
        args.out / "manifest.json",
        manifest
        | {
            "evaluation": {
                "command": f"scripts/train_policy_export.py --eval-episodes {args.eval_episodes}"
                + f" --seed {args.seed}"
                + (
                    f" --stand-with-trot {args.stand_with_trot}"
                    if args.stand_with_trot is not None
                    else ""
                )
                + (f" --scenes {' '.join(args.scenes)}" if args.scenes else ""),
                "policy": results[0],
                "trot": results[1],
            }
        },
    )


if __name__ == "__main__":
    logging.basicConfig(level=logging.INFO)
    main(tyro.cli(ExportArgs))
