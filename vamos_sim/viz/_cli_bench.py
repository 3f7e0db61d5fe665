"""``vamos-sim bench`` with ``--rerun`` / ``--rerun-save`` (see ``vamos_sim/viz/_cli.py``)."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from vamos_sim.errors import UserError
from vamos_sim.nav.bench import BenchConfig, bench
from vamos_sim.viz._session import check_save_path, open_recording


@dataclass(frozen=True, kw_only=True)
class BenchVizConfig(BenchConfig):
    """``vamos-sim bench``."""

    rerun: bool = False
    """Spawn the rerun viewer and stream every run to it: paths by outcome, candidates with
    their scores, the chosen one, the camera view, the affordance layers."""
    rerun_save: Path | None = None
    """Write that recording to this .rrd file instead of (or as well as) spawning a viewer."""
    rerun_camera_runs: int = 2
    """Runs per mode whose camera view is ray-cast into the recording (>= 0)."""


def check_options(cfg: BenchVizConfig) -> None:
    """An option that would do nothing with the others given is a one-line error: ``--out`` and
    ``--force`` belong to ``--all``; ``--all`` runs both built-in robots with their shipped
    models and writes a report (no ``--robot``, ``--affordance``, ``--json``);
    ``--rerun-camera-runs`` belongs to ``--rerun`` / ``--rerun-save``."""
    defaults = BenchVizConfig()
    if not cfg.all:
        for flag, given in (("--out", cfg.out is not None), ("--force", cfg.force)):
            if given:
                raise UserError(
                    f"{flag} belongs to --all (the report directory); give --all --out DIR, "
                    f"or drop {flag} (--scenario prints its table; --json adds a JSON line)."
                )
    else:
        ignored = [
            (f"--robot {cfg.robot}", cfg.robot != defaults.robot),
            (f"--affordance {cfg.affordance}", cfg.affordance is not None),
            ("--json", cfg.json),
        ]
        for flag, given in ignored:
            if given:
                raise UserError(
                    f"{flag} does nothing with --all (it runs both built-in robots with their "
                    f"shipped models and writes a report); drop it, or give --scenario NAME "
                    "instead of --all."
                )
    if cfg.rerun_camera_runs != defaults.rerun_camera_runs and not (
        cfg.rerun or cfg.rerun_save is not None
    ):
        raise UserError(
            f"--rerun-camera-runs {cfg.rerun_camera_runs} does nothing without --rerun or "
            "--rerun-save FILE.rrd; give one, or drop it."
        )


def run_bench(cfg: BenchVizConfig) -> int:
    """``vamos-sim bench`` with ``--rerun`` / ``--rerun-save``; ``--all`` also writes figures."""
    check_save_path(cfg.rerun_save)
    if cfg.rerun_camera_runs < 0:
        raise UserError(f"--rerun-camera-runs must be >= 0, got {cfg.rerun_camera_runs}")
    check_options(cfg)
    rec = None
    if cfg.rerun or cfg.rerun_save is not None:
        from vamos_sim.nav.bench import scenes as bench_scenes
        from vamos_sim.viz.bench_rec import blueprint, scene_entity

        # The same checks bench does first, so that a bad option fails before a viewer opens.
        if cfg.all == (cfg.scenario is not None):
            raise UserError("give either --scenario NAME (or FILE.json) or --all --out DIR.")
        found = bench_scenes(cfg.scenario, cfg.seed) if cfg.scenario is not None else []
        scenes = [scene_entity(s.name, cfg.robot) for s in found]
        rec = open_recording(
            f"bench {cfg.scenario or 'all'} {cfg.robot}",
            spawn=cfg.rerun,
            save=cfg.rerun_save,
            blueprint=blueprint(scenes),
        )
    if rec is None:
        _print_all(bench(cfg))
    else:
        from vamos_sim.nav.runner import observe
        from vamos_sim.viz.bench_rec import BenchRecorder

        recorder = BenchRecorder(
            rec.stream,
            affordance={cfg.robot: cfg.affordance} if cfg.affordance else None,
            camera_runs=cfg.rerun_camera_runs,
        )
        with rec, observe(recorder):
            _print_all(bench(cfg))
        if rec.path is not None:
            print(f"rerun: wrote {rec.path}")
    if cfg.all and cfg.out is not None:
        from vamos_sim.viz.figures import path_choice_figure, success_table_figure

        print(f"figures: {success_table_figure(cfg.out)}, {path_choice_figure(cfg.out)}")
    return 0


def _print_all(blocks: Iterable[str]) -> None:
    """Print each block of text as it comes (a scenario's table when its runs end)."""
    for text in blocks:
        print(text)
