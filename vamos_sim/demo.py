"""``vamos-sim demo``: the main job of vamos-sim on a small default, end to end.

For now: a small terrain set (the ``demo`` preset, 10 terrains of the five kinds), a PNG preview
of each terrain, a contact sheet of all of them, and traversability labels: each robot's own
controller rolled out in MuJoCo from random starts and headings on every terrain, labelled the
paper's way (``labels.json``, a success-rate table per kind and robot on stdout), and closed-loop
runs of the ``cross-embodiment`` scene with and without modulation (``nav/``, a table on stdout).
The demo grows with the pipeline: each stage
is one function ``stage(cfg, ctx) -> None`` in ``STAGES``, run in order; ``ctx`` carries what the
earlier stages made (paths, objects) to the later ones.
"""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)


@dataclass(frozen=True, kw_only=True)
class DemoConfig:
    """What the demo makes, and where."""

    out: Path = Path("demo_out")
    """Output directory; the demo owns it (its terrain set is replaced if its settings changed)."""
    preset: str = "demo"
    """Terrain-set preset in terrains/ (``demo``: 10 terrains of 10 m x 10 m, five kinds)."""
    count: int | None = None
    """Number of terrains (default: the preset's, 10)."""
    seed: int | None = None
    """Set seed (default: the preset's)."""
    workers: int = 2
    """Worker processes."""
    progress: bool = True
    """Show progress bars."""
    robots: tuple[str, ...] = ("spot", "hound")
    """Robots whose controllers are rolled out on every terrain (``vamos_sim.robots`` names)."""
    rollouts_per_terrain: int = 16
    """Rollouts per terrain and robot: starts uniform in the terrain's interior (1 m margin),
    headings uniform in [0, 2 pi); 0 skips the labels stage."""
    nav_runs: int = 4
    """Closed-loop runs per robot and mode on the ``cross-embodiment`` scene, with and without
    modulation by the shipped affordance models (``vamos-sim bench``); 0 skips the stage."""


Stage = Callable[[DemoConfig, dict[str, Any]], None]


def stage_terrains(cfg: DemoConfig, ctx: dict[str, Any]) -> None:
    """Generate the terrain set into ``out/terrains``; ``ctx["terrains"]`` = the loaded set."""
    from vamos_sim.terrain import generate_set, load_set, preset_config

    given = {k: v for k, v in (("count", cfg.count), ("seed", cfg.seed)) if v is not None}
    set_cfg = preset_config(
        cfg.preset,
        out=cfg.out / "terrains",
        workers=cfg.workers,
        force=True,
        progress=cfg.progress,
        **given,
    )
    report = generate_set(set_cfg)
    ctx["terrain_set"] = report
    ctx["set_seed"] = set_cfg.seed
    ctx["terrains"] = load_set(report.out)


def stage_previews(cfg: DemoConfig, ctx: dict[str, Any]) -> None:
    """A preview PNG per terrain in ``out/previews`` and a contact sheet ``out/terrains.png``."""
    from vamos_sim.terrain import save_contact_sheet, save_preview

    terrains = ctx["terrains"]
    previews = cfg.out / "previews"
    paths = [
        save_preview(t, previews / f"terrain_{i:04d}.png", title=f"#{i}")
        for i, t in enumerate(terrains)
    ]
    sheet = save_contact_sheet(
        list(terrains), cfg.out / "terrains.png", labels=[f"#{i}" for i in range(len(terrains))]
    )
    ctx["previews"] = paths
    ctx["contact_sheet"] = sheet


def stage_labels(cfg: DemoConfig, ctx: dict[str, Any]) -> None:
    """Label random rollouts of every robot on every terrain; writes ``out/labels.json``.

    Starts and headings are drawn from ``np.random.default_rng([set seed, terrain index])`` so
    the same demo gives the same labels; ``ctx["labels"]`` = the JSON document.
    """
    import json

    import numpy as np

    from vamos_sim.data import LabelConfig, label_rollouts
    from vamos_sim.data.sampling import heading_of_bin, sample_starts, travel_distance
    from vamos_sim.outputs import atomic_write
    from vamos_sim.robots import get_robot

    label_cfg = LabelConfig()

    n = cfg.rollouts_per_terrain
    if n < 0:
        raise ValueError(f"rollouts_per_terrain must be >= 0, got {n}")
    if n == 0:
        return
    terrains = ctx["terrains"]
    set_seed = int(ctx["set_seed"])
    rows = []
    for i, terrain in enumerate(terrains):
        rng = np.random.default_rng([set_seed, i])
        for robot in cfg.robots:
            # The data set's own sampler: 8 heading bins, starts clear of the map's edge.
            starts, bins = sample_starts(
                terrain.size,
                n,
                rng,
                margin_m=label_cfg.off_map_margin_m,
                travel_m=travel_distance(get_robot(robot).command_speed, label_cfg.horizon_s),
            )
            lab = label_rollouts(robot, terrain, starts, heading_of_bin(bins), seed=i)
            causes = {c: int(np.count_nonzero(lab.cause == c)) for c in sorted(set(lab.cause))}
            rows.append(
                {
                    "terrain": i,
                    "kind": terrain.kind,
                    "robot": robot,
                    "rollouts": n,
                    "success_rate": float(np.mean(lab.success[lab.labelled]))
                    if lab.labelled.any()
                    else None,
                    "causes": causes,
                    "mean_distance_m": float(np.nanmean(lab.distance_m)),
                }
            )
    doc = {"horizon_s": float(lab.horizon_s), "rows": rows}
    path = cfg.out / "labels.json"
    atomic_write(path, json.dumps(doc, indent=1))  # NaN allowed: a robot with no valid rollout
    ctx["labels"] = doc
    ctx["labels_path"] = path


