"""Terrain sets on disk: many terrains of the registered kinds, sharded, resumable.

A set directory holds ``manifest.json`` and shards ``shard_00000.npz``, ``shard_00001.npz``, ...
(format in ``_shards.py``). Terrain ``i`` has kind ``kinds[i % len(kinds)]`` (so kinds are equally
represented, to within one) and seed ``terrain_seed(set_seed, i)``, so any one terrain can be
regenerated alone (``regenerate``). Shards are written atomically and are independent; a re-run
with the same settings checks the shards already there (the sha256 the manifest records, then
every member decompressed and the terrains as planned) and builds only the missing or broken
ones. Each shard is one job of an executor (``vamos_sim.executors``: worker processes here, or
one Ray task per shard with ``executor="ray"``); a job returns the shard's bytes and this process
writes them and records each in the manifest as it arrives (``vamos_sim.shards.run_sharded``,
the job ``collect`` and ``vlm-data`` run too), so either executor gives the same bytes and a
retried Ray task writes nothing twice. Reading back is ``load_set`` (``_set_load.py``). ``out``
may be an fsspec URL (``s3://bucket/sets/paper``): the same manifest, ``--force`` and resume
rules, each shard put whole (``vamos_sim/_urls.py``); no writer lock (a warning says so). One
writer at a time: ``DIR/.writer.lock`` is taken before anything in ``DIR`` is removed
(``vamos_sim.outputs.open_output``).

Manifest fields: ``format``, ``format_version``, ``package_version``, ``complete``, ``settings``
(what defines the set: count, seed, kinds, cell_size, difficulty, shard_size, package_version
and ``generators``, a fingerprint of what the generators make, see ``generator_fingerprint``),
``config`` (the ``TerrainSetConfig`` fields that define the set, ``SET_FIELDS``), ``kinds``,
``count``, ``cell_size`` (metres, shared by every terrain; null if they differ), ``overrides``
(the generator overrides every terrain got), ``shards`` (``[{file, start, stop, sha256}]``, each
recorded as it is written) and ``terrains`` (``[{index, kind, seed, shard, shape, cell_size,
params}]``; params, shape and cell_size are filled in when the set completes). Nothing of where
or how it was run: the same settings give the same manifest, byte for byte, in any directory on
any machine.

``run.json`` (``vamos_sim.outputs.write_run``, rewritten by every run, after each shard it builds
and at its end) records the run: ``out`` (as given), ``executor``, ``workers``, ``address``,
``shards_built``, ``shards_reused`` and ``seconds``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vamos_sim._resources import resource
from vamos_sim.executors import EXECUTORS
from vamos_sim.outputs import LOCK_NAME, RUN, Location, Prepared, location
from vamos_sim.shards import Done, Shard, ShardedJob, ShardProblem, ShardReport, run_sharded
from vamos_sim.terrain import _shards
from vamos_sim.terrain._checks import check_difficulty
from vamos_sim.terrain._registry import PAPER_KINDS, generate, make_config

log = logging.getLogger(__name__)

MANIFEST = "manifest.json"
MANIFEST_FORMAT = "vamos-sim terrain set"
MANIFEST_VERSION = 1
#: Keys a preset file may set (the set's definition; execution options come from the caller).
PRESET_KEYS = ("count", "seed", "kinds", "cell_size", "difficulty", "kind_overrides", "shard_size")
#: The ``TerrainSetConfig`` fields a manifest's ``config`` records: what the set is, not where
#: or how it was made (``out``, ``workers``, ``executor``, ``address``: ``run.json``).
SET_FIELDS = PRESET_KEYS
COMMAND = "vamos-sim terrains generate"


@dataclass(frozen=True, kw_only=True)
class TerrainSetConfig:
    """What terrain set to make, where, and how."""

    out: Path | str
    """Directory of the set, or an fsspec URL (``s3://bucket/sets/x``, its package installed:
    s3fs); created if missing."""
    count: int = 1000
    """Number of terrains (>= 1). Paper: 1000."""
    seed: int = 42
    """Set seed (>= 0). Terrain i's seed is derived from (seed, i) by ``terrain_seed``."""
    kinds: tuple[str, ...] | None = None
    """Kinds in order; terrain i has kind ``kinds[i % len(kinds)]``. None: the paper's five
    (``PAPER_KINDS``: stairs, ramp, wfc, mounds, irregular_stairs), not the feature kinds
    registered after them (steps, ditches, walls, boxes, clutter: preset ``affordance_mix``)."""
    cell_size: float | None = None
    """Cell edge in metres given to every generator; None: each kind's default (paper: 0.05 m)."""
    difficulty: float | None = None
    """Difficulty in [0, 1] for every terrain; None: the paper's parameter ranges."""
    kind_overrides: dict[str, dict[str, Any]] | None = None
    """Generator config overrides per kind, ``{kind: {field: value}}``, e.g. ``{"stairs":
    {"direction": "random"}}`` (what the shipped presets do for stairs and ramps, so that no
    direction is special to a model trained on the set). None: none."""
    shard_size: int = 50
    """Terrains per shard file (>= 1)."""
    workers: int = 2
    """Worker processes (>= 1) of the local executor; 1 builds in this process."""
    executor: str = "local"
    """Where shards are built: ``local`` (``workers`` processes) or ``ray`` (one task per shard
    on a Ray cluster; ``pip install -e '.[ray]'``). The same bytes either way."""
    address: str | None = None
    """Ray cluster to join (``executor="ray"``): ``HOST:PORT`` of a ``ray start --head``, or
    ``auto``; None: ``RAY_ADDRESS``, else a new local cluster."""
    force: bool = False
    """Replace a terrain set in ``out`` made with other settings (only its shards and manifest
    are removed). Without it such an ``out`` is refused; anything else in ``out`` (another
    kind of output, files of your own) is refused whatever ``force`` says."""
    progress: bool = True
    """Show progress: a bar on a terminal, periodic log lines otherwise (``vamos_sim.logs``)."""


