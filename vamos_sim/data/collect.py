"""Collect a robot's labelled data set over a terrain set: ``vamos-sim collect``.

For each terrain of the set, ``per_terrain`` rollouts of the robot's own controller through
``label_rollouts`` (settle phase, then the paper's horizon and terminations; on the native
backend a shard's terrains go through ``label_rollouts_batch`` together, one controller call
per control step for all their robots): starts and
headings from ``vamos_sim.data.sampling.sample_starts`` (8 heading bins of 45 deg, positions
clear of the map's edge, where the robot can be placed: ``vamos_sim.sim.standable``, no body
part inside the terrain, every foot or wheel on the ground; a start that is not is drawn
again, up to 50 times), Spot commanded a unit-vector velocity along the heading at its
nominal speed, Hound driving a straight line. Exactly ``per_terrain x terrains`` rows, rows
with cause ``invalid``, ``start_fall`` and ``off_map`` included and marked.

**Determinism and resume.** Terrain ``i``'s starts come from ``SeedSequence([seed, i])``, the
physics is deterministic and independent of threads and batch composition, and shards are
written byte-reproducibly, so the same settings give the same data set, bit for bit. The
manifest is written first and rewritten after every shard; a run that is interrupted (Ctrl-C,
SIGKILL) is finished by running the same command again, which checks every recorded shard's
sha256 and rolls out only what is missing or damaged. An ``--out`` holding a data set of
another robot, controller, terrain set or settings is refused unless ``--force``, which removes
only what ``collect`` writes (its shards, ``manifest.json`` and ``run.json``; not the figure
``vamos-sim figures dataset`` drew there). One writer at a time: ``OUT/.writer.lock`` is taken
before anything in ``OUT`` is removed (``vamos_sim.outputs.open_output``), so a second
``collect`` into an ``--out`` another one is writing is refused, ``--force`` or not, with
nothing removed.

**Manifest and run record.** The manifest is what the data set is (robot, controller,
terrain set by content hash, settings, shards, counts): the same settings give the same
manifest, byte for byte, wherever and whenever they run. How the last run that rolled out
shards went is in ``run.json`` (``vamos_sim.outputs.write_run``): ``out`` and
``terrain_set.path`` as given, ``terrain_set.from_out`` (the terrain set's path relative to the
data set, for ``load_dataset``), and ``collection``: ``executor``, ``workers``, ``machine``,
``last_run_env_steps`` and ``last_run_seconds``.

**Parallelism.** Each shard is one job of an executor (``vamos_sim.executors``): with
``--executor local`` (the default) ``workers`` processes on this machine, with ``--executor ray``
one Ray task per shard on a cluster (``--address``). Either way each job runs the engine on one
thread and evaluates its own controller, so the (numpy) controllers run in parallel with the
physics instead of on one main thread while the others wait. A job is a pure function of its
shard's terrains and the settings (``_shard_job``): it returns the shard's bytes and this process
writes them, atomically, once (``vamos_sim.shards.run_sharded``, the job ``terrains generate``
and ``vlm-data`` run too); so a Ray task that is retried after its worker died writes nothing
twice, the workers need no file system in common with this process, and both executors give the
same bytes. Each job also reports the hash of the code that made its rows: a worker running
other vamos-sim code is refused.

**Where.** ``--out`` (and ``--terrains``) is a local directory or an fsspec URL
(``s3://bucket/data/hound``; ``vamos_sim.outputs``): the same manifest, ``--force`` and resume
rules, each shard put whole (``vamos_sim/_urls.py``), the manifest rewritten after it; a URL has
no writer lock (a warning says so).
"""

from __future__ import annotations

import dataclasses
import logging
import platform
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from vamos_sim._cli_types import PathOrURL
from vamos_sim.data.dataset import (
    COLUMNS,
    FIGURE_PNG,
    FORMAT,
    FORMAT_VERSION,
    shard_bytes,
    shard_name,
    terrain_set_hash,
)
from vamos_sim.data.labels import CAUSES, LabelConfig
from vamos_sim.data.rows import controller_identity, rows_code_hash, shard_rows
from vamos_sim.errors import UserError
from vamos_sim.executors import EXECUTORS
from vamos_sim.outputs import (
    MANIFEST,
    RUN,
    Location,
    Prepared,
    exists,
    join,
    location,
    relative_to,
)
from vamos_sim.robots import RobotSpec, get_robot, robots
from vamos_sim.shards import Done, Shard, ShardedJob, ShardReport, run_sharded
from vamos_sim.sim.engine import BACKENDS, available_cpus
from vamos_sim.terrain import TerrainSet, load_set