def _label_table(doc: dict[str, Any], robots: tuple[str, ...]) -> str:
    """Success rate per terrain kind (rows) and robot (columns), pooled over terrains."""
    kinds = list(dict.fromkeys(r["kind"] for r in doc["rows"]))
    lines = [f"{'kind':<18}" + "".join(f"{r:>10}" for r in robots)]
    for kind in kinds:
        cells = []
        for robot in robots:
            sel = [r for r in doc["rows"] if r["kind"] == kind and r["robot"] == robot]
            ok = sum(r["causes"].get("timeout", 0) for r in sel)
            valid = sum(r["rollouts"] - r["causes"].get("invalid", 0) for r in sel)
            cells.append(f"{ok:>4}/{valid:<4}" if valid else f"{'-':>9}")
        lines.append(f"{kind:<18}" + "".join(f"{c:>10}" for c in cells))
    return "\n".join(lines)


FORMAT = "vamos-sim demo"
"""The manifest's ``format`` in the demo's ``out`` (``vamos_sim.outputs``)."""
#: What an ``out`` of a demo made before it had a manifest holds (it is taken over).
_LEGACY = {"terrains", "previews", "terrains.png", "labels.json"}


def _prepare_out(out: Path) -> None:
    """The demo owns ``out``: a demo's output is reused (each stage replaces its own files); a
    file, another kind of output or files the demo did not write are refused (one line)."""
    from vamos_sim.outputs import identify, prepare_output, write_manifest

    found = identify(out)
    legacy = found.state == "foreign" and {p.name for p in out.iterdir()} <= _LEGACY
    if not legacy:
        prepare_output(out, FORMAT, force=False, owned=(), changes=lambda m: None)
    write_manifest(out, FORMAT, 1, stages=[s.__name__ for s in STAGES])


def stage_closed_loop(cfg: DemoConfig, ctx: dict[str, Any]) -> None:
    """Cross-embodiment closed-loop runs with and without modulation (``out/nav``: figures and
    ``results.json``); ``ctx["nav"]`` = the summaries (``vamos_sim.nav.bench.demo_closed_loop``)."""
    if cfg.nav_runs <= 0:
        return
    from vamos_sim.nav.bench import demo_closed_loop

    ctx["nav"] = demo_closed_loop(cfg.out / "nav", cfg.robots, runs=cfg.nav_runs)


#: The demo's stages, in order; each pipeline stage that lands adds its function to this list.
STAGES: list[Stage] = [stage_terrains, stage_previews, stage_labels, stage_closed_loop]


def run(cfg: DemoConfig) -> int:
    """Run every stage of the demo into ``cfg.out``; prints where the results are.

    Returns 0, or 2 (with one ``error:`` line) when another demo is writing the same ``out``.
    """
    from vamos_sim.terrain import TerrainSetBusy

    t0 = time.perf_counter()
    _prepare_out(cfg.out)
    ctx: dict[str, Any] = {}
    for stage in STAGES:
        ts = time.perf_counter()
        try:
            stage(cfg, ctx)
        except TerrainSetBusy as e:  # another demo is writing the same folder
            print(f"vamos-sim demo: error: {e}", file=sys.stderr)
            return 2
        log.info("demo stage %s: %.1f s", stage.__name__, time.perf_counter() - ts)
    n = len(ctx["terrains"])
    print(f"demo: {n} terrains in {cfg.out / 'terrains'}")
    print(f"demo: previews in {cfg.out / 'previews'}, contact sheet {ctx['contact_sheet']}")
    if "labels" in ctx:
        print(
            f"demo: {cfg.rollouts_per_terrain} rollouts per terrain and robot, "
            f"{ctx['labels']['horizon_s']:g} s horizon, in {ctx['labels_path']}; "
            "successes / valid rollouts:"
        )
        print(_label_table(ctx["labels"], cfg.robots))
    if "nav" in ctx:
        from vamos_sim.nav.metrics import format_table

        for robot, summ in ctx["nav"].items():
            if "skipped" in summ:
                print(f"demo: closed loop, {robot}: skipped ({summ['skipped']})")
            else:
                title = f"demo: cross-embodiment closed loop, {robot}, {cfg.nav_runs} runs per mode"
                print(format_table(title, summ))
        print(f"demo: closed-loop figures in {cfg.out / 'nav'}")
    print(f"demo: done in {time.perf_counter() - t0:.1f} s")
    return 0
