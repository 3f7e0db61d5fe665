"""``vamos-sim vlm-data``: a planner fine-tuning set of hindsight path labels from simulation.

Pipeline: terrains from the registry -> trajectories (:mod:`vamos_sim.planner.trajectories`) ->
hindsight labels (short and long horizons, :mod:`vamos_sim.planner.labels`) -> curvature filter
and 50/50 mix -> one camera image per anchor pose (MuJoCo offscreen,
:mod:`vamos_sim.planner.render`) -> ``data.jsonl`` and ``manifest.json``.

Trajectory sources (``source``): ``"pursuit"`` (default; Hound's pure-pursuit controller on
random smooth curved paths, MuJoCo physics), ``"rollouts"`` (the robot's controller on straight
lines, MuJoCo physics; Hound or Spot) and ``"unicycle"`` (kinematic, **no physics**: curved
paths that may climb walls). The manifest says which, in words (``trajectory_note``).

Images are what the robot's camera sees: a first-person view rendered from the camera's pose
(:meth:`CameraRig.world_from_optical` of the anchor pose, the same rig that projects the label
points), showing the terrain (the robot's own body is not drawn; a forward camera on its front
does not see it). Where no offscreen OpenGL backend works, records carry ``"image": null`` and
the manifest says why; no image is ever faked. Each record carries the camera pose it was
rendered from (``camera_world_from_optical``, 4 x 4) and the manifest the intrinsics, the mount
and the frame conventions.

Output layout and resume (``OUT`` = ``--out``)::

    OUT/settings.json              the options the set was made with (written first)
    OUT/trajectories/terrain_NNNN.npz   one shard per terrain: its travelled trajectories
    OUT/images/*.png               one image per kept anchor pose
    OUT/data.jsonl                 the records, written last
    OUT/manifest.json              written first ("complete": false), after each shard (its
                                   sha256 in "shards") and last ("complete": true)

The trajectory shards are one sharded job (``vamos_sim.shards.run_sharded``, the job of
``collect`` and ``terrains generate`` too): each terrain's trajectories are one job of an
executor (``--workers`` processes here, or a Ray task with ``--executor ray``), a pure function
of the options and the terrain; this process writes each shard and records its sha256 in the
manifest as it arrives. Every file is written atomically (temporary file, then ``os.replace``),
so an interrupted run leaves only whole files. Re-running the same command resumes: the
trajectory shards whose sha256 the manifest records are reused (a damaged one, or one the
manifest does not record, is simulated again, with a log line naming it), so are the images
that exist (the simulation and rendering are the costly parts), the rest is made, and the
result is byte-identical to an uninterrupted run (every terrain has its own random stream,
``default_rng([seed, index])``), whatever executor made it. An ``OUT`` made with other settings
is refused unless ``--force``, which deletes only this command's own files there before starting
again; one holding anything but a vlm-data set is refused whatever ``--force`` says. One writer
at a time: ``OUT/.writer.lock`` is taken before anything in ``OUT`` is removed
(``vamos_sim.outputs.open_output``), so a second ``vlm-data`` into an ``OUT`` another one is
writing is refused with nothing removed.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import logging
import math
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from vamos_sim.errors import ConfigError, UserError, check_field
from vamos_sim.executors import EXECUTORS
from vamos_sim.outputs import Location, Prepared, npz_bytes, write_json
from vamos_sim.planner._vlm_records import IMAGE_DIR, camera_manifest, label_records
from vamos_sim.planner.camera import CameraMount, CameraRig, PinholeCamera
from vamos_sim.planner.labels import HindsightConfig, write_jsonl
from vamos_sim.planner.trajectories import (
    Trajectory,
    pursuit_trajectories,
    rollout_trajectories,
    tangent_yaw,
    unicycle_trajectories,
)
from vamos_sim.shards import Done, Shard, ShardedJob, ShardProblem, run_sharded
from vamos_sim.terrain import PAPER_KINDS, Terrain, generate, kinds

__all__ = ["VlmDataConfig", "run", "tangent_yaw"]

log = logging.getLogger(__name__)

SHARD_FORMAT = 1
"""Version of the trajectory shard layout (stored in each shard and in settings.json)."""

FORMAT = "vamos-sim vlm-data set"
"""The manifest's ``format`` (``vamos_sim.outputs``)."""
FORMAT_VERSION = 2
"""The manifest's ``format_version`` (2: each record's ``dense_in_image``, per dense point)."""

