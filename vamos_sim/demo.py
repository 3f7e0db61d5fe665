"""``vamos-sim demo``: the main job of vamos-sim on a small default, end to end.

For now: a small terrain set (the ``demo`` preset, 10 terrains of the five kinds), a PNG preview
of each terrain and a contact sheet of all of them. The demo grows with the pipeline: each stage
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


Stage = Callable[[DemoConfig, dict[str, Any]], None]


def stage_terrains(cfg: DemoConfig, ctx: dict[str, Any]) -> None:
    """Generate the terrain set into ``out/terrains``; ``ctx["terrains"]`` = the loaded set."""
    from vamos_sim.terrain import generate_set, load_set
    from vamos_sim.terrain._sets import preset_config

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


#: The demo's stages, in order; each pipeline stage that lands adds its function to this list.
STAGES: list[Stage] = [stage_terrains, stage_previews]


def run(cfg: DemoConfig) -> int:
    """Run every stage of the demo into ``cfg.out``; prints where the results are.

    Returns 0, or 2 (with one ``error:`` line) when another demo is writing the same ``out``.
    """
    from vamos_sim.terrain import TerrainSetBusy

    t0 = time.perf_counter()
    cfg.out.mkdir(parents=True, exist_ok=True)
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
    print(f"demo: done in {time.perf_counter() - t0:.1f} s")
    return 0
