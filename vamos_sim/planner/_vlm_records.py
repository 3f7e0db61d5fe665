"""``vlm-data``'s second stage: from every terrain's trajectories to the set's records.

Hindsight labels of each trajectory (short and long horizons), the 50/50 horizon mix, one camera
image per kept anchor pose (rendered into ``OUT/images``, the images already there reused) and
the ``data.jsonl`` records; the camera's entry of the manifest. ``vamos_sim.planner.vlm_data``
runs it once its trajectory shards are all there.
"""

from __future__ import annotations

import dataclasses
import logging
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vamos_sim.planner.camera import CameraRig
from vamos_sim.planner.labels import HindsightConfig, PathLabel, hindsight_labels, mix_horizons
from vamos_sim.planner.trajectories import Trajectory
from vamos_sim.terrain import Terrain

log = logging.getLogger(__name__)

IMAGE_DIR = "images"
"""Where the images go, under ``OUT``."""


@dataclass(frozen=True)
class Records:
    """What :func:`label_records` made."""

    records: list[dict[str, Any]]
    """The ``data.jsonl`` records, one per kept label."""
    kept: list[PathLabel]
    """The kept labels (after the horizon mix), in record order."""
    candidates: dict[str, int]
    """Labels per horizon (``short``, ``long``) before the mix."""
    rejected: dict[str, int]
    """Rejected label candidates, ``HORIZON/reason -> count``, sorted."""
    images: str
    """The manifest's image status (``mujoco offscreen``, ``unavailable: ...``, ...)."""


def label_records(
    out: Path,
    rig: CameraRig,
    terrains: list[Terrain],
    trajectories: list[Trajectory],
    *,
    labels: HindsightConfig,
    images: bool,
) -> Records:
    """The records of ``trajectories`` (each on ``terrains[t.terrain]``) seen through ``rig``:
    labels, the mix, the images (rendered into ``out / IMAGE_DIR`` when ``images``)."""
    pools: dict[str, list[PathLabel]] = {"short": [], "long": []}
    rejected: Counter[str] = Counter()
    for j, tr in enumerate(trajectories):
        for horizon in ("short", "long"):
            found, rej = hindsight_labels(
                tr.times,
                tr.poses,
                rig,
                terrains[tr.terrain],
                horizon=horizon,
                config=labels,
                trajectory=j,
            )
            pools[horizon] += found
            rejected.update({f"{horizon}/{k}": v for k, v in rej.items()})
    kept = mix_horizons(pools["short"], pools["long"], labels)
    status = "not requested (--no-images)"
    names: dict[tuple[int, float], str | None] = {}
    if images and not kept:
        status = "requested; none rendered: no records were kept"
    elif images:
        status = _render_images(out, rig, terrains, trajectories, kept, names)
    return Records(
        records=[_record(lab, rig, trajectories, terrains, names) for lab in kept],
        kept=kept,
        candidates={h: len(p) for h, p in pools.items()},
        rejected=dict(sorted(rejected.items())),
        images=status,
    )


def camera_manifest(rig: CameraRig) -> dict[str, Any]:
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


def _record(
    lab: PathLabel,
    rig: CameraRig,
    trajectories: list[Trajectory],
    terrains: list[Terrain],
    names: dict[tuple[int, float], str | None],
) -> dict[str, Any]:
    """The ``data.jsonl`` record of kept label ``lab``: its image, the camera pose it was
    rendered from and its terrain."""
    t_idx = trajectories[lab.trajectory].terrain
    rec = lab.record(names.get((lab.trajectory, lab.time_s)))
    rot, t = rig.world_from_optical(lab.pose)
    pose4 = np.eye(4)
    pose4[:3, :3], pose4[:3, 3] = rot, t
    rec["camera_world_from_optical"] = np.round(pose4, 6).tolist()
    rec["terrain"] = {"index": t_idx, "kind": terrains[t_idx].kind, "seed": terrains[t_idx].seed}
    return rec


def _image_name(lab: PathLabel, terrain: int) -> str:
    return f"{IMAGE_DIR}/t{terrain:03d}_r{lab.trajectory:04d}_{round(lab.time_s * 1000):07d}ms.png"


def _render_images(
    out: Path,
    rig: CameraRig,
    terrains: list[Terrain],
    trajectories: list[Trajectory],
    kept: list[PathLabel],
    names: dict[tuple[int, float], str | None],
) -> str:
    """Render the missing images of the kept anchor poses into ``out/images`` (existing files
    are whole, thanks to atomic writes, and reused); fills ``names``; returns the manifest's
    image status."""
    from vamos_sim.planner.render import open_renderer, save_png

    status = "mujoco offscreen"  # the same words whether images were rendered now or reused
    reused = 0
    for t_idx, terrain in enumerate(terrains):
        mine: dict[tuple[int, float], str] = {}
        for lab in kept:
            if trajectories[lab.trajectory].terrain == t_idx:
                mine.setdefault((lab.trajectory, lab.time_s), _image_name(lab, t_idx))
        todo = {key: name for key, name in mine.items() if not (out / name).exists()}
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
                save_png(out / name, renderer.render(poses[key]))
                names[key] = name
    if reused:
        log.info("resumed: reused %d images", reused)
    return status
