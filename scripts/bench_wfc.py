"""Time the ``wfc`` generator (solve and render apart) next to ``stairs`` as a baseline.

    .venv/bin/python scripts/bench_wfc.py [--count 200]

Prints per-terrain wall times (mean, median, p99) on one core of this machine; the whole set's
wall time is ``make bench``'s business.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from vamos_sim.terrain import generate
from vamos_sim.terrain._wfc import (
    WfcConfig,
    draw_levels,
    render,
    required_runs,
    rules,
    tile_weights,
)
from vamos_sim.terrain._wfc_solver import solve


def _summary(name: str, seconds: list[float]) -> str:
    ms = np.array(seconds) * 1e3
    return (
        f"{name:<14} mean {ms.mean():6.2f} ms  median {np.median(ms):6.2f} ms  "
        f"p99 {np.percentile(ms, 99):6.2f} ms  ({len(ms)} terrains)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--count", type=int, default=200, help="terrains per kind")
    count = parser.parse_args().count
    cfg = WfcConfig()
    compat, border = rules(cfg.n_levels)
    weights = tile_weights(cfg)
    t_stairs, t_wfc, t_solve, t_render = [], [], [], []
    for seed in range(count):
        t0 = time.perf_counter()
        generate("stairs", seed=seed)
        t1 = time.perf_counter()
        generate("wfc", seed=seed)
        t2 = time.perf_counter()
        rng = np.random.default_rng(seed)
        levels = draw_levels(cfg, rng)
        allowed = required_runs(cfg, border, rng)
        tiles, _ = solve(cfg.grid_shape, compat, border, weights, rng, allowed=allowed)
        t3 = time.perf_counter()
        render(cfg, tiles, levels, rng)
        t4 = time.perf_counter()
        t_stairs.append(t1 - t0)
        t_wfc.append(t2 - t1)
        t_solve.append(t3 - t2)
        t_render.append(t4 - t3)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cpus")
    print(_summary("stairs (base)", t_stairs))
    print(_summary("wfc", t_wfc))
    print(_summary("  wfc solve", t_solve))
    print(_summary("  wfc render", t_render))


if __name__ == "__main__":
    main()
