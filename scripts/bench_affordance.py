"""Affordance model latencies and training wall time, each next to its baseline from the same run.

    .venv/bin/python scripts/bench_affordance.py [--model hound] [--threads 2] [--repeats 20]

Timed (best of ``--repeats``, milliseconds), on a 16 m x 16 m mounds map at 0.1 m (160 x 160):

- ``score`` of 50 candidate paths x 5 points (250 queries; target <= 5 ms), next to its floor:
  the MLP alone on the same, already cropped, inputs; and ``rerank`` of the 50 paths densified
  the release's way (20 points a segment: 4,050 queries);
- the dense map, every cell x 8 headings (204,800 queries; target <= 0.5 s), next to the
  baseline of one ``score`` call over all 204,800 queries (a crop and an MLP row per query),
  and their largest difference;
- the deployment graph (onnxruntime, (1, 21, 21) -> (21, 21, 8));
- training wall time on a fixed development set (geometric labels on 20 generated terrains,
  6,000 rows, 10 epochs), to compare runs; the shipped models' own training times are in their
  manifests.

``--model``: a shipped model name or a model directory; a randomly initialised network of the
default architecture when it is missing (the cost does not depend on the weights).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time
from collections.abc import Callable

import numpy as np
import torch

from vamos_sim.affordance import HEADING_BINS, AffordanceModel, CropConfig, load
from vamos_sim.affordance._crop import crop_inputs, prepare_map
from vamos_sim.affordance._net import AffordanceNet
from vamos_sim.affordance.devdata import geometric_columns
from vamos_sim.affordance.export import deploy_onnx_bytes, onnx_session, run_deploy
from vamos_sim.affordance.train import TrainConfig, train_affordance
from vamos_sim.planner import rerank
from vamos_sim.terrain import PAPER_KINDS, generate


def best_ms(fn: Callable[[], object], repeats: int) -> float:
    return best_wall_cpu_ms(fn, repeats)[0]


def best_wall_cpu_ms(fn: Callable[[], object], repeats: int) -> tuple[float, float]:
    """Best wall time and best process CPU time (all threads), ms. On a machine shared with
    other jobs the CPU time is the work itself: with one thread it is what the wall time would
    be on an idle machine."""
    wall, cpu = math.inf, math.inf
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall = min(wall, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    return 1e3 * wall, 1e3 * cpu


def get_model(name: str) -> tuple[AffordanceModel, str]:
    try:
        return load(name), f"model {name}"
    except (OSError, ValueError):
        crop = CropConfig()
        net = AffordanceNet(2 * crop.n_samples, (64, 64))
        return AffordanceModel(net, crop, robot="hound"), f"random network (no model {name!r})"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", default="hound")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--no-train", action="store_true", help="skip the training row")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    reps = args.repeats
    model, what = get_model(args.model)
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
        f"load {os.getloadavg()[0]:.2f}; torch threads {args.threads}; {what}"
    )

    t = generate("mounds", seed=0, size_x=16.0, size_y=16.0, cell_size=0.1)
    h, cs = t.heights, t.cell_size
    rng = np.random.default_rng(0)
    paths = [
        np.cumsum(rng.normal(0, 0.6, (5, 2)), axis=0) + rng.uniform(4, 12, 2) for _ in range(50)
    ]
    paths = [np.clip(p, 0.5, 15.5) for p in paths]
    pts = np.concatenate(paths)
    hd = rng.uniform(-math.pi, math.pi, len(pts))
    x, _ = crop_inputs(model.crop, prepare_map(model.crop, h, cs), cs, pts, hd)

    def mlp_only() -> None:
        model._probabilities(x, "torch")

    score, score_cpu = best_wall_cpu_ms(lambda: model.score(h, cs, pts, hd), reps)
    floor = best_ms(mlp_only, reps)
    rr = best_ms(lambda: rerank(paths, model, h, cs), max(3, reps // 4))
    print(
        f"score 50 paths x 5 points (250 queries): {score:.2f} ms (cpu {score_cpu:.2f}; target 5)"
        f"  | baseline MLP alone on the cropped inputs: {floor:.2f} ms;"
        f" rerank of the 50 paths densified (4,050 queries): {rr:.1f} ms"
    )

    rows, cols = h.shape
    r, c, k = np.meshgrid(np.arange(rows), np.arange(cols), np.arange(8), indexing="ij")
    all_pts = np.column_stack([(c.ravel() + 0.5) * cs, (r.ravel() + 0.5) * cs])
    all_hd = HEADING_BINS[k.ravel()]
    dense_ms, dense_cpu = best_wall_cpu_ms(lambda: model.dense(h, cs), max(2, reps // 5))
    t0 = time.perf_counter()
    per_query = model.score(h, cs, all_pts, all_hd)
    per_query_ms = 1e3 * (time.perf_counter() - t0)
    diff = np.abs(model.dense(h, cs)[k.ravel(), r.ravel(), c.ravel()] - per_query).max()
    print(
        f"dense map {rows} x {cols} x 8 headings ({len(all_pts):,} queries): {dense_ms:.0f} ms"
        f" (cpu {dense_cpu:.0f}; target 500)"
        f"  | baseline one score call, a crop per query: {per_query_ms:.0f} ms;"
        f" largest difference {diff:.1e}"
    )

    sess = onnx_session(deploy_onnx_bytes(model))
    m21 = h[:21, :21][None].astype(np.float32)
    run_deploy(sess, m21)
    deploy_ms = best_ms(lambda: run_deploy(sess, m21), reps)
    print(f"deployment graph (1, 21, 21) -> (21, 21, 8), onnxruntime: {deploy_ms:.2f} ms")

    if not args.no_train:
        terrains = [generate(kind, seed=s) for s in range(4) for kind in PAPER_KINDS]
        t0 = time.perf_counter()
        columns, terrain = geometric_columns(terrains, 300, seed=0)
        cfg = TrainConfig(max_epochs=10, patience=10, threads=args.threads)
        res = train_affordance(columns, terrain, cfg, robot="hound")
        total = time.perf_counter() - t0
        print(
            f"training, 6,000 rows (geometric labels), 10 epochs: {total:.1f} s wall"
            f" ({res.wall_s:.1f} s fitting, {res.metrics['epochs']} epochs)"
        )


if __name__ == "__main__":
    main()