@dataclass(frozen=True)
class GenerateReport:
    """What ``generate_set`` did."""

    out: Location
    """The set directory (or URL)."""
    count: int
    """Terrains in the set."""
    shards_built: int
    """Shards generated and written by this call."""
    shards_reused: int
    """Shards already on disk, checked and kept."""
    seconds: float
    """Wall time of the call."""


def terrain_seed(set_seed: int, index: int) -> int:
    """The seed of terrain ``index`` in a set seeded ``set_seed``: a uint32 from SeedSequence."""
    ss = np.random.SeedSequence(entropy=int(set_seed), spawn_key=(int(index),))
    return int(ss.generate_state(1, np.uint32)[0])


def _overrides(cfg: TerrainSetConfig) -> dict[str, Any]:
    """Overrides every kind gets."""
    return {} if cfg.cell_size is None else {"cell_size": float(cfg.cell_size)}


def _kind_overrides(cfg: TerrainSetConfig) -> dict[str, dict[str, Any]]:
    """Overrides per kind of the set (JSON-ready); those of kinds the set does not have (a
    preset's, with ``--kinds`` narrowed) do not apply."""
    kinds = PAPER_KINDS if cfg.kinds is None else tuple(cfg.kinds)
    return {k: dict(v) for k, v in (cfg.kind_overrides or {}).items() if k in kinds}


def kind_generate_kwargs(
    overrides: dict[str, Any], kind_overrides: dict[str, dict[str, Any]], kind: str
) -> dict[str, Any]:
    """The generator overrides terrain of ``kind`` gets: the set-wide ones, then its kind's."""
    return {**overrides, **kind_overrides.get(kind, {})}


