"""What vamos-sim draws in rerun: terrains, paths, candidate paths, affordance layers, cameras.

Frames: the world frame is the terrain frame (x right, y up the terrain's rows, z up, metres;
origin at the corner of cell (0, 0)), logged as rerun's ``RIGHT_HAND_Z_UP`` on ``world``.
Images of maps (affordance layers) are flipped so that +y is up, like ``imshow(origin="lower")``.
Colours: heights by matplotlib's ``terrain`` map over the terrain's own range; affordance
scores by ``RdYlGn`` on [0, 1] (red: not traversable, green: traversable); outcomes and causes
by :data:`CAUSE_COLOURS`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vamos_sim.planner.camera import CameraRig, RobotPose
from vamos_sim.terrain import Terrain

CAUSE_COLOURS: dict[str, tuple[int, int, int]] = {
    "timeout": (46, 160, 67),  # the success label of a rollout
    "goal": (46, 160, 67),  # a closed-loop run that reached its goal
    "wall": (255, 127, 14),
    "fall": (214, 39, 40),
    "stuck": (148, 103, 189),
    "invalid": (127, 127, 127),
    "start_fall": (140, 86, 75),
    "off_map": (188, 189, 34),
    "running": (31, 119, 180),
}
"""RGB of each rollout cause (``vamos_sim.data.CAUSES``) and closed-loop outcome."""
CHOSEN_COLOUR = (30, 144, 255)
"""The candidate path a run took."""
GOAL_COLOUR = (220, 20, 60)
SKY_COLOUR = (180, 205, 230)
MAX_MESH_VERTICES = 250_000
"""Terrains with more cells are drawn on every k-th cell (the viewer stays responsive)."""


def _cmap(name: str, values: NDArray[np.float64]) -> NDArray[np.uint8]:
    """(...) values in [0, 1] (NaN: grey) -> (..., 3) uint8 RGB of matplotlib's map ``name``."""
    from matplotlib import colormaps

    rgb = colormaps[name](np.nan_to_num(np.clip(values, 0.0, 1.0)))[..., :3]
    out = (255 * rgb).astype(np.uint8)
    out[~np.isfinite(values)] = 128
    return out


def height_colours(z: ArrayLike, lo: float, hi: float) -> NDArray[np.uint8]:
    """(...) heights in metres -> (..., 3) uint8, matplotlib's ``terrain`` map over [lo, hi]."""
    span = hi - lo if hi > lo else 1.0
    return _cmap("terrain", (np.asarray(z, dtype=np.float64) - lo) / span)


def score_colours(scores: ArrayLike) -> NDArray[np.uint8]:
    """(...) affordance scores in [0, 1] -> (..., 3) uint8, ``RdYlGn``."""
    return _cmap("RdYlGn", np.asarray(scores, dtype=np.float64))


def set_up_world(rec: Any) -> None:
    """The world frame is z-up, right-handed (static)."""
    import rerun as rr

    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)


def terrain_mesh(
    terrain: Terrain, *, max_vertices: int = MAX_MESH_VERTICES
) -> tuple[NDArray[np.float32], NDArray[np.uint32], NDArray[np.float32], int]:
    """The terrain surface as (vertices (V, 3) m, triangles (F, 3), normals (V, 3), stride):
    one vertex per cell centre (every ``stride``-th cell on each axis when there are more than
    ``max_vertices`` cells), two triangles per square of four vertices."""
    rows, cols = terrain.shape
    stride = max(1, math.ceil(math.sqrt(rows * cols / max_vertices)))
    h = terrain.heights[::stride, ::stride].astype(np.float64)
    r, c = h.shape
    xs = (np.arange(0, cols, stride)[:c] + 0.5) * terrain.cell_size
    ys = (np.arange(0, rows, stride)[:r] + 0.5) * terrain.cell_size
    gx, gy = np.meshgrid(xs, ys)
    verts = np.stack([gx.ravel(), gy.ravel(), h.ravel()], axis=1).astype(np.float32)
    idx = np.arange(r * c, dtype=np.uint32).reshape(r, c)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    d, e = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    tris = np.concatenate([np.stack([a, b, e], 1), np.stack([a, e, d], 1)])
    step = stride * terrain.cell_size
    dzdy, dzdx = np.gradient(h, step) if min(r, c) > 1 else (np.zeros_like(h), np.zeros_like(h))
    n = np.stack([-dzdx.ravel(), -dzdy.ravel(), np.ones(r * c)], axis=1)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return verts, tris, n.astype(np.float32), stride


def log_terrain(rec: Any, entity: str, terrain: Terrain, *, static: bool = True) -> None:
    """The terrain at ``entity`` as a ``Mesh3D`` coloured by height (module docstring)."""
    import rerun as rr

    verts, tris, normals, _ = terrain_mesh(terrain)
    lo, hi = float(terrain.heights.min()), float(terrain.heights.max())
    rec.log(
        entity,
        rr.Mesh3D(
            vertex_positions=verts,
            triangle_indices=tris,
            vertex_normals=normals,
            vertex_colors=height_colours(verts[:, 2], lo, hi),
        ),
        static=static,
    )