#: Options that only one trajectory source uses.
_SOURCE_OPTIONS = {
    "unicycle": ("unicycle_speed_mps", "unicycle_max_yaw_rate"),
    "pursuit": ("pursuit_max_curvature",),
}

_TRAJ_DIR = "trajectories"
#: Every file this command writes in ``--out`` (``--force`` removes these and nothing else).
OWNED = (
    "settings.json",
    "data.jsonl",
    "manifest.json",
    f"{_TRAJ_DIR}/terrain_*.npz",
    f"{IMAGE_DIR}/*.png",
)


@dataclass(frozen=True, kw_only=True)
class VlmDataConfig:
    """Options of ``vamos-sim vlm-data``."""

    out: Path
    """Output directory (created). Re-running with the same options resumes an unfinished set."""
    force: bool = False
    """Accept an ``out`` made with other options: delete this command's files there and start
    again (with the same options a run resumes, force or not)."""
    workers: int = 1
    """Worker processes (>= 1) of ``--executor local`` that make the terrains' trajectories; 1
    (the default) runs in this process. The same set whatever the number."""
    executor: Literal["local", "ray"] = "local"
    """Where the trajectory shards are made: ``local`` (worker processes on this machine) or
    ``ray`` (one task per terrain on a Ray cluster; ``pip install -e '.[ray]'``)."""
    address: str | None = None
    """Ray cluster to join (``--executor ray``): ``HOST:PORT`` of a ``ray start --head``, or
    ``auto``; default: ``RAY_ADDRESS``, else a new local cluster."""
    source: Literal["pursuit", "rollouts", "unicycle"] = "pursuit"
    """Trajectories: Hound pure pursuit on random curved paths (physics), the robot's controller
    on straight lines (physics), or a kinematic unicycle (no physics)."""
    robot: Literal["hound", "spot"] = "hound"
    """Robot whose rollouts are labelled (``source="rollouts"``; ``"pursuit"`` is Hound's)."""
    terrain_kinds: tuple[str, ...] = ()
    """Terrain kinds, cycled over the terrains; empty = the paper's five (``PAPER_KINDS``)."""
    terrains: int = 2
    """Number of terrains generated."""
    trajectories_per_terrain: int = 8
    """Trajectories per terrain."""
    seed: int = 0
    """Seed of terrains, starts, headings and paths."""
    image_width: int = 224
    """Image width, pixels (paper: PaliGemma 2 at 224 x 224)."""
    image_height: int = 224
    """Image height, pixels."""
    fovy_deg: float = 70.0
    """Vertical field of view, degrees."""
    camera_forward_m: float = 0.3
    """Camera position ahead of the footprint, metres (robot frame x)."""
    camera_height_m: float = 0.5
    """Camera height above the footprint, metres (Spot-like; about 0.2 for Hound)."""
    camera_pitch_deg: float = 30.0
    """Downward camera tilt, degrees."""
    images: bool = True
    """Render camera images (MuJoCo offscreen); False writes records without images."""
    labels: HindsightConfig = field(default_factory=HindsightConfig)
    """Horizons, k, curvature filter and mix."""
    extra_horizon_s: float = 4.0
    """Trajectories run this many seconds past the long horizon (more anchors per trajectory)."""
    pursuit_max_curvature: float = 0.4
    """Largest path curvature of the pursuit source, 1/m (turning radius >= 2.5 m at 0.4)."""
    unicycle_speed_mps: float = 1.0
    """Unicycle forward speed, m/s."""
    unicycle_max_yaw_rate: float = 0.6
    """Unicycle yaw rates are drawn from U(-max, max), rad/s."""

    def __post_init__(self) -> None:
        for name, least in (
            ("terrains", 1),
            ("trajectories_per_terrain", 1),
            ("image_width", 1),
            ("image_height", 1),
            ("seed", 0),
            ("workers", 1),
        ):
            v = getattr(self, name)
            whole = isinstance(v, int) and not isinstance(v, bool)
            check_field(whole and v >= least, name, f"a whole number >= {least}", v)
        check_field(self.executor in EXECUTORS, "executor", f"one of {EXECUTORS}", self.executor)
        if self.address is not None and self.executor != "ray":
            raise ConfigError(
                f"address {self.address!r} is for executor 'ray'; drop it, or add executor ray",
                "address",
                "executor",
            )
        unknown = sorted(set(self.terrain_kinds) - set(kinds()))
        if unknown:
            raise ConfigError(
                f"terrain_kinds holds unknown kinds {unknown}; known: {', '.join(kinds())}",
                "terrain_kinds",
            )
        if self.source == "pursuit" and self.robot != "hound":
            raise ConfigError(
                f"source 'pursuit' drives Hound's pure-pursuit controller, not robot "
                f"{self.robot!r}; give --source rollouts for {self.robot} (straight lines)",
                "source",
                "robot",
            )
        # An option of one source given with another would do nothing: refused.
        defaults = {f.name: f.default for f in dataclasses.fields(self)}
        for only, names in _SOURCE_OPTIONS.items():
            for name in names:
                v = getattr(self, name)
                if self.source != only and v != defaults[name]:
                    raise ConfigError(
                        f"{name} {v!r} is for source {only!r} alone and does nothing with source "
                        f"{self.source!r}; drop it, or give --source {only}",
                        name,
                        "source",
                    )
        if self.source == "unicycle" and self.robot != defaults["robot"]:
            raise ConfigError(
                f"robot {self.robot!r} does nothing with source 'unicycle' (kinematic paths, no "
                f"controller); give --source rollouts to label {self.robot}'s own rollouts",
                "robot",
                "source",
            )
        for name, unit in (("extra_horizon_s", "seconds"), ("pursuit_max_curvature", "1/m")):
            v = getattr(self, name)
            check_field(math.isfinite(v) and v >= 0, name, f"a number >= 0 ({unit})", v)
        for name, unit in (
            ("unicycle_speed_mps", "m/s"),
            ("unicycle_max_yaw_rate", "rad/s"),
            ("fovy_deg", "degrees"),
        ):
            v = getattr(self, name)
            check_field(math.isfinite(v) and v > 0, name, f"a number > 0 ({unit})", v)

    def rig(self) -> CameraRig:
        """The camera rig these options describe."""
        return CameraRig(
            camera=PinholeCamera.from_fov(
                width=self.image_width, height=self.image_height, fovy_deg=self.fovy_deg
            ),
            mount=CameraMount(
                position=(self.camera_forward_m, 0.0, self.camera_height_m),
                pitch=math.radians(self.camera_pitch_deg),
            ),
        )

    def settings(self) -> dict[str, Any]:
        """The options that define the set (all but ``out``, ``force`` and where it runs:
        ``workers``, ``executor``, ``address``), JSON-ready."""
        d = dataclasses.asdict(self)
        for name in ("out", "force", "workers", "executor", "address"):
            del d[name]
        d["shard_format"] = SHARD_FORMAT
        out: dict[str, Any] = json.loads(json.dumps(d, default=str))
        return out