def validate_config(cfg: TerrainSetConfig) -> tuple[str, ...]:
    """Check ``cfg``; return its kinds. Errors name the bad field, its value and the fix."""
    if isinstance(cfg.count, bool) or not isinstance(cfg.count, int) or cfg.count < 1:
        raise ValueError(f"count must be a whole number >= 1 of terrains, got {cfg.count!r}")
    if isinstance(cfg.seed, bool) or not isinstance(cfg.seed, int) or cfg.seed < 0:
        raise ValueError(f"seed must be a whole number >= 0, got {cfg.seed!r}")
    for name in ("shard_size", "workers"):
        v = getattr(cfg, name)
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ValueError(f"{name} must be a whole number >= 1, got {v!r}")
    if cfg.executor not in EXECUTORS:
        raise ValueError(
            f"unknown executor {cfg.executor!r}; valid executors: {', '.join(EXECUTORS)}"
        )
    if cfg.cell_size is not None and not (
        isinstance(cfg.cell_size, int | float)
        and not isinstance(cfg.cell_size, bool)
        and np.isfinite(cfg.cell_size)
        and cfg.cell_size > 0
    ):
        raise ValueError(f"cell_size must be a positive number of metres, got {cfg.cell_size!r}")
    if cfg.difficulty is not None:
        check_difficulty(cfg.difficulty)
    if isinstance(cfg.kinds, str):
        raise ValueError(f"kinds must be a list of kind names, got the string {cfg.kinds!r}")
    kinds = PAPER_KINDS if cfg.kinds is None else tuple(cfg.kinds)
    if not kinds:
        raise ValueError("a terrain set needs at least one kind; no kinds were given or registered")
    dupes = sorted({k for k in kinds if kinds.count(k) > 1})
    if dupes:
        raise ValueError(f"kinds must be distinct, got {dupes} more than once in {list(kinds)}")
    ko = cfg.kind_overrides
    if ko is not None and (
        not isinstance(ko, dict) or not all(isinstance(v, dict) for v in ko.values())
    ):
        raise ValueError(
            f"kind_overrides must map kind names to {{field: value}} objects, got {ko!r}"
        )
    for kind in kinds:  # unknown kinds and overrides fail here, listing what is valid
        make_config(kind, difficulty=cfg.difficulty, **_kwargs(cfg, kind))
    return kinds


def generator_fingerprint(cfg: TerrainSetConfig, kinds: tuple[str, ...]) -> dict[str, str]:
    """What this code's generators make, per kind: ``{kind: 16 hex digits of a sha256}``.

    Hashes one probe terrain per kind (seed 0, the set's ``difficulty`` and overrides: heights
    and params) as generated now. A set on disk whose recorded fingerprint differs for a kind
    with the same difficulty and cell size was made by generators that behave differently (the
    terrain code changed, even at the same package version), so resuming it would mix two
    kinds of terrain. Costs one terrain per kind.
    """
    prints = {}
    for kind in kinds:
        t = generate(kind, seed=0, difficulty=cfg.difficulty, **_kwargs(cfg, kind))
        digest = hashlib.sha256(np.ascontiguousarray(t.heights).tobytes())
        digest.update(json.dumps(_shards.json_safe(t.params), sort_keys=True).encode())
        prints[kind] = digest.hexdigest()[:16]
    return prints


def _settings(cfg: TerrainSetConfig, kinds: tuple[str, ...]) -> dict[str, Any]:
    """What defines the set: equal settings, the same terrains (the manifest's ``settings``)."""
    from vamos_sim import __version__

    return {
        "count": cfg.count,
        "seed": cfg.seed,
        "kinds": list(kinds),
        "cell_size": cfg.cell_size,
        "difficulty": cfg.difficulty,
        "kind_overrides": _kind_overrides(cfg),
        "shard_size": cfg.shard_size,
        "package_version": __version__,
        "generators": generator_fingerprint(cfg, kinds),
    }


def _kwargs(cfg: TerrainSetConfig, kind: str) -> dict[str, Any]:
    return kind_generate_kwargs(_overrides(cfg), _kind_overrides(cfg), kind)


