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
    OUT/data.jsonl, OUT/manifest.json   written last; manifest "complete": true

Every file is written atomically (temporary file, then ``os.replace``), so an interrupted run
leaves only whole files. Re-running the same command resumes: trajectory shards and images that
exist are reused (the simulation and rendering are the costly parts), the rest is made, and the
result is byte-identical to an uninterrupted run (every terrain has its own random stream,
``default_rng([seed, index])``). An ``OUT`` made with other settings, or holding files that are
not a vlm-data set, is refused unless ``--force``, which deletes only this command's own files
there before starting again. One writer at a time: ``OUT/.writer.lock`` is taken before anything
in ``OUT`` is removed (``vamos_sim.outputs.open_output``), so a second ``vlm-data`` into an
``OUT`` another one is writing is refused with nothing removed.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import itertools
import json
import logging
import math
import zipfile
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from vamos_sim.errors import ConfigError, UserError, check_field
from vamos_sim.logs import progress
from vamos_sim.outputs import (
    atomic_write,
    open_output,
    write_json,
    write_manifest,
)
from vamos_sim.planner.camera import CameraMount, CameraRig, PinholeCamera
from vamos_sim.planner.labels import (
    HindsightConfig,
    PathLabel,
    hindsight_labels,
    mix_horizons,
    write_jsonl,
)
from vamos_sim.planner.trajectories import (
    Trajectory,
    pursuit_trajectories,
    rollout_trajectories,
    tangent_yaw,
    unicycle_trajectories,
)
from vamos_sim.terrain import Terrain, generate, kinds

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
_IMAGE_DIR = "images"
#: Every file this command writes in ``--out`` (``--force`` removes these and nothing else).
OWNED = (
    "settings.json",
    "data.jsonl",
    "manifest.json",
    f"{_TRAJ_DIR}/terrain_*.npz",
    f"{_IMAGE_DIR}/*.png",
)


@dataclass(frozen=True, kw_only=True)
class VlmDataConfig:
    """Options of ``vamos-sim vlm-data``."""

    out: Path
    """Output directory (created). Re-running with the same options resumes an unfinished set."""
    force: bool = False
    """Accept an ``out`` made with other options: delete this command's files there and start
    again (with the same options a run resumes, force or not)."""
    source: Literal["pursuit", "rollouts", "unicycle"] = "pursuit"
    """Trajectories: Hound pure pursuit on random curved paths (physics), the robot's controller
    on straight lines (physics), or a kinematic unicycle (no physics)."""
    robot: Literal["hound", "spot"] = "hound"
    """Robot whose rollouts are labelled (``source="rollouts"``; ``"pursuit"`` is Hound's)."""
    terrain_kinds: tuple[str, ...] = ()
    """Terrain kinds, cycled over the terrains; empty = every registered kind."""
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
        ):
            v = getattr(self, name)
            whole = isinstance(v, int) and not isinstance(v, bool)
            check_field(whole and v >= least, name, f"a whole number >= {least}", v)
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
        """The options that define the set (all but ``out`` and ``force``), JSON-ready."""
        d = dataclasses.asdict(self)
        del d["out"], d["force"]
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
    kind_list = cfg.terrain_kinds or kinds()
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


def _save_shard(path: Path, terrain: Terrain, trajs: list[Trajectory]) -> None:
    buf = io.BytesIO()
    lengths = np.array([len(t.times) for t in trajs], dtype=np.int64)
    np.savez(
        buf,
        format=np.int64(SHARD_FORMAT),
        kind=np.str_(terrain.kind),
        seed=np.int64(-1 if terrain.seed is None else terrain.seed),
        lengths=lengths,
        times=np.concatenate([t.times for t in trajs]) if trajs else np.zeros(0),
        poses=np.concatenate([t.poses for t in trajs]) if trajs else np.zeros((0, 3)),
    )
    atomic_write(path, buf.getvalue())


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


