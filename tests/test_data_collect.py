"""Data sets: ``vamos-sim collect``, ``load_dataset``, ``data stats``, the way a user meets them.

Tiny sets: 10 m terrains at 0.1 m cells (the rollouts need 10 m: 0.6 m margins and 3.45 m of
travel), a few rollouts per terrain, Hound (the fast robot) unless Spot is the point.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from vamos_sim import cli
from vamos_sim.data import load_dataset
from vamos_sim.data.collect import CollectConfig, collect
from vamos_sim.data.dataset import COLUMNS, FIGURE_PNG, _terrain_location, read_manifest, run_record
from vamos_sim.data.sampling import sample_starts, travel_distance
from vamos_sim.data.stats import dataset_stats
from vamos_sim.outputs import LOCK_NAME, OutputError, read_run
from vamos_sim.terrain import TerrainSetConfig, generate_set

CONSOLE = Path(sys.executable).with_name("vamos-sim")


@pytest.fixture(scope="module")
def terrains(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Five terrains, one per kind, 0.1 m cells."""
    out = tmp_path_factory.mktemp("t") / "set"
    generate_set(
        TerrainSetConfig(out=out, count=5, seed=3, cell_size=0.1, workers=1, progress=False)
    )
    return out


def _cfg(terrains: Path, out: Path, **kw: object) -> CollectConfig:
    base: dict[str, object] = dict(
        robot="hound",
        terrains=terrains,
        out=out,
        per_terrain=4,
        seed=1,
        workers=1,
        shard_terrains=2,
        progress=False,
    )
    base.update(kw)
    return CollectConfig(**base)  # type: ignore[arg-type]


def _cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(CONSOLE), *args], capture_output=True, text=True, timeout=timeout, check=False
    )


def _tiny_set(out: Path) -> TerrainSetConfig:
    """Two terrains (ramp, stairs), one a shard."""
    return TerrainSetConfig(out=out, count=2, seed=4, kinds=("ramp", "stairs"), cell_size=0.1,
                            shard_size=1, workers=1, progress=False)  # fmt: skip


def _error_line(code: int, err: str) -> str:
    """The one error line of a command that exited 2 (log warnings aside)."""
    lines = [e for e in err.splitlines() if e.strip() and "WARNING" not in e]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, (code, err)
    return lines[0]


