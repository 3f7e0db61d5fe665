"""The minimum score's sweep (issue [worlds] item 4): closed-loop runs with modulation for a few
values of ``RunConfig.min_score``, per robot, over the built-in scenarios.

    .venv/bin/python scripts/sweep_min_score.py [--robots hound spot] [--values 0 0.05 0.1 0.2 0.3]
        [--runs 5] [--seed 17] [--scenarios ...] [--affordance ROBOT=DIR ...] [--baseline]
        [--out FILE.jsonl]

For each robot and each value it runs ``--runs`` modulated runs (``bench``'s: the scripted
planner of each scene, the robot's shipped affordance model unless ``--affordance`` names
another, ``runner.run_batch`` with ``modes=("with",)``) of every scenario (default: the two
experiments and the six courses, each built from ``--seed``, as ``bench --seed`` builds them),
and prints one markdown table: success over all runs and per scenario, interventions (all runs),
planning steps below the minimum, looks, time-outs, the planner's mistakes chosen, and the wall
time. ``--baseline`` adds a row without modulation (the minimum does not apply there). Each
(robot, value, scenario) is also one JSON line in ``--out``. The seed should be one the loop was
not developed on (17: not used elsewhere in the repository's benchmarks or tests).

The last line names the value the sweep supports: the highest success over all robots' runs,
the smallest such value on a tie (the least change to the loop).
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

from vamos_sim import affordance as aff
from vamos_sim.nav.runner import RunConfig, RunResult, Selection, run_batch
from vamos_sim.nav.scenario_file import load_scenario, proposer_for
from vamos_sim.nav.scenarios import COURSES

SCENARIOS = ("cross-embodiment", "obstacle-filter", *COURSES)
SHORT = {
    "cross-embodiment": "x-emb",
    "obstacle-filter": "obst",
    "course-corridor": "corr",
    "course-cluttered": "clut",
    "course-occluder": "occl",
    "course-long": "long",
    "course-mounds": "mnd",
    "course-down-ramp": "down",
}


def _row(results: list[RunResult]) -> dict[str, Any]:
    n = len(results)
    return {
        "runs": n,
        "success": sum(r.success for r in results),
        "interventions": sum(r.interventions for r in results),
        "below_min": sum(r.below_min for r in results),
        "looks": sum(r.looks for r in results),
        "timeouts": sum(r.cause == "timeout" for r in results),
        "stuck": sum(r.cause == "stuck" for r in results),
        "mistakes": sum(c == "mistake" for r in results for c in r.chosen),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robots", nargs="+", default=["hound", "spot"])
    ap.add_argument("--values", nargs="+", type=float, default=[0.0, 0.05, 0.1, 0.2, 0.3])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--seed", type=int, default=17)
    ap.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    ap.add_argument("--affordance", nargs="*", default=[], help="ROBOT=DIR: another model")
    ap.add_argument("--baseline", action="store_true", help="add a row without modulation")
    ap.add_argument("--timeout-s", type=float, default=180.0)
    ap.add_argument("--num-threads", type=int, default=None)
    ap.add_argument("--out", type=Path, default=None, help="JSON lines, one per batch")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    models = dict(a.split("=", 1) for a in args.affordance)

    scenes = {name: load_scenario(name, args.seed) for name in args.scenarios}
    rows: list[tuple[str, str, dict[str, Any], dict[str, dict[str, Any]], float]] = []
    out = args.out.open("w") if args.out is not None else None
    jobs: list[tuple[Selection, float]] = [("with", v) for v in args.values]
    if args.baseline:
        jobs.insert(0, ("without", 0.0))
    for robot in args.robots:
        model = aff.load(models.get(robot, robot), robot=robot)
        for mode, value in jobs:
            t0 = time.perf_counter()
            per: dict[str, dict[str, Any]] = {}
            every: list[RunResult] = []
            for name, sc in scenes.items():
                cfg = RunConfig(
                    runs=args.runs,
                    seed=args.seed,
                    modes=(mode,),
                    min_score=value,
                    timeout_s=args.timeout_s,
                    num_threads=args.num_threads,
                )
                res = run_batch(sc, robot, proposer_for(sc), model, cfg)
                every += res
                per[name] = _row(res)
                if out is not None:
                    doc = {"robot": robot, "mode": mode, "min_score": value, "scenario": name}
                    out.write(json.dumps({**doc, "seed": args.seed, **per[name]}) + "\n")
                    out.flush()
            wall = time.perf_counter() - t0
            label = f"{value:g}" if mode == "with" else "without"
            rows.append((robot, label, _row(every), per, wall))
            print(f"done {robot} {label}: {_row(every)} in {wall:.0f} s", flush=True)
    if out is not None:
        out.close()

    names = list(scenes)
    head = ["robot", "min_score", "success", *(SHORT.get(n, n) for n in names)]
    head += ["interv.", "below min", "looks", "timeouts", "mistakes", "wall"]
    print("\n| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for robot, label, tot, per, wall in rows:
        cells = [robot, label, f"{tot['success'] / tot['runs']:.2f}"]
        cells += [f"{per[n]['success']}/{per[n]['runs']}" for n in names]
        cells += [str(tot[k]) for k in ("interventions", "below_min", "looks", "timeouts")]
        cells += [str(tot["mistakes"]), f"{wall:.0f} s"]
        print("| " + " | ".join(cells) + " |")
    wins: dict[str, int] = defaultdict(int)
    for _, label, tot, _, _ in rows:
        if label != "without":
            wins[label] += tot["success"]
    best = max(wins.values())
    pick = min((float(v) for v, w in wins.items() if w == best))
    print(f"\nsupported min_score: {pick:g} ({best} successes over the robots' modulated runs)")


if __name__ == "__main__":
    main()
