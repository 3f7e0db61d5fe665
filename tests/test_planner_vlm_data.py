"""vlm-data end to end: records, the 50/50 mix, images where OpenGL works, reproducibility."""

from __future__ import annotations

import gc
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage

from vamos_sim.cli import main
from vamos_sim.planner import parse_paths
from vamos_sim.planner.camera import CameraMount, CameraRig, PinholeCamera, RobotPose
from vamos_sim.planner.labels import HindsightConfig
from vamos_sim.planner.render import open_renderer
from vamos_sim.planner.vlm_data import VlmDataConfig, run, tangent_yaw
from vamos_sim.terrain import Terrain

SMALL = HindsightConfig(short_horizon_s=3.0, long_horizon_s=6.0, stride_s=1.0)


def _records(out: Path) -> list[dict]:
    return [json.loads(s) for s in (out / "data.jsonl").read_text().splitlines()]


def test_unicycle_set_is_mixed_and_reproducible(tmp_path: Path) -> None:
    cfg = VlmDataConfig(
        out=tmp_path / "a", source="unicycle", terrains=2, trajectories_per_terrain=4,
        images=False, labels=SMALL, seed=3,
    )  # fmt: skip
    assert run(cfg) == 0
    recs = _records(cfg.out)
    manifest = json.loads((cfg.out / "manifest.json").read_text())
    assert manifest["records"] == len(recs) > 0
    assert manifest["short"] == manifest["long"] == len(recs) // 2
    assert manifest["images"].startswith("not requested")
    for rec in recs:
        assert rec["image"] is None
        parsed = parse_paths(rec["target"])
        assert parsed.dropped == [] and parsed.paths[0].shape == (5, 2)
        toks = re.findall(r"<loc\d{4}>", rec["target"])
        assert rec["prompt"] == f"Navigate to x={toks[-2]}, y={toks[-1]}"  # goal = last point
    run(VlmDataConfig(**{**cfg.__dict__, "out": tmp_path / "b"}))
    assert (tmp_path / "a" / "data.jsonl").read_bytes() == (
        tmp_path / "b" / "data.jsonl"
    ).read_bytes()


def test_rollout_set_through_the_cli(tmp_path: Path) -> None:
    out = tmp_path / "r"
    argv = ["vlm-data", "--out", str(out), "--source", "rollouts", "--terrains", "1",
            "--trajectories-per-terrain", "3",
            "--terrain-kinds", "ramp", "--labels.short-horizon-s", "3", "--labels.long-horizon-s",
            "6", "--labels.stride-s", "1"]  # fmt: skip
    assert main(argv) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    recs = _records(out)
    assert manifest["source"] == "rollouts" and manifest["robot"] == "hound"
    assert manifest["records"] == len(recs)
    cam = manifest["camera"]
    rig = VlmDataConfig(out=out).rig()
    assert cam["K"] == [[rig.camera.fx, 0, 112.0], [0, rig.camera.fy, 112.0], [0, 0, 1]]
    np.testing.assert_allclose(
        np.array(cam["robot_from_optical"])[:3, :3], rig.mount.robot_from_optical(), atol=1e-9
    )
    for rec in recs:  # each record states the camera pose its image and pixels come from
        x, y, z, yaw, pitch, roll = rec["pose"]
        pose = RobotPose(x=x, y=y, z=z, yaw=yaw, pitch=pitch, roll=roll)
        rot, t = rig.world_from_optical(pose)
        np.testing.assert_allclose(
            np.array(rec["camera_world_from_optical"])[:3, :3], rot, atol=1e-5
        )
        np.testing.assert_allclose(np.array(rec["camera_world_from_optical"])[:3, 3], t, atol=1e-5)
        uv, _ = rig.project(np.array(rec["ground"]), pose)
        np.testing.assert_allclose(uv, rec["pixels"], atol=0.05)
    if manifest["images"].startswith("mujoco offscreen"):
        from PIL import Image

        from vamos_sim.terrain import generate

        terrain = generate("ramp", seed=0)
        assert recs[0]["terrain"] == {"index": 0, "kind": "ramp", "seed": 0}
        renderer, _ = open_renderer(terrain, rig)
        assert renderer is not None
        with renderer:
            for rec in recs:
                with Image.open(out / rec["image"]) as im:
                    assert im.size == (224, 224) and im.mode == "RGB"
                    saved = np.asarray(im).astype(float)
                x, y, z, yaw, pitch, roll = rec["pose"]
                again = renderer.render(RobotPose(x=x, y=y, z=z, yaw=yaw, pitch=pitch, roll=roll))
                assert (
                    np.abs(again - saved).mean() < 0.5
                )  # rendered from the recorded pose (a 1 deg
                # yaw error gives ~2.2)
    else:  # no OpenGL here: no image is made up
        assert manifest["images"].startswith("unavailable")
        assert all(rec["image"] is None for rec in recs)


