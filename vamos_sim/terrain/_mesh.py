"""Terrain -> triangle mesh (``trimesh.Trimesh``), and export to .obj / .ply / .stl.

The surface has one vertex per terrain cell, at the cell centre, with the cell's height: the same
samples the MuJoCo hfield interpolates (see ``_mujoco.py``), so the mesh and the hfield describe
one surface. Each grid square between four centres is split into two triangles along the same
diagonal. With a base (the default) the surface is closed into a watertight solid: vertical walls
down from the border vertices to a flat bottom ``base`` metres below the lowest cell.
"""

from __future__ import annotations

from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from vamos_sim.outputs import atomic_path
from vamos_sim.terrain._terrain import Terrain

if TYPE_CHECKING:  # trimesh takes ~1 s to import: only when a mesh is made
    import trimesh

#: Export formats chosen by the file suffix.
MESH_FORMATS = (".obj", ".ply", ".stl")


def _surface_faces(rows: int, cols: int) -> NDArray[np.int64]:
    """(2*(rows-1)*(cols-1), 3) counter-clockwise (seen from +z) faces over a row-major grid."""
    idx = np.arange(rows * cols, dtype=np.int64).reshape(rows, cols)
    a = idx[:-1, :-1].ravel()  # (r, c)
    b = idx[:-1, 1:].ravel()  # (r, c+1)
    c = idx[1:, 1:].ravel()  # (r+1, c+1)
    d = idx[1:, :-1].ravel()  # (r+1, c)
    # x along columns, y along rows: a -> b -> c is counter-clockwise seen from above.
    return np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def _border_loop(rows: int, cols: int) -> NDArray[np.int64]:
    """Row-major indices of the grid's border vertices, counter-clockwise seen from +z."""
    idx = np.arange(rows * cols, dtype=np.int64).reshape(rows, cols)
    bottom = idx[0, :-1]  # y = min, x increasing
    right = idx[:-1, -1]  # x = max, y increasing
    top = idx[-1, :0:-1]  # y = max, x decreasing
    left = idx[:0:-1, 0]  # x = min, y decreasing
    return np.concatenate([bottom, right, top, left])


def to_mesh(terrain: Terrain, *, base: float | None = 0.5) -> trimesh.Trimesh:
    """The terrain surface as a triangle mesh, in the terrain frame (metres).

    Vertices ``0 .. rows*cols-1`` are the cell centres in row-major order:
    vertex ``r*cols + c`` is ``((c+0.5)*h, (r+0.5)*h, heights[r, c])``.

    base: depth in metres of the solid below the lowest cell (> 0). With a base the mesh is
        watertight: walls from the border down to a flat bottom at ``min(heights) - base``
        (one extra vertex per border vertex, plus one at the bottom centre). ``None`` gives the
        open surface only.
    """
    import trimesh

    if base is not None and not (np.isfinite(base) and base > 0):
        raise ValueError(f"base must be a positive depth in metres or None, got {base!r}")
    rows, cols = terrain.shape
    xs, ys = terrain.cell_centres()
    gx, gy = np.meshgrid(xs, ys)  # (rows, cols) each
    top = np.stack([gx.ravel(), gy.ravel(), terrain.heights.astype(np.float64).ravel()], 1)
    faces = _surface_faces(rows, cols)
    if base is None:
        return trimesh.Trimesh(vertices=top, faces=faces, process=False)

    n = rows * cols
    loop = _border_loop(rows, cols)  # (m,)
    m = loop.size
    z_bottom = float(terrain.heights.min()) - float(base)
    bottom = top[loop].copy()
    bottom[:, 2] = z_bottom
    centre = np.array([[xs.mean(), ys.mean(), z_bottom]])
    vertices = np.concatenate([top, bottom, centre])

    # Walls: the loop runs counter-clockwise seen from above, so (t_i, b_i, b_j) with j = i + 1
    # faces outwards.
    t_i, t_j = loop, np.roll(loop, -1)
    b_i = n + np.arange(m, dtype=np.int64)
    b_j = np.roll(b_i, -1)
    walls = np.concatenate([np.stack([t_i, b_i, b_j], 1), np.stack([t_i, b_j, t_j], 1)])
    # Bottom: a fan around the centre, wound clockwise seen from above so it faces down.
    c_idx = np.full(m, n + m, dtype=np.int64)
    floor = np.stack([c_idx, b_j, b_i], 1)
    return trimesh.Trimesh(
        vertices=vertices, faces=np.concatenate([faces, walls, floor]), process=False
    )


def export_mesh(terrain: Terrain, path: str | PathLike[str], *, base: float | None = 0.5) -> Path:
    """Write ``to_mesh(terrain, base=base)`` to ``path``; the suffix picks the format.

    Supported suffixes: ``.obj``, ``.ply`` (binary), ``.stl`` (binary). The file is written to a
    temporary name first and renamed, so a reader never sees half a mesh. Returns the path.
    """
    out = Path(path)
    suffix = out.suffix.lower()
    if suffix not in MESH_FORMATS:
        raise ValueError(
            f"cannot export a mesh to {str(out)!r}: unknown suffix {out.suffix!r}; "
            f"use one of {', '.join(MESH_FORMATS)}"
        )
    mesh = to_mesh(terrain, base=base)
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        mesh.export(tmp, file_type=suffix[1:])
    return out
