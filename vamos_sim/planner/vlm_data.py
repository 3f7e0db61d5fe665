"""``vamos-sim vlm-data``: a planner fine-tuning set of hindsight path labels from simulation.

Pipeline: terrains from the registry -> trajectories -> hindsight labels (short and long
horizons, :mod:`vamos_sim.planner.labels`) -> curvature filter and 50/50 mix -> one camera image
per anchor pose (MuJoCo offscreen, :mod:`vamos_sim.planner.render`) -> ``data.jsonl`` and
``manifest.json``.

Trajectory sources (``source``):

- ``"rollouts"``: the robot's own controller in MuJoCo through
  :func:`vamos_sim.data.label_rollouts` (Hound and Spot drive/walk straight lines along a
  random heading, as the paper's affordance data does). The rollout paths carry (x, y) only: the
  yaw at each time is taken from the path tangent, and the footprint z from the terrain.
  Straight lines have curvature ~1, so the curvature ranking mostly sorts small deviations.
- ``"unicycle"``: a kinematic unicycle (constant speed, yaw rate redrawn uniformly every second)
  integrated over the heightfield without physics: it goes anywhere, including up walls; it
  exists to give curved paths for the curvature ranking, not traversable ones.

Images show the terrain only (the robot is not drawn). Where no offscreen OpenGL backend works,
records are written with ``"image": null`` and the manifest says why; no image is ever faked.
Output layout: ``OUT/data.jsonl``, ``OUT/manifest.json``, ``OUT/images/*.png``. Re-running
overwrites the set (it is small; there is no resume).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from vamos_sim.planner.camera import CameraMount, CameraRig, PinholeCamera
from vamos_sim.planner.labels import (
    HindsightConfig,
    PathLabel,
    hindsight_labels,
    mix_horizons,
    write_jsonl,
)
from vamos_sim.terrain import Terrain, generate, kinds

log = logging.getLogger(__name__)


@dataclass(frozen=True, kw_only=True)
class VlmDataConfig:
    """Options of ``vamos-sim vlm-data``."""

    out: Path
    """Output directory (created; an existing set there is overwritten)."""
    source: Literal["rollouts", "unicycle"] = "rollouts"
    """Where trajectories come from: the robot's controller in MuJoCo, or a kinematic unicycle."""
    robot: Literal["hound", "spot"] = "hound"
    """Robot whose rollouts are labelled (``source="rollouts"``)."""
    terrain_kinds: tuple[str, ...] = ()
    """Terrain kinds, cycled over the terrains; empty = every registered kind."""
    terrains: int = 2
    """Number of terrains generated."""
    trajectories_per_terrain: int = 8
    """Trajectories per terrain."""
    seed: int = 0
    """Seed of terrains, starts, headings and unicycle turns."""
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
    unicycle_speed_mps: float = 1.0
    """Unicycle forward speed, m/s."""
    unicycle_max_yaw_rate: float = 0.6
    """Unicycle yaw rates are drawn from U(-max, max), rad/s."""

    def __post_init__(self) -> None:
        for name in ("terrains", "trajectories_per_terrain", "image_width", "image_height"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)!r}.")
        unknown = sorted(set(self.terrain_kinds) - set(kinds()))
        if unknown:
            raise ValueError(f"unknown terrain kinds {unknown}; known: {', '.join(kinds())}.")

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


@dataclass(frozen=True, kw_only=True, eq=False)
class Trajectory:
    """One travelled path: (T,) times, seconds, and (T, 3) poses x, y, yaw (world frame)."""

    terrain: int
    times: NDArray[np.float64]
    poses: NDArray[np.float64]