def test_collect_end_to_end_rows_columns_stats_and_reproducibility(
    terrains: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Exactly K x terrains rows, every column, kinds from the terrain set, labels that agree
    with their causes; the same seed gives byte-identical shards; stats add up."""
    rep = collect(_cfg(terrains, tmp_path / "a"))
    assert (rep.rows, rep.shards_built, rep.shards_reused) == (20, 3, 0)
    ds = load_dataset(tmp_path / "a")
    assert len(ds) == 20 and ds.robot == "hound"
    # terrains= given relative is taken from the working directory (datasets/README.md's use).
    monkeypatch.chdir(terrains.parent)
    assert len(load_dataset(tmp_path / "a", terrains=terrains.name)) == 20
    assert set(ds.columns) == {*COLUMNS, "kind"}
    c = ds.columns
    np.testing.assert_array_equal(c["terrain_index"], np.repeat(np.arange(5), 4))
    assert list(dict.fromkeys(c["kind"])) == ["stairs", "ramp", "wfc", "mounds", "irregular_stairs"]
    np.testing.assert_allclose(c["heading"], c["heading_bin"] * np.pi / 4)
    assert np.array_equal(c["success"], c["cause"] == "timeout")
    assert np.all(np.isnan(c["returns"][~ds.labelled]))
    assert np.all(c["returns"][c["success"]] == 0.0) and np.all(c["returns"][ds.labelled] <= 0)
    assert ds.terrain(3).kind == "mounds"
    # Same settings, another directory: the same bytes.
    collect(_cfg(terrains, tmp_path / "b"))
    for f in sorted((tmp_path / "a").glob("shard_*.npz")):
        assert f.read_bytes() == (tmp_path / "b" / f.name).read_bytes()
    # Re-running a finished set does nothing.
    again = collect(_cfg(terrains, tmp_path / "a"))
    assert (again.shards_built, again.shards_reused) == (0, 3)
    s = dataset_stats(ds)
    assert s["rows"] == 20 and sum(s["causes"].values()) == 20
    assert sum(v["rows"] for v in s["per_kind"].values()) == 20
    b = s["class_balance"]
    assert b["positive"] + b["negative"] == s["labelled"] == int(ds.labelled.sum())
    # The command line: the table, and --json as one object.
    out = _cli("data", "stats", str(tmp_path / "a"), "--json")
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["rows"] == 20
    table = _cli("data", "stats", str(tmp_path / "a"))
    assert "class balance" in table.stdout and "stairs" in table.stdout


def test_killed_collection_resumes_to_the_same_data_set(terrains: Path, tmp_path: Path) -> None:
    """A ``collect`` killed with SIGKILL after its first shard, run again with the same
    options, finishes only what is missing and gives the uninterrupted run's data set."""
    args = [
        "collect",
        "--robot",
        "hound",
        "--terrains",
        str(terrains),
        "--per-terrain",
        "4",
        "--seed",
        "1",
        "--workers",
        "1",
        "--shard-terrains",
        "1",
        "--no-progress",
    ]
    out = tmp_path / "killed"
    proc = subprocess.Popen([str(CONSOLE), *args, "--out", str(out)], stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 240
    try:
        while time.monotonic() < deadline:
            try:
                m = json.loads((out / "manifest.json").read_text())
                if m.get("rows_done", 0) >= 4:
                    break
            except (OSError, ValueError):
                pass
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    m = json.loads((out / "manifest.json").read_text())
    assert not m["complete"] and 4 <= m["rows_done"] < 20
    r = _cli(*args, "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "reused" in r.stdout
    ref = tmp_path / "ref"
    assert _cli(*args, "--out", str(ref)).returncode == 0
    a, b = load_dataset(out), load_dataset(ref)
    for k in COLUMNS:
        np.testing.assert_array_equal(a.columns[k], b.columns[k], err_msg=k)


def test_damaged_shards_are_named_on_load_and_rebuilt_by_collect(
    terrains: Path, tmp_path: Path
) -> None:
    collect(_cfg(terrains, tmp_path / "d"))
    shard = tmp_path / "d" / "shard_00001.npz"
    good = shard.read_bytes()
    shard.write_bytes(good[: len(good) // 2])  # truncated
    with pytest.raises(ValueError, match=r"shard_00001\.npz' is corrupted or truncated"):
        load_dataset(tmp_path / "d")
    shard.unlink()
    with pytest.raises(ValueError, match=r"shard_00001\.npz' is missing"):
        load_dataset(tmp_path / "d")
    rep = collect(_cfg(terrains, tmp_path / "d"))  # rebuilds only the missing shard
    assert (rep.shards_built, rep.shards_reused) == (1, 2)
    assert shard.read_bytes() == good


def test_bad_input_is_one_line_exit_2_and_damages_nothing(
    terrains: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    collect(_cfg(terrains, tmp_path / "h"))
    before = {p.name: p.read_bytes() for p in (tmp_path / "h").iterdir()}
    base = ["--terrains", str(terrains), "--no-progress", "--workers", "1"]
    x = str(tmp_path / "x")
    same = ["--per-terrain", "4", "--seed", "1", "--shard-terrains", "2"]
    cases = [
        (["--robot", "tank", "--out", x], "unknown robot 'tank'; valid robots"),
        (["--robot", "hound", "--per-terrain", "0", "--out", x], "--per-terrain must be a whole"),
        (["--robot", "hound", "--per-terrain", "-3", "--out", x], "--per-terrain must be a whole"),
        (["--robot", "hound", "--backend", "gpu", "--out", x], "backend"),
        # Another robot's data set in --out: refused without --force.
        (
            [*same, "--robot", "spot", "--out", str(tmp_path / "h")],
            "made with other settings (robot: 'hound' -> 'spot')",
        ),
        # A terrain set is not a data set, with or without --force.
        (["--robot", "hound", "--out", str(terrains), "--force"], "holds a vamos-sim terrain set"),
        # A directory that is not a terrain set.
        (["--robot", "hound", "--terrains", str(tmp_path), "--out", x], "terrain"),
    ]
    for args, message in cases:
        code = cli.main(["collect", *base, *args])
        err = capsys.readouterr().err
        lines = [e for e in err.splitlines() if e.strip() and "WARNING" not in e]
        assert code == 2, (args, err)
        assert len(lines) == 1 and "Traceback" not in err, err
        assert message in lines[0], (message, lines[0])
    assert cli.main(["data", "stats", str(terrains)]) == 2
    assert "data set" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in (tmp_path / "h").iterdir()} == before
    assert (terrains / "manifest.json").is_file() and len(load_dataset(tmp_path / "h")) == 20
    assert not (tmp_path / "x").exists() or not any((tmp_path / "x").iterdir())


def test_force_replaces_only_its_own_files(
    terrains: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """``collect --force`` removes its shards, manifest and run.json, never the figure
    ``figures dataset`` drew there (it says that figure is stale) nor a file of yours."""
    out = tmp_path / "f"
    collect(_cfg(terrains, out))
    assert cli.main(["figures", "dataset", str(out)]) == 0
    figure = (out / FIGURE_PNG).read_bytes()
    (out / "notes.txt").write_text("mine")
    argv = ["collect", "--robot", "hound", "--terrains", str(terrains), "--out", str(out)]
    argv += ["--per-terrain", "2", "--shard-terrains", "5", "--workers", "1", "--no-progress"]
    assert cli.main([*argv, "--force"]) == 0
    assert f"kept {out / FIGURE_PNG}" in caplog.text and "removed 5 files" in caplog.text
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["manifest.json", "run.json", "shard_00000.npz", FIGURE_PNG, "notes.txt"]
    )
    assert (out / FIGURE_PNG).read_bytes() == figure and (out / "notes.txt").read_text() == "mine"
    assert len(load_dataset(out)) == 10


def test_a_second_collect_into_a_running_one_removes_nothing(
    terrains: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A ``collect`` into an ``--out`` another ``collect`` is writing (held stopped mid-run) is
    refused in one line naming ``vamos-sim collect``, with ``--force`` too, before it removes
    anything; the first one then finishes the whole data set."""
    out = tmp_path / "busy"
    args = ["collect", "--robot", "hound", "--terrains", str(terrains), "--out", str(out),
            "--seed", "1", "--workers", "1", "--shard-terrains", "1", "--no-progress"]  # fmt: skip
    first = subprocess.Popen(
        [str(CONSOLE), *args, "--per-terrain", "4"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 240
    while not (out / "shard_00000.npz").exists() and time.monotonic() < deadline:
        if first.poll() is not None:
            break
        time.sleep(0.005)
    first.send_signal(signal.SIGSTOP)  # hold the first writer mid-run, alive
    try:
        assert not json.loads((out / "manifest.json").read_text())["complete"]
        lock = json.loads((out / LOCK_NAME).read_text())
        assert lock["command"] == "vamos-sim collect" and lock["pid"] == first.pid
        before = {p.name: p.read_bytes() for p in out.iterdir()}
        for extra in (["--per-terrain", "4"], ["--per-terrain", "2", "--force"]):
            line = _error_line(cli.main([*args, *extra]), capsys.readouterr().err)
            assert "vamos-sim collect: error:" in line, line
            assert f"being written by another `vamos-sim collect` (pid {first.pid}" in line, line
            assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    finally:
        first.send_signal(signal.SIGCONT)
    assert first.wait(timeout=240) == 0, first.stderr.read() if first.stderr else ""
    assert len(load_dataset(out)) == 20 and not (out / LOCK_NAME).exists()


def test_the_same_inputs_give_byte_identical_manifests_anywhere(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Two terrain sets of the same settings in two directories, and two collects of the same
    settings from them into two more: the same manifest.json and shards, byte for byte. What
    differs (paths as given, wall time, workers) is in run.json."""
    monkeypatch.chdir(tmp_path)
    t1, t2 = Path("t1"), tmp_path / "elsewhere" / "t2"
    generate_set(_tiny_set(t1))
    generate_set(_tiny_set(t2))
    names = ["manifest.json", "shard_00000.npz", "shard_00001.npz"]
    assert sorted(p.name for p in t1.iterdir()) == sorted([*names, "run.json"])
    for f in names:
        assert (t1 / f).read_bytes() == (t2 / f).read_bytes(), f
    assert json.loads((t1 / "run.json").read_text())["out"] == "t1"  # as given: relative
    assert json.loads((t2 / "run.json").read_text())["out"] == str(t2)

    d1, d2 = Path("d1"), tmp_path / "elsewhere" / "d2"
    collect(_cfg(t1, d1, per_terrain=2, shard_terrains=1))
    collect(_cfg(t2, d2, per_terrain=2, shard_terrains=1))
    for f in names:
        assert (d1 / f).read_bytes() == (d2 / f).read_bytes(), f
    m = json.loads((d1 / "manifest.json").read_text())
    assert "collection" not in m and set(m["terrain_set"]) == {"hash", "count"}
    run = json.loads((d1 / "run.json").read_text())
    assert run["terrain_set"] == {"path": "t1", "from_out": "../t1"} and run["out"] == "d1"
    assert run["collection"]["last_run_env_steps"] > 0 and run["collection"]["workers"] == 1
    # data stats reports the run's throughput from run.json.
    s = dataset_stats(load_dataset(d1))
    assert s["throughput"]["env_steps"] == run["collection"]["last_run_env_steps"]
    # Moved together, a data set still finds its terrain set (run.json's from_out).
    shutil.move(tmp_path / "elsewhere", tmp_path / "moved")
    ds = load_dataset(tmp_path / "moved" / "d2")
    assert len(ds) == 4 and ds.terrain(1).kind == "stairs"
    # Its terrain set gone, the error says where it looked and what to pass.
    shutil.rmtree(tmp_path / "moved" / "t2")
    with pytest.raises(OutputError, match=r"is not at '.*t2', where its run\.json says"):
        load_dataset(tmp_path / "moved" / "d2")


def test_a_data_set_of_the_older_layout_still_loads(terrains: Path, tmp_path: Path) -> None:
    """A manifest written before run.json (the committed ``datasets/``) holds the run
    (``collection``) and the terrain set's absolute ``path``: it loads as before, ``Dataset.run``
    and ``data stats`` read the run from it."""
    out = tmp_path / "old"
    collect(_cfg(terrains, out))
    m = json.loads((out / "manifest.json").read_text())
    run = json.loads((out / "run.json").read_text())
    m["terrain_set"]["path"] = str(terrains.resolve())
    m["collection"] = run["collection"]
    (out / "manifest.json").write_text(json.dumps(m, indent=1))
    (out / "run.json").unlink()
    ds = load_dataset(out)
    assert len(ds) == 20 and ds.run["collection"] == run["collection"]
    assert dataset_stats(ds)["throughput"]["env_steps"] == run["collection"]["last_run_env_steps"]
    # The committed data sets: their run comes from their manifests, their terrain set is looked
    # for where those say (the terrain set itself is not here: 1000 terrains).
    committed = sorted((Path(__file__).parents[1] / "datasets").glob("*/manifest.json"))
    assert committed
    for f in committed:
        cm = read_manifest(f.parent)
        rec = run_record(f.parent, cm)
        if "collection" not in cm:  # collected again since run.json (the mix sets): run.json
            assert rec == read_run(f.parent) and "path" not in cm["terrain_set"], f
            continue
        assert rec["collection"] == cm["collection"], f
        assert _terrain_location(f.parent, cm, rec) == Path(cm["terrain_set"]["path"])


def test_a_corrupt_terrain_shard_is_one_line_everywhere(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """One flipped byte in a terrain-set shard: ``terrains show``, ``collect --terrains`` and
    ``load_dataset(...).terrain(i)`` name the shard and the command that rebuilds it."""
    t = tmp_path / "t"
    generate_set(_tiny_set(t))
    collect(_cfg(t, tmp_path / "d", per_terrain=2, shard_terrains=1))
    shard = t / "shard_00001.npz"
    good = shard.read_bytes()
    data = bytearray(good)
    data[len(data) // 2] ^= 0xFF
    shard.write_bytes(bytes(data))
    want = f"shard {str(shard)!r} is corrupted or truncated"
    fix = f"`vamos-sim terrains generate --out {t}`"
    show = ["terrains", "show", str(t), "--index", "1", "--out", str(tmp_path / "t1.png")]
    coll = ["collect", "--robot", "hound", "--terrains", str(t), "--out", str(tmp_path / "d2")]
    coll += ["--per-terrain", "2", "--workers", "1", "--no-progress"]
    for argv in (show, coll):
        line = _error_line(cli.main(argv), capsys.readouterr().err)
        assert want in line and fix in line, line
    ds = load_dataset(tmp_path / "d")
    assert ds.terrain(0).kind == "ramp"
    with pytest.raises(OutputError, match="corrupted or truncated") as e:
        ds.terrain(1)
    assert want in str(e.value) and fix in str(e.value)
    # The fix it names works: the same generate rebuilds that shard alone.
    assert generate_set(_tiny_set(t)).shards_built == 1 and shard.read_bytes() == good
    assert load_dataset(tmp_path / "d").terrain(1).kind == "stairs"


@pytest.mark.parametrize("seed", range(5))
def test_starts_cover_every_bin_and_stay_clear_of_the_edge(seed: int) -> None:
    rng = np.random.default_rng(seed)
    k = 8 * 3 + 5
    travel = travel_distance(1.0, 3.0)
    starts, bins = sample_starts((10.0, 10.0), k, rng, margin_m=0.6, travel_m=travel)
    counts = np.bincount(bins, minlength=8)
    assert counts.min() >= 3 and counts.max() <= 4 and counts.sum() == k
    ahead = starts + travel * np.column_stack([np.cos(bins * np.pi / 4), np.sin(bins * np.pi / 4)])
    for p in (starts, ahead):
        assert np.all((p >= 0.6 - 1e-9) & (p <= 10.0 - 0.6 + 1e-9))
    with pytest.raises(ValueError, match="too small"):
        sample_starts((4.0, 10.0), 8, rng, margin_m=0.6, travel_m=travel)
