"""``vamos-sim collect`` with ``--rerun`` / ``--rerun-save`` (see ``vamos_sim/viz/_cli.py``)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from vamos_sim.data.collect import CollectConfig, collect
from vamos_sim.errors import UserError
from vamos_sim.viz._session import check_save_path, open_recording

#: ``--rerun-terrains``' default.
RERUN_TERRAINS = 4


@dataclass(frozen=True, kw_only=True)
class CollectVizConfig(CollectConfig):
    """``vamos-sim collect``: a robot's labelled data set over a terrain set."""

    # Redeclared for its help text alone (CollectConfig's names a command that does not exist).
    robot: str
    """A registered robot's name: spot, hound or a plugin's (``vamos-sim robots list``)."""
    rerun: bool = False
    """After collecting, spawn the rerun viewer with the rollouts of the first --rerun-terrains
    terrains (rolled out again from the rows: a data set keeps no paths)."""
    rerun_save: Path | None = None
    """Write that recording to this .rrd file instead of (or as well as) spawning a viewer."""
    rerun_terrains: int = RERUN_TERRAINS
    """Terrains (the first N of the set) to record with --rerun/--rerun-save (>= 1)."""


def run_collect(cfg: CollectVizConfig) -> int:
    """``vamos-sim collect`` with ``--rerun`` / ``--rerun-save``."""
    check_save_path(cfg.rerun_save)
    if cfg.rerun_terrains < 1:
        raise UserError(f"--rerun-terrains must be >= 1, got {cfg.rerun_terrains}")
    if cfg.rerun_terrains != RERUN_TERRAINS and not (cfg.rerun or cfg.rerun_save is not None):
        raise UserError(
            f"--rerun-terrains {cfg.rerun_terrains} does nothing without --rerun or --rerun-save "
            "FILE.rrd; give one, or drop it"
        )
    rep = collect(cfg)
    rate = rep.env_steps / rep.seconds if rep.seconds > 0 else math.nan
    print(
        f"{rep.rows} rows in {rep.out} ({rep.shards_built} shards rolled out, "
        f"{rep.shards_reused} reused) in {rep.seconds:.1f} s; {rep.env_steps} physics steps "
        f"({rate:,.0f}/s)"
    )
    print(f"statistics: vamos-sim data stats {rep.out}")
    if not (cfg.rerun or cfg.rerun_save is not None):
        return 0
    from vamos_sim.viz.collect_rec import blueprint, record_dataset

    rec = open_recording(
        f"collect {cfg.robot} {cfg.out}",
        spawn=cfg.rerun,
        save=cfg.rerun_save,
        blueprint=blueprint(),
    )
    if rec is None:
        return 0
    from vamos_sim.data import load_dataset

    n = len({int(i) for i in load_dataset(cfg.out).columns["terrain_index"]})
    with rec:
        replay = record_dataset(rec.stream, cfg.out, range(min(cfg.rerun_terrains, n)))
    print(
        f"rerun: {replay.rollouts} rollouts on terrains {list(replay.terrains)} recorded"
        + (
            f" ({replay.mismatched} ended otherwise than in the data set)"
            if replay.mismatched
            else ""
        )
        + (f"; wrote {rec.path}" if rec.path is not None else "")
    )
    return 0
