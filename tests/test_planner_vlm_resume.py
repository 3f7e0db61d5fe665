"""vlm-data resumes: an interrupted run finishes to the same bytes; other settings are refused."""

from __future__ import annotations

import json
import logging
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
    other = tmp_path / "other"
    other.mkdir()
    (other / "x.txt").write_text("x")
    with pytest.raises(ValueError, match=r"files that no vamos-sim command wrote.*x\.txt"):
        run(_cfg(other, terrains=1, images=False))


def test_a_damaged_or_unrecorded_shard_is_named_and_simulated_again(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    """Resume checks each trajectory shard against the sha256 its manifest records: one whose
    bytes differ (damaged, or another run's arrays), or that the manifest does not record, is
    named in a log line and simulated again; the set ends as an uninterrupted run's, byte for
    byte. The shards the manifest records intact are reused, not simulated."""
    cfg = _cfg(tmp_path / "set", images=False)
    run(cfg)
    want = _files(cfg.out)
    shards = json.loads(want["manifest.json"])["shards"]
    assert [s["file"] for s in shards] == [f"trajectories/terrain_{i:04d}.npz" for i in range(3)]
    assert all(len(s["sha256"]) == 64 and s["trajectories"] == 3 for s in shards)
    made = vlm_data._make_trajectories
    calls: list[int] = []
    monkeypatch.setattr(
        vlm_data, "_make_trajectories", lambda c, t, i: calls.append(i) or made(c, t, i)
    )
    traj = cfg.out / "trajectories"
    data = bytearray((traj / "terrain_0001.npz").read_bytes())
    data[len(data) // 2] ^= 0xFF  # one flipped byte
    (traj / "terrain_0001.npz").write_bytes(bytes(data))
    # Shard 2 holds shard 0's trajectories: a whole, readable shard of the wrong terrain.
    (traj / "terrain_0002.npz").write_bytes(want["trajectories/terrain_0000.npz"])
    with caplog.at_level(logging.WARNING):
        assert run(cfg) == 0
    assert calls == [1, 2]
    for i in (1, 2):
        assert f"rebuilding shard {traj / f'terrain_000{i}.npz'}: its sha256 differs" in caplog.text
    assert _files(cfg.out) == want

    # A shard the manifest does not record (e.g. a run killed between the two writes).
    m = json.loads(want["manifest.json"])
    m["complete"], m["shards"] = False, shards[:2]
    (cfg.out / "manifest.json").write_text(json.dumps(m, indent=1) + "\n")
    calls.clear()
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        assert run(cfg) == 0
    assert calls == [2] and "terrain_0002.npz: the manifest does not record it" in caplog.text
    assert _files(cfg.out) == want
    calls.clear()
    assert run(cfg) == 0 and calls == [] and _files(cfg.out) == want  # all verified: reused


def test_two_workers_give_the_set_of_one(tmp_path: Path) -> None:
    """The trajectory shards run through the executor: two worker processes give the bytes one
    process gives (shards, records, manifest)."""
    one = _cfg(tmp_path / "one", images=False)
    two = _cfg(tmp_path / "two", images=False, workers=2)
    run(one)
    run(two)
    assert _files(one.out) == _files(two.out)