_NOTES = {
    "pursuit": "physics: Hound's pure-pursuit controller (vamos_sim.robots.PurePursuitController"
    ".reset_path) following random smooth curved waypoint paths in MuJoCo (vamos_sim.sim."
    "simulate); camera poses from the simulated base (x, y, yaw, pitch, roll), footprint z "
    "from the terrain under the base",
    "rollouts": "physics: the robot's own controller in MuJoCo (vamos_sim.data.label_rollouts), "
    "straight lines along random headings; yaw from the path tangent, footprint z and camera "
    "tilt from the terrain",
    "unicycle": "NOT physical: kinematic unicycle integrated over the heightfield without physics "
    "(may climb anything); for curvature diversity, not traversability",
}


def _terrain(cfg: VlmDataConfig, i: int) -> Terrain:
    kind_list = cfg.terrain_kinds or PAPER_KINDS
    return generate(kind_list[i % len(kind_list)], seed=cfg.seed * 10_000 + i)


def _make_trajectories(cfg: VlmDataConfig, terrain: Terrain, i: int) -> list[Trajectory]:
    """Terrain i's trajectories, from its own random stream (so shards are independent)."""
    rng = np.random.default_rng([cfg.seed, i])
    n = cfg.trajectories_per_terrain
    horizon = cfg.labels.long_horizon_s + cfg.extra_horizon_s
    if cfg.source == "pursuit":
        return pursuit_trajectories(
            terrain, i, n, horizon, rng, max_curvature=cfg.pursuit_max_curvature
        )
    if cfg.source == "rollouts":
        return rollout_trajectories(cfg.robot, terrain, i, n, horizon, rng)
    return unicycle_trajectories(
        terrain,
        i,
        n,
        horizon,
        rng,
        speed_mps=cfg.unicycle_speed_mps,
        max_yaw_rate=cfg.unicycle_max_yaw_rate,
    )


