"""vlm-data resumes: an interrupted run finishes to the same bytes; other settings are refused."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import vamos_sim.planner.render as render
import vamos_sim.planner.vlm_data as vlm_data
from vamos_sim.planner.labels import HindsightConfig
from vamos_sim.planner.vlm_data import VlmDataConfig, run

SMALL = HindsightConfig(short_horizon_s=3.0, long_horizon_s=6.0, stride_s=1.0)


def _cfg(out: Path, **kw: object) -> VlmDataConfig:
    base: dict = dict(
        out=out, source="unicycle", terrains=3, trajectories_per_terrain=3, labels=SMALL,
        seed=5, terrain_kinds=("ramp", "mounds"), extra_horizon_s=2.0,
    )  # fmt: skip
    return VlmDataConfig(**(base | kw))


def _files(out: Path) -> dict[str, bytes]:
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}


class Boom(RuntimeError):
    pass


def test_interrupted_run_resumes_to_identical_bytes(tmp_path: Path, monkeypatch) -> None:
    clean = _cfg(tmp_path / "clean")
    run(clean)
    want = _files(clean.out)
    images = [k for k in want if k.startswith("images/")]
    records = [json.loads(s) for s in want["data.jsonl"].decode().splitlines()]
    with_image = [r for r in records if r["image"] is not None]
    if json.loads(want["manifest.json"])["images"].startswith("mujoco offscreen"):
        assert len(images) == len({r["image"] for r in with_image}) > 3
    assert len(want) > 5

    cfg = _cfg(tmp_path / "resumed")
    made = vlm_data._make_trajectories
    calls: list[int] = []

    def dies_on_terrain_2(c: VlmDataConfig, terrain, i: int):  # type: ignore[no-untyped-def]
        calls.append(i)
        if i == 2:
            raise Boom("killed while simulating terrain 2")
        return made(c, terrain, i)

    monkeypatch.setattr(vlm_data, "_make_trajectories", dies_on_terrain_2)
    with pytest.raises(Boom):
        run(cfg)
    done = _files(cfg.out)
    assert sorted(k for k in done if k.startswith("trajectories/")) == [
        "trajectories/terrain_0000.npz",
        "trajectories/terrain_0001.npz",
    ]
    assert "data.jsonl" not in done  # nothing half-made; the manifest says so
    assert json.loads(done["manifest.json"])["complete"] is False
    for k in ("trajectories/terrain_0000.npz", "trajectories/terrain_0001.npz"):
        assert done[k] == want[k]

    # Second interruption: while rendering images (after 3 of them).
    monkeypatch.setattr(
        vlm_data, "_make_trajectories", lambda c, t, i: calls.append(i) or made(c, t, i)
    )
    saved = render.save_png
    count = [0]

    def dies_after_three(path, image):  # type: ignore[no-untyped-def]
        if count[0] == 3:
            raise Boom("killed while rendering")
        count[0] += 1
        saved(path, image)

    monkeypatch.setattr(render, "save_png", dies_after_three)
    calls.clear()
    if images:
        with pytest.raises(Boom):
            run(cfg)
        assert calls == [2]  # shards 0 and 1 were reused, not simulated again
        assert len(list((cfg.out / "images").glob("*.png"))) == 3
        assert not list((cfg.out / "images").glob(".*"))  # no temporary file left behind
    monkeypatch.setattr(render, "save_png", saved)
    calls.clear()
    assert run(cfg) == 0
    assert calls == ([] if images else [2])
    assert _files(cfg.out) == want  # every file, byte for byte (settings, shards, images, data)
    assert run(cfg) == 0 and _files(cfg.out) == want  # a finished set: re-running changes nothing


def test_other_settings_are_refused_unless_forced(tmp_path: Path) -> None:
    cfg = _cfg(tmp_path / "set", terrains=1, images=False)
    run(cfg)
    first = _files(cfg.out)
    with pytest.raises(ValueError, match=r"other settings \(differ: seed\).*--force"):
        run(_cfg(cfg.out, terrains=1, images=False, seed=6))
    assert _files(cfg.out) == first  # refused: nothing touched
    (cfg.out / "notes.txt").write_text("mine")
    run(_cfg(cfg.out, terrains=1, images=False, seed=6, force=True))
    after = _files(cfg.out)
    assert after["notes.txt"] == b"mine"  # force deletes only vlm-data's own files
    assert json.loads(after["settings.json"])["seed"] == 6
    assert after["data.jsonl"] != first["data.jsonl"]
    shard = cfg.out / "trajectories" / "terrain_0000.npz"
    shard.write_bytes(b"not a zip")  # damaged by something else: named, with the fix
    with pytest.raises(ValueError, match=r"terrain_0000\.npz is not a readable.*delete it"):
        run(_cfg(cfg.out, terrains=1, images=False, seed=6))
    other = tmp_path / "other"
    other.mkdir()
    (other / "x.txt").write_text("x")
    with pytest.raises(ValueError, match=r"files that no vamos-sim command wrote.*x\.txt"):
        run(_cfg(other, terrains=1, images=False))
