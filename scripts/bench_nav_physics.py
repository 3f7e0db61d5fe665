"""Physics check of the cross-embodiment scene: can each robot's own controller climb its stairs
and its ramp from the flat, driving straight at them (``label_rollouts``, settle phase included)?

    .venv/bin/python scripts/bench_nav_physics.py [--seeds 5] [--per-seed 4]

Prints, per robot and lane, the fraction of rollouts whose base ends on the elevated floor
(x past its edge), and the label causes.
"""

from __future__ import annotations

import argparse
import collections

import numpy as np

from vamos_sim.data import label_rollouts
from vamos_sim.nav.scenarios import cross_embodiment


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--per-seed", type=int, default=4)
    ap.add_argument("--robots", nargs="+", default=["hound", "spot"])
    a = ap.parse_args()
    for robot in a.robots:
        for lane in ("stairs", "ramp"):
            up, total, causes, rises = 0, 0, collections.Counter(), []
            for seed in range(a.seeds):
                sc = cross_embodiment(seed)
                x0, x1, y0, y1 = sc.regions[lane]
                rng = np.random.default_rng(seed)
                n = a.per_seed
                ys = rng.uniform(y0 + 0.8, y1 - 0.8, n)
                starts = np.column_stack([np.full(n, x0 - 1.5), ys])
                headings = rng.uniform(-0.15, 0.15, n)
                horizon = (x1 - x0 + 3.0) / 1.0
                lab = label_rollouts(
                    robot, sc.terrain, starts, headings, seed=seed, horizon_s=horizon
                )
                last = lab.path[np.arange(n), lab.path_len - 1]
                up += int(np.sum(last[:, 0] > x1 + 0.3))
                total += n
                causes.update(lab.cause.tolist())
                rises.append(sc.terrain.params["rise"])
            print(
                f"{robot:5s} {lane:6s} on the floor {up}/{total} ({up / total:.0%}) "
                f"causes {dict(causes)} rise {min(rises):.3f}-{max(rises):.3f} m "
                f"slope {sc.terrain.params['slope']}",
                flush=True,
            )


if __name__ == "__main__":
    main()
