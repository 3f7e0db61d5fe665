"""Benchmark: scene assembly, robot placement and controller cost per call.

Times ``build_scene`` and ``SceneBuilder.build`` per robot on 200 x 200 heightfields, against the
compile of the terrain alone (``to_mjspec(t).compile()``, the baseline of the same run), and
``initial_qpos`` / one controller call on batches of starts. Prints what it timed and where.

    .venv/bin/python scripts/bench_scene.py
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable

import numpy as np

from vamos_sim.robots import get_robot, robots
from vamos_sim.sim import SceneBuilder, build_scene, initial_qpos
from vamos_sim.terrain import Terrain, to_mjspec


def _best_ms(fn: Callable[[], object], reps: int = 5) -> float:
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * min(times)


def main() -> None:
    """Print one table row per measurement."""
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
        f"load {os.getloadavg()[0]:.1f}, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}"
    )
    rng = np.random.default_rng(0)
    terrains = [Terrain(rng.uniform(0, 1, (200, 200)).astype(np.float32), 0.05) for _ in range(6)]

    def per_terrain(f: Callable[[Terrain], object]) -> float:
        return _best_ms(lambda: [f(t) for t in terrains]) / len(terrains)

    base = per_terrain(lambda t: to_mjspec(t).compile())
    print(f"| terrain alone: to_mjspec(t).compile() (baseline) | {base:.2f} ms |")
    for name in robots():
        builder = SceneBuilder(name)
        builder.build(terrains[0])
        print(
            f"| {name}: build_scene | {per_terrain(lambda t, n=name: build_scene(t, n)):.2f} ms |"
        )
        print(f"| {name}: SceneBuilder.build | {per_terrain(builder.build):.2f} ms |")
        model, spec = build_scene(terrains[0], name), get_robot(name)
        for n in (256, 1024):
            xs, ys = rng.uniform(1, 9, n), rng.uniform(1, 9, n)
            yaw = rng.uniform(-np.pi, np.pi, n)
            ms = _best_ms(
                lambda m=model, x=xs, y=ys, a=yaw, r=name: initial_qpos(m, terrains[0], r, x, y, a),
                3,
            )
            q = initial_qpos(model, terrains[0], name, xs, ys, yaw)
            ctrl = spec.make_controller(model)
            ctrl.reset(q, np.stack([np.cos(yaw), np.sin(yaw)], 1) * spec.command_speed)
            v = np.zeros((n, model.nv))
            call = _best_ms(lambda c=ctrl, q=q, v=v: [c(q, v, 0.0) for _ in range(100)]) / 100
            print(f"| {name}: initial_qpos, N={n} | {ms:.1f} ms ({1e3 * ms / n:.0f} us/env) |")
            print(
                f"| {name}: controller call, N={n} | {1e3 * call:.0f} us "
                f"({1e3 * call / n:.2f} us/env) |"
            )


if __name__ == "__main__":
    main()