def _plan(cfg: TerrainSetConfig, kinds: tuple[str, ...]) -> list[dict[str, Any]]:
    """One ``{index, kind, seed, shard}`` record per terrain."""
    return [
        {
            "index": i,
            "kind": kinds[i % len(kinds)],
            "seed": terrain_seed(cfg.seed, i),
            "shard": f"shard_{i // cfg.shard_size:05d}.npz",
        }
        for i in range(cfg.count)
    ]


def _manifest(
    cfg: TerrainSetConfig,
    kinds: tuple[str, ...],
    settings: dict[str, Any],
    terrains: list[dict[str, Any]],
    shards: list[dict[str, Any]],
    complete: bool,
) -> dict[str, Any]:
    from vamos_sim import __version__

    sizes = {t.get("cell_size") for t in terrains}
    return {
        "format": MANIFEST_FORMAT,
        "format_version": MANIFEST_VERSION,
        "package_version": __version__,
        "complete": complete,
        "settings": settings,
        "config": _shards.json_safe({k: getattr(cfg, k) for k in SET_FIELDS}),
        "kinds": list(kinds),
        "count": cfg.count,
        "cell_size": sizes.pop() if len(sizes) == 1 else cfg.cell_size,
        "difficulty": cfg.difficulty,
        "overrides": _overrides(cfg),
        "kind_overrides": _kind_overrides(cfg),
        "shards": shards,
        "terrains": terrains,
    }


#: What a terrain set writes in its directory (``--force`` removes these and nothing else).
OWNED = ("shard_*.npz", MANIFEST, RUN)
#: Names that do not make a directory non-empty: the writer lock, temporary files of a killed run.
_IGNORED = (LOCK_NAME, ".shard_*.npz.*", f".{MANIFEST}.*")


def _changes(settings: dict[str, Any]) -> Callable[[dict[str, Any]], str | None]:
    """What differs between the set found in ``out`` and ``settings`` (None: the same set)."""

    def changes(old: dict[str, Any]) -> str | None:
        if old.get("format_version") != MANIFEST_VERSION:
            return f"format version {old.get('format_version')!r} -> {MANIFEST_VERSION}"
        if old.get("settings") == settings:
            return None  # same set: resume / re-check
        before = old.get("settings") or {}
        diff = ", ".join(
            f"{k}: {before.get(k)!r} -> {v!r}" for k, v in settings.items() if before.get(k) != v
        )
        old_prints = before.get("generators") or {}
        changed = [
            k for k, v in settings["generators"].items() if old_prints.get(k, v) != v
        ]  # fmt: skip
        same_inputs = all(before.get(k) == settings[k] for k in ("difficulty", "cell_size"))
        if changed and same_inputs:
            diff += f"; the {', '.join(changed)} generator(s) changed since the set was made"
        return diff

    return changes


def _build_shard(job: dict[str, Any]) -> dict[str, Any]:
    """Build the shard ``job["file"]``: its terrains (``job["terrains"]``, ``{index, kind,
    seed}`` each), generated. Writes nothing.

    Module-level and fed plain data, so it runs in spawned worker processes and Ray tasks.
    Returns ``{file, records, payload}``: the meta records (with each grid's ``shape``) and the
    shard's bytes.
    """
    expected: list[dict[str, Any]] = job["terrains"]
    pairs = []
    for e in expected:
        kw = kind_generate_kwargs(job["overrides"], job["kind_overrides"], e["kind"])
        t = generate(e["kind"], seed=e["seed"], difficulty=job["difficulty"], **kw)
        if t.kind != e["kind"]:
            t = dataclasses.replace(t, kind=e["kind"])
        pairs.append((e["index"], t))
    payload, records = _shards.shard_bytes(pairs)
    for r, (_, t) in zip(records, pairs, strict=True):
        r["shape"] = list(t.shape)
    return {"file": job["file"], "records": records, "payload": payload}