MARKERS = np.array([[4.0, 5.0, 0.8], [3.5, 5.8, 0.5], [6.0, 6.0, 1.0]])
POSE = RobotPose(x=1.0, y=5.0, z=0.0, yaw=0.5)
FLAT = Terrain(heights=np.zeros((100, 100), np.float32), cell_size=0.1)


def _rig(width: int, height: int, fovy: float = 70.0) -> CameraRig:
    return CameraRig(
        camera=PinholeCamera.from_fov(width=width, height=height, fovy_deg=fovy),
        mount=CameraMount(position=(0.3, 0.0, 0.5), pitch=math.radians(10.0), roll=0.3),
    )


def _marker_errors(img: np.ndarray, rig: CameraRig) -> np.ndarray:
    """Distance, pixels, from each in-image marker's projection to the nearest red blob."""
    red = (img[:, :, 0] > 150) & (img[:, :, 1] < 80) & (img[:, :, 2] < 80)
    lab, n = ndimage.label(red)
    # pixel (row i, col j) covers [j, j+1) x [i, i+1): its centre is (j + 0.5, i + 0.5)
    seen = np.array(ndimage.center_of_mass(red, lab, range(1, n + 1)))[:, ::-1] + 0.5
    uv, _ = rig.project(MARKERS, POSE)
    uv = uv[rig.camera.in_image(uv)]
    assert n == len(uv) >= 2, (n, len(uv))
    return np.linalg.norm(seen[:, None] - uv[None], axis=2).min(axis=0)


@pytest.mark.parametrize(("width", "height", "fovy"), [(224, 224, 70.0), (320, 240, 60.0),
                                                       (200, 300, 60.0)])  # fmt: skip
def test_render_agrees_with_the_pinhole_model(width: int, height: int, fovy: float) -> None:
    """The rendering camera is the projecting camera: marker spheres appear where
    ``CameraRig.project`` puts their centres (square and non-square images)."""
    rig = _rig(width, height, fovy)
    renderer, why = open_renderer(FLAT, rig, markers=MARKERS)
    if renderer is None:
        assert "no offscreen OpenGL backend" in why
        return
    with renderer:
        img = renderer.render(POSE)
    assert img.shape == (height, width, 3) and img.dtype == np.uint8
    err = _marker_errors(img, rig)
    assert err.max() < 0.3, err  # measured under 0.3 px (EGL, llvmpipe)


def test_an_unclosed_camera_does_not_corrupt_the_next() -> None:
    """Dropping a renderer without close() (garbage collection) frees its GL resources in its
    own context, not in the one another renderer is using."""
    first, _ = open_renderer(FLAT, _rig(224, 224), markers=MARKERS)
    if first is None:
        return
    first.render(POSE)
    second, _ = open_renderer(FLAT, _rig(200, 300, 60.0), markers=MARKERS)
    assert second is not None
    del first
    gc.collect()
    with second:
        assert _marker_errors(second.render(POSE), _rig(200, 300, 60.0)).max() < 0.3


def test_tangent_yaw() -> None:
    xy = np.column_stack([np.arange(10.0), np.zeros(10)])
    np.testing.assert_allclose(tangent_yaw(xy, 1.0), 0.0)
    still = np.zeros((5, 2))
    np.testing.assert_allclose(tangent_yaw(still, 0.7), 0.7)


def test_an_empty_result_is_an_error_that_says_why(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Issue 14: one pursuit trajectory on one terrain: every candidate falls outside the image.
    out = tmp_path / "empty"
    argv = ["vlm-data", "--out", str(out), "--terrains", "1", "--trajectories-per-terrain", "1"]
    assert main(argv) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if "error:" in ln]
    assert len(err) == 1 and "has no records" in err[0] and "rejected: " in err[0], err
    assert "--trajectories-per-terrain" in err[0]
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["records"] == 0 and sum(manifest["rejected"].values()) > 0
    assert manifest["images"].startswith("requested; none rendered")  # not "not requested"
    assert main(argv) == 2  # re-running the same options: the same answer, not a success


def test_records_flag_the_dense_points_off_the_image(tmp_path: Path) -> None:
    out = tmp_path / "v"
    argv = ["vlm-data", "--out", str(out), "--source", "unicycle", "--terrains", "1",
            "--trajectories-per-terrain", "4", "--no-images", "--labels.short-horizon-s", "3",
            "--labels.long-horizon-s", "6", "--labels.stride-s", "1"]  # fmt: skip
    assert main(argv) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["format_version"] == 2 and "dense_in_image" in manifest["camera"]["frames"]
    w, h = manifest["camera"]["width"], manifest["camera"]["height"]
    flags = []
    for rec in _records(out):
        assert len(rec["dense_in_image"]) == len(rec["dense_pixels"]) > 0
        for p, inside in zip(rec["dense_pixels"], rec["dense_in_image"], strict=True):
            assert inside == (p is not None and 0 <= p[0] <= w and 0 <= p[1] <= h), (p, inside)
            flags.append(inside)
    assert any(flags) and not all(flags)  # this set has points off the image