log = logging.getLogger(__name__)

COMMAND = "vamos-sim collect"
#: What ``collect`` writes in ``--out`` (``--force`` removes these and nothing else).
OWNED = ("shard_*.npz", MANIFEST, RUN)


@dataclass(frozen=True, kw_only=True)
class CollectConfig:
    """``vamos-sim collect``: a robot's labelled data set over a terrain set."""

    robot: str
    """Registered robot name (``vamos-sim robots``: spot, hound)."""
    terrains: PathOrURL
    """Terrain set directory (``vamos-sim terrains generate``), or its fsspec URL."""
    out: PathOrURL
    """Data set directory, or an fsspec URL (``s3://bucket/data/x``; its package installed,
    e.g. s3fs); created if missing, resumed if it holds this job."""
    per_terrain: int = 32
    """Rollouts per terrain (>= 1): starts over the 8 heading bins, positions clear of the
    map's edge."""
    seed: int = 0
    """Seed of the starts (>= 0): terrain i's come from SeedSequence([seed, i])."""
    workers: int | None = None
    """Worker processes (>= 1) of ``--executor local``, each stepping the engine on one thread;
    default: one per available CPU. 1 runs in this process."""
    executor: Literal["local", "ray"] = "local"
    """Where the shards are rolled out: ``local`` (worker processes on this machine) or ``ray``
    (one task per shard on a Ray cluster; ``pip install -e '.[ray]'``). Same rows either way."""
    address: str | None = None
    """Ray cluster to join (``--executor ray``): ``HOST:PORT`` of a ``ray start --head``, or
    ``auto``; default: ``RAY_ADDRESS``, else a new local cluster on this machine's CPUs."""
    backend: Literal["native", "mjx"] = "native"
    """Physics backend: native MuJoCo on CPU threads, or MJX (GPU machines)."""
    shard_terrains: int = 20
    """Terrains per shard file (>= 1): the unit of work, of writing and of resuming."""
    force: bool = False
    """Replace a data set in ``out`` made with other settings (only its shards, manifest and
    run.json are removed); anything else in ``out`` is refused whatever ``force`` says."""
    progress: bool = True
    """Show a progress bar on a terminal (plain log lines otherwise)."""


@dataclass(frozen=True)
class CollectReport:
    """What ``collect`` did."""

    out: Location
    """The data set directory (or URL)."""
    rows: int
    """Rows in the data set."""
    shards_built: int
    """Shards rolled out and written by this call."""
    shards_reused: int
    """Shards already on disk, checked and kept."""
    seconds: float
    """Wall time of this call."""
    env_steps: int
    """Physics steps simulated by this call (settle phases included)."""


def _validate(cfg: CollectConfig) -> RobotSpec:
    if cfg.robot not in robots():
        raise UserError(f"unknown robot {cfg.robot!r}; valid robots: {', '.join(robots())}")
    if cfg.backend not in BACKENDS:
        raise UserError(f"unknown backend {cfg.backend!r}; valid backends: {', '.join(BACKENDS)}")
    if cfg.executor not in EXECUTORS:
        raise UserError(
            f"unknown executor {cfg.executor!r}; valid executors: {', '.join(EXECUTORS)}"
        )
    if cfg.address is not None and cfg.executor != "ray":
        raise UserError(
            f"--address {cfg.address!r} is for --executor ray; drop it, or add --executor ray"
        )
    for name in ("per_terrain", "shard_terrains"):
        v = getattr(cfg, name)
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            flag = "--" + name.replace("_", "-")
            raise UserError(f"{flag} must be a whole number >= 1, got {v!r}")
    if isinstance(cfg.seed, bool) or not isinstance(cfg.seed, int) or cfg.seed < 0:
        raise UserError(f"--seed must be a whole number >= 0, got {cfg.seed!r}")
    if cfg.workers is not None and (
        isinstance(cfg.workers, bool) or not isinstance(cfg.workers, int) or cfg.workers < 1
    ):
        raise UserError(f"--workers must be a whole number >= 1, got {cfg.workers!r}")
    return get_robot(cfg.robot)