def generate_set(cfg: TerrainSetConfig) -> GenerateReport:
    """Generate (or finish, or re-check) the terrain set ``cfg`` describes in ``cfg.out``.

    Refuses an ``out`` holding a set with other settings unless ``cfg.force``, and one holding
    anything else (a file, another kind of output, files with no manifest) always. Shards already
    there are checked (sha256 as an earlier run recorded, every member decompressed, records as
    planned) and kept; missing or broken ones are built, in ``cfg.workers`` processes. The
    manifest is written first (``complete: false``), after each shard built, and again, complete,
    at the end (``vamos_sim.shards.run_sharded``). One writer at a time: a second
    ``generate_set`` into the same ``out`` while the first runs raises :class:`TerrainSetBusy`
    (``vamos_sim/_lock.py``) before it removes anything.
    """
    t0 = time.perf_counter()
    kinds = validate_config(cfg)
    out = location(cfg.out)
    job = _TerrainSet(cfg, kinds, _settings(cfg, kinds), t0)
    rep = run_sharded(
        job,
        out,
        force=cfg.force,
        build=_build_shard,
        executor=cfg.executor,
        workers=cfg.workers,
        address=cfg.address,
        show_progress=cfg.progress,
    )
    seconds = time.perf_counter() - t0
    log.info(
        "terrain set %s: %d terrains, %d shards built, %d reused, %.1f s",
        out,
        cfg.count,
        rep.built,
        rep.reused,
        seconds,
    )
    return GenerateReport(
        out=out,
        count=cfg.count,
        shards_built=rep.built,
        shards_reused=rep.reused,
        seconds=seconds,
    )


class _TerrainSet(ShardedJob):
    """A terrain set as a sharded job (``vamos_sim.shards``): ``shard_size`` terrains a shard,
    its manifest record ``{file, start, stop, sha256}``; a shard's value is its meta records."""

    kind, version, command, owned, ignore = (
        MANIFEST_FORMAT,
        MANIFEST_VERSION,
        COMMAND,
        OWNED,
        _IGNORED,
    )
    progress_desc, progress_unit = "terrains", "terrain"

    def __init__(
        self, cfg: TerrainSetConfig, kinds: tuple[str, ...], settings: dict[str, Any], t0: float
    ) -> None:
        self.cfg, self.kinds, self.settings, self.t0 = cfg, kinds, settings, t0
        self._diff = _changes(settings)
        self.terrains = _plan(cfg, kinds)

    def changes(self, found: dict[str, Any]) -> str | None:
        """What differs from the set found (None: this set, resumed or re-checked)."""
        return self._diff(found)

    def plan(self, prep: Prepared) -> list[Shard]:
        """One shard per ``shard_size`` consecutive terrains."""
        if isinstance(prep.path, Path):
            for stale in [
                *prep.path.glob(".shard_*.npz.tmp-*"),
                *prep.path.glob(f".{MANIFEST}.tmp-*"),
            ]:
                stale.unlink()  # temporary names of vamos-sim <= 0.1.0 writers
        by_file: dict[str, list[dict[str, Any]]] = {}
        for p in self.terrains:
            by_file.setdefault(p["shard"], []).append({k: p[k] for k in ("index", "kind", "seed")})
        cfg = self.cfg
        return [
            Shard(
                f,
                {
                    "file": f,
                    "terrains": expected,
                    "difficulty": cfg.difficulty,
                    "overrides": _overrides(cfg),
                    "kind_overrides": _kind_overrides(cfg),
                },
                size=len(expected),
            )
            for f, expected in sorted(by_file.items())
        ]

    def accept(self, shard: Shard, result: Mapping[str, Any]) -> tuple[bytes, Any]:
        return result["payload"], result["records"]

    def record(self, shard: Shard, value: Any, sha256: str) -> dict[str, Any]:
        idx = [e["index"] for e in shard.job["terrains"]]
        return {"file": shard.file, "start": idx[0], "stop": idx[-1] + 1, "sha256": sha256}

    def reuse(self, shard: Shard, path: Location, record: Mapping[str, Any]) -> Any:
        """The shard's meta records, once every member decompresses and it holds the planned
        terrains with good height grids (``_shards.check_shard``)."""
        problem, records = _shards.check_shard(path, shard.job["terrains"])
        if problem is not None:
            raise ShardProblem(problem)
        return records

    def manifest(self, done: Sequence[Done], *, complete: bool) -> dict[str, Any]:
        """The plan's terrains (their params, shapes and cell sizes once ``complete``)."""
        terrains = self.terrains
        if complete:
            terrains = []
            for d in done:
                recs = {r["index"]: r for r in d.value}
                for e in d.shard.job["terrains"]:
                    r = recs[e["index"]]
                    terrains.append(
                        {
                            **e,
                            "shard": d.shard.file,
                            "shape": r["shape"],
                            "cell_size": r["cell_size"],
                            "params": r["params"],
                        }
                    )
        doc = _manifest(
            self.cfg, self.kinds, self.settings, terrains, [d.record for d in done], complete
        )
        return {k: v for k, v in doc.items() if k not in ("format", "format_version")}

    def run_record(self, report: ShardReport) -> dict[str, Any]:
        cfg = self.cfg
        return {
            "out": str(cfg.out),
            "executor": cfg.executor,
            "workers": cfg.workers,
            "address": cfg.address,
            "shards_built": report.built,
            "shards_reused": report.reused,
            "seconds": round(time.perf_counter() - self.t0, 3),
        }


