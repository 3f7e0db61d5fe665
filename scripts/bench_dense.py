"""The dense affordance map (``model.dense``): the batched pass against its baseline, same run.

    .venv/bin/python scripts/bench_dense.py [--models spot hound] [--threads 2] [--repeats 3]

For each model, on a 16 m x 16 m mounds map at 0.1 m (160 x 160 cells) x the 8 heading bins
(204,800 queries; issue 27's bar: <= 250 ms, moonshot 100 ms, best of 3 on 2 threads), timed
interleaved (baseline, new, baseline, new, ...; best of ``--repeats``, wall and process CPU):

- ``baseline``: the dense pass of ``--baseline`` (a git revision; default 2fd5c7f, the last
  before the batched pass: S shifted, weighted map slices per heading and block of rows),
  its ``_dense.py`` read with ``git show`` and run on today's crop code;
- ``new``: ``model.dense`` of the working tree;

then the largest difference of ``new`` from ``score`` on the same 204,800 queries (one call, a
crop per query; ``--no-score`` skips it) and from the baseline, and ``score`` of 250 queries
(50 paths x 5 points, best of 20; its bar: <= 5 ms). The CPU time of the best run is the work
itself; on a shared machine (see the load printed before and after) the wall time is not.

``--models``: shipped model names or model directories.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import numpy as np
import torch

from vamos_sim.affordance import HEADING_BINS, AffordanceModel, load
from vamos_sim.terrain import generate

REPO = Path(__file__).resolve().parents[1]
BASELINE = "2fd5c7f"
"""The last revision of ``_dense.py`` before the batched pass (issue 27, item 3)."""


def baseline_module(rev: str) -> ModuleType:
    """``vamos_sim/affordance/_dense.py`` at git revision ``rev``, imported under another name."""
    src = subprocess.run(
        ["git", "show", f"{rev}:vamos_sim/affordance/_dense.py"],
        cwd=REPO,
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    path = Path(tempfile.mkdtemp()) / "baseline_dense.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location("baseline_dense", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def timed(fn: Callable[[], object]) -> tuple[float, float]:
    """(wall, process CPU) seconds of one call."""
    t0, c0 = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - t0, time.process_time() - c0


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return f"{cpu}, {os.cpu_count()} CPUs, torch {torch.__version__}"


def load_avg() -> str:
    return " / ".join(f"{x:.2f}" for x in os.getloadavg())


def bench(model: AffordanceModel, name: str, old: ModuleType, args: argparse.Namespace) -> None:
    t = generate("mounds", seed=0, size_x=16.0, size_y=16.0, cell_size=0.1)
    h, cs = t.heights, t.cell_size
    rows, cols = h.shape
    runs: dict[str, Callable[[], np.ndarray]] = {
        "baseline": lambda: old.dense_map(model, h, cs),
        "new": lambda: model.dense(h, cs),
    }
    maps = {k: f() for k, f in runs.items()}  # warm-up, and the maps compared below
    best = {k: (math.inf, math.inf) for k in runs}
    for _ in range(args.repeats):
        for k, f in runs.items():
            wall, cpu = timed(f)
            best[k] = min(best[k], (wall, cpu))
    n = len(HEADING_BINS) * rows * cols
    for which, (wall, cpu) in best.items():
        print(
            f"{name:>6} {which:>8}: {1e3 * wall:7.1f} ms wall (cpu {1e3 * cpu:6.1f}), "
            f"{rows} x {cols} x {len(HEADING_BINS)} = {n:,} queries"
        )
    speedup = best["baseline"][0] / best["new"][0]
    print(f"{name:>6}    new / baseline: {speedup:.2f}x faster (wall); bar 250 ms, moonshot 100")
    diff = float(np.abs(maps["new"] - maps["baseline"]).max())
    line = f"{name:>6}  largest difference: new - baseline {diff:.1e}"
    if not args.no_score:
        r, c, b = (g.ravel() for g in np.meshgrid(*map(np.arange, (rows, cols, 8)), indexing="ij"))
        pts = np.column_stack([(c + 0.5) * cs, (r + 0.5) * cs])
        s = model.score(h, cs, pts, HEADING_BINS[b])
        worst = float(np.abs(maps["new"][b, r, c] - s).max())
        line += f", new - score {worst:.1e} (bound 1e-4)"
    print(line)

    rng = np.random.default_rng(0)
    paths = [np.cumsum(rng.normal(0, 0.6, (5, 2)), 0) + rng.uniform(4, 12, 2) for _ in range(50)]
    pts = np.clip(np.concatenate(paths), 0.5, 15.5)
    hd = rng.uniform(-math.pi, math.pi, len(pts))
    model.score(h, cs, pts, hd)
    score_ms = 1e3 * min(timed(lambda: model.score(h, cs, pts, hd))[0] for _ in range(20))
    print(f"{name:>6}  score of 250 queries: {score_ms:.2f} ms (bar 5)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--models", nargs="+", default=["spot", "hound"])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--baseline", default=BASELINE, help="git revision of the baseline")
    ap.add_argument("--no-score", action="store_true", help="skip the comparison with score")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    old = baseline_module(args.baseline)
    head = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True
    ).stdout.strip()
    print(f"machine: {machine()}; torch threads {args.threads}; commit {head}")
    print(f"load average (1 / 5 / 15 min) before: {load_avg()}")
    print(f"baseline: _dense.py at {args.baseline}; best of {args.repeats}, interleaved")
    for name in args.models:
        model = load(name)
        bench(model, Path(name).name if os.sep in name else name, old, args)
    print(f"load average (1 / 5 / 15 min) after: {load_avg()}")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