@contextlib.contextmanager
def _open_out(cfg: VlmDataConfig) -> Iterator[None]:
    """Hold ``out``'s writer lock for the block, having refused an ``out`` holding anything but
    a vlm-data set (another set too, unless ``force``: then only this command's files are
    removed, under the lock), and written ``settings.json`` and a first manifest
    (``complete: false``) for a new set."""
    settings = cfg.settings()

    def changes(old: dict[str, Any]) -> str | None:
        before = old.get("settings")
        if old.get("format_version") == FORMAT_VERSION and before == settings:
            return None
        if not isinstance(before, dict):
            return f"format version {old.get('format_version')!r} -> {FORMAT_VERSION}"
        diff = sorted(
            k for k in settings.keys() | before.keys() if settings.get(k) != before.get(k)
        )
        return f"differ: {', '.join(diff)}"

    with open_output(
        cfg.out,
        FORMAT,
        command="vamos-sim vlm-data",
        force=cfg.force,
        owned=OWNED,
        changes=changes,
        ignore=(".*.tmp",),
    ) as prep:
        for sub in (_TRAJ_DIR, _IMAGE_DIR):
            (cfg.out / sub).mkdir(parents=True, exist_ok=True)
        if prep.state != "resume":
            write_json(cfg.out / "settings.json", settings, indent=2)
            write_manifest(cfg.out, FORMAT, FORMAT_VERSION, complete=False, settings=settings)
        yield


def _image_name(lab: PathLabel, terrain: int) -> str:
    return f"{_IMAGE_DIR}/t{terrain:03d}_r{lab.trajectory:04d}_{round(lab.time_s * 1000):07d}ms.png"


class EmptyResult(UserError):
    """The options gave a set with no records (every label candidate was rejected)."""


def run(cfg: VlmDataConfig) -> int:
    """Build (or resume) the data set in ``cfg.out``; returns 0 (the CLI exit status).

    Raises :class:`EmptyResult` (after writing the manifest, which says why) when no record
    survives the filters: an empty set is not a success.
    """
    with _open_out(cfg):
        return _run(cfg)


def _run(cfg: VlmDataConfig) -> int:
    """``run`` once ``cfg.out`` is prepared and its writer lock held."""
    rig = cfg.rig()
    terrains: list[Terrain] = []
    trajectories: list[Trajectory] = []
    reused = 0
    bar = progress(cfg.terrains, desc="vlm-data trajectories", unit="terrain")
    for i in range(cfg.terrains):
        terrain = _terrain(cfg, i)
        terrains.append(terrain)
        shard = cfg.out / _TRAJ_DIR / f"terrain_{i:04d}.npz"
        if shard.exists():
            trajectories += _load_shard(shard, terrain, i)
            reused += 1
            bar.update()
            continue
        made = _make_trajectories(cfg, terrain, i)
        _save_shard(shard, terrain, made)
        trajectories += made
        log.info(
            "terrain %d/%d (%s): %d trajectories", i + 1, cfg.terrains, terrain.kind, len(made)
        )
        bar.update()
    bar.close()
    if reused:
        log.info("resumed: reused %d of %d trajectory shards", reused, cfg.terrains)
    pools: dict[str, list[PathLabel]] = {"short": [], "long": []}
    rejected: Counter[str] = Counter()
    for j, tr in enumerate(trajectories):
        for horizon in ("short", "long"):
            labels, rej = hindsight_labels(
                tr.times,
                tr.poses,
                rig,
                terrains[tr.terrain],
                horizon=horizon,
                config=cfg.labels,
                trajectory=j,
            )
            pools[horizon] += labels
            rejected.update({f"{horizon}/{k}": v for k, v in rej.items()})
    kept = mix_horizons(pools["short"], pools["long"], cfg.labels)
    image_status = "not requested (--no-images)"
    names: dict[tuple[int, float], str | None] = {}
    if cfg.images and not kept:
        image_status = "requested; none rendered: no records were kept"
    elif cfg.images:
        image_status = _render_images(cfg, rig, terrains, trajectories, kept, names)
    records = []
    for lab in kept:
        t_idx = trajectories[lab.trajectory].terrain
        rec = lab.record(names.get((lab.trajectory, lab.time_s)))
        rot, t = rig.world_from_optical(lab.pose)
        pose4 = np.eye(4)
        pose4[:3, :3], pose4[:3, 3] = rot, t
        rec["camera_world_from_optical"] = np.round(pose4, 6).tolist()
        rec["terrain"] = {
            "index": t_idx,
            "kind": terrains[t_idx].kind,
            "seed": terrains[t_idx].seed,
        }
        records.append(rec)
    n = write_jsonl(cfg.out / "data.jsonl", records)
    manifest: dict[str, Any] = {
        "complete": True,
        "records": n,
        "short": sum(lab.horizon == "short" for lab in kept),
        "long": sum(lab.horizon == "long" for lab in kept),
        "candidates": {h: len(p) for h, p in pools.items()},
        "rejected": dict(sorted(rejected.items())),
        "trajectories": len(trajectories),
        "source": cfg.source,
        "physics": cfg.source != "unicycle",
        "robot": cfg.robot if cfg.source != "unicycle" else None,
        "trajectory_note": _NOTES[cfg.source],
        "images": image_status,
        "camera": _camera_manifest(rig),
        "settings": cfg.settings(),
    }
    write_manifest(cfg.out, FORMAT, FORMAT_VERSION, **manifest)
    if n == 0:
        why = ", ".join(f"{k} {v}" for k, v in sorted(rejected.items())) or "none"
        short, long = len(pools["short"]), len(pools["long"])
        raise EmptyResult(
            f"--out {str(cfg.out)!r} has no records: {len(trajectories)} trajectory(ies) on "
            f"{cfg.terrains} terrain(s) gave {short} short- and {long} long-horizon labels "
            f"(rejected: {why}) and the 50/50 horizon mix keeps min(short, long) of each; give "
            "more --terrains or --trajectories-per-terrain (into another --out, or with --force)"
        )
    log.info("wrote %d records (%s) to %s; images: %s", n, cfg.source, cfg.out, image_status)
    return 0


