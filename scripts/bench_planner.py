"""Planner-interface latencies for one re-planning step, next to their baselines.

    .venv/bin/python scripts/bench_planner.py [--paths 10] [--repeats 50]

A re-planning step (paper, "Deployment"): K sampled strings -> ``parse_paths`` -> K x 5 pixels
-> ground points -> ``rerank``. Timed in the same run, best of ``--repeats`` (milliseconds):

- ``parse_paths`` of K strings (baseline: a bare ``re.findall`` of the tokens, the release);
- ``unproject_to_ground`` of the K x 5 pixels on a 200 x 200 mounds terrain (baseline:
  ``unproject_to_plane``, the release's flat plane at the feet, which is wrong on slopes);
- ``rerank`` of the K paths (20 points a segment) with a trivial analytic affordance (so the
  figure is the re-ranker's own overhead; the MLP's cost comes with the affordance issue);
- ``frechet`` and ``dtw`` of a batch of 1024 5-point predictions against 100-point trajectories
  (baseline: the plain double-loop DP on 16 of them, scaled to 1024);
- the vlm-data camera image (224 x 224, MuJoCo offscreen) per frame, if a GL backend works;
- the vlm-data trajectory sources, 8 trajectories x 12 s on the mounds terrain, best of 2:
  ``pursuit`` (Hound pure pursuit on curved paths, MuJoCo) next to ``rollouts`` (straight-line
  ``label_rollouts``, the same physics) and the kinematic ``unicycle``.
"""

from __future__ import annotations

import argparse
import math
import platform
import re
import time
from collections.abc import Callable

import numpy as np

from vamos_sim.planner import (
    CameraMount,
    CameraRig,
    PinholeCamera,
    encode_path,
    parse_paths,
    pose_on_terrain,
    rerank,
)
from vamos_sim.planner.metrics import dtw, frechet
from vamos_sim.terrain import generate


def best_ms(fn: Callable[[], object], repeats: int) -> float:
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return 1e3 * best


class Flat:
    def score(self, m: object, c: float, points: np.ndarray, headings: np.ndarray) -> np.ndarray:
        return np.clip(1.0 - 0.01 * np.abs(points[:, 0]), 0.0, 1.0)


def ref_dtw(p: np.ndarray, q: np.ndarray) -> float:
    n, m = len(p), len(q)
    acc = np.full((n + 1, m + 1), np.inf)
    acc[0, 0] = 0.0
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            d = math.dist(p[i - 1], q[j - 1])
            acc[i, j] = d + min(acc[i - 1, j], acc[i - 1, j - 1], acc[i, j - 1])
    return acc[n, m] / max(n, m)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--paths", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=50)
    args = ap.parse_args()
    k, reps = args.paths, args.repeats
    rng = np.random.default_rng(0)
    print(f"machine: {platform.processor() or platform.machine()}, {platform.node()}")

    token_re = re.compile(r"<loc\d{4}>")
    texts = [encode_path(rng.uniform(0.2, 0.9, (5, 2))) for _ in range(k)]
    print(
        f"parse_paths x{k}: {best_ms(lambda: [parse_paths(t) for t in texts], reps):.3f} ms"
        f"  | baseline re.findall: "
        f"{best_ms(lambda: [token_re.findall(t) for t in texts], reps):.3f} ms"
    )

    terrain = generate("mounds", seed=0)
    rig = CameraRig(
        camera=PinholeCamera.from_fov(width=224, height=224, fovy_deg=70.0),
        mount=CameraMount(position=(0.3, 0.0, 0.5), pitch=math.radians(30.0)),
    )
    pose = pose_on_terrain(terrain, 5.0, 5.0, 0.3)
    pix = np.column_stack([rng.uniform(20, 204, 5 * k), rng.uniform(120, 220, 5 * k)])
    ground = best_ms(lambda: rig.unproject_to_ground(pix, terrain, pose), reps)
    plane = best_ms(lambda: rig.unproject_to_plane(pix, pose), reps)
    pts, ok = rig.unproject_to_ground(pix, terrain, pose)
    print(
        f"unproject_to_ground {5 * k} px: {ground:.3f} ms ({ok.sum()} valid)"
        f"  | baseline unproject_to_plane: {plane:.3f} ms"
    )

    paths = [np.nan_to_num(pts[i * 5 : i * 5 + 5, :2], nan=5.0) for i in range(k)]
    hmap, cell = terrain.heights, terrain.cell_size
    print(f"rerank {k} paths: {best_ms(lambda: rerank(paths, Flat(), hmap, cell), reps):.3f} ms")

    pred = rng.normal(size=(1024, 5, 2))
    target = rng.normal(size=(1024, 100, 2))
    fr = best_ms(lambda: frechet(pred, target), max(3, reps // 10))
    dt = best_ms(lambda: dtw(pred, target), max(3, reps // 10))
    ref = best_ms(lambda: [ref_dtw(pred[i], target[i]) for i in range(16)], 3) * 1024 / 16
    print(
        f"frechet 1024 x (5 vs 100): {fr:.1f} ms; dtw: {dt:.1f} ms"
        f"  | baseline double-loop dtw (16, scaled to 1024): {ref:.0f} ms"
    )

    from vamos_sim.planner.render import open_renderer

    renderer, why = open_renderer(terrain, rig)
    if renderer is None:
        print(f"camera image: unavailable ({why})")
    else:
        with renderer:
            renderer.render(pose)
            ms = best_ms(lambda: renderer.render(pose), max(3, reps // 5))
        print(f"camera image 224 x 224 ({why}): {ms:.1f} ms/frame")

    from vamos_sim.planner.trajectories import (
        pursuit_trajectories,
        rollout_trajectories,
        unicycle_trajectories,
    )

    def gen(make: Callable[[np.random.Generator], object]) -> float:
        return best_ms(lambda: make(np.random.default_rng(0)), 2) / 1e3

    pursuit = gen(lambda r: pursuit_trajectories(terrain, 0, 8, 12.0, r))
    straight = gen(lambda r: rollout_trajectories("hound", terrain, 0, 8, 12.0, r))
    uni = gen(lambda r: unicycle_trajectories(terrain, 0, 8, 12.0, r))
    print(
        f"vlm-data trajectories, 8 x 12 s on mounds: pursuit {pursuit:.2f} s"
        f"  | baseline straight-line rollouts (hound): {straight:.2f} s; unicycle: {uni:.3f} s"
    )


if __name__ == "__main__":
    main()