# ---------------------------------------------------------------------------------------------
# Presets: JSON files in the top-level ``terrains/`` folder, shipped in the package as
# ``vamos_sim/terrain/presets`` (a link to ``terrains/`` in the source tree; package data in a
# wheel), so they are found from any working directory.

#: The presets that ship with vamos-sim (``terrains/`` of the source tree; importlib.resources).
PACKAGE_PRESETS = resource("terrain", "presets", must_exist=False)


def preset_dirs() -> list[Path]:
    """Where preset names are looked up, in order: ``./terrains`` (your own presets, in the
    working directory), then the presets shipped with the package (``terrains/``)."""
    dirs = [Path.cwd() / "terrains", PACKAGE_PRESETS]
    unique: list[Path] = []
    for d in dirs:
        if d.resolve() not in [u.resolve() for u in unique]:
            unique.append(d)
    return unique


def preset_names() -> list[str]:
    """Names of the presets found in ``preset_dirs()``."""
    return sorted({p.stem for d in preset_dirs() if d.is_dir() for p in d.glob("*.json")})


def load_preset(name: str) -> dict[str, Any]:
    """The settings of preset ``name``: a path to a .json file, or a name looked up in
    ``preset_dirs()`` (``./terrains``, then the shipped presets)."""
    candidates = [Path(name)] if name.endswith(".json") else []
    candidates += [d / f"{name}.json" for d in preset_dirs()]
    path = next((c for c in candidates if c.is_file()), None)
    if path is None:
        raise ValueError(
            f"unknown terrain-set preset {name!r}; known presets: "
            f"{', '.join(preset_names()) or '(none found)'} (looked in "
            f"{', '.join(str(d) for d in preset_dirs())}), or give a path to a .json file"
        )
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except ValueError as e:
        raise ValueError(
            f"preset {str(path)!r} is not valid JSON ({e}); fix or remove it"
        ) from None
    if not isinstance(data, dict):
        raise ValueError(f"preset {str(path)!r} must hold a JSON object of {PRESET_KEYS}")
    data.pop("description", None)
    unknown = sorted(set(data) - set(PRESET_KEYS))
    if unknown:
        raise ValueError(f"preset {str(path)!r} has unknown keys {unknown}; valid: {PRESET_KEYS}")
    if isinstance(data.get("kinds"), list):
        data["kinds"] = tuple(data["kinds"])
    return data


def preset_config(name: str, *, out: Path | str, **overrides: Any) -> TerrainSetConfig:
    """A ``TerrainSetConfig`` from preset ``name``; keyword ``overrides`` (config fields) win.
    out: a directory, or an fsspec URL (a ``str``)."""
    return TerrainSetConfig(out=location(out), **{**load_preset(name), **overrides})
