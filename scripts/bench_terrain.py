"""Benchmark: terrain generation rate per kind, and the paper's 1000-terrain set end to end.

Usage: ``.venv/bin/python scripts/bench_terrain.py [--count 1000] [--workers 1 2]``
(``make bench`` runs it with the defaults). Prints the machine, then

1. per kind: terrains/s and ms per terrain for ``generate(kind, seed=i)`` at the paper defaults
   (10 m x 10 m, 0.05 m cells) in this process;
2. the default preset (``terrains/paper_1000.json``) generated and written to a fresh temporary
   directory with each worker count, wall time from the call to the complete manifest (worker
   start-up, generation, compression, fsync'd atomic writes). 1 worker is the baseline of the
   same run. Target: <= 30 s with 2 workers on a 2-core machine.
"""

from __future__ import annotations

import os
import platform
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tyro

import vamos_sim
from vamos_sim.terrain import generate, generate_set, kinds, preset_config


@dataclass(frozen=True, kw_only=True)
class BenchConfig:
    """Terrain benchmark options."""

    preset: str = "paper_1000"
    """Terrain-set preset for the end-to-end timing."""
    count: int | None = None
    """Terrains in the set (default: the preset's, 1000)."""
    workers: tuple[int, ...] = (1, 2)
    """Worker counts to time the set with (the first is the baseline)."""
    min_seconds: float = 1.0
    """Time each kind for at least this long (and at least 5 terrains)."""
    tmp: Path | None = None
    """Directory for the temporary sets (default: the system temp dir)."""


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> str:
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return (
        f"{cpu_model()}; {os.cpu_count()} logical cores ({usable} usable); "
        f"Python {platform.python_version()}, numpy {np.__version__}, vamos-sim "
        f"{vamos_sim.__version__}"
    )


def bench_kind(kind: str, min_seconds: float) -> tuple[int, float]:
    """(terrains generated, seconds) for ``kind`` at its defaults, seeds 0, 1, 2, ..."""
    generate(kind, seed=10_000)  # warm caches / lazy imports outside the timing
    n, t0 = 0, time.perf_counter()
    while n < 5 or time.perf_counter() - t0 < min_seconds:
        generate(kind, seed=n)
        n += 1
    return n, time.perf_counter() - t0


def main(cfg: BenchConfig) -> None:
    print(f"machine: {machine()}")
    print("\n1. generate(kind, seed=i), paper defaults (200 x 200 cells), one process")
    print(f"   {'kind':<18}{'terrains/s':>12}{'ms each':>10}{'n':>6}")
    for kind in kinds():
        n, dt = bench_kind(kind, cfg.min_seconds)
        print(f"   {kind:<18}{n / dt:>12.1f}{1000 * dt / n:>10.2f}{n:>6}")

    root = Path(tempfile.mkdtemp(prefix="bench_terrain_", dir=cfg.tmp))
    try:
        base = None
        extra = {} if cfg.count is None else {"count": cfg.count}
        probe = preset_config(cfg.preset, out=root / "probe", **extra)
        print(
            f"\n2. preset {cfg.preset!r}: {probe.count} terrains, shard_size {probe.shard_size}, "
            f"written to {root}"
        )
        print(f"   {'workers':>8}{'wall s':>9}{'terrains/s':>12}{'speed-up':>10}{'MB':>8}")
        for w in cfg.workers:
            out = root / f"w{w}"
            set_cfg = preset_config(cfg.preset, out=out, workers=w, progress=False, **extra)
            t0 = time.perf_counter()
            generate_set(set_cfg)
            dt = time.perf_counter() - t0
            base = dt if base is None else base
            mb = sum(p.stat().st_size for p in out.iterdir()) / 1e6
            print(f"   {w:>8}{dt:>9.1f}{set_cfg.count / dt:>12.1f}{base / dt:>9.2f}x{mb:>8.1f}")
            shutil.rmtree(out)
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":  # guard: the set's worker processes are spawned
    main(tyro.cli(BenchConfig))