def _artifact(spec: RobotSpec) -> dict[str, str]:
    """``{"artifact_sha256": ...}`` where the controller loads trained weights (a learned
    policy's), so that the manifest names them; {} for a controller of code alone."""
    a = getattr(spec.make_controller, "artifact_sha256", "")
    return {"artifact_sha256": str(a)} if a else {}


def _settings(cfg: CollectConfig, spec: RobotSpec, tmanifest: dict[str, Any]) -> dict[str, Any]:
    """Everything the rows depend on: a data set with other settings is another data set."""
    label = LabelConfig()
    return {
        "robot": spec.name,
        "controller": controller_identity(spec) | _artifact(spec),
        "rows_code": rows_code_hash(),
        "terrain_set_hash": terrain_set_hash(tmanifest),
        "terrain_count": len(tmanifest["terrains"]),
        "per_terrain": cfg.per_terrain,
        "seed": cfg.seed,
        "backend": cfg.backend,
        "shard_terrains": cfg.shard_terrains,
        "command_speed": spec.command_speed,
        "settle_s": spec.settle_s,
        "label_config": dataclasses.asdict(label),
        "format_version": FORMAT_VERSION,
    }


def _changes(settings: dict[str, Any]) -> Callable[[dict[str, Any]], str | None]:
    def diff(found: dict[str, Any]) -> str | None:
        old = found.get("settings", {})
        changed = [k for k in settings if old.get(k) != settings[k]]
        if not changed:
            return None
        k = changed[0]
        if k == "controller":
            return (
                f"controller: {old.get(k, {}).get('hash', '?')[:12]} -> {settings[k]['hash'][:12]}"
            )
        if k in ("rows_code", "terrain_set_hash"):
            return f"{k}: {str(old.get(k))[:12]} -> {settings[k][:12]}"
        return f"{k}: {old.get(k)!r} -> {settings[k]!r}"

    return diff


def _shard_job(job: dict[str, Any]) -> dict[str, Any]:
    """Worker: roll out the terrains of one shard (``job["terrains"]``: the ``Terrain`` of each
    index ``start .. stop - 1``) and return the shard's bytes, row count and causes. Runs in a
    worker process or a Ray task; writes nothing (the caller writes the shard)."""
    t0 = time.perf_counter()
    columns, steps = shard_rows(
        job["robot"],
        list(range(job["start"], job["stop"])),
        job["terrains"],
        per_terrain=job["per_terrain"],
        seed=job["seed"],
        backend=job["backend"],
        num_threads=job["num_threads"],
    )
    causes = columns["cause"]
    return {
        "file": job["file"],
        "payload": shard_bytes({k: columns[k] for k in COLUMNS}),
        "rows": len(columns["terrain_index"]),
        "counts": {c: int(np.count_nonzero(causes == c)) for c in CAUSES},
        "rows_code": rows_code_hash(),
        "env_steps": steps,
        "seconds": time.perf_counter() - t0,
    }


def collect(cfg: CollectConfig) -> CollectReport:
    """Collect (or finish) the data set of ``cfg``; see the module docstring."""
    t0 = time.perf_counter()
    spec = _validate(cfg)
    out = location(cfg.out)
    tset = load_set(location(cfg.terrains, option="--terrains"))
    job = _DataSet(cfg, out, spec, tset, t0)
    rep = run_sharded(
        job,
        out,
        force=cfg.force,
        build=_shard_job,
        executor=cfg.executor,
        workers=cfg.workers,
        address=cfg.address,
        show_progress=cfg.progress,
    )
    return CollectReport(
        out=out,
        rows=job.planned,
        shards_built=rep.built,
        shards_reused=rep.reused,
        seconds=time.perf_counter() - t0,
        env_steps=job.env_steps,
    )


