"""``vamos-sim bench``: closed-loop benchmarks with and without modulation, in the same run.

    vamos-sim bench --scenario cross-embodiment --robot hound --runs 10 [--seed 0] [--json]
    vamos-sim bench --scenario my-scene.json --robot hound --runs 10     a scenario file
    vamos-sim bench --all --out DIR [--runs 10]      markdown report, tables and plots
    vamos-sim bench --worlds 30 --world-seed S --robot hound [--json]   procedural worlds

Each invocation runs every run once per selection mode (with: the robot's affordance model
re-ranks the scripted planner's candidates; without: the planner's first candidate) on the same
seeds, all of them stepped together (``runner.run_batch``). ``--json`` makes the last line one
object ``{"scenario", "robot", "runs", "seed", "with_modulation": {...},
"without_modulation": {...}}`` (``metrics.summarise``).

A ``--scenario`` value ending in ``.json`` is a scenario file (``nav.scenario_file``): its one
scene, ``--seed`` seeding the runs only, and ``"scenario"`` in the JSON line is the file's
``name`` (a file exported from a built-in gives the built-in's line, ``wall_s`` aside). Built-in
names are built from ``--seed``. Either way the scene is checked and the scripted proposer set
up from it (``scenario_file.load_scenario``, ``proposer_for``) before anything runs.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vamos_sim.errors import UserError
from vamos_sim.nav.metrics import by_mode, format_table, summarise
from vamos_sim.nav.runner import RunConfig, RunResult, run_batch
from vamos_sim.nav.scenario_file import (
    default_proposer,
    is_scenario_file,
    load_scenario,
    proposer_for,
)
from vamos_sim.nav.scenarios import COURSES, Scenario, expand
from vamos_sim.nav.worlds import FAMILIES
from vamos_sim.robots import BUILTIN_ROBOTS, check_robot

log = logging.getLogger(__name__)

FORMAT = "vamos-sim nav report"
"""The ``format`` of a ``bench --all`` output directory."""
FORMAT_VERSION = 1
"""Its layout version."""
ALL: tuple[tuple[str, str], ...] = tuple(
    (s, r)
    for s in ("cross-embodiment", "obstacle-filter", *COURSES)
    for r in sorted(BUILTIN_ROBOTS)
)
"""What ``--all`` runs: (scenario, robot), the built-in robots (the paper's report); a plugin
robot runs with ``--scenario S --robot NAME --affordance DIR``."""


@dataclass(frozen=True, kw_only=True)
class BenchConfig:
    """``vamos-sim bench``."""

    scenario: str | None = None
    """Scenario or suite: ``cross-embodiment``, ``obstacle-filter``, ``courses`` or one course
    (``course-corridor`` ...); or a scenario file, a value ending in ``.json`` (``vamos-sim
    scenario export`` writes one)."""
    robot: str = "hound"
    """A registered robot (``vamos-sim robots list``)."""
    runs: int = 10
    """Runs per selection mode (>= 1)."""
    seed: int = 0
    """Seed of the scene (a built-in's) and of the runs (starts, planner samples)."""
    json: bool = False
    """End with one JSON line of the results."""
    all: bool = False
    """Run every scenario with both robots and write a report to ``--out``."""
    out: Path | None = None
    """Report directory of ``--all``."""
    force: bool = False
    """Replace a report made with other settings."""
    affordance: str | None = None
    """Affordance model directory (default: the robot's shipped model)."""
    timeout_s: float = 180.0
    """Time-out of a run, seconds (the paper's 3 minutes)."""
    proposer: str | None = None
    """The planner: ``sampler`` (told no routes; the default for a scenario file and for
    worlds) or ``scripted`` (along the scene's routes; the default for a built-in)."""
    worlds: int | None = None
    """Run procedural worlds instead of a scenario: this many per family (``nav.worlds``)."""
    world_seed: int = 0
    """Seed of the worlds (``--seed`` seeds the runs)."""
    families: tuple[str, ...] = FAMILIES
    """World families to run (``stairs-ramp``, ``wall-gap``, ``boxes``, ``mounds``, ``wfc``,
    ``corridor``)."""
    runs_per_world: int = 1
    """Runs per world and mode."""
    save_worlds: Path | None = None
    """Write each world as a scenario file here (``bench --scenario DIR/NAME.json`` runs one
    again alone)."""
    min_score: float | None = None
    """The least score a candidate needs with modulation (default ``EpisodeConfig``'s)."""

    def __post_init__(self) -> None:
        RunConfig(runs=self.runs, seed=self.seed, timeout_s=self.timeout_s)  # the runs' checks


def scenes(value: str, seed: int, proposer: str | None = None) -> list[Scenario]:
    """The scenarios a ``--scenario`` value stands for: a file's one, a built-in's, a suite's
    (built from ``seed``), each checked and with its proposer (``proposer_for``; None: the
    value's default); a bad file, unknown name or proposer, or a route-less scene for the
    scripted proposer is a one-line ``UserError``."""
    if is_scenario_file(value):
        found = [load_scenario(value)]
    else:
        found = [load_scenario(name, seed) for name in expand(value)]
    for sc in found:
        proposer_for(sc, proposer or default_proposer(value))
    return found


def _check(cfg: BenchConfig) -> list[Scenario]:
    """The options checked; the scenarios to run (none with ``--all``)."""
    if isinstance(cfg.runs, bool) or int(cfg.runs) != cfg.runs or cfg.runs < 1:
        raise UserError(f"--runs must be an integer >= 1, got {cfg.runs!r}.")
    chosen = [cfg.all, cfg.scenario is not None, cfg.worlds is not None]
    if sum(chosen) != 1:
        raise UserError(
            "give one of --scenario NAME (or FILE.json), --worlds N or --all --out DIR."
        )
    if cfg.worlds is not None:
        if isinstance(cfg.worlds, bool) or int(cfg.worlds) != cfg.worlds or cfg.worlds < 1:
            raise UserError(f"--worlds must be an integer >= 1, got {cfg.worlds!r}.")
        bad = [f for f in cfg.families if f not in FAMILIES]
        if bad or not cfg.families:
            raise UserError(
                f"--families: unknown {', '.join(map(repr, bad)) or '(none given)'}; valid: "
                f"{', '.join(FAMILIES)}."
            )
        if int(cfg.runs_per_world) != cfg.runs_per_world or cfg.runs_per_world < 1:
            raise UserError(
                f"--runs-per-world must be an integer >= 1, got {cfg.runs_per_world!r}."
            )
        if cfg.proposer is not None and cfg.proposer != "sampler":
            raise UserError(
                f"--proposer {cfg.proposer!r}: worlds have no planner routes; use the sampler."
            )
    if cfg.all and cfg.out is None:
        raise UserError("--all writes a report: give --out DIR.")
    found = scenes(cfg.scenario, cfg.seed, cfg.proposer) if cfg.scenario is not None else []
    check_robot(cfg.robot)
    return found


def bench_one(
    scenario: str | Scenario,
    robot: str,
    *,
    runs: int,
    seed: int,
    affordance: str | None = None,
    timeout_s: float = 180.0,
    proposer: str | None = None,
) -> tuple[list[RunResult], dict[str, Any]]:
    """Run one scenario (not a suite: a built-in's name, built from ``seed``, a file's path, or a
    ``Scenario``) for one robot in both modes, the runs seeded by ``seed``, with ``proposer``
    (None: ``default_proposer``'s; the scripted planner for a ``Scenario``); (results, summary
    by mode)."""
    from vamos_sim import affordance as aff

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario, seed)
    if proposer is None:
        proposer = "scripted" if isinstance(scenario, Scenario) else default_proposer(scenario)
    prop = proposer_for(sc, proposer)
    model = aff.load(affordance if affordance is not None else robot, robot=robot)
    t0 = time.perf_counter()
    res = run_batch(sc, robot, prop, model, RunConfig(runs=runs, seed=seed, timeout_s=timeout_s))
    log.info("%s / %s: %d runs x 2 modes in %.1f s", sc.name, robot, runs, time.perf_counter() - t0)
    return res, by_mode(res)


def bench(cfg: BenchConfig) -> Iterator[str]:
    """What ``vamos-sim bench`` does, as the text it prints, each block when it is ready: with
    ``--all`` the report's path once it is written; else each scenario's table when its runs
    end, the wall time, and with ``--json`` one JSON line. The options are checked first."""
    found = _check(cfg)
    if cfg.worlds is not None:
        from vamos_sim.nav.world_bench import bench_worlds, format_worlds

        if cfg.save_worlds is not None:
            cfg.save_worlds.mkdir(parents=True, exist_ok=True)
        found_doc, _ = bench_worlds(
            cfg.worlds,
            cfg.world_seed,
            cfg.robot,
            families=cfg.families,
            runs_per_world=cfg.runs_per_world,
            seed=cfg.seed,
            affordance=cfg.affordance,
            timeout_s=cfg.timeout_s,
            min_score=cfg.min_score,
            save_worlds=cfg.save_worlds,
        )
        yield format_worlds(found_doc)
        yield f"wall time {found_doc['wall_s']:.1f} s (world checks {found_doc['check_s']:.1f} s)"
        if cfg.json:
            yield json.dumps(found_doc)
        return
    if cfg.all:
        from vamos_sim.nav.report import write_report

        assert cfg.out is not None
        write_report(
            cfg.out, runs=cfg.runs, seed=cfg.seed, force=cfg.force, timeout_s=cfg.timeout_s
        )
        yield f"report: {cfg.out / 'report.md'}"
        return
    assert cfg.scenario is not None
    everything: list[RunResult] = []
    per: dict[str, Any] = {}
    t0 = time.perf_counter()
    for sc in found:
        name = sc.name
        res, summ = bench_one(
            sc,
            cfg.robot,
            runs=cfg.runs,
            seed=cfg.seed,
            affordance=cfg.affordance,
            timeout_s=cfg.timeout_s,
            proposer=cfg.proposer or default_proposer(cfg.scenario),
        )
        everything += res
        per[name] = summ
        yield format_table(f"{name} / {cfg.robot} ({cfg.runs} runs, seed {cfg.seed})", summ)
    wall = time.perf_counter() - t0
    yield f"wall time {wall:.1f} s"
    if cfg.json:
        doc: dict[str, Any] = {
            "scenario": found[0].name if is_scenario_file(cfg.scenario) else cfg.scenario,
            "robot": cfg.robot,
            "runs": cfg.runs,
            "seed": cfg.seed,
        }
        for mode in ("with", "without"):
            doc[f"{mode}_modulation"] = summarise([r for r in everything if r.mode == mode])
        if len(found) > 1:
            doc["scenarios"] = per
        doc["wall_s"] = round(wall, 1)
        yield json.dumps(doc)


def demo_closed_loop(
    out: Path, robots: tuple[str, ...], *, runs: int, seed: int = 0, timeout_s: float = 120.0
) -> dict[str, Any]:
    """The demo's closed-loop stage: ``cross-embodiment`` with and without modulation for each
    robot whose shipped affordance model is there (the others are listed as skipped, with the
    command that makes their model), ``out/results.json`` and one path figure per robot.
    Returns ``{robot: summary by mode | {"skipped": why}}``."""
    from vamos_sim.nav.report import plot_paths
    from vamos_sim.outputs import write_json

    out.mkdir(parents=True, exist_ok=True)
    doc: dict[str, Any] = {}
    for robot in robots:
        try:
            res, summ = bench_one(
                "cross-embodiment", robot, runs=runs, seed=seed, timeout_s=timeout_s
            )
        except (FileNotFoundError, OSError, ValueError) as e:
            doc[robot] = {"skipped": str(e)}
            continue
        doc[robot] = summ
        plot_paths(out / f"paths_cross-embodiment_{robot}.png", "cross-embodiment", seed, res)
    write_json(out / "results.json", {"scenario": "cross-embodiment", "runs": runs, **doc})
    return doc
