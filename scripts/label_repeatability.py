"""Label repeatability: a data set's rows rolled out again from starts moved by a few cm.

    .venv/bin/python scripts/label_repeatability.py datasets/spot_policy_mix --shift-m 0.02
    .venv/bin/python scripts/label_repeatability.py datasets/hound_mix --shift-m 0.02
    .venv/bin/python scripts/label_repeatability.py DATA --policy policies/spot_proxy

``--policy DIR`` rolls Spot out with that learned policy (for a data set collected with it);
without it, with the robot's registry controller.

For ``--terrains`` terrains drawn at random (seed 0), up to ``--rows`` labelled rows each
(timeout, wall or fall) are rolled out again through ``label_rollouts`` with the same heading
from a start moved ``--shift-m`` metres in a random direction; the script prints the share of
rows whose success label comes out the same, overall and per terrain kind. With ``--shift-m 0``
every label must come back (the physics is deterministic). The share bounds what any
affordance model can predict from the terrain alone: a label that flips when the start moves
2 cm is a coin toss at the map's resolution.
"""

from __future__ import annotations

import argparse
import dataclasses
from functools import partial
from pathlib import Path

import numpy as np

from vamos_sim.data import Dataset, label_rollouts, load_dataset
from vamos_sim.robots import RobotSpec, get_robot
from vamos_sim.robots.learned import make_policy_controller

LABELS = ("timeout", "wall", "fall")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", help="a data set directory")
    ap.add_argument("--terrains-dir", default="out/paper_1000", help="its terrain set")
    ap.add_argument("--shift-m", type=float, default=0.02)
    ap.add_argument("--terrains", type=int, default=40)
    ap.add_argument("--rows", type=int, default=12, help="rows per terrain")
    ap.add_argument("--policy", type=Path, default=None, help="a learned Spot policy folder")
    args = ap.parse_args()
    ds = load_dataset(args.data, terrains=args.terrains_dir)
    robot = ds.robot
    if args.policy is not None and robot != "spot":
        raise SystemExit(f"--policy runs a Spot policy; {args.data} holds {robot}'s rollouts.")
    spec = get_robot(robot)
    if args.policy is not None:
        factory = partial(make_policy_controller, directory=args.policy)
        spec = dataclasses.replace(spec, make_controller=factory)
    _repeat(ds, spec, args)


def _repeat(ds: Dataset, spec: RobotSpec, args: argparse.Namespace) -> None:
    c = ds.columns
    rng = np.random.default_rng(0)
    picked = rng.choice(np.unique(c["terrain_index"]), args.terrains, replace=False)
    same: dict[str, list[bool]] = {}
    for i in picked:
        rows = np.flatnonzero((c["terrain_index"] == i) & np.isin(c["cause"], LABELS))
        rows = rows[: args.rows]
        if len(rows) == 0:
            continue
        terrain = ds.terrain(int(i))
        angle = rng.uniform(0.0, 2.0 * np.pi, len(rows))
        xy = np.column_stack([c["x"][rows], c["y"][rows]])
        xy = xy + args.shift_m * np.column_stack([np.cos(angle), np.sin(angle)])
        lab = label_rollouts(spec, terrain, xy, c["heading"][rows], seed=0)
        kept = np.isin(lab.cause, LABELS)
        agree = (lab.success == c["success"][rows])[kept]
        same.setdefault(str(terrain.kind), []).extend(agree.tolist())
    every = [a for v in same.values() for a in v]
    kinds = "  ".join(f"{k} {np.mean(v):.3f} ({len(v)})" for k, v in sorted(same.items()))
    print(
        f"{spec.name}: starts moved {args.shift_m} m: same label in {np.mean(every):.3f} of "
        f"{len(every)} rows; {kinds}"
    )


if __name__ == "__main__":
    main()
