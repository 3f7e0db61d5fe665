"""The commands that show things: ``--rerun`` on ``terrains show``, ``collect`` and ``bench``, and
``vamos-sim figures ...``.

``terrains show``, ``collect`` and ``bench`` are the commands of their own layers with two more
options, ``--rerun`` (spawn the rerun viewer) and ``--rerun-save FILE.rrd`` (write a recording):
each config here (``_cli_collect.py``, ``_cli_bench.py``: imported alone, so that a command loads
only its own layer) subclasses the layer's own and its ``run`` calls the layer's ``run`` with an
observer or afterwards records what was made, so the lower layers never import rerun. A
``bench --all`` report also gets its figures (``success_table.png``, ``path_choice.png``).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import tyro

from vamos_sim.errors import UserError
from vamos_sim.viz._session import check_save_path, open_recording

log = logging.getLogger(__name__)

Dir = Annotated[Path, tyro.conf.Positional]


@dataclass(frozen=True, kw_only=True)
class TerrainShowArgs:
    """Preview one terrain of a set: a PNG (--out) and/or a rerun recording (--rerun,
    --rerun-save) of its mesh coloured by height, with a model's affordance layers."""

    dir: Dir
    """The set directory."""
    out: Path | None = None
    """PNG file to write (hillshade, contours, colorbar in metres); optional with --rerun or
    --rerun-save."""
    index: int = 0
    """Index of the terrain in the set."""
    rerun: bool = False
    """Spawn the rerun viewer and stream the terrain to it (needs a display)."""
    rerun_save: Path | None = None
    """Write a rerun recording to this .rrd file (open it with `rerun FILE.rrd`)."""
    affordance: str | None = None
    """With --rerun/--rerun-save: also log this affordance model's map per heading (a robot's
    name, e.g. hound, or a model directory)."""


def run_terrain_show(args: TerrainShowArgs) -> int:
    """``vamos-sim terrains show``."""
    from vamos_sim.terrain import load_set, save_preview

    if args.out is None and not args.rerun and args.rerun_save is None:
        raise UserError("give --out x.png, --rerun or --rerun-save FILE.rrd (or several)")
    if args.affordance is not None and not args.rerun and args.rerun_save is None:
        raise UserError(
            f"--affordance {args.affordance} draws its layers into the rerun recording only (the "
            "PNG has none): add --rerun or --rerun-save FILE.rrd, or drop --affordance"
        )
    check_save_path(args.rerun_save)
    terrains = load_set(args.dir)
    if not 0 <= args.index < len(terrains):
        raise IndexError(
            f"--index {args.index} is out of range: the set in {str(args.dir)!r} has "
            f"{len(terrains)} terrains, 0..{len(terrains) - 1}"
        )
    if args.out is not None:
        path = save_preview(terrains[args.index], args.out, title=f"#{args.index}")
        print(f"wrote {path}")
    from vamos_sim.viz.terrain_rec import blueprint, record_terrain

    rec = open_recording(
        f"terrains show {args.dir} #{args.index}",
        spawn=args.rerun,
        save=args.rerun_save,
        blueprint=blueprint(args.affordance is not None),
    )
    if rec is None:
        return 0
    with rec:
        record_terrain(rec.stream, terrains[args.index], affordance=args.affordance)
    if rec.path is not None:
        print(f"wrote {rec.path}")
    return 0


# -- vamos-sim figures ... --------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class DatasetFigureArgs:
    """Success by terrain kind and heading of a data set, as a heat map PNG beside it."""

    path: Dir
    """The data set directory (``vamos-sim collect --out``)."""
    out: Path | None = None
    """PNG to write (default: DIR/success_by_kind_heading.png)."""


def run_dataset_figure(args: DatasetFigureArgs) -> int:
    from vamos_sim.viz.figures import dataset_figure

    print(f"wrote {dataset_figure(args.path, out=args.out)}")
    return 0


@dataclass(frozen=True, kw_only=True)
class BenchFigureArgs:
    """A ``bench --all`` report's success table and path-choice bars, as PNGs beside it."""

    path: Dir
    """The report directory (``vamos-sim bench --all --out``)."""
    scenario: str = "cross-embodiment"
    """Scenario of the path-choice bars."""


def run_bench_figure(args: BenchFigureArgs) -> int:
    from vamos_sim.viz.figures import path_choice_figure, success_table_figure

    a = success_table_figure(args.path)
    b = path_choice_figure(args.path, scenario=args.scenario)
    print(f"wrote {a} and {b}")
    return 0


@dataclass(frozen=True, kw_only=True)
class TrainingFigureArgs:
    """The training curve of each trained model, as a PNG beside it: affordance model
    directories (``train-affordance --out``) and policy runs (``train-policy --out``)."""

    paths: Annotated[tuple[Path, ...], tyro.conf.Positional]
    """Model or run directories."""


def run_training_figure(args: TrainingFigureArgs) -> int:
    from vamos_sim.viz.figures import training_figure

    if not args.paths:
        raise UserError("give at least one model or run directory")
    for p in args.paths:
        print(f"wrote {training_figure(p)}")
    return 0


@dataclass(frozen=True, kw_only=True)
class AffordanceFigureArgs:
    """The robots' affordance maps of one scene side by side (the paper's Spot vs Hound figure);
    a robot without a model gets a panel saying so."""

    out: Path
    """PNG to write."""
    model: tuple[str, ...] = ("spot", "hound")
    """Robots (the model each ships) or model directories, one column each."""
    terrain: str = "stairs_ramp"
    """A scene (stairs_ramp, wall, flat), a generator kind, or a terrain-set directory."""
    seed: int = 0
    """Generator seed (when --terrain is a kind)."""
    index: int = 0
    """Terrain index (when --terrain is a terrain-set directory)."""
    cell_size: float = 0.1
    """Cell size of the dense maps, metres."""


def run_affordance_figure(args: AffordanceFigureArgs) -> int:
    from vamos_sim.viz.figures import affordance_figure

    if not (args.cell_size > 0):
        raise UserError(f"--cell-size must be a positive number of metres, got {args.cell_size}")
    path, missing = affordance_figure(
        args.out,
        args.model,
        terrain=args.terrain,
        seed=args.seed,
        index=args.index,
        cell_size=args.cell_size,
    )
    print(f"wrote {path}")
    for m, why in missing.items():
        print(f"  {m}: no model, drawn as a panel saying so ({why})")
    return 0