class _DataSet(ShardedJob):
    """``collect``'s data set as a sharded job (``vamos_sim.shards``): a shard per
    ``shard_terrains`` terrains, its manifest record ``{file, start, stop, rows, sha256,
    counts}``."""

    kind, version, command, owned = FORMAT, FORMAT_VERSION, COMMAND, OWNED
    ignore = (".*.tmp",)
    progress_desc = "collect"
    rebuild_note = "shard {path} is missing or damaged: rolling it out again"

    def __init__(
        self, cfg: CollectConfig, out: Location, spec: RobotSpec, tset: TerrainSet, t0: float
    ) -> None:
        self.cfg, self.out, self.spec, self.tset, self.t0 = cfg, out, spec, tset, t0
        self.settings = _settings(cfg, spec, dict(tset.manifest))
        self._diff = _changes(self.settings)
        self.planned = len(tset) * cfg.per_terrain
        self.env_steps = 0

    def changes(self, found: dict[str, Any]) -> str | None:
        """What differs from the data set found (None: this one, resumed)."""
        return self._diff(found)

    def plan(self, prep: Prepared) -> list[Shard]:
        """A shard per ``shard_terrains`` terrains (``shard_00000.npz``, ...)."""
        if prep.state == "replaced" and exists(join(self.out, FIGURE_PNG)):
            log.warning(
                "--force: kept %s (written by `vamos-sim figures dataset`, not by collect); it "
                "shows the replaced data set until `vamos-sim figures dataset %s` draws it again",
                join(self.out, FIGURE_PNG),
                self.out,
            )
        cfg, n = self.cfg, len(self.tset)
        return [
            Shard(
                shard_name(k),
                {
                    "file": shard_name(k),
                    "start": start,
                    "stop": min(start + cfg.shard_terrains, n),
                    "robot": cfg.robot,
                    "per_terrain": cfg.per_terrain,
                    "seed": cfg.seed,
                    "backend": cfg.backend,
                },
            )
            for k, start in enumerate(range(0, n, cfg.shard_terrains))
        ]

    def inputs(self, shard: Shard, *, parallel: bool) -> dict[str, Any]:
        """The job with its shard's terrains, read from the set as the executor asks for it (so
        the workers need not see the terrain set's directory, and only the shards in flight are
        in memory); one thread per job where several run at once, else every CPU."""
        j = shard.job
        terrains = self.tset[j["start"] : j["stop"]]
        return {**j, "terrains": terrains, "num_threads": 1 if parallel else None}

    def accept(self, shard: Shard, result: Mapping[str, Any]) -> tuple[bytes, Any]:
        """The shard's bytes, once the worker's code is this process's."""
        rows_code = self.settings["rows_code"]
        if result["rows_code"] != rows_code:
            raise UserError(
                f"a worker rolled out shard {shard.file} with other vamos-sim code (rows code "
                f"{result['rows_code'][:12]} != {rows_code[:12]} here): install this same "
                "vamos-sim on every worker"
            )
        self.env_steps += int(result["env_steps"])
        return result["payload"], result

    def record(self, shard: Shard, value: Any, sha256: str) -> dict[str, Any]:
        return {
            "file": shard.file,
            "start": shard.job["start"],
            "stop": shard.job["stop"],
            "rows": value["rows"],
            "sha256": sha256,
            "counts": value["counts"],
        }

    def manifest(self, done: Sequence[Done], *, complete: bool) -> dict[str, Any]:
        shards = [d.record for d in done]
        return {
            "complete": complete,
            "robot": self.spec.name,
            "controller": self.settings["controller"],
            "terrain_set": {"hash": self.settings["terrain_set_hash"], "count": len(self.tset)},
            "settings": self.settings,
            "rows_planned": self.planned,
            "rows_done": sum(r["rows"] for r in shards),
            "counts": {c: sum(r["counts"][c] for r in shards) for c in CAUSES},
            "shards": shards,
        }

    def run_record(self, report: ShardReport) -> dict[str, Any] | None:
        """The run that rolled out shards (kept as it was by a run that rolls out none; written
        for a set an older vamos-sim finished without one)."""
        if report.built == 0 and exists(join(self.out, RUN)):
            return None
        return {
            "out": str(self.cfg.out),
            "terrain_set": {
                "path": str(self.cfg.terrains),
                "from_out": relative_to(self.tset.root, self.out),
            },
            "collection": {
                "executor": self.cfg.executor,
                "workers": report.workers,
                "machine": f"{platform.machine()} {available_cpus()} CPU(s), "
                f"{platform.python_implementation()} {platform.python_version()}",
                "last_run_env_steps": self.env_steps,
                "last_run_seconds": round(time.perf_counter() - self.t0, 3),
            },
        }

    def interrupted(self, written: int, total: int) -> None:
        log.warning(
            "interrupted: %d of %d shards are written; run the same command again to finish "
            "the data set",
            written,
            total,
        )
