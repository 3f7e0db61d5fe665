"""Terrain -> MuJoCo heightfield, through ``mujoco.MjSpec``.

MuJoCo places the ``nrow x ncol`` heightfield vertices on a regular grid spanning
``[-size_x, size_x] x [-size_y, size_y]`` around the geom, with elevations ``data * size_z``
(``data`` normalised to [0, 1]) above the geom origin; row 0 is at ``-size_y``. We put one vertex
at each terrain cell centre, so the hfield surface interpolates exactly the terrain's samples and
the world frame equals the terrain frame (origin at the outer corner of cell (0, 0)).
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from vamos_sim.terrain._terrain import Terrain

#: Elevation range used for a perfectly flat terrain (MuJoCo needs size_z > 0).
_MIN_ELEVATION_RANGE = 1e-3


def hfield_layout(terrain: Terrain) -> tuple[NDArray[np.float64], NDArray[np.float32], float]:
    """The MuJoCo hfield parameters for ``terrain``.

    Returns ``(size (4,), data (rows*cols,) in [0, 1], z_offset)``: ``size`` is the hfield
    ``(radius_x, radius_y, elevation_range, base_thickness)`` in metres, ``data`` the normalised
    elevations in row-major order, and ``z_offset`` the height of the geom origin (the terrain's
    minimum height).
    """
    rows, cols = terrain.shape
    h = terrain.heights.astype(np.float64)
    lo, hi = float(h.min()), float(h.max())
    span = max(hi - lo, _MIN_ELEVATION_RANGE)
    radius_x = 0.5 * (cols - 1) * terrain.cell_size
    radius_y = 0.5 * (rows - 1) * terrain.cell_size
    base = max(0.5, 0.1 * span)  # a solid slab below the surface, so nothing tunnels under it
    size = np.array([radius_x, radius_y, span, base])
    data = ((h - lo) / span).astype(np.float32).ravel()
    return size, data, lo


def add_hfield(
    spec: mujoco.MjSpec,
    terrain: Terrain,
    *,
    name: str = "terrain",
    friction: float = 1.0,
    rgba: tuple[float, float, float, float] = (0.55, 0.5, 0.45, 1.0),
) -> mujoco.MjsGeom:
    """Add ``terrain`` to ``spec`` as an hfield asset ``name`` and a static geom ``name``.

    The geom sits in the world body so that world coordinates equal terrain coordinates.
    ``friction`` is the sliding friction coefficient. Returns the geom.
    """
    size, data, z0 = hfield_layout(terrain)
    rows, cols = terrain.shape
    hf = spec.add_hfield()
    hf.name = name
    hf.nrow = rows
    hf.ncol = cols
    hf.size = size
    hf.userdata = data.tolist()
    geom = spec.worldbody.add_geom()
    geom.name = name
    geom.type = mujoco.mjtGeom.mjGEOM_HFIELD
    geom.hfieldname = name
    cx = 0.5 * cols * terrain.cell_size
    cy = 0.5 * rows * terrain.cell_size
    geom.pos = [cx, cy, z0]
    geom.friction = [friction, 0.005, 0.0001]
    geom.rgba = list(rgba)
    return geom


def to_mjspec(terrain: Terrain, *, name: str = "terrain") -> mujoco.MjSpec:
    """A new ``MjSpec`` holding only ``terrain`` (plus a light), ready to add robots to."""
    spec = mujoco.MjSpec()
    spec.modelname = f"terrain_{terrain.kind}"
    light = spec.worldbody.add_light()
    light.pos = [0.5 * terrain.size[0], 0.5 * terrain.size[1], 10.0]
    light.dir = [0.0, 0.0, -1.0]
    add_hfield(spec, terrain, name=name)
    return spec


def heights_from_model(model: mujoco.MjModel, *, name: str = "terrain") -> NDArray[np.float64]:
    """Read back the (rows, cols) heights, metres, of the hfield ``name`` in a compiled model."""
    hid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_HFIELD, name)
    if hid < 0:
        raise ValueError(f"model has no hfield named {name!r}")
    gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
    rows, cols = int(model.hfield_nrow[hid]), int(model.hfield_ncol[hid])
    adr = int(model.hfield_adr[hid])
    data = np.asarray(model.hfield_data[adr : adr + rows * cols], dtype=np.float64)
    z0 = float(model.geom_pos[gid, 2]) if gid >= 0 else 0.0
    return data.reshape(rows, cols) * float(model.hfield_size[hid, 2]) + z0
