"""MJX on a GPU: Hound and Spot rollouts through ``label_rollouts(backend="mjx")``, against native.

    .venv/bin/python scripts/bench_mjx_gpu.py [--robots hound spot] [--terrains 5] [--batch 1024]
    .venv/bin/python scripts/bench_mjx_gpu.py --smoke     # CPU: 1 terrain, 2 rollouts, 0.2 s

The check a session with a GPU runs (``pip install -U "jax[cuda12]"`` beside the ``mjx``
extra first: the venv's jax is the CPU build); it refuses to run at scale without one (MJX on
a CPU runs tens of steps per second and has been seen to hang in XLA). In one run, for each
robot, on ``--terrains`` terrains of the paper preset (kinds in turn, seed 42), ``--batch``
starts each drawn as ``vamos-sim collect`` draws them (``SeedSequence([0, i])``, only where the
robot can be placed):

- **native**: ``label_rollouts(..., backend="native")`` on every CPU thread;
- **mjx**: the same call with ``backend="mjx"`` (one jitted program per robot: every terrain
  after the first reuses its compile, see ``vamos_sim/sim/_mjx.py``); the first terrain's extra
  time is reported as the compile;

then throughput (physics steps/s, rollouts/s, compile s) and agreement, judged against the
tolerances below (MJX runs float32 and its collision and solver differ in detail from C MuJoCo,
and a falling quadruped is chaotic, so per-rollout equality is not expected):

- same cause for >= 90 % of the rollouts; success rates within 0.05;
- where the causes agree and the rollout terminated: |duration difference| <= 0.10 s for
  >= 90 % of them;
- where the causes agree: the largest base (x, y) distance over the common path rows is
  <= 0.05 m in the median and <= 0.25 m at the 90th percentile.

Prints the card (``jax.devices()``, ``nvidia-smi``), the load average and a markdown table for
``BENCHMARKS.md``; exit status 1 if a tolerance fails. The Spot controller is the numpy
perceptive trot, evaluated on the host between device steps (the learned policy is not the
data path's default), so Spot's figure includes a device -> host -> device round trip per
control step.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from vamos_sim.data import LabelConfig, RolloutLabels, label_rollouts
from vamos_sim.data.rows import terrain_starts
from vamos_sim.data.sampling import heading_of_bin
from vamos_sim.sim.engine import available_cpus
from vamos_sim.terrain import generate_set, load_set, preset_config

#: The tolerances of the module docstring.
CAUSE_AGREEMENT = 0.90
SUCCESS_DIFF = 0.05
DURATION_S, DURATION_SHARE = 0.10, 0.90
PATH_MEDIAN_M, PATH_P90_M = 0.05, 0.25


def card() -> str:
    """The accelerator, as JAX and nvidia-smi name it."""
    import jax

    devs = ", ".join(f"{d.platform}:{getattr(d, 'device_kind', '?')}" for d in jax.devices())
    smi = ""
    if shutil.which("nvidia-smi"):
        q = subprocess.run(
            ["nvidia-smi", "--query-gpu=name,memory.total,driver_version", "--format=csv,noheader"],
            capture_output=True,
            text=True,
            check=False,
        )
        smi = "; nvidia-smi: " + "; ".join(q.stdout.strip().splitlines())
    return f"jax {jax.__version__} devices [{devs}]{smi}"


def agreement(nat: list[RolloutLabels], mjx: list[RolloutLabels]) -> dict[str, Any]:
    """The tolerance figures of the module docstring over every rollout of every terrain."""
    cn = np.concatenate([x.cause for x in nat])
    cm = np.concatenate([x.cause for x in mjx])
    same = cn == cm
    dn = np.concatenate([x.duration_s for x in nat])
    dm = np.concatenate([x.duration_s for x in mjx])
    term = same & (cn != "timeout") & np.isin(cn, ["wall", "fall", "off_map"])
    ddur = np.abs(dn - dm)[term]
    worst = []
    for a, b in zip(nat, mjx, strict=True):
        for i in np.flatnonzero(a.cause == b.cause):
            k = int(min(a.path_len[i], b.path_len[i]))
            if k > 0:
                worst.append(float(np.max(np.linalg.norm(a.path[i, :k] - b.path[i, :k], axis=1))))
    w = np.asarray(worst) if worst else np.zeros(1)
    out = {
        "rollouts": len(cn),
        "cause_agreement": float(same.mean()),
        "success_native": float(np.mean(cn == "timeout")),
        "success_mjx": float(np.mean(cm == "timeout")),
        "duration_within": float(np.mean(ddur <= DURATION_S)) if len(ddur) else 1.0,
        "path_median_m": float(np.median(w)),
        "path_p90_m": float(np.percentile(w, 90)),
    }
    out["pass"] = {
        "causes": out["cause_agreement"] >= CAUSE_AGREEMENT,
        "success": abs(out["success_native"] - out["success_mjx"]) <= SUCCESS_DIFF,
        "durations": out["duration_within"] >= DURATION_SHARE,
        "paths": out["path_median_m"] <= PATH_MEDIAN_M and out["path_p90_m"] <= PATH_P90_M,
    }
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robots", nargs="+", default=["hound", "spot"])
    ap.add_argument("--terrains", type=int, default=5)
    ap.add_argument("--batch", type=int, default=1024, help="rollouts per terrain (one batch)")
    ap.add_argument("--horizon-s", type=float, default=None, help="default: the labels' 3 s")
    ap.add_argument("--smoke", action="store_true", help="tiny CPU check of this script")
    args = ap.parse_args()
    import jax

    on_gpu = jax.default_backend() != "cpu"
    if args.smoke:
        args.robots, args.terrains, args.batch, args.horizon_s = ["hound"], 1, 2, 0.2
    elif not on_gpu:
        print(
            "bench_mjx_gpu: no GPU (jax.default_backend() is 'cpu'): MJX at scale on a CPU "
            "is slow and can hang; run this on a GPU machine, or --smoke for a tiny CPU check",
            file=sys.stderr,
        )
        return 2
    print(f"# bench_mjx_gpu: {card()}")
    print(f"# load before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(
        f"# {args.terrains} terrains (paper preset) x {args.batch} rollouts, horizon "
        f"{args.horizon_s or LabelConfig().horizon_s} s; native on {available_cpus()} threads"
    )
    tmp = Path(tempfile.mkdtemp(prefix="bench_mjx_"))
    failed = False
    rows = []
    try:
        cfg = preset_config("paper_1000", out=tmp / "t", count=args.terrains, progress=False)
        generate_set(cfg)
        tset = load_set(tmp / "t")
        for robot in args.robots:
            nat, mj, t_nat, t_mjx, steps_nat, steps_mjx = [], [], 0.0, [], 0, 0
            for i in range(len(tset)):
                t = tset[i]
                s, bins = terrain_starts(robot, i, t, args.batch, seed=0)
                h = heading_of_bin(bins)
                kw: dict[str, Any] = dict(seed=0, horizon_s=args.horizon_s)
                t0 = time.perf_counter()
                nat.append(label_rollouts(robot, t, s, h, backend="native", **kw))
                t_nat += time.perf_counter() - t0
                steps_nat += nat[-1].env_steps
                t0 = time.perf_counter()
                mj.append(label_rollouts(robot, t, s, h, backend="mjx", **kw))
                t_mjx.append(time.perf_counter() - t0)
                steps_mjx += mj[-1].env_steps
                print(f"#   {robot} terrain {i} ({t.kind}): native {t_nat:.1f} s so far, "
                      f"mjx {t_mjx[-1]:.1f} s")  # fmt: skip
            steady = t_mjx[1:] if len(t_mjx) > 1 else t_mjx
            per = float(np.mean(steady))
            compile_s = t_mjx[0] - per if len(t_mjx) > 1 else float("nan")
            mjx_s = per * len(t_mjx)
            ag = agreement(nat, mj)
            failed |= not all(ag["pass"].values())
            rows.append(
                f"| {robot} | {args.terrains} x {args.batch} | {steps_nat / t_nat:,.0f} | "
                f"{steps_mjx / mjx_s:,.0f} | {ag['rollouts'] / mjx_s:,.1f} | {compile_s:.1f} | "
                f"{ag['cause_agreement']:.3f} | {ag['success_native']:.2f} / "
                f"{ag['success_mjx']:.2f} | {ag['duration_within']:.2f} | "
                f"{ag['path_median_m']:.3f} / {ag['path_p90_m']:.3f} | "
                f"{'PASS' if all(ag['pass'].values()) else 'FAIL ' + str(ag['pass'])} |"
            )
        print()
        print(
            "| robot | terrains x batch | native steps/s | mjx steps/s (compiled) | mjx "
            "rollouts/s | compile s | same cause | success native / mjx | durations within "
            "0.1 s | path dev. median / p90 m | tolerances |"
        )
        print("|---|---|---|---|---|---|---|---|---|---|---|")
        print("\n".join(rows))
        print(f"# load after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 1 if failed and not args.smoke else 0


if __name__ == "__main__":
    raise SystemExit(main())
