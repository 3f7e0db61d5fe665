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
from vamos_sim.terrain._preview import cast_shadows, relief_rgb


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
    stairs = generate("stairs", seed=0, cell_size=0.1, direction="+x")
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


# --------------------------------------------------------------------- hillshade and shadows


def test_cast_shadow_of_a_wall_is_its_height_over_tan_altitude() -> None:
    h = np.zeros((10, 60))
    h[:, 20] = 1.0  # a 1 m wall, one 0.05 m cell thick, at x = 1.0 m
    # Sun from the west (azimuth 270), 45 degrees up: 1 m of shadow east of the wall, i.e. the
    # centres 0.05 .. 0.95 m past it (the one exactly 1 m away just sees the sun).
    west = cast_shadows(h, 0.05, azdeg=270.0, altdeg=45.0)
    assert np.all(west[:, 21:40]) and not west[:, :21].any() and not west[:, 40:].any()
    # At 30 degrees the shadow is 1 / tan(30) = 1.73 m long: 34 centres.
    low = cast_shadows(h, 0.05, azdeg=270.0, altdeg=30.0)
    assert low[0].sum() == 34 and np.all(low[:, 21:55])
    # Sun from the north (+y = rows up, azimuth 0): a wall along x at row 20 shades the 19
    # rows south of it (y decreasing), nothing north.
    north = cast_shadows(h.T, 0.05, azdeg=0.0, altdeg=45.0)
    assert np.all(north[1:20]) and not north[0].any() and not north[20:].any()
    flat = cast_shadows(np.ones((5, 5)), 0.05)
    assert not flat.any()


def test_cast_shadow_matches_brute_force_ray_marching() -> None:
    rng = np.random.default_rng(3)
    h = rng.uniform(0.0, 0.4, (12, 14))
    az, alt, cell = 45.0, 30.0, 0.1
    got = cast_shadows(h, cell, azdeg=az, altdeg=alt)
    ux, uy = np.sin(np.radians(az)), np.cos(np.radians(az))
    want = np.zeros_like(got)
    for r in range(12):
        for c in range(14):
            for k in range(1, 40):  # whole-cell steps towards the sun, rounded to cells
                rr, cc = r + round(k * uy), c + round(k * ux)
                if not (0 <= rr < 12 and 0 <= cc < 14):
                    break
                rise = np.hypot(rr - r, cc - c) * cell * np.tan(np.radians(alt))
                if h[rr, cc] - rise > h[r, c] + 1e-9:
                    want[r, c] = True
    np.testing.assert_array_equal(got, want)


def test_relief_shading_level_ground_neutral_slopes_and_shadows_shaded() -> None:
    from matplotlib import colormaps
    from matplotlib.colors import Normalize

    # A 0.3 m box on flat ground, and a ridge: west face up to the crest, east face down.
    h = np.zeros((60, 60))
    h[20:30, 20:30] = 0.3
    x = (np.arange(60) + 0.5) * 0.05
    ridge = np.broadcast_to(0.5 - np.abs(x - 1.5) * 0.3, (60, 60))
    box, hill = Terrain(h, 0.05), Terrain(ridge.copy(), 0.05)
    norm = Normalize(0.0, 0.3)
    rgb = relief_rgb(box, norm=norm, azdeg=45.0, altdeg=30.0)  # sun from the north-east
    colour = colormaps["terrain"](norm(0.0))[:3]
    np.testing.assert_allclose(rgb[50, 5], colour, atol=1e-12)  # level ground: true colour
    lum = rgb.sum(axis=2)
    # South-west of the box lies its shadow; north-east of it the ground is lit.
    assert lum[17, 17] < 0.8 * lum[32, 32]
    np.testing.assert_allclose(lum[32, 32], lum[50, 5])
    shade = relief_rgb(hill, azdeg=90.0, altdeg=30.0).sum(axis=2)  # sun from the east
    # Columns 45 and 14 are at the same height (0.775 m either side of the crest), so the same
    # colour before shading: the face towards the sun is lit, the other is shaded.
    assert shade[30, 45] > shade[30, 14] + 0.1


def test_preview_shows_the_shadow_of_a_box(tmp_path: Path) -> None:
    h = np.zeros((100, 100))
    h[40:60, 40:60] = 0.5  # a 1 m x 1 m box 0.5 m high in a 5 m x 5 m terrain
    img = _png(save_preview(Terrain(h, 0.05), tmp_path / "box.png", contours=0))[..., :3]
    lum = img.sum(axis=2)
    # Ground pixels (same colour before shading) in the box's shadow are clearly darker.
    assert np.percentile(lum, 2) < 0.75 * np.median(lum)
