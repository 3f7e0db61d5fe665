"""Ray executor against the local executor on this machine, and a scaling model for N nodes.

    .venv/bin/python scripts/bench_ray.py [--terrains 20] [--per-terrain 32] [--repeats 2]

In one run, on one terrain set (the paper preset's kinds in turn, ``--terrains`` terrains):

- for each robot, ``collect`` with ``--executor local`` (2 worker processes) and with
  ``--executor ray`` (a local Ray cluster of this machine's CPUs, started once, untimed, then
  reused), alternating ``--repeats`` times and keeping each one's best; ``--shard-terrains``
  terrains per shard (one job each). The two data sets are checked to be byte-identical;
- ``terrains generate`` of the same set with each executor;
- Ray's fixed costs, timed alone: ``ray.init`` of a local cluster, and the first task's
  latency (a worker process starting and importing vamos_sim);

then the scaling model (see ``BENCHMARKS.md``): from the measured CPU-seconds per terrain of
each robot (the faster executor's wall x slots / terrains: an upper bound, since the slots are
never all busy)
and the bytes each shard moves, the wall time and vCPU-hours of a ``--model-terrains``
both-robot data set on N nodes of C CPUs. The load average is printed before and after.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

from vamos_sim.data.collect import CollectConfig, collect
from vamos_sim.executors import make_executor
from vamos_sim.sim.engine import available_cpus
from vamos_sim.terrain import generate_set, preset_config

sys.path.insert(0, str(Path(__file__).parent))
from bench_engine import machine


def _size(d: Path) -> int:
    return sum(f.stat().st_size for f in d.glob("shard_*.npz"))


def _same(a: Path, b: Path) -> bool:
    fa, fb = sorted(a.glob("shard_*.npz")), sorted(b.glob("shard_*.npz"))
    return [f.name for f in fa] == [f.name for f in fb] and all(
        x.read_bytes() == y.read_bytes() for x, y in zip(fa, fb, strict=True)
    )


def _first_task_s() -> float:
    """Seconds from submitting to getting back one task that imports vamos_sim, on a fresh
    worker process (what each new node or worker pays once)."""
    import ray

    @ray.remote(num_cpus=1)
    def probe() -> str:
        import vamos_sim.data.collect as c

        return c.__name__

    t0 = time.perf_counter()
    ray.get(probe.remote())
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--terrains", type=int, default=20)
    ap.add_argument("--per-terrain", type=int, default=32)
    ap.add_argument("--shard-terrains", type=int, default=2)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--robots", nargs="+", default=["hound", "spot"])
    ap.add_argument("--model-terrains", type=int, default=1000)
    ap.add_argument(
        "--usd-per-vcpu-hour",
        type=float,
        default=0.05,
        help="price assumed for the cost column (not measured: a typical on-demand cloud vCPU)",
    )
    args = ap.parse_args()
    import ray

    print(f"# bench_ray: {machine()}; ray {ray.__version__}")
    print(f"# load before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(
        f"# {args.terrains} terrains (paper preset, kinds in turn) x {args.per_terrain} rollouts, "
        f"{args.shard_terrains} terrains per shard, local: {args.workers} workers, "
        f"best of {args.repeats}"
    )
    tmp = Path(tempfile.mkdtemp(prefix="bench_ray_"))
    try:
        t0 = time.perf_counter()
        ray.init(
            num_cpus=available_cpus(),
            include_dashboard=False,
            log_to_driver=False,
            logging_level=logging.WARNING,
        )
        init_s = time.perf_counter() - t0
        first_s = _first_task_s()
        print(f"# ray.init (local cluster, {available_cpus()} CPUs): {init_s:.1f} s")
        print(f"# first task on a fresh worker (start + import vamos_sim): {first_s:.1f} s")

        tdir = tmp / "terrains"
        base = preset_config("paper_1000", out=tdir, count=args.terrains, progress=False)
        gen: dict[str, float] = {}
        for ex in ("local", "ray"):
            out = tmp / f"terrains_{ex}"
            cfg = base.__class__(**{**base.__dict__, "out": out, "executor": ex})
            t0 = time.perf_counter()
            generate_set(cfg)
            gen[ex] = time.perf_counter() - t0
        assert _same(tmp / "terrains_local", tmp / "terrains_ray"), "terrain shards differ"
        shutil.copytree(tmp / "terrains_local", tdir)
        terrain_bytes = _size(tdir) / args.terrains
        print(
            f"# terrains generate ({args.terrains}): local {gen['local']:.2f} s, ray "
            f"{gen['ray']:.2f} s; identical shards; {terrain_bytes / 1e3:.1f} kB per terrain"
        )
        print()
        print(
            "| robot | executor | wall s (best) | rollouts/s | ray / local | identical | "
            "data bytes / terrain |"
        )
        print("|---|---|---|---|---|---|---|")
        cost: dict[str, float] = {}
        data_bytes: dict[str, float] = {}
        for robot in args.robots:
            best = {"local": math.inf, "ray": math.inf}
            for k in range(args.repeats):
                for ex in ("local", "ray"):
                    out = tmp / f"{robot}_{ex}_{k}"
                    t0 = time.perf_counter()
                    collect(
                        CollectConfig(
                            robot=robot,
                            terrains=tdir,
                            out=out,
                            per_terrain=args.per_terrain,
                            workers=args.workers,
                            shard_terrains=args.shard_terrains,
                            executor=ex,  # type: ignore[arg-type]
                            progress=False,
                        )
                    )
                    best[ex] = min(best[ex], time.perf_counter() - t0)
            same = _same(tmp / f"{robot}_local_0", tmp / f"{robot}_ray_0")
            data_bytes[robot] = _size(tmp / f"{robot}_local_0") / args.terrains
            rows = args.terrains * args.per_terrain
            for ex in ("local", "ray"):
                print(
                    f"| {robot} | {ex} | {best[ex]:.1f} | {rows / best[ex]:.1f} | "
                    f"{best['ray'] / best['local']:.2f} | {same} | {data_bytes[robot]:,.0f} |"
                )
            # Both executors do the same work: the faster one is the nearer bound on its cost.
            cost[robot] = min(best["local"], best["ray"]) * args.workers / args.terrains
        print()
        _model(args, cost, data_bytes, terrain_bytes, init_s, first_s)
        with make_executor("ray") as ex:  # the executor joins the running cluster
            print(f"# ray executor slots: {ex.slots}")
        print(f"# load after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
        print(f"# {platform.python_version()}")
    finally:
        if ray.is_initialized():
            ray.shutdown()
        shutil.rmtree(tmp, ignore_errors=True)


def _model(
    args: argparse.Namespace,
    cost: dict[str, float],
    data_bytes: dict[str, float],
    terrain_bytes: float,
    init_s: float,
    first_s: float,
) -> None:
    """Wall time and vCPU-hours of a ``--model-terrains`` data set of every robot measured."""
    n = args.model_terrains
    per_terrain_s = sum(cost.values())
    cpu_s = n * per_terrain_s
    shard = 20  # collect's default --shard-terrains: n / 20 tasks per robot
    tasks = math.ceil(n / shard) * len(cost)
    longest = max(cost.values()) * shard  # one shard of the slower robot
    moved = n * len(cost) * (200 * 200 * 4 + sum(data_bytes.values()) / len(cost))
    print(
        f"# model: {n} terrains x {args.per_terrain} rollouts x {'+'.join(cost)}; measured "
        + ", ".join(f"{r} {c:.2f} CPU-s/terrain" for r, c in cost.items())
        + f": {cpu_s / 3600:.2f} CPU-hours; {tasks} tasks of {shard} terrains (longest "
        f"{longest:.0f} s); ~{moved / 1e6:.0f} MB through the object store (terrains as "
        f"float32 200x200 grids out, rows back); fixed cost {init_s + first_s:.0f} s"
    )
    print()
    print("| nodes x CPUs | CPUs | wall (model) | vCPU-hours held | cost at the assumed price |")
    print("|---|---|---|---|---|")
    for nodes, cpus in ((1, 2), (1, 16), (4, 16), (16, 16), (64, 16)):
        slots = nodes * cpus
        # Work divides over the slots until there are fewer tasks than slots: then the wall
        # is the longest task. Fixed costs: cluster start (measured locally) + a first task.
        wall = init_s + first_s + max(cpu_s / slots, longest)
        held = wall * slots / 3600
        print(
            f"| {nodes} x {cpus} | {slots} | {wall / 60:.1f} min | {held:.2f} | "
            f"${held * args.usd_per_vcpu_hour:.2f} |"
        )


if __name__ == "__main__":
    main()
