"""Worlds on a development seed, route-checked by one robot only (fast), every failed run listed.

    python scripts/bench_worlds_dev.py --worlds 6 --world-seed 1 --robot hound [--affordance DIR]
        [--families stairs-ramp,corridor] [--min-score 0.5]

The acceptance figures are ``vamos-sim bench --worlds``'s (worlds checked by every built-in
robot); this is for finding what fails. The worlds are cached in ``--cache`` (a pickle this
script wrote: trusted).
"""

from __future__ import annotations

import argparse
import pickle
from pathlib import Path

from vamos_sim.nav.world_bench import bench_worlds, format_worlds
from vamos_sim.nav.worlds import FAMILIES, make_worlds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worlds", type=int, default=6)
    ap.add_argument("--world-seed", type=int, default=1)
    ap.add_argument("--robot", default="hound")
    ap.add_argument("--affordance", default=None)
    ap.add_argument("--families", default=",".join(FAMILIES))
    ap.add_argument("--min-score", type=float, default=None)
    ap.add_argument("--cache", type=Path, default=Path("out/worlds_dev"))
    args = ap.parse_args()
    args.cache.mkdir(parents=True, exist_ok=True)
    cache = args.cache / f"worlds_{args.worlds}_{args.world_seed}_{args.robot}.pkl"
    if cache.is_file():
        ws = pickle.loads(cache.read_bytes())
    else:
        ws = make_worlds(args.worlds, args.world_seed, FAMILIES, robots=(args.robot,))
        cache.write_bytes(pickle.dumps(ws))
    fams = tuple(args.families.split(","))
    doc, every = bench_worlds(
        args.worlds, args.world_seed, args.robot, families=fams, worlds=ws,
        affordance=args.affordance, min_score=args.min_score,
    )  # fmt: skip
    print(format_worlds(doc), f"\nwall {doc['wall_s']} s")
    for family, res in every.items():
        for r in res:
            if not r.success:
                events = [e[1] for e in r.events]
                print(family, r.mode, r.run, r.cause, round(r.time_s, 1), events, r.chosen[:8])


if __name__ == "__main__":
    main()