def _camera_manifest(rig: CameraRig) -> dict[str, Any]:
    """Intrinsics, extrinsics and frame conventions of the rig, for the manifest."""
    c = rig.camera
    r_ro = rig.mount.robot_from_optical()
    t_ro = np.eye(4)
    t_ro[:3, :3], t_ro[:3, 3] = r_ro, rig.mount.position
    return dataclasses.asdict(c) | {
        "K": [[c.fx, 0.0, c.cx], [0.0, c.fy, c.cy], [0.0, 0.0, 1.0]],
        "mount": dataclasses.asdict(rig.mount),
        "robot_from_optical": np.round(t_ro, 9).tolist(),
        "frames": "pixels (u, v): (0, 0) top-left corner, u right, v down, "
        "u = fx X/Z + cx, v = fy Y/Z + cy; optical frame x right, y down, z forward; robot "
        "frame x forward, y left, z up, origin at the footprint; world = terrain frame; record "
        "camera_world_from_optical maps optical-frame points to the world (4 x 4); record "
        "dense_pixels may lie far outside the image (null: behind the camera), dense_in_image "
        "is true for those inside [0, width] x [0, height]",
    }


def _render_images(
    cfg: VlmDataConfig,
    rig: CameraRig,
    terrains: list[Terrain],
    trajectories: list[Trajectory],
    kept: list[PathLabel],
    names: dict[tuple[int, float], str | None],
) -> str:
    """Render the missing images of the kept anchor poses into ``cfg.out/images`` (existing
    files are whole, thanks to atomic writes, and reused); fills ``names``; returns the
    manifest's image status."""
    from vamos_sim.planner.render import open_renderer, save_png

    status = "mujoco offscreen"  # the same words whether images were rendered now or reused
    reused = 0
    for t_idx, terrain in enumerate(terrains):
        mine: dict[tuple[int, float], str] = {}
        for lab in kept:
            if trajectories[lab.trajectory].terrain == t_idx:
                mine.setdefault((lab.trajectory, lab.time_s), _image_name(lab, t_idx))
        todo = {key: name for key, name in mine.items() if not (cfg.out / name).exists()}
        reused += len(mine) - len(todo)
        names.update({key: name for key, name in mine.items() if key not in todo})
        if not todo:
            continue
        poses = {(lab.trajectory, lab.time_s): lab.pose for lab in kept}
        renderer, why = open_renderer(terrain, rig)
        if renderer is None:
            return f"unavailable: {why}"
        log.info("terrain %d: rendering %d images, %s", t_idx, len(todo), why)
        with renderer:
            for key, name in todo.items():
                save_png(cfg.out / name, renderer.render(poses[key]))
                names[key] = name
    if reused:
        log.info("resumed: reused %d images", reused)
    return status
