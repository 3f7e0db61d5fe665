"""Terrain -> mesh (trimesh, .obj/.ply/.stl) and PNG previews."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh
from matplotlib.image import imread

from vamos_sim.terrain import (
    Terrain,
    export_mesh,
    generate,
    kinds,
    save_contact_sheet,
    save_preview,
    to_mesh,
)


def _random_terrain(seed: int, rows: int = 7, cols: int = 9, cell: float = 0.25) -> Terrain:
    rng = np.random.default_rng(seed)
    return Terrain(rng.uniform(-1.0, 2.0, (rows, cols)), cell, kind="custom", seed=seed)


def _prism_volume(t: Terrain, z_bottom: float) -> float:
    """Brute force: the volume under the two triangles of every grid square, down to z_bottom."""
    h = t.heights.astype(np.float64) - z_bottom
    rows, cols = t.shape
    tri_area = 0.5 * t.cell_size**2
    vol = 0.0
    for r in range(rows - 1):
        for c in range(cols - 1):
            a, b, cc, d = h[r, c], h[r, c + 1], h[r + 1, c + 1], h[r + 1, c]
            vol += tri_area * (a + b + cc) / 3 + tri_area * (a + cc + d) / 3
    return vol


@pytest.mark.parametrize("kind", kinds())
def test_mesh_vertices_are_the_cell_centres_at_the_terrain_heights(kind: str) -> None:
    t = generate(kind, seed=3, cell_size=0.1)
    rows, cols = t.shape
    for base in (None, 0.5):
        mesh = to_mesh(t, base=base)
        top = mesh.vertices[: rows * cols].reshape(rows, cols, 3)
        xs, ys = t.cell_centres()
        np.testing.assert_array_equal(top[..., 2], t.heights.astype(np.float64))
        np.testing.assert_allclose(top[0, :, 0], xs)
        np.testing.assert_allclose(top[:, 0, 1], ys)
        # The same samples the MuJoCo hfield interpolates: bilinear sampling at a vertex.
        probe = top[rows // 3, cols // 2]
        assert t.height_at(probe[:2]) == pytest.approx(probe[2], abs=1e-6)


def test_open_surface_counts_and_hand_worked_flat_solid() -> None:
    t = Terrain(np.zeros((3, 4)), 1.0)
    surface = to_mesh(t, base=None)
    assert surface.vertices.shape == (12, 3) and surface.faces.shape == (2 * 2 * 3, 3)
    assert not surface.is_watertight
    # Cell centres span [0.5, 3.5] x [0.5, 2.5]: a 3 x 2 x 0.5 slab.
    solid = to_mesh(t, base=0.5)
    assert solid.is_watertight and solid.is_winding_consistent
    assert solid.volume == pytest.approx(3.0)
    np.testing.assert_allclose(solid.bounds, [[0.5, 0.5, -0.5], [3.5, 2.5, 0.0]])
    # Every upward surface normal points up (winding seen from +z is counter-clockwise).
    assert np.all(surface.face_normals[:, 2] > 0)


@pytest.mark.parametrize("seed", range(5))
def test_solid_volume_equals_brute_force_prisms(seed: int) -> None:
    t = _random_terrain(seed)
    mesh = to_mesh(t, base=0.3)
    assert mesh.is_watertight and mesh.is_volume
    z_bottom = float(t.heights.min()) - 0.3
    assert mesh.volume == pytest.approx(_prism_volume(t, z_bottom), rel=1e-9)


def test_bad_base_is_refused() -> None:
    with pytest.raises(ValueError, match="base must be a positive depth"):
        to_mesh(_random_terrain(0), base=0.0)


@pytest.mark.parametrize("suffix", [".obj", ".ply", ".stl"])
def test_export_round_trip_by_format(tmp_path: Path, suffix: str) -> None:
    t = _random_terrain(1)
    mesh = to_mesh(t)
    path = export_mesh(t, tmp_path / f"sub/terrain{suffix}")
    assert path.is_file() and not list(path.parent.glob(".*tmp*"))
    back = trimesh.load(path, process=False, force="mesh")
    assert isinstance(back, trimesh.Trimesh)
    assert len(back.faces) == len(mesh.faces)
    assert back.is_watertight or suffix == ".stl"  # stl stores unshared triangle corners
    # .ply and .stl store float32 vertices; .obj keeps them as decimal text.
    tol = 1e-6 if suffix == ".obj" else 1e-5
    if suffix == ".stl":
        back = trimesh.load(path, process=True, force="mesh")  # merge shared corners
        got = np.unique(np.round(back.vertices, 5), axis=0)
        want = np.unique(np.round(mesh.vertices, 5), axis=0)
        np.testing.assert_allclose(got, want, atol=tol)
    else:
        np.testing.assert_allclose(back.vertices, mesh.vertices, atol=tol)
        np.testing.assert_array_equal(back.faces, mesh.faces)
    assert back.volume == pytest.approx(mesh.volume, rel=1e-5)


def test_export_unknown_suffix_names_the_formats(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"\.obj, \.ply, \.stl"):
        export_mesh(_random_terrain(0), tmp_path / "x.gltf")


def _png(path: Path) -> np.ndarray:
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    return imread(path)


def test_preview_is_a_real_image_of_the_terrain(tmp_path: Path) -> None:
    stairs = generate("stairs", seed=0, cell_size=0.1)
    mounds = generate("mounds", seed=0, cell_size=0.1)
    a = _png(save_preview(stairs, tmp_path / "a.png", title="#0"))
    b = _png(save_preview(mounds, tmp_path / "b.png"))
    assert a.shape == b.shape and a.shape[0] >= 400 and a.shape[1] >= 500
    # Non-trivial: many colours (shading, colorbar), and different terrains differ.
    colours = np.unique((a[..., :3] * 255).astype(np.uint8).reshape(-1, 3), axis=0)
    assert len(colours) > 200
    assert np.mean(np.abs(a - b)) > 0.01
    # Same terrain, same picture.
    np.testing.assert_array_equal(_png(save_preview(stairs, tmp_path / "c.png", title="#0")), a)
    flat = _png(save_preview(Terrain(np.ones((4, 4)), 1.0), tmp_path / "flat.png"))
    assert flat.shape == a.shape


def test_contact_sheet_layout_and_errors(tmp_path: Path) -> None:
    ts = [generate(k, seed=1, cell_size=0.1) for k in kinds()][:5]
    one_row = _png(save_contact_sheet(ts[:3], tmp_path / "row.png", ncols=3))
    grid = _png(save_contact_sheet(ts[:5], tmp_path / "grid.png", ncols=3, labels=list("abcde")))
    # 3 columns both; 1 row vs 2 rows (figure size is 3.2 x 2.9 inches per panel at 80 dpi).
    assert one_row.shape[1] == grid.shape[1] == round(3 * 3.2 * 80)
    assert (one_row.shape[0], grid.shape[0]) == (round(2.9 * 80), round(2 * 2.9 * 80))
    with pytest.raises(ValueError, match="at least one terrain"):
        save_contact_sheet([], tmp_path / "e.png")
    with pytest.raises(ValueError, match="one label per terrain"):
        save_contact_sheet(ts[:2], tmp_path / "e.png", labels=["x"])
    with pytest.raises(ValueError, match=r"ending in \.png"):
        save_preview(ts[0], tmp_path / "x.jpg")
