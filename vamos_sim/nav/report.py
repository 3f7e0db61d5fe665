"""``vamos-sim bench --all --out DIR``: every scenario, both robots, one markdown report.

DIR holds ``manifest.json`` (format ``"vamos-sim nav report"``), ``results.json`` (every
summary), ``report.md`` (the paper-style tables: success, interventions on successful runs,
time-outs, path choices, with and without modulation; then the paper's Table 1 layout, a row
per course: SR %, NI averaged over the successful runs, T a count, :func:`table1`) and one
``paths_<scenario>_<robot>.png`` per row (the runs' paths over the scene, both modes). A robot
whose affordance model is missing is reported as such, not run.

The settings are the runs, seed, time-out, the (scenario, robot) pairs and the sha256 of each
robot's model weights. A re-run with the same settings reuses every pair already done
(``results.json`` is written after each pair, so an interrupted report resumes where it
stopped; a finished one is only written out again); other settings are refused, naming what
changed (``runs: 1 -> 2``), unless ``--force``.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path
from typing import Any

import numpy as np

from vamos_sim._changes import describe_changes
from vamos_sim.nav.bench import ALL, FORMAT, FORMAT_VERSION, bench_one
from vamos_sim.nav.runner import RunResult
from vamos_sim.nav.scenarios import get_scenario
from vamos_sim.outputs import (
    atomic_path,
    atomic_write,
    prepare_output,
    read_bytes,
    write_json,
    write_manifest,
)

log = logging.getLogger(__name__)

OWNED = ("report.md", "results.json", "paths_*.png", "success_table.png", "path_choice.png")
"""The files a report directory holds besides its manifest (the last two: the figures that
``vamos-sim bench --all`` and ``vamos-sim figures bench`` draw from results.json)."""


def plot_paths(path: Path, scenario: str, seed: int, results: list[RunResult]) -> None:
    """Top-down heights of the scene with every run's path (with: blue, without: orange)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sc = get_scenario(scenario, seed)
    t = sc.terrain
    fig, ax = plt.subplots(figsize=(6, 6 * t.size[1] / t.size[0] + 0.5))
    ax.imshow(t.heights, origin="lower", extent=(0, t.size[0], 0, t.size[1]), cmap="gray")
    for r in results:
        if len(r.path) > 1:
            p = np.asarray(r.path)
            ax.plot(
                p[:, 0],
                p[:, 1],
                color="tab:blue" if r.mode == "with" else "tab:orange",
                lw=1.0,
                alpha=0.8,
            )
    ax.plot(*sc.start[:2], "go")
    ax.plot(*sc.goal, "r*", ms=12)
    ax.set_title(f"{scenario}: with (blue) / without (orange) modulation")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=90)
    plt.close(fig)


def _row(scenario: str, robot: str, mode: str, s: dict[str, Any]) -> str:
    ch = ", ".join(f"{k} {v}" for k, v in s["choices"].items())
    return (
        f"| {scenario} | {robot} | {mode} | {s['success_rate']:.0%} | {s['interventions']} | "
        f"{s['timeouts']} | {ch} |"
    )


def table1(results: dict[str, Any]) -> list[str]:
    """The paper's Table 1 layout of ``results`` (``"scenario/robot"`` -> summary by mode): a
    row per course, per robot and mode SR (success, %), NI (interventions averaged over the
    successful runs) and T (time-outs, a count)."""
    scenarios = list(dict.fromkeys(k.split("/")[0] for k in results))
    robots = sorted({k.split("/")[1] for k in results})
    cols = [(r, m) for r in robots for m in ("with", "without")]
    head = "| course | " + " | ".join(f"{r} {m}: SR / NI / T" for r, m in cols) + " |"
    lines = ["## Table 1 layout", "", head, "|---|" + "---|" * len(cols)]
    for sc in scenarios:
        cells = []
        for r, m in cols:
            s = results.get(f"{sc}/{r}", {}).get(f"{m}_modulation")
            if not isinstance(s, dict):
                cells.append("-")
                continue
            ok = round(s["success_rate"] * s["runs"]) if "runs" in s else None
            ni = f"{s['interventions'] / ok:.2f}" if ok else "-"
            cells.append(f"{s['success_rate']:.0%} / {ni} / {s['timeouts']}")
        lines.append(f"| {sc} | " + " | ".join(cells) + " |")
    return lines