def _trajectory_job(job: dict[str, Any]) -> dict[str, Any]:
    """Worker: terrain ``job["index"]``'s trajectories (``job["terrain"]``, the options
    ``job["config"]``) and the bytes of its shard. Runs in a worker process or a Ray task;
    writes nothing (the caller writes the shard)."""
    trajs = _make_trajectories(job["config"], job["terrain"], job["index"])
    return {
        "file": job["file"],
        "payload": _shard_bytes(job["terrain"], trajs),
        "trajectories": trajs,
    }


def _shard_bytes(terrain: Terrain, trajs: list[Trajectory]) -> bytes:
    """The bytes of the trajectory shard of ``trajs`` on ``terrain`` (``outputs.npz_bytes``:
    the same trajectories give the same bytes)."""
    lengths = np.array([len(t.times) for t in trajs], dtype=np.int64)
    return npz_bytes(
        {
            "format": np.asarray(SHARD_FORMAT, dtype=np.int64),
            "kind": np.asarray(terrain.kind, dtype=np.str_),
            "seed": np.asarray(-1 if terrain.seed is None else terrain.seed, dtype=np.int64),
            "lengths": lengths,
            "times": np.concatenate([t.times for t in trajs]) if trajs else np.zeros(0),
            "poses": np.concatenate([t.poses for t in trajs]) if trajs else np.zeros((0, 3)),
        }
    )


def _load_shard(path: Path, terrain: Terrain, index: int) -> list[Trajectory]:
    try:
        with np.load(path, allow_pickle=False) as z:
            fmt, kind, seed = int(z["format"]), str(z["kind"]), int(z["seed"])
            lengths, times, poses = z["lengths"], z["times"], z["poses"]
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as e:
        raise ValueError(
            f"{path} is not a readable trajectory shard ({type(e).__name__}: {e}); delete it to "
            "simulate that terrain again, or rerun with --force."
        ) from e
    if fmt != SHARD_FORMAT or kind != terrain.kind or seed != terrain.seed:
        raise ValueError(
            f"{path} was made for another terrain or format ({kind}, seed {seed}, format {fmt});"
            " rerun with --force to start the set again."
        )
    bounds = np.concatenate([[0], np.cumsum(lengths)])
    return [
        Trajectory(terrain=index, times=times[a:b], poses=poses[a:b])
        for a, b in itertools.pairwise(bounds)
    ]


class EmptyResult(UserError):
    """The options gave a set with no records (every label candidate was rejected)."""


def run(cfg: VlmDataConfig) -> int:
    """Build (or resume) the data set in ``cfg.out``; returns 0 (the CLI exit status).

    Raises :class:`EmptyResult` (after writing the manifest, which says why) when no record
    survives the filters: an empty set is not a success.
    """
    job = _VlmData(cfg)
    run_sharded(
        job,
        cfg.out,
        force=cfg.force,
        build=_trajectory_job,
        executor=cfg.executor,
        workers=cfg.workers,
        address=cfg.address,
    )
    if job.empty is not None:
        raise EmptyResult(job.empty)
    log.info("wrote %d records (%s) to %s; images: %s", *job.summary)
    return 0


