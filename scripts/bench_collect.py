"""Data-set collection throughput: labelled rollouts per second against the physics ceiling.

    .venv/bin/python scripts/bench_collect.py [--terrains 10] [--per-terrain 32] [--workers 2]

For each robot, in the same run:

- ``collect``: ``vamos-sim collect`` (the Python API, ``workers`` processes, one engine thread
  each) over a ``--terrains`` terrain set of the paper's preset (the five kinds in turn),
  ``--per-terrain`` rollouts each: labelled rollouts per second, physics steps per rollout
  (settle phase included, early stops at termination), physics steps per second;
- ``ceiling``: the raw replay of the same physics: on the same terrains, the same starts and
  headings, the robot's own controls recorded in one untimed engine run (settle phase, then
  the horizon, without early stops) and replayed in one ``mujoco.rollout`` call per terrain
  on ``--workers`` threads: physics steps per second with no controller, no Python and no
  labelling in the loop. Divided by the physics steps per rollout of ``collect``, that is the
  most labelled rollouts per second this machine's MuJoCo can give;

and the ratio collect / ceiling (the issue's target: >= 0.9 on 2 threads). Runs alternate
collect and ceiling ``--repeats`` times and keep each one's best, so that load from other
processes hits both alike; the load average is printed.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from vamos_sim.data import LabelConfig
from vamos_sim.data.collect import CollectConfig, collect
from vamos_sim.data.rows import terrain_rows
from vamos_sim.robots import get_robot
from vamos_sim.sim import build_scene, initial_qpos, make_initial_state, simulate
from vamos_sim.sim.engine import substeps
from vamos_sim.terrain import generate_set, load_set, preset_config

sys.path.insert(0, str(Path(__file__).parent))
from bench_engine import Recording, machine


def replay_rate(robot: str, terrains: Path, per_terrain: int, threads: int) -> float:
    """Physics steps/s of raw ``mujoco.rollout`` replays of the robot's own controls on each
    terrain of the set, from the collection's own starts (settle + horizon, no early stop)."""
    spec = get_robot(robot)
    label = LabelConfig()
    steps, seconds = 0, 0.0
    tset = load_set(terrains)
    for i in range(len(tset)):
        t = tset[i]
        cols, _ = terrain_rows(robot, i, t, per_terrain=per_terrain, seed=0)
        model = build_scene(t, spec)
        qpos = initial_qpos(model, t, spec, cols["x"], cols["y"], cols["heading"])
        s0 = make_initial_state(model, qpos)
        cmd = spec.command_speed * np.column_stack(
            [np.cos(cols["heading"]), np.sin(cols["heading"])]
        )
        rec = Recording(spec.make_controller(model))
        horizon = spec.settle_s + label.horizon_s
        # One recording of settle + horizon with the data command throughout: the same amount
        # and kind of physics as a rollout (a settling robot's contacts cost alike).
        simulate(model, s0, rec, cmd, horizon_s=horizon, base_body=spec.base_body)
        control = np.repeat(np.stack(rec.log, axis=1), substeps(model, rec.control_dt), axis=1)
        n, nstep = control.shape[:2]
        datas = [mujoco.MjData(model) for _ in range(threads)]
        state = np.empty((n, nstep, s0.shape[1]))
        with mj_rollout.Rollout(nthread=0 if threads == 1 else threads) as pool:
            t0 = time.perf_counter()
            pool.rollout(
                [model] * n, datas, s0, control, state=state, skip_checks=True, nstep=nstep
            )
            seconds += time.perf_counter() - t0
        steps += n * nstep
    return steps / seconds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--terrains", type=int, default=10)
    ap.add_argument("--per-terrain", type=int, default=32)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--robots", nargs="+", default=["hound", "spot"])
    ap.add_argument(
        "--shard-terrains",
        type=int,
        default=10,
        help="terrains per shard: labelled in one batch; a few shards per worker balance them",
    )
    args = ap.parse_args()
    print(f"# bench_collect: {machine()}")
    print(
        f"# {args.terrains} terrains (paper preset, kinds in turn) x {args.per_terrain} "
        f"rollouts, {args.workers} workers / threads, {args.shard_terrains} terrains per shard, "
        f"best of {args.repeats}"
    )
    tmp = Path(tempfile.mkdtemp(prefix="bench_collect_"))
    try:
        tdir = tmp / "terrains"
        cfg = preset_config("paper_1000", out=tdir, count=args.terrains, workers=1)
        generate_set(cfg.__class__(**{**cfg.__dict__, "progress": False}))
        print(
            "| robot | collect rollouts/s | physics steps / rollout | collect steps/s | "
            "ceiling (raw replay) steps/s | ceiling rollouts/s | collect / ceiling |"
        )
        print("|---|---|---|---|---|---|---|")
        for robot in args.robots:
            best_c, best_r, per = 0.0, 0.0, 0.0
            for k in range(args.repeats):
                out = tmp / f"{robot}_{k}"
                t0 = time.perf_counter()
                rep = collect(
                    CollectConfig(
                        robot=robot,
                        terrains=tdir,
                        out=out,
                        per_terrain=args.per_terrain,
                        workers=args.workers,
                        progress=False,
                        shard_terrains=args.shard_terrains,
                    )
                )
                el = time.perf_counter() - t0
                best_c = max(best_c, rep.rows / el)
                per = rep.env_steps / rep.rows
                best_r = max(best_r, replay_rate(robot, tdir, args.per_terrain, args.workers))
                shutil.rmtree(out)
            ceiling = best_r / per
            print(
                f"| {robot} | {best_c:.1f} | {per:.0f} | {best_c * per:,.0f} | {best_r:,.0f} | "
                f"{ceiling:.1f} | {best_c / ceiling:.2f} |"
            )
        print(f"# load after: {os.getloadavg()[0]:.2f}; {platform.python_version()}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
