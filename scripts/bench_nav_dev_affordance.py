"""A small interim affordance model per robot, trained with the project's own code, for closed-loop
development before the shipped models land in ``policies/`` (never for reported benchmarks).

    .venv/bin/python scripts/bench_nav_dev_affordance.py --robot hound --out /tmp/nav_models/hound

Data: ``devdata.rollout_columns`` (the robot's own controller, MuJoCo physics, labelled the
paper's way) on stairs / ramp / wfc terrains; training: ``vamos_sim.affordance.train``.
"""

from __future__ import annotations

import argparse
import json
import time

from vamos_sim.affordance.devdata import rollout_columns
from vamos_sim.affordance.train import TrainConfig, build_examples, train_on_examples
from vamos_sim.terrain import generate


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--robot", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--terrains", type=int, default=24)
    ap.add_argument("--per-terrain", type=int, default=96)
    a = ap.parse_args()
    t0 = time.time()
    kinds = ("stairs", "ramp", "wfc")
    terrains = [generate(kinds[i % 3], seed=1000 + i) for i in range(a.terrains)]
    cols, ter = rollout_columns(a.robot, terrains, a.per_terrain, seed=7)
    t1 = time.time()
    cfg = TrainConfig(max_epochs=60)
    ex = build_examples(cols, ter, cfg.crop)
    res = train_on_examples(ex, cfg, robot=a.robot)
    res.model.save(a.out, interim=True, note="scripts/bench_nav_dev_affordance.py")
    print(
        json.dumps(
            {
                "rollouts_s": round(t1 - t0, 1),
                "train_s": round(res.wall_s, 1),
                "metrics": res.metrics,
            },
            default=str,
        )[:2000]
    )


if __name__ == "__main__":
    main()