def write_report(
    out: Path,
    *,
    runs: int,
    seed: int,
    force: bool,
    timeout_s: float = 180.0,
    which: tuple[tuple[str, str], ...] | None = None,
    affordances: dict[str, str] | None = None,
) -> dict[str, Any]:
    """Run ``which`` ((scenario, robot) pairs; default ``ALL``) and write the report (module
    docstring). affordances: robot -> model directory (default: the shipped models)."""
    from vamos_sim import affordance as aff

    which = ALL if which is None else which
    models = {r: (affordances or {}).get(r, r) for r in sorted({r for _, r in which})}
    settings = {
        "runs": runs,
        "seed": seed,
        "timeout_s": timeout_s,
        "which": [list(w) for w in which],
        "models": {r: aff.weights_sha256(m) for r, m in models.items()},
    }
    prep = prepare_output(
        out,
        FORMAT,
        force=force,
        owned=list(OWNED),
        changes=lambda m: describe_changes(m.get("settings"), settings),
    )
    done = _results_so_far(out) if prep.state == "resume" else {}
    write_manifest(out, FORMAT, FORMAT_VERSION, complete=False, settings=settings)
    results: dict[str, Any] = {}
    lines = [
        "# vamos-sim closed-loop benchmarks",
        "",
        f"`vamos-sim bench --all --out {out} --runs {runs} --seed {seed}`: {runs} runs per mode, "
        "the same seeds with and without modulation (scripted planner, each robot's shipped "
        "affordance model, each robot's default controller).",
        "",
        "| scenario | robot | modulation | success | interventions (successful runs) | "
        "time-outs | path choice |",
        "|---|---|---|---|---|---|---|",
    ]
    reused = 0
    for scenario, robot in which:
        key = f"{scenario}/{robot}"
        paths_png = out / f"paths_{scenario}_{robot}.png"
        if key in done and ("error" in done[key] or paths_png.is_file()):
            results[key] = done[key]
            reused += 1
        else:
            results[key] = _bench_pair(
                scenario, robot, paths_png, runs=runs, seed=seed, timeout_s=timeout_s,
                affordance=(affordances or {}).get(robot),
            )  # fmt: skip
            write_json(out / "results.json", {**done, **results})  # what a re-run reuses
        summ = results[key]
        if "error" in summ:
            lines.append(f"| {scenario} | {robot} | - | not run: {summ['error']} | | | |")
            continue
        for mode, s in summ.items():
            if isinstance(s, dict):
                lines.append(_row(scenario, robot, mode.split("_")[0], s))
    if reused:
        log.info("%s: %d of %d results reused (the same settings)", out, reused, len(which))
    lines += ["", *table1(results), "", "Paths: `paths_<scenario>_<robot>.png`."]
    write_json(out / "results.json", results)
    atomic_write(out / "report.md", "\n".join(lines) + "\n")
    write_manifest(out, FORMAT, FORMAT_VERSION, complete=True, settings=settings)
    return results


def _bench_pair(
    scenario: str,
    robot: str,
    paths_png: Path,
    *,
    runs: int,
    seed: int,
    timeout_s: float,
    affordance: str | None,
) -> dict[str, Any]:
    """One (scenario, robot) pair of the report: its summary by mode (and wall time) with its
    path figure, or ``{"error": why}`` for a robot without an affordance model."""
    t0 = time.perf_counter()
    try:
        res, summ = bench_one(
            scenario, robot, runs=runs, seed=seed, timeout_s=timeout_s, affordance=affordance
        )
    except FileNotFoundError as e:
        return {"error": str(e)}
    summ["wall_s"] = round(time.perf_counter() - t0, 1)
    plot_paths(paths_png, scenario, seed, res)
    return summ


def _results_so_far(out: Path) -> dict[str, Any]:
    """The pairs an earlier run of the same settings finished (its ``results.json``)."""
    try:
        doc = json.loads(read_bytes(out / "results.json"))
    except (FileNotFoundError, ValueError):
        return {}
    return doc if isinstance(doc, dict) else {}
