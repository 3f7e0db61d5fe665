"""Terrain sets on disk: seeds, balance, shards, resume, refusal, lazy loading, CLI, demo."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import trimesh

from vamos_sim import _lock, cli
from vamos_sim.terrain import (
    TerrainSetBusy,
    TerrainSetConfig,
    _registry,
    _sets,
    generate,
    generate_set,
    kinds,
    load_set,
    read_manifest,
    regenerate,
    terrain_seed,
)
from vamos_sim.terrain._sets import load_preset, preset_config

PAPER_KINDS = ("stairs", "ramp", "wfc", "mounds", "irregular_stairs")
CONSOLE = Path(sys.executable).with_name("vamos-sim")


def _cfg(out: Path, **kw: Any) -> TerrainSetConfig:
    """A small, fast set: 0.1 m cells (100 x 100), 3 terrains a shard, in this process."""
    base: dict[str, Any] = dict(
        count=10, seed=7, kinds=PAPER_KINDS, cell_size=0.1, shard_size=3, workers=1,
        progress=False,
    )  # fmt: skip
    base.update(kw)
    return TerrainSetConfig(out=out, **base)


def _shas(out: Path) -> dict[str, str]:
    return {s["file"]: s["sha256"] for s in read_manifest(out)["shards"]}


def _heights(out: Path) -> list[np.ndarray]:
    return [t.heights for t in load_set(out)]


def test_terrain_seed_is_a_seedsequence_child_and_distinct() -> None:
    seeds = [terrain_seed(42, i) for i in range(1000)]
    assert seeds[5] == int(
        np.random.SeedSequence(42, spawn_key=(5,)).generate_state(1, np.uint32)[0]
    )
    assert len(set(seeds)) == 1000 and all(0 <= s < 2**32 for s in seeds)
    assert terrain_seed(42, 5) == seeds[5] and terrain_seed(43, 5) != seeds[5]


@pytest.mark.parametrize(("count", "expected"), [(10, [2, 2, 2, 2, 2]), (12, [3, 3, 2, 2, 2])])
def test_kinds_are_equally_represented_in_order(
    tmp_path: Path, count: int, expected: list[int]
) -> None:
    generate_set(_cfg(tmp_path, count=count))
    got = Counter(t["kind"] for t in read_manifest(tmp_path)["terrains"])
    assert [got[k] for k in PAPER_KINDS] == expected


def test_set_round_trip_lazy_loading_and_regenerate(tmp_path: Path) -> None:
    report = generate_set(_cfg(tmp_path))
    assert (report.count, report.shards_built, report.shards_reused) == (10, 4, 0)
    m = read_manifest(tmp_path)
    assert m["complete"] and m["kinds"] == list(PAPER_KINDS) and m["cell_size"] == 0.1
    assert [t["kind"] for t in m["terrains"]] == [PAPER_KINDS[i % 5] for i in range(10)]
    assert Counter(t["kind"] for t in m["terrains"]) == {k: 2 for k in PAPER_KINDS}
    assert [t["seed"] for t in m["terrains"]] == [terrain_seed(7, i) for i in range(10)]
    assert [s["file"] for s in m["shards"]] == [f"shard_{k:05d}.npz" for k in range(4)]
    assert m["terrains"][4]["shard"] == "shard_00001.npz"
    assert m["terrains"][4]["shape"] == [100, 100]

    s = load_set(tmp_path)
    assert len(s) == 10 and s.shard_reads == 0  # nothing but the manifest read yet
    t3 = s[3]
    assert s.shard_reads == 1 and t3.kind == "mounds" and t3.seed == terrain_seed(7, 3)
    assert t3.params == m["terrains"][3]["params"] and t3.params["n_seeds"] >= 1
    s[4], s[5]  # same shard: cached
    assert s.shard_reads == 1
    assert s[-1].seed == s[9].seed and [t.seed for t in s[2:5]] == [
        terrain_seed(7, i) for i in (2, 3, 4)
    ]
    with pytest.raises(IndexError, match="out of range for a set of 10"):
        s[10]
    fresh = load_set(tmp_path)
    for i, t in enumerate(fresh):
        # Each terrain alone, from its kind and seed, equals the stored one bit for bit.
        alone = regenerate(m, i)
        assert alone.kind == t.kind and alone.seed == t.seed
        np.testing.assert_array_equal(alone.heights, t.heights)
        direct = generate(m["terrains"][i]["kind"], seed=terrain_seed(7, i), cell_size=0.1)
        assert direct.heights.tobytes() == t.heights.tobytes()
    assert fresh.shard_reads == 4  # iterating in order reads each shard once
    np.testing.assert_array_equal(regenerate(tmp_path, 9).heights, s[9].heights)


def test_two_workers_give_byte_identical_shards(tmp_path: Path) -> None:
    generate_set(_cfg(tmp_path / "one", workers=1, shard_size=2))
    generate_set(_cfg(tmp_path / "two", workers=2, shard_size=2))
    assert _shas(tmp_path / "one") == _shas(tmp_path / "two")
    for a, b in zip(_heights(tmp_path / "one"), _heights(tmp_path / "two"), strict=True):
        assert a.tobytes() == b.tobytes()
    # Another set seed gives other terrains.
    generate_set(_cfg(tmp_path / "other", seed=8))
    assert not np.array_equal(_heights(tmp_path / "other")[0], _heights(tmp_path / "one")[0])


def test_corrupt_and_missing_shards_are_rebuilt_alone(tmp_path: Path) -> None:
    generate_set(_cfg(tmp_path))
    before = _shas(tmp_path)
    mtimes = {f: (tmp_path / f).stat().st_mtime_ns for f in before}
    bad = tmp_path / "shard_00001.npz"
    data = bytearray(bad.read_bytes())
    data[len(data) // 2] ^= 0xFF
    bad.write_bytes(bytes(data))
    (tmp_path / "shard_00002.npz").unlink()
    report = generate_set(_cfg(tmp_path))
    assert (report.shards_built, report.shards_reused) == (2, 2)
    assert _shas(tmp_path) == before  # rebuilt byte-identical
    for f in ("shard_00000.npz", "shard_00003.npz"):
        assert (tmp_path / f).stat().st_mtime_ns == mtimes[f]  # kept, not rewritten
    # A shard whose bytes still decode but differ from the recorded digest is rebuilt too.
    z = np.load(tmp_path / "shard_00000.npz")
    members = {k: z[k] for k in z.files}
    z.close()
    np.savez(tmp_path / "shard_00000.npz", **members)  # same arrays, other zip bytes
    assert generate_set(_cfg(tmp_path)).shards_built == 1 and _shas(tmp_path) == before


def test_interrupted_run_resumes_to_the_uninterrupted_set(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    generate_set(_cfg(tmp_path / "clean"))
    real = _sets._build_shard
    calls = []

    def dies_on_third(job: dict[str, Any]) -> dict[str, Any]:
        calls.append(job["file"])
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(job)

    monkeypatch.setattr(_sets, "_build_shard", dies_on_third)
    with pytest.raises(KeyboardInterrupt):
        generate_set(_cfg(tmp_path / "cut"))
    monkeypatch.setattr(_sets, "_build_shard", real)
    assert read_manifest(tmp_path / "cut")["complete"] is False
    assert sorted(p.name for p in (tmp_path / "cut").glob("shard_*")) == calls[:2]
    with pytest.raises(ValueError, match="incomplete"):
        load_set(tmp_path / "cut")
    report = generate_set(_cfg(tmp_path / "cut"))
    assert (report.shards_built, report.shards_reused) == (2, 2)
    assert _shas(tmp_path / "cut") == _shas(tmp_path / "clean")


def test_killed_console_script_resumes_bit_identical(tmp_path: Path) -> None:
    args = ["terrains", "generate", "--count", "40", "--seed", "5", "--kinds", "mounds",
            "--cell-size", "0.1", "--shard-size", "2", "--workers", "1",
            "--no-progress"]  # fmt: skip
    cut = tmp_path / "cut"
    proc = subprocess.Popen([str(CONSOLE), *args, "--out", str(cut)], stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while not (cut / "shard_00001.npz").exists() and time.monotonic() < deadline:
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    assert proc.wait(timeout=30) == -signal.SIGKILL  # killed mid-run, not finished
    assert read_manifest(cut)["complete"] is False
    assert 2 <= len(list(cut.glob("shard_*.npz"))) < 20
    assert cli.main([*args, "--out", str(cut)]) == 0
    assert not list(cut.glob(".*tmp*"))
    assert cli.main([*args, "--out", str(tmp_path / "clean")]) == 0
    assert _shas(cut) == _shas(tmp_path / "clean")


def test_out_with_other_settings_is_refused_unless_forced(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "set"
    generate_set(_cfg(out, count=4))
    with pytest.raises(ValueError, match=r"other settings \(count: 4 -> 5\).*--force"):
        generate_set(_cfg(out, count=5))
    with pytest.raises(ValueError, match=r"seed: 7 -> 8"):
        generate_set(_cfg(out, count=4, seed=8))
    assert len(load_set(out)) == 4  # untouched
    generate_set(_cfg(out, count=5, force=True))
    assert len(load_set(out)) == 5 and read_manifest(out)["settings"]["count"] == 5
    # A shrunk set leaves no stale shard behind.
    generate_set(_cfg(out, count=2, force=True))
    assert sorted(p.name for p in out.glob("shard_*")) == ["shard_00000.npz"]

    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    for force in (False, True):  # --force replaces only a terrain set, never files of yours
        with pytest.raises(ValueError, match=r"files that no vamos-sim command wrote.*'notes.txt'"):
            generate_set(_cfg(foreign, force=force))
    assert [p.name for p in foreign.iterdir()] == ["notes.txt"]

    argv = ["terrains", "generate", "--out", str(out), "--count", "3", "--no-progress"]
    assert cli.main(argv) == 2
    assert "other settings" in capsys.readouterr().err


def test_a_set_made_by_other_generator_code_is_refused_unless_forced(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "set"
    generate_set(_cfg(out, count=5))
    fingerprint = read_manifest(out)["settings"]["generators"]
    assert list(fingerprint) == list(PAPER_KINDS) and all(
        len(v) == 16 for v in fingerprint.values()
    )
    assert generate_set(_cfg(out, count=5)).shards_reused == 2
    # The stairs generator changes (same package version, same options): no silent mixing.
    stairs = _registry.get_kind("stairs")

    def raised(cfg: Any, rng: np.random.Generator) -> Any:
        t = stairs.generate(cfg, rng)
        return dataclasses.replace(t, heights=t.heights + np.float32(0.01))

    monkeypatch.setitem(_registry._KINDS, "stairs", dataclasses.replace(stairs, generate=raised))
    with pytest.raises(ValueError, match=r"other settings \(generators: .*the stairs generator"):
        generate_set(_cfg(out, count=5))
    report = generate_set(_cfg(out, count=5, force=True))
    now = read_manifest(out)["settings"]["generators"]
    assert report.shards_built == 2
    assert [k for k in now if now[k] != fingerprint[k]] == ["stairs"]
    assert load_set(out)[0].heights.min() == pytest.approx(0.01)


def test_bad_input_errors_name_the_fix(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(ValueError, match="count must be a whole number >= 1"):
        generate_set(_cfg(tmp_path, count=0))
    with pytest.raises(ValueError, match="shard_size must be"):
        generate_set(_cfg(tmp_path, shard_size=0))
    with pytest.raises(ValueError, match=r"difficulty must be a number in \[0, 1\]"):
        generate_set(_cfg(tmp_path, difficulty=1.5))
    with pytest.raises(ValueError, match="more than once"):
        generate_set(_cfg(tmp_path, kinds=("ramp", "ramp")))
    gen = ["terrains", "generate", "--out", str(tmp_path / "x"), "--no-progress"]
    assert cli.main([*gen, "--count", "0"]) == 2
    assert "count must be a whole number >= 1 of terrains, got 0" in capsys.readouterr().err
    assert cli.main([*gen, "--count", "3", "--kinds", "stairs", "stars"]) == 2
    err = capsys.readouterr().err
    assert "unknown terrain kind 'stars'" in err and ", ".join(kinds()) in err
    assert cli.main([*gen, "--preset", "nope"]) == 2
    err = capsys.readouterr().err
    assert "unknown terrain-set preset 'nope'" in err and "paper_1000" in err and "demo" in err
    # The CLI's generator overrides (--cell-size, --difficulty) name themselves and their range.
    assert cli.main([*gen, "--count", "3", "--difficulty", "1.5"]) == 2
    assert "difficulty must be a number in [0, 1], got 1.5" in capsys.readouterr().err
    assert cli.main([*gen, "--count", "3", "--cell-size", "0.03"]) == 2
    err = capsys.readouterr().err
    assert "StairsConfig.size_x (10.0 m) must be a whole, positive number of cell_size" in err
    assert cli.main([*gen, "--count", "3", "--cell-size", "-0.1"]) == 2
    assert "cell_size must be a positive number of metres, got -0.1" in capsys.readouterr().err
    assert cli.main([*gen, "--count", "3", "--seed", "-1"]) == 2
    assert "seed must be a whole number >= 0, got -1" in capsys.readouterr().err
    assert cli.main([*gen, "--count", "3", "--workers", "0"]) == 2
    assert "workers must be a whole number >= 1, got 0" in capsys.readouterr().err
    assert cli.main(["terrains", "show", str(tmp_path / "none"), "--out", "a.png"]) == 2
    assert "no terrain set" in capsys.readouterr().err
    assert not (tmp_path / "x" / "manifest.json").exists()  # nothing written on bad input


def test_presets() -> None:
    paper = load_preset("paper_1000")
    assert (paper["count"], paper["seed"], paper["cell_size"]) == (1000, 42, 0.05)
    assert paper["kinds"] == PAPER_KINDS and set(PAPER_KINDS) <= set(kinds())
    demo = preset_config("demo", out=Path("d"), count=4)
    assert demo.count == 4 and demo.kinds == PAPER_KINDS and demo.out == Path("d")
    # The CLI default preset is the paper's set.
    from vamos_sim.terrain._cli import GenerateArgs, make_set_config

    cfg = make_set_config(GenerateArgs(out=Path("o"), count=10))
    assert (cfg.count, cfg.seed, cfg.kinds, cfg.shard_size) == (10, 42, PAPER_KINDS, 50)


def test_presets_are_found_from_any_working_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # The shipped presets are the top-level terrains/ folder (linked into the package).
    top = Path(__file__).resolve().parents[1] / "terrains"
    assert _sets.PACKAGE_PRESETS.resolve() == top.resolve()
    assert {p.name for p in top.glob("*.json")} <= {
        p.name for p in _sets.PACKAGE_PRESETS.glob("*.json")
    }
    monkeypatch.chdir(tmp_path)  # no terrains/ here
    assert load_preset("paper_1000")["count"] == 1000
    assert cli.main(["terrains", "generate", "--preset", "demo", "--count", "2", "--out", "s",
                     "--workers", "1", "--no-progress"]) == 0  # fmt: skip
    assert len(load_set(tmp_path / "s")) == 2
    # Your own presets in ./terrains come first; a path to a .json file works too.
    (tmp_path / "terrains").mkdir()
    (tmp_path / "terrains" / "mine.json").write_text('{"count": 3, "seed": 9}')
    assert load_preset("mine") == {"count": 3, "seed": 9}
    assert load_preset(str(tmp_path / "terrains" / "mine.json"))["seed"] == 9
    (tmp_path / "terrains" / "broken.json").write_text("{count: 3")
    with pytest.raises(ValueError, match=r"broken\.json' is not valid JSON"):
        load_preset("broken")
    (tmp_path / "terrains" / "odd.json").write_text('{"count": 3, "colour": "red"}')
    with pytest.raises(ValueError, match=r"unknown keys \['colour'\]"):
        load_preset("odd")
    assert cli.main(["terrains", "generate", "--preset", "nope", "--out", "t"]) == 2
    err = capsys.readouterr().err
    assert "known presets: affordance_mix, broken, demo, mine, odd, paper_1000" in err
    assert str(tmp_path / "terrains") in err and "presets" in err


def test_cli_end_to_end_count_10(tmp_path: Path) -> None:
    out = tmp_path / "set"
    # Once through the installed console script, with the default 2 workers.
    done = subprocess.run(
        [str(CONSOLE), "terrains", "generate", "--count", "10", "--seed", "42", "--out", str(out)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "10 terrains in" in done.stdout and "1 shards built" in done.stdout
    s = load_set(out)
    m = read_manifest(out)
    assert len(s) == 10 and m["settings"]["seed"] == 42 and m["cell_size"] == 0.05
    assert [t.kind for t in s] == [PAPER_KINDS[i % 5] for i in range(10)]
    assert s[0].shape == (200, 200)
    # Re-running the same command re-checks and builds nothing.
    assert cli.main(["terrains", "generate", "--count", "10", "--seed", "42", "--out", str(out),
                     "--no-progress"]) == 0  # fmt: skip
    assert read_manifest(out)["shards"] == m["shards"]

    png = tmp_path / "t3.png"
    assert cli.main(["terrains", "show", str(out), "--index", "3", "--out", str(png)]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG" and png.stat().st_size > 20_000
    sheet = tmp_path / "sheet.png"
    assert cli.main(["terrains", "sheet", str(out), "--out", str(sheet), "--indices", "0", "2",
                     "4", "6"]) == 0  # fmt: skip
    assert sheet.read_bytes()[:4] == b"\x89PNG"
    mesh_path = tmp_path / "t4.ply"
    assert cli.main(["terrains", "export", str(out), "--index", "4", "--out", str(mesh_path)]) == 0
    mesh = trimesh.load(mesh_path, process=False, force="mesh")
    np.testing.assert_allclose(mesh.vertices[: 200 * 200, 2], s[4].heights.ravel())
    assert mesh.is_watertight
    assert cli.main(["terrains", "show", str(out), "--index", "10", "--out", str(png)]) == 2


def test_cli_count_10_interrupted_then_resumed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["terrains", "generate", "--count", "10", "--seed", "42", "--shard-size", "2",
            "--workers", "1", "--no-progress"]  # fmt: skip
    cut, clean = tmp_path / "cut", tmp_path / "clean"
    real, calls = _sets._build_shard, []

    def ctrl_c_on_third(job: dict[str, Any]) -> dict[str, Any]:
        calls.append(job["file"])
        if len(calls) == 3:
            raise KeyboardInterrupt  # what Ctrl-C raises in the middle of the run
        return real(job)

    monkeypatch.setattr(_sets, "_build_shard", ctrl_c_on_third)
    assert cli.main([*args, "--out", str(cut)]) == 130
    assert "interrupted with 2 shard(s)" in capsys.readouterr().err
    monkeypatch.setattr(_sets, "_build_shard", real)
    assert read_manifest(cut)["complete"] is False and not (cut / _lock.LOCK_NAME).exists()
    # Resumed through the console script: builds only the 3 missing shards, then equals a clean run.
    done = subprocess.run([str(CONSOLE), *args, "--out", str(cut)], capture_output=True,
                          text=True, timeout=120)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "10 terrains in" in done.stdout and "(3 shards built, 2 reused)" in done.stdout
    assert cli.main([*args, "--out", str(clean)]) == 0
    assert _shas(cut) == _shas(clean)
    assert [t.heights.tobytes() for t in load_set(cut)] == [
        t.heights.tobytes() for t in load_set(clean)
    ]


@pytest.mark.slow
def test_demo_writes_a_set_previews_and_a_sheet(tmp_path: Path) -> None:
    from vamos_sim.demo import DemoConfig, run

    cfg = DemoConfig(
        out=tmp_path / "demo",
        workers=1,
        progress=False,
        count=3,
        rollouts_per_terrain=3,
        nav_runs=1,
    )
    assert run(cfg) == 0
    # The closed-loop stage: run 0 of seed 0 on cross-embodiment, Hound re-ranked by its model
    # takes the ramp and reaches the goal; its planner's first candidates take the stairs.
    nav = json.loads((tmp_path / "demo" / "nav" / "results.json").read_text())
    hound = nav["hound"]
    assert hound["with_modulation"]["success_rate"] == 1.0
    assert hound["with_modulation"]["choices"] == {"ramp": 1}
    assert hound["without_modulation"]["success_rate"] == 0.0
    # It drives at the stairs and stalls at the first riser's foot, short of the stairs' region
    # (put back 1 m clear of where it stalled, it never climbs onto them).
    assert hound["without_modulation"]["chosen_routes"].get("stairs", 0) >= 1
    assert (tmp_path / "demo" / "nav" / "paths_cross-embodiment_hound.png").is_file()
    assert set(nav["spot"]) >= {"with_modulation", "without_modulation"}
    assert len(load_set(tmp_path / "demo" / "terrains")) == 3
    previews = sorted((tmp_path / "demo" / "previews").glob("terrain_*.png"))
    assert [p.name for p in previews] == [f"terrain_{i:04d}.png" for i in range(3)]
    assert (tmp_path / "demo" / "terrains.png").read_bytes()[:4] == b"\x89PNG"
    # Labels: one row per terrain and robot; every rollout has exactly one cause.
    labels = json.loads((tmp_path / "demo" / "labels.json").read_text())
    assert [(r["terrain"], r["robot"]) for r in labels["rows"]] == [
        (i, robot) for i in range(3) for robot in ("spot", "hound")
    ]
    for row in labels["rows"]:
        assert sum(row["causes"].values()) == 3
        assert set(row["causes"]) <= {"timeout", "wall", "fall", "invalid", "start_fall", "off_map"}
        valid = 3 - sum(row["causes"].get(c, 0) for c in ("invalid", "start_fall", "off_map"))
        if valid:
            assert row["success_rate"] == pytest.approx(row["causes"].get("timeout", 0) / valid)
        else:
            assert row["success_rate"] is None
    # Run again with other settings: the demo owns its folder and replaces the set.
    again = DemoConfig(
        out=tmp_path / "demo", workers=1, progress=False, count=4, rollouts_per_terrain=0
    )
    assert run(again) == 0
    assert json.loads((tmp_path / "demo" / "terrains" / "manifest.json").read_text())["count"] == 4
    assert os.path.getsize(tmp_path / "demo" / "terrains.png") > 10_000


# ----------------------------------------------------------------------- one writer at a time


def _lock_file(out: Path, **info: Any) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    path = out / _lock.LOCK_NAME
    path.write_text(json.dumps(info))
    return path


def test_a_live_writer_locks_out_a_second_one(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "set"
    me = {"pid": os.getpid(), "host": socket.gethostname(), "started": "then",
          "proc_start": _lock._proc_start(os.getpid())}  # fmt: skip
    lock = _lock_file(out, **me)
    with pytest.raises(TerrainSetBusy, match=rf"being written by another .*pid {os.getpid()}"):
        generate_set(_cfg(out))
    assert cli.main(["terrains", "generate", "--out", str(out), "--count", "3",
                     "--no-progress"]) == 2  # fmt: skip
    err = capsys.readouterr().err
    assert "being written by another" in err and str(lock) in err
    assert lock.exists() and sorted(p.name for p in out.iterdir()) == [_lock.LOCK_NAME]
    # A lock from another host cannot be checked from here: refused too.
    _lock_file(out, pid=1, host="elsewhere", started="then", proc_start=None)
    with pytest.raises(TerrainSetBusy, match="on elsewhere"):
        generate_set(_cfg(out))


def test_a_stale_lock_is_removed_and_the_run_goes_on(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    out = tmp_path / "set"
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    _lock_file(out, pid=dead.pid, host=socket.gethostname(), started="then", proc_start="1")
    generate_set(_cfg(out, count=3))
    assert "removing a stale lock" in caplog.text
    assert len(load_set(out)) == 3 and not (out / _lock.LOCK_NAME).exists()
    # A live pid whose start time differs from the recorded one is a reused pid: stale too.
    _lock_file(out, pid=os.getpid(), host=socket.gethostname(), started="then", proc_start="-1")
    generate_set(_cfg(out, count=3))
    assert not (out / _lock.LOCK_NAME).exists()


def test_two_concurrent_console_runs_into_one_out(tmp_path: Path) -> None:
    out = tmp_path / "set"
    args = ["terrains", "generate", "--count", "40", "--kinds", "mounds", "--cell-size", "0.1",
            "--shard-size", "2", "--workers", "1", "--no-progress", "--out", str(out)]  # fmt: skip
    first = subprocess.Popen([str(CONSOLE), *args], stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not (out / "shard_00000.npz").exists() and time.monotonic() < deadline:
        time.sleep(0.005)
    first.send_signal(signal.SIGSTOP)  # hold the first writer mid-run, alive
    try:
        second = subprocess.run([str(CONSOLE), *args], capture_output=True, text=True, timeout=120)
    finally:
        first.send_signal(signal.SIGCONT)
    assert first.wait(timeout=120) == 0, first.stderr.read() if first.stderr else ""
    assert second.returncode == 2 and "being written by another" in second.stderr
    assert len(load_set(out)) == 40 and not (out / _lock.LOCK_NAME).exists()


def test_demo_refuses_a_folder_another_demo_is_writing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from vamos_sim.demo import DemoConfig, run

    me = {"pid": os.getpid(), "host": socket.gethostname(), "started": "now",
          "proc_start": _lock._proc_start(os.getpid())}  # fmt: skip
    _lock_file(tmp_path / "demo" / "terrains", **me)
    assert run(DemoConfig(out=tmp_path / "demo", workers=1, progress=False, count=2)) == 2
    assert "vamos-sim demo: error: --out" in capsys.readouterr().err
    assert not (tmp_path / "demo" / "terrains" / "manifest.json").exists()


def test_shipped_presets_draw_stairs_and_ramp_directions(tmp_path: Path) -> None:
    """The paper and demo presets turn every staircase and ramp to a direction drawn per
    terrain (all four appear over 40 of each); ``regenerate`` rebuilds them the same. The demo's
    stairs rise 0.12-0.15 m (steps a car does not climb: the demo's first table contrasts the
    robots there)."""
    assert load_preset("paper_1000")["kind_overrides"] == {
        "stairs": {"direction": "random"},
        "ramp": {"direction": "random"},
    }
    assert load_preset("demo")["kind_overrides"] == {
        "stairs": {"direction": "random", "step_rise": [0.12, 0.15]},
        "ramp": {"direction": "random"},
    }
    cfg = preset_config("paper_1000", out=tmp_path / "s", count=80, cell_size=0.1, workers=1)
    cfg = dataclasses.replace(cfg, progress=False)
    generate_set(cfg)
    s = load_set(tmp_path / "s")
    seen = {k: set() for k in ("stairs", "ramp")}
    for i, rec in enumerate(s.manifest["terrains"]):
        if rec["kind"] in seen:
            seen[rec["kind"]].add(rec["params"]["direction"])
            if i < 10:
                np.testing.assert_array_equal(regenerate(tmp_path / "s", i).heights, s[i].heights)
    assert seen == {"stairs": {"+x", "-x", "+y", "-y"}, "ramp": {"+x", "-x", "+y", "-y"}}
    with pytest.raises(ValueError, match="direction must be one of"):
        generate_set(_cfg(tmp_path / "t", kind_overrides={"ramp": {"direction": "up"}}))
    # A preset's overrides for kinds a narrowed --kinds drops do not apply.
    narrow = dataclasses.replace(cfg, out=tmp_path / "n", count=2, kinds=("wfc", "mounds"))
    generate_set(narrow)
    assert load_set(tmp_path / "n").manifest["kind_overrides"] == {}
