"""``vamos-sim terrains ...`` commands: one config dataclass and one ``run_*`` function each.

These are the command-line face of the terrain package (``vamos_sim/cli.py`` dispatches to them;
``terrains show``, which also records to rerun, is ``vamos_sim/viz/_cli.py``'s); they print, the
library logs. Bad input (unknown kind, mismatched ``--out``, an ``--out`` another
``generate`` is writing, index out of range) prints one ``error:`` line and returns exit status 2
instead of a traceback.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal, TypeVar

import tyro

from vamos_sim._cli_types import PathOrURL
from vamos_sim._lock import TerrainSetBusy
from vamos_sim.outputs import is_url
from vamos_sim.terrain._mesh import export_mesh
from vamos_sim.terrain._preview import save_contact_sheet
from vamos_sim.terrain._set_load import TerrainSet, load_set
from vamos_sim.terrain._sets import TerrainSetConfig, generate_set, preset_config

T = TypeVar("T")
SetDir = Annotated[Path, tyro.conf.Positional]


def _guard(prog: str, fn: Callable[[], T]) -> T | int:
    """``fn()``, or exit status 2 with a one-line message for bad input."""
    try:
        return fn()
    except (ValueError, FileNotFoundError, IndexError, TerrainSetBusy) as e:
        print(f"vamos-sim {prog}: error: {e}", file=sys.stderr)
        return 2


def _index(terrains: TerrainSet, index: int, option: str = "--index") -> int:
    """``index`` if it is a terrain of ``terrains`` (0 .. len - 1; negative ones are refused)."""
    n = len(terrains)
    if not 0 <= index < n:
        raise IndexError(
            f"{option} {index} is out of range: the set in {str(terrains.root)!r} has {n} "
            f"terrains, 0..{n - 1}"
        )
    return index


@dataclass(frozen=True, kw_only=True)
class GenerateArgs:
    """Generate a terrain set (or finish an interrupted one) into --out."""

    out: PathOrURL
    """Directory of the set, or an fsspec URL (s3://bucket/sets/x, with its package: s3fs);
    created if missing."""
    preset: str = "paper_1000"
    """Preset: a name (looked up in ./terrains, then in the shipped terrains/ presets:
    paper_1000, affordance_mix, demo) or a path to a .json file; the options below override it."""
    count: int | None = None
    """Number of terrains (preset paper_1000: 1000)."""
    seed: int | None = None
    """Set seed; terrain i's seed is derived from (seed, i) (preset paper_1000: 42)."""
    kinds: tuple[str, ...] | None = None
    """Kinds, equally represented in this order (preset paper_1000: the five paper kinds)."""
    cell_size: float | None = None
    """Cell edge in metres (preset paper_1000: 0.05)."""
    difficulty: float | None = None
    """Difficulty in [0, 1] for every terrain (default: the paper's ranges)."""
    shard_size: int | None = None
    """Terrains per shard file (preset paper_1000: 50)."""
    workers: int = 2
    """Worker processes (--executor local)."""
    executor: Literal["local", "ray"] = "local"
    """Where shards are built: local processes, or one Ray task per shard (pip install -e
    '.[ray]'); the same bytes either way."""
    address: str | None = None
    """Ray cluster to join (--executor ray): HOST:PORT of a `ray start --head`, or auto;
    default: RAY_ADDRESS, else a new local cluster."""
    force: bool = False
    """Replace a set in --out made with other settings."""
    progress: bool = True
    """Show a progress bar."""


def make_set_config(args: GenerateArgs) -> TerrainSetConfig:
    """The ``TerrainSetConfig`` of ``args``: the preset, then every option given explicitly."""
    given = {
        k: getattr(args, k)
        for k in ("count", "seed", "kinds", "cell_size", "difficulty", "shard_size")
        if getattr(args, k) is not None
    }
    execution: dict[str, Any] = {
        "workers": args.workers,
        "executor": args.executor,
        "address": args.address,
        "force": args.force,
        "progress": args.progress,
    }
    return preset_config(args.preset, out=args.out, **given, **execution)


def run_generate(args: GenerateArgs) -> int:
    def go() -> int:
        report = generate_set(make_set_config(args))
        print(
            f"{report.count} terrains in {report.out} ({report.shards_built} shards built, "
            f"{report.shards_reused} reused) in {report.seconds:.1f} s"
        )
        return 0

    try:
        return int(_guard("terrains generate", go))
    except KeyboardInterrupt:
        done = "some" if is_url(args.out) else len(list(Path(args.out).glob("shard_*.npz")))
        print(
            f"vamos-sim terrains generate: interrupted with {done} shard(s) in {args.out}; "
            "re-run the same command to finish only what is missing",
            file=sys.stderr,
        )
        return 130


@dataclass(frozen=True, kw_only=True)
class SheetArgs:
    """Write a contact sheet (a grid of previews) of several terrains of a set."""

    dir: SetDir
    """The set directory."""
    out: Path
    """PNG file to write."""
    indices: tuple[int, ...] | None = None
    """Terrain indices to show (default: the first 20, or all if fewer)."""
    ncols: int = 5
    """Panels per row."""


def run_sheet(args: SheetArgs) -> int:
    def go() -> int:
        if args.ncols < 1:
            raise ValueError(f"--ncols must be >= 1 panels per row, got {args.ncols}")
        if args.indices is not None and not args.indices:
            raise ValueError(
                "--indices needs at least one terrain index (or leave it out for the first 20)"
            )
        terrains = load_set(args.dir)
        idx = list(range(min(20, len(terrains)))) if args.indices is None else list(args.indices)
        chosen = [terrains[_index(terrains, i, "--indices")] for i in idx]
        path = save_contact_sheet(chosen, args.out, ncols=args.ncols, labels=[f"#{i}" for i in idx])
        print(f"wrote {path} ({len(idx)} terrains)")
        return 0

    return int(_guard("terrains sheet", go))


@dataclass(frozen=True, kw_only=True)
class ExportArgs:
    """Export one terrain of a set as a mesh (.obj, .ply or .stl, by the suffix of --out)."""

    dir: SetDir
    """The set directory."""
    out: Path
    """Mesh file to write: .obj, .ply or .stl."""
    index: int = 0
    """Index of the terrain in the set, 0 .. count - 1."""
    base: float | None = 0.5
    """Depth in metres of the solid base under the lowest cell (watertight mesh); None: the
    open surface only."""


def run_export(args: ExportArgs) -> int:
    def go() -> int:
        terrains = load_set(args.dir)
        path = export_mesh(terrains[_index(terrains, args.index)], args.out, base=args.base)
        print(f"wrote {path}")
        return 0

    return int(_guard("terrains export", go))