def log_affordance_layers(
    rec: Any,
    prefix: str,
    maps: NDArray[np.float32],
    headings_deg: Sequence[float],
    *,
    terrain: Terrain | None = None,
    static: bool = True,
) -> list[str]:
    """Each heading's dense affordance map ((H, rows, cols) in [0, 1], row = y) as an image at
    ``prefix/heading_DDD`` (+y up); with ``terrain`` (the same grid), the minimum over headings
    is also draped over the terrain in 3D at ``prefix/min_over_headings``, 2 cm above it.
    Returns the image entities."""
    import rerun as rr

    names = []
    for m, deg in zip(maps, headings_deg, strict=True):
        name = f"{prefix}/heading_{round(deg) % 360:03d}"
        rec.log(name, rr.Image(score_colours(np.flipud(m))), static=static)
        names.append(name)
    if terrain is not None:
        low = maps.min(axis=0)
        verts, tris, normals, stride = terrain_mesh(terrain)
        cols = score_colours(low[::stride, ::stride].ravel())
        rec.log(
            f"{prefix}/min_over_headings",
            rr.Mesh3D(
                vertex_positions=verts + np.array([0, 0, 0.02], dtype=np.float32),
                triangle_indices=tris,
                vertex_normals=normals,
                vertex_colors=cols,
            ),
            static=static,
        )
    return names


def lift(terrain: Terrain, xy: ArrayLike, dz: float = 0.05) -> NDArray[np.float64]:
    """(k, 2) world (x, y) -> (k, 3) on the ground plus ``dz`` metres (clipped to the map)."""
    p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    sx, sy = terrain.size
    q = np.clip(p, 0.0, [sx - 1e-6, sy - 1e-6])
    return np.column_stack([p, terrain.height_at(q) + dz])


def ground_view(
    rig: CameraRig, pose: RobotPose, terrain: Terrain, *, stride: int = 4
) -> NDArray[np.uint8]:
    """The camera's view of the heightfield by ray casting, (height, width, 3) uint8: every
    ``stride``-th pixel's ray meets the ground (``CameraRig.unproject_to_ground``, 0.1 m steps),
    coloured by the height there and dimmed with distance; sky where it meets none. For the
    camera panel where no OpenGL renderer is available (a picture of the geometry the planner
    sees, not a photograph)."""
    c = rig.camera
    us = np.arange(stride / 2, c.width, stride)
    vs = np.arange(stride / 2, c.height, stride)
    gu, gv = np.meshgrid(us, vs)
    uv = np.stack([gu.ravel(), gv.ravel()], axis=1)
    pts, ok = rig.unproject_to_ground(uv, terrain, pose, max_range=25.0, step=0.1, refine_iters=8)
    lo, hi = float(terrain.heights.min()), float(terrain.heights.max())
    rgb = np.empty((len(uv), 3), dtype=np.float64)
    rgb[:] = SKY_COLOUR
    if ok.any():
        _, t = rig.world_from_optical(pose)
        dist = np.linalg.norm(pts[ok] - t, axis=1)
        shade = np.clip(1.1 - dist / 30.0, 0.35, 1.0)[:, None]
        rgb[ok] = height_colours(pts[ok, 2], lo, hi) * shade
    img = rgb.reshape(len(vs), len(us), 3).astype(np.uint8)
    img = np.repeat(np.repeat(img, stride, axis=0), stride, axis=1)
    return np.ascontiguousarray(img[: c.height, : c.width])


def log_camera(
    rec: Any,
    entity: str,
    rig: CameraRig,
    pose: RobotPose,
    *,
    image: NDArray[np.uint8] | None,
    goal_pixel: ArrayLike,
    pixel_paths: Sequence[NDArray[np.float64]],
    labels: Sequence[str],
    colours: Sequence[tuple[int, int, int]] | None = None,
    radii: Sequence[float] | None = None,
) -> None:
    """The robot's camera at ``entity``: its pose (``Transform3D``, world from optical), its
    intrinsics (``Pinhole``), the ``image`` if given (JPEG), the goal (``entity/goal``) and every
    candidate pixel path with its label, colour and width (``entity/candidates``)."""
    import rerun as rr

    rot, t = rig.world_from_optical(pose)
    c = rig.camera
    k = np.array([[c.fx, 0.0, c.cx], [0.0, c.fy, c.cy], [0.0, 0.0, 1.0]])
    rec.log(entity, rr.Transform3D(translation=t, mat3x3=rot))
    rec.log(
        entity,
        rr.Pinhole(
            image_from_camera=k,
            resolution=[c.width, c.height],
            camera_xyz=rr.ViewCoordinates.RDF,
            image_plane_distance=1.0,
        ),
    )
    if image is not None:
        rec.log(f"{entity}/image", rr.Image(image).compress(jpeg_quality=85))
    rec.log(
        f"{entity}/goal",
        rr.Points2D([np.asarray(goal_pixel, dtype=np.float64)], radii=5.0, colors=[GOAL_COLOUR]),
    )
    if pixel_paths:
        rec.log(
            f"{entity}/candidates",
            rr.LineStrips2D(
                [np.asarray(p, dtype=np.float64) for p in pixel_paths],
                labels=list(labels),
                colors=None if colours is None else list(colours),
                radii=1.5 if radii is None else list(radii),
            ),
        )