class _VlmData(ShardedJob):
    """A vlm-data set as a sharded job (``vamos_sim.shards``): one trajectory shard per terrain
    (``trajectories/terrain_NNNN.npz``, its manifest record ``{file, terrain, trajectories,
    sha256}``, its value the trajectories); labels, images and ``data.jsonl`` are made from
    all of them at the end (:meth:`finish`)."""

    kind, version, command, owned = FORMAT, FORMAT_VERSION, "vamos-sim vlm-data", OWNED
    ignore = (".*.tmp",)
    progress_desc, progress_unit = "vlm-data trajectories", "terrain"

    def __init__(self, cfg: VlmDataConfig) -> None:
        self.cfg = cfg
        self.settings = cfg.settings()
        self.terrains: list[Terrain] = []
        self.empty: str | None = None
        """Why the set has no records (``run`` raises :class:`EmptyResult`), once finished."""
        self.summary: tuple[Any, ...] = ()

    def changes(self, found: dict[str, Any]) -> str | None:
        before = found.get("settings")
        if found.get("format_version") == FORMAT_VERSION and before == self.settings:
            return None
        if not isinstance(before, dict):
            return f"format version {found.get('format_version')!r} -> {FORMAT_VERSION}"
        diff = sorted(
            k for k in self.settings.keys() | before.keys() if self.settings.get(k) != before.get(k)
        )
        return f"differ: {', '.join(diff)}"

    def plan(self, prep: Prepared) -> list[Shard]:
        """A shard per terrain; ``settings.json`` first, for a new set."""
        cfg = self.cfg
        for sub in (_TRAJ_DIR, IMAGE_DIR):
            (cfg.out / sub).mkdir(parents=True, exist_ok=True)
        if prep.state != "resume":
            write_json(cfg.out / "settings.json", self.settings, indent=2)
        self.terrains = [_terrain(cfg, i) for i in range(cfg.terrains)]
        return [
            Shard(f"{_TRAJ_DIR}/terrain_{i:04d}.npz", {"index": i}) for i in range(cfg.terrains)
        ]

    def inputs(self, shard: Shard, *, parallel: bool) -> dict[str, Any]:
        i = shard.job["index"]
        return {"file": shard.file, "index": i, "terrain": self.terrains[i], "config": self.cfg}

    def accept(self, shard: Shard, result: Mapping[str, Any]) -> tuple[bytes, Any]:
        i, trajs = shard.job["index"], result["trajectories"]
        kind = self.terrains[i].kind
        log.info("terrain %d/%d (%s): %d trajectories", i + 1, self.cfg.terrains, kind, len(trajs))
        return result["payload"], trajs

    def record(self, shard: Shard, value: Any, sha256: str) -> dict[str, Any]:
        return {
            "file": shard.file,
            "terrain": shard.job["index"],
            "trajectories": len(value),
            "sha256": sha256,
        }

    def reuse(self, shard: Shard, path: Location, record: Mapping[str, Any]) -> Any:
        i = shard.job["index"]
        try:
            return _load_shard(Path(path), self.terrains[i], i)
        except ValueError as e:
            raise ShardProblem(str(e)) from e

    def manifest(self, done: Sequence[Done], *, complete: bool) -> dict[str, Any]:
        """An unfinished set's: its settings and the shards written."""
        return {"complete": complete, "settings": self.settings, "shards": [d.record for d in done]}

    def finish(self, done: Sequence[Done]) -> dict[str, Any]:
        """Labels, the mix, images and ``data.jsonl`` from every terrain's trajectories
        (``vamos_sim.planner._vlm_records``); the finished set's manifest."""
        cfg, rig = self.cfg, self.cfg.rig()
        reused = sum(not d.built for d in done)
        if reused:
            log.info("resumed: reused %d of %d trajectory shards", reused, cfg.terrains)
        trajectories: list[Trajectory] = [t for d in done for t in d.value]
        made = label_records(
            cfg.out, rig, self.terrains, trajectories, labels=cfg.labels, images=cfg.images
        )
        n = write_jsonl(cfg.out / "data.jsonl", made.records)
        if n == 0:
            why = ", ".join(f"{k} {v}" for k, v in made.rejected.items()) or "none"
            short, long = made.candidates["short"], made.candidates["long"]
            self.empty = (
                f"--out {str(cfg.out)!r} has no records: {len(trajectories)} trajectory(ies) on "
                f"{cfg.terrains} terrain(s) gave {short} short- and {long} long-horizon labels "
                f"(rejected: {why}) and the 50/50 horizon mix keeps min(short, long) of each; "
                "give more --terrains or --trajectories-per-terrain (into another --out, or with "
                "--force)"
            )
        self.summary = (n, cfg.source, cfg.out, made.images)
        return {
            "complete": True,
            "records": n,
            "short": sum(lab.horizon == "short" for lab in made.kept),
            "long": sum(lab.horizon == "long" for lab in made.kept),
            "candidates": made.candidates,
            "rejected": made.rejected,
            "trajectories": len(trajectories),
            "source": cfg.source,
            "physics": cfg.source != "unicycle",
            "robot": cfg.robot if cfg.source != "unicycle" else None,
            "trajectory_note": _NOTES[cfg.source],
            "images": made.images,
            "camera": camera_manifest(rig),
            "settings": self.settings,
            "shards": [d.record for d in done],
        }
