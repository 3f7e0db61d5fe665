"""``vamos-sim bench --worlds N``: the closed loop on procedural worlds, with and without
modulation.

    vamos-sim bench --worlds 30 --world-seed 5 --robot hound [--families wall-gap boxes]
                    [--runs-per-world 1] [--seed 0] [--save-worlds DIR] [--json]

``--world-seed`` draws the worlds (``worlds.make_worlds``: N per family, each route-checked with
every built-in robot, so the worlds of a seed are the same whichever robot runs them); ``--seed``
the runs (start jitter, planner samples). Each family's ``N x K`` runs per mode step together
in one batch on the family's tiled worlds (``worlds.sheet``, ``runner.run_batch``), the
planner the route-free sampler (``--proposer sampler``; the worlds' routes are the generator's,
never the planner's). The last line of ``--json`` is::

    {"robot", "worlds", "worlds_total", "runs_per_world", "world_seed", "seed", "redrawn",
     "with_modulation": {...}, "without_modulation": {...},
     "families": {"stairs-ramp": {"with_modulation": {...}, "without_modulation": {...}}, ...}}

each summary ``metrics.summarise_worlds``'s (success rate and its 95% Wilson interval, BARN's
score with OT = the world's checked route length / the robot's command speed, interventions,
interventions per success, time-outs, causes).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from vamos_sim.nav.metrics import summarise_worlds
from vamos_sim.nav.runner import RunConfig, RunResult, run_batch
from vamos_sim.nav.scenario_file import proposer_for, write_scenario
from vamos_sim.nav.worlds import FAMILIES, World, WorldSet, make_worlds, sheet
from vamos_sim.robots import BUILTIN_ROBOTS, get_robot

log = logging.getLogger(__name__)


def run_family(
    worlds: Sequence[World],
    robot: str,
    affordance: Any,
    *,
    runs_per_world: int,
    seed: int,
    timeout_s: float,
    proposer: str = "sampler",
    min_score: float | None = None,
) -> tuple[list[RunResult], list[float]]:
    """Every world of one family, ``runs_per_world`` runs each per mode, in one batch: (results,
    mode by mode and run by run as ``run_batch`` orders them; each result's OT, seconds). Run
    ``i`` is world ``i // runs_per_world``'s."""
    whole, tiled = sheet(worlds)
    episodes = [tiled[i] for i in range(len(worlds)) for _ in range(runs_per_world)]
    cfg = RunConfig(runs=len(episodes), seed=seed, timeout_s=timeout_s)
    if min_score is not None:
        cfg = replace(cfg, min_score=min_score)
    prop = proposer_for(worlds[0].scenario, proposer)
    res = run_batch(whole, robot, prop, affordance, cfg, episodes=episodes)
    speed = float(get_robot(robot).command_speed)
    ot = [worlds[r.run // runs_per_world].route_m / speed for r in res]
    return res, ot


def bench_worlds(
    n: int,
    world_seed: int,
    robot: str,
    *,
    families: Sequence[str] = FAMILIES,
    runs_per_world: int = 1,
    seed: int = 0,
    affordance: str | None = None,
    timeout_s: float = 180.0,
    proposer: str = "sampler",
    min_score: float | None = None,
    save_worlds: Path | None = None,
    worlds: WorldSet | None = None,
) -> tuple[dict[str, Any], dict[str, list[RunResult]]]:
    """The worlds benchmark (module docstring): (the JSON document, results per family)."""
    from vamos_sim import affordance as aff

    t0 = time.perf_counter()
    if worlds is None:
        worlds = make_worlds(n, world_seed, families, robots=sorted(BUILTIN_ROBOTS))
    t_check = time.perf_counter() - t0
    log.info("worlds: %d per family drawn and checked in %.1f s", n, t_check)
    if save_worlds is not None:
        for ws in worlds.worlds.values():
            for w in ws:
                write_scenario(w.scenario, save_worlds / f"{w.scenario.name}.json", force=True)
    model = aff.load(affordance if affordance is not None else robot, robot=robot)
    doc: dict[str, Any] = {
        "robot": robot,
        "worlds": n,
        "worlds_total": n * len(families),
        "runs_per_world": runs_per_world,
        "world_seed": world_seed,
        "seed": seed,
        "redrawn": sum(worlds.redrawn.values()),
    }
    every: dict[str, list[RunResult]] = {}
    ots: dict[str, list[float]] = {}
    doc["families"] = {}
    for family in families:
        t1 = time.perf_counter()
        res, ot = run_family(
            worlds.worlds[family],
            robot,
            model,
            runs_per_world=runs_per_world,
            seed=seed,
            timeout_s=timeout_s,
            proposer=proposer,
            min_score=min_score,
        )
        every[family], ots[family] = res, ot
        doc["families"][family] = _by_mode(res, ot) | {"redrawn": worlds.redrawn[family]}
        log.info("worlds %s / %s: %.1f s", family, robot, time.perf_counter() - t1)
    all_res = [r for f in families for r in every[f]]
    all_ot = [o for f in families for o in ots[f]]
    doc |= _by_mode(all_res, all_ot)
    doc["check_s"] = round(t_check, 1)
    doc["wall_s"] = round(time.perf_counter() - t0, 1)
    # The overall summaries before the families (the key order).
    order = ["robot", "worlds", "worlds_total", "runs_per_world", "world_seed", "seed", "redrawn"]
    order += ["with_modulation", "without_modulation", "families", "check_s", "wall_s"]
    return {k: doc[k] for k in order if k in doc}, every


def _by_mode(res: Sequence[RunResult], ot: Sequence[float]) -> dict[str, Any]:
    out = {}
    for mode in ("with", "without"):
        pick = [i for i, r in enumerate(res) if r.mode == mode]
        out[f"{mode}_modulation"] = summarise_worlds([res[i] for i in pick], [ot[i] for i in pick])
    return out


def format_worlds(doc: dict[str, Any]) -> str:
    """The worlds table: a row per family and mode, then the whole."""
    head = (
        f"worlds / {doc['robot']} ({doc['worlds']} per family, world seed {doc['world_seed']}, "
        f"seed {doc['seed']}, {doc['runs_per_world']} run(s) each, {doc['redrawn']} redrawn)"
    )
    lines = [
        head,
        f"{'family':14s} {'mode':8s} {'success':>8s} {'95% CI':>13s} {'score':>6s} "
        f"{'NI':>5s} {'T':>3s}  causes",
    ]

    def row(name: str, mode: str, s: dict[str, Any]) -> str:
        lo, hi = s["success_ci"]
        ni = s["interventions_per_success"]
        causes = ", ".join(f"{k} {v}" for k, v in s["causes"].items())
        return (
            f"{name:14s} {mode:8s} {s['success_rate']:>8.0%} {f'[{lo:.2f}, {hi:.2f}]':>13s} "
            f"{s['score']:>6.3f} {'-' if ni is None else f'{ni:.2f}':>5s} {s['timeouts']:>3d}"
            f"  {causes}"
        )

    for family, d in doc["families"].items():
        for mode in ("with", "without"):
            lines.append(row(family, mode, d[f"{mode}_modulation"]))
    for mode in ("with", "without"):
        lines.append(row("all", mode, doc[f"{mode}_modulation"]))
    return "\n".join(lines)