def tangent_yaw(
    xy: NDArray[np.float64], initial_yaw: float, *, window: int = 5, min_step: float = 1e-3
) -> NDArray[np.float64]:
    """(T, 2) path -> (T,) yaw from the displacement over ``window`` rows either side; where the
    robot moved less than ``min_step`` metres, the previous yaw (the first: ``initial_yaw``)."""
    n = len(xy)
    lo = np.maximum(np.arange(n) - window, 0)
    hi = np.minimum(np.arange(n) + window, n - 1)
    d = xy[hi] - xy[lo]
    yaw = np.arctan2(d[:, 1], d[:, 0])
    moved = np.hypot(d[:, 0], d[:, 1]) >= min_step
    out = np.empty(n)
    last = initial_yaw
    for i in range(n):  # forward fill; T is a few hundred
        last = float(yaw[i]) if moved[i] else last
        out[i] = last
    return np.unwrap(out)


def _starts(
    terrain: Terrain, n: int, rng: np.random.Generator, margin: float = 1.0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Uniform starts ``margin`` metres inside the map, headed within 45 deg of the map centre
    (so that most paths stay on the map for a long horizon)."""
    sx, sy = terrain.size
    m = min(margin, 0.25 * sx, 0.25 * sy)
    starts = np.column_stack([rng.uniform(m, sx - m, n), rng.uniform(m, sy - m, n)])
    to_centre = np.arctan2(0.5 * sy - starts[:, 1], 0.5 * sx - starts[:, 0])
    return starts, to_centre + rng.uniform(-math.pi / 4, math.pi / 4, n)


def rollout_trajectories(
    cfg: VlmDataConfig, terrain: Terrain, index: int, rng: np.random.Generator
) -> list[Trajectory]:
    """Trajectories of the robot's own controller (``source="rollouts"``)."""
    from vamos_sim.data import label_rollouts

    starts, headings = _starts(terrain, cfg.trajectories_per_terrain, rng)
    horizon = cfg.labels.long_horizon_s + 4.0
    lab = label_rollouts(
        cfg.robot, terrain, starts, headings, seed=int(rng.integers(2**31)), horizon_s=horizon
    )
    out = []
    for i in range(len(lab)):
        n = int(lab.path_len[i])
        if not lab.valid[i] or n < 2:
            continue
        xy = lab.path[i, :n]
        yaw = tangent_yaw(xy, float(lab.headings[i]))
        times = np.arange(n, dtype=np.float64) * lab.control_dt
        out.append(Trajectory(terrain=index, times=times, poses=np.column_stack([xy, yaw])))
    return out


def unicycle_trajectories(
    cfg: VlmDataConfig, terrain: Terrain, index: int, rng: np.random.Generator, dt: float = 0.05
) -> list[Trajectory]:
    """Kinematic unicycle paths over the terrain, cut where they leave it (no physics)."""
    starts, headings = _starts(terrain, cfg.trajectories_per_terrain, rng)
    steps = math.ceil((cfg.labels.long_horizon_s + 4.0) / dt)
    per_turn = max(1, round(1.0 / dt))
    out = []
    for (x0, y0), h0 in zip(starts, headings, strict=True):
        rates = rng.uniform(-cfg.unicycle_max_yaw_rate, cfg.unicycle_max_yaw_rate, steps)
        rates = np.repeat(rates[::per_turn], per_turn)[:steps]
        yaw = h0 + np.concatenate([[0.0], np.cumsum(rates[:-1] * dt)])
        v = cfg.unicycle_speed_mps * dt
        xy = np.column_stack(
            [
                x0 + np.concatenate([[0.0], np.cumsum(v * np.cos(yaw[:-1]))]),
                y0 + np.concatenate([[0.0], np.cumsum(v * np.sin(yaw[:-1]))]),
            ]
        )
        inside = terrain.contains(xy)
        n = int(np.argmin(inside)) if not inside.all() else len(xy)
        if n >= 2:
            out.append(
                Trajectory(
                    terrain=index,
                    times=np.arange(n, dtype=np.float64) * dt,
                    poses=np.column_stack([xy[:n], yaw[:n]]),
                )
            )
    return out


_NOTES = {
    "rollouts": "the robot's own controller in MuJoCo (vamos_sim.data.label_rollouts), straight "
    "lines along random headings; yaw from the path tangent, footprint z from the terrain",
    "unicycle": "kinematic unicycle integrated over the heightfield without physics (may climb "
    "anything); for curvature diversity, not traversability",
}


def _image_name(lab: PathLabel, terrain: int) -> str:
    return f"images/t{terrain:03d}_r{lab.trajectory:04d}_{round(lab.time_s * 1000):07d}ms.png"


def run(cfg: VlmDataConfig) -> int:
    """Build the data set in ``cfg.out``; returns 0 (the CLI exit status)."""
    rig = cfg.rig()
    kind_list = cfg.terrain_kinds or kinds()
    rng = np.random.default_rng(cfg.seed)
    terrains: list[Terrain] = []
    trajectories: list[Trajectory] = []
    for i in range(cfg.terrains):
        terrain = generate(kind_list[i % len(kind_list)], seed=cfg.seed * 10_000 + i)
        terrains.append(terrain)
        make = rollout_trajectories if cfg.source == "rollouts" else unicycle_trajectories
        trajectories += make(cfg, terrain, i, rng)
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
    cfg.out.mkdir(parents=True, exist_ok=True)
    image_status = "not requested (images=False)"
    names: dict[tuple[int, float], str | None] = {}
    if cfg.images and kept:
        image_status = _render_images(cfg, rig, terrains, trajectories, kept, names)
    records = []
    for lab in kept:
        t_idx = trajectories[lab.trajectory].terrain
        rec = lab.record(names.get((lab.trajectory, lab.time_s)))
        rec["terrain"] = {
            "index": t_idx,
            "kind": terrains[t_idx].kind,
            "seed": terrains[t_idx].seed,
        }
        records.append(rec)
    n = write_jsonl(cfg.out / "data.jsonl", records)
    manifest = {
        "records": n,
        "short": sum(lab.horizon == "short" for lab in kept),
        "long": sum(lab.horizon == "long" for lab in kept),
        "candidates": {h: len(p) for h, p in pools.items()},
        "rejected": dict(sorted(rejected.items())),
        "trajectories": len(trajectories),
        "source": cfg.source,
        "robot": cfg.robot if cfg.source == "rollouts" else None,
        "trajectory_note": _NOTES[cfg.source],
        "images": image_status,
        "camera": dataclasses.asdict(rig.camera) | {"mount": dataclasses.asdict(rig.mount)},
        "config": json.loads(json.dumps(dataclasses.asdict(cfg), default=str)),
    }
    tmp = cfg.out / "manifest.json.tmp"
    tmp.write_text(json.dumps(manifest, indent=2) + "\n")
    tmp.replace(cfg.out / "manifest.json")
    log.info("wrote %d records (%s) to %s; images: %s", n, cfg.source, cfg.out, image_status)
    return 0


def _render_images(
    cfg: VlmDataConfig,
    rig: CameraRig,
    terrains: list[Terrain],
    trajectories: list[Trajectory],
    kept: list[PathLabel],
    names: dict[tuple[int, float], str | None],
) -> str:
    """Render one image per anchor pose into ``cfg.out/images``; fills ``names``; returns the
    manifest's image status."""
    from vamos_sim.planner.render import open_renderer, save_png

    (cfg.out / "images").mkdir(exist_ok=True)
    status = ""
    for t_idx, terrain in enumerate(terrains):
        mine = [lab for lab in kept if trajectories[lab.trajectory].terrain == t_idx]
        if not mine:
            continue
        renderer, status = open_renderer(terrain, rig)
        if renderer is None:
            return f"unavailable: {status}"
        with renderer:
            for lab in mine:
                key = (lab.trajectory, lab.time_s)
                if key in names:
                    continue
                name = _image_name(lab, t_idx)
                save_png(cfg.out / name, renderer.render(lab.pose))
                names[key] = name
    return status
