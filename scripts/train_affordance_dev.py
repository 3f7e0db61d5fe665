"""Train an affordance model on a development data set made here (not a default data set).

    .venv/bin/python scripts/train_affordance_dev.py --robot hound \\
        --out policies/hound_affordance [--terrains-per-kind 16] [--rollouts 192] \\
        [--terrain-seed 200] [--seed 1] [--labels-cache /tmp/hound_dev.npz] [--force]

For when the default data sets (``vamos-sim collect`` over the paper's 1000 terrains) are not
there yet. The terrains are ``vamos_sim.terrain.generate(kind, seed=terrain_seed + s)`` for
``s < terrains_per_kind`` and every kind; the labels are ``devdata.rollout_columns`` (the
robot's own controller through ``label_rollouts``, random starts 1 m clear of the edges, the 8
heading bins). ``--labels-cache`` keeps the labels (an ``.npz`` of the columns) so a second run
skips the physics; a cache made with other settings is refused. Training and the model
directory are those of ``vamos-sim train-affordance`` (``model_dir.write_model``); the manifest's
``data_manifest`` says what the data is, with the sha256 of its columns.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import shlex
import sys
from pathlib import Path
from typing import Any

import numpy as np

from vamos_sim.affordance.devdata import rollout_columns
from vamos_sim.affordance.model_dir import summary, write_model
from vamos_sim.affordance.train import TrainConfig
from vamos_sim.data.rows import controller_identity
from vamos_sim.robots import get_robot
from vamos_sim.terrain import PAPER_KINDS, Terrain, generate


class DevDataset:
    """``columns``, ``terrain(i)`` and ``manifest``, like ``vamos_sim.data.Dataset``."""

    def __init__(
        self, columns: dict[str, np.ndarray], terrains: list[Terrain], manifest: dict[str, Any]
    ) -> None:
        self.columns, self.terrains, self.manifest = columns, terrains, manifest

    def terrain(self, i: int) -> Terrain:
        return self.terrains[int(i)]


def columns_sha256(columns: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for k in sorted(columns):
        h.update(k.encode())
        h.update(np.ascontiguousarray(columns[k]).tobytes())
    return h.hexdigest()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--robot", required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--terrains-per-kind", type=int, default=16)
    ap.add_argument("--rollouts", type=int, default=192, help="rollouts per terrain")
    ap.add_argument("--terrain-seed", type=int, default=200)
    ap.add_argument("--seed", type=int, default=1, help="seed of the starts")
    ap.add_argument("--train-seed", type=int, default=0)
    ap.add_argument("--labels-cache", type=Path)
    ap.add_argument("--force", action="store_true")
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    spec = {
        "robot": args.robot,
        "terrains": {
            "kinds": list(PAPER_KINDS),
            "per_kind": args.terrains_per_kind,
            "seed": args.terrain_seed,
        },
        "rollouts_per_terrain": args.rollouts,
        "start_seed": args.seed,
        "starts": "devdata.random_starts: uniform 1 m clear of the edges, heading bins 0..7",
    }
    terrains = [
        generate(k, seed=args.terrain_seed + s)
        for s in range(args.terrains_per_kind)
        for k in PAPER_KINDS
    ]
    columns = None
    if args.labels_cache and args.labels_cache.exists():
        with np.load(args.labels_cache, allow_pickle=False) as z:
            if json.loads(str(z["spec"])) != spec:
                sys.exit(
                    f"--labels-cache {args.labels_cache} holds labels of other settings; remove it"
                )
            columns = {k: z[k] for k in z.files if k != "spec"}
    if columns is None:
        columns, _ = rollout_columns(args.robot, terrains, args.rollouts, seed=args.seed)
        if args.labels_cache:
            np.savez(args.labels_cache, spec=json.dumps(spec), **columns)
    causes, counts = np.unique(columns["cause"], return_counts=True)
    manifest = {
        "format": "affordance development data (scripts/train_affordance_dev.py)",
        **spec,
        "controller": controller_identity(get_robot(args.robot)),
        "counts": {str(c): int(n) for c, n in zip(causes, counts, strict=True)},
        "columns_sha256": columns_sha256(columns),
    }
    command = ".venv/bin/python scripts/train_affordance_dev.py " + shlex.join(sys.argv[1:])
    train = TrainConfig(seed=args.train_seed)
    result = write_model(
        args.out,
        DevDataset(columns, terrains, manifest),
        train,
        robot=args.robot,
        data="development data set (see data_manifest)",
        command=command,
        force=args.force,
    )
    print(summary(args.out, args.robot, train, result))


if __name__ == "__main__":
    main()
