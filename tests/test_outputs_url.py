"""fsspec URL outputs: ``terrains generate`` and ``collect`` to a URL, resumed, loaded back.

fsspec's ``memory://`` file system stands for an object store (no rename, one put per object);
the shards must be the local run's, byte for byte, with the same seed.
"""

from __future__ import annotations

import importlib.util
import logging
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import fsspec
import numpy as np
import pytest

from vamos_sim import _urls, cli
from vamos_sim.data import load_dataset
from vamos_sim.data.collect import CollectConfig, collect
from vamos_sim.errors import UserError
from vamos_sim.outputs import OutputError, location, prepare_output, remove_stale_temps
from vamos_sim.terrain import TerrainSetConfig, generate_set, load_set, read_manifest

MEM = fsspec.filesystem("memory")


@pytest.fixture
def url() -> Iterator[str]:
    """A fresh ``memory://`` prefix, removed afterwards (the memory file system is global)."""
    root = f"memory://vamos-test-{uuid.uuid4().hex[:8]}"
    yield root
    path = root.removeprefix("memory://")
    if MEM.exists(path):
        MEM.rm(path, recursive=True)


def _set_cfg(out: Path | str, **kw: Any) -> TerrainSetConfig:
    base: dict[str, Any] = dict(count=5, seed=3, cell_size=0.1, shard_size=2, workers=1,
                                progress=False)  # fmt: skip
    base.update(kw)
    return TerrainSetConfig(out=out, **base)


def _bytes(root: Path | str, name: str) -> bytes:
    if isinstance(root, Path):
        return (root / name).read_bytes()
    return bytes(MEM.cat_file(f"{root.removeprefix('memory://')}/{name}"))


def _shard_names(manifest: dict[str, Any]) -> list[str]:
    return [s["file"] for s in manifest["shards"]]


def test_terrain_set_to_a_url_is_the_local_set_resumes_and_loads(
    url: str, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    local = tmp_path / "set"
    generate_set(_set_cfg(local))
    with caplog.at_level(logging.WARNING):
        rep = generate_set(_set_cfg(f"{url}/set/"))  # a trailing slash is the same URL
    assert "no writer lock" in caplog.text  # the missing protection is said, not hidden
    assert rep.out == f"{url}/set" and (rep.shards_built, rep.shards_reused) == (3, 0)
    m_local, m_url = read_manifest(local), read_manifest(f"{url}/set")
    assert m_url["complete"] and m_url["shards"] == m_local["shards"]
    for name in ["manifest.json", *_shard_names(m_local)]:  # the manifest names no path
        assert _bytes(f"{url}/set", name) == _bytes(local, name)
    # No temporary objects were left: every name is the manifest, the run record or a shard.
    assert _urls.names(f"{url}/set") == sorted(
        ["manifest.json", "run.json", *_shard_names(m_local)]
    )

    # Resume: every shard checked and kept; a damaged one is rebuilt, identical again.
    rep = generate_set(_set_cfg(f"{url}/set"))
    assert (rep.shards_built, rep.shards_reused) == (0, 3)
    shard = f"{url.removeprefix('memory://')}/set/shard_00001.npz"
    MEM.pipe_file(shard, b"truncated")
    rep = generate_set(_set_cfg(f"{url}/set"))
    assert (rep.shards_built, rep.shards_reused) == (1, 2)
    assert _bytes(f"{url}/set", "shard_00001.npz") == _bytes(local, "shard_00001.npz")

    got, want = load_set(f"{url}/set"), load_set(local)
    assert len(got) == len(want) == 5
    for a, b in zip(got, want, strict=True):
        np.testing.assert_array_equal(a.heights, b.heights)
        assert (a.kind, a.seed) == (b.kind, b.seed)

    # Other settings: refused without --force; --force removes only the set's own files.
    MEM.pipe_file(f"{url.removeprefix('memory://')}/set/notes.txt", b"mine")
    with pytest.raises(OutputError, match="other settings"):
        generate_set(_set_cfg(f"{url}/set", seed=4))
    generate_set(_set_cfg(f"{url}/set", seed=4, count=2, force=True))
    assert _urls.names(f"{url}/set") == [
        "manifest.json",
        "notes.txt",
        "run.json",
        "shard_00000.npz",
    ]
    assert read_manifest(f"{url}/set")["settings"]["seed"] == 4


def test_collect_to_a_url_is_the_local_data_set_resumes_and_loads(url: str, tmp_path: Path) -> None:
    generate_set(_set_cfg(tmp_path / "set"))
    generate_set(_set_cfg(f"{url}/set"))
    kw: dict[str, Any] = dict(robot="hound", per_terrain=2, seed=1, workers=1, shard_terrains=2,
                              progress=False)  # fmt: skip
    collect(CollectConfig(terrains=tmp_path / "set", out=tmp_path / "data", **kw))
    rep = collect(CollectConfig(terrains=f"{url}/set", out=f"{url}/data", **kw))
    assert (rep.rows, rep.shards_built, rep.shards_reused) == (10, 3, 0)
    local = load_dataset(tmp_path / "data")
    names = [s["file"] for s in local.manifest["shards"]]
    for name in ["manifest.json", *names]:  # the manifest names no path
        assert _bytes(f"{url}/data", name) == _bytes(tmp_path / "data", name)

    ds = load_dataset(f"{url}/data")  # the terrain set from the URL its run.json records
    assert (
        ds.run["terrain_set"]["path"] == f"{url}/set" and "path" not in ds.manifest["terrain_set"]
    )
    assert ds.manifest["shards"] == local.manifest["shards"]
    for k, col in local.columns.items():
        np.testing.assert_array_equal(ds.columns[k], col)
    ds = load_dataset(f"{url}/data", terrains=f"{url}/set")
    np.testing.assert_array_equal(ds.terrain(3).heights, local.terrain(3).heights)

    # Resume: a lost shard is rolled out again, the others reused; the bytes stay the local's.
    MEM.rm_file(f"{url.removeprefix('memory://')}/data/{names[0]}")
    rep = collect(CollectConfig(terrains=f"{url}/set", out=f"{url}/data", **kw))
    assert (rep.shards_built, rep.shards_reused) == (1, 2)
    assert _bytes(f"{url}/data", names[0]) == _bytes(tmp_path / "data", names[0])
    assert len(load_dataset(f"{url}/data")) == 10
    assert cli.main(["data", "stats", f"{url}/data", "--json"]) == 0  # the URL reaches it whole


def test_a_url_output_refuses_what_a_local_one_refuses(url: str) -> None:
    MEM.pipe_file(f"{url.removeprefix('memory://')}/x/theirs.csv", b"a,b\n")
    with pytest.raises(OutputError, match="no vamos-sim manifest"):
        prepare_output(f"{url}/x", "vamos-sim terrain set", force=True, owned=["shard_*.npz"])
    MEM.pipe_file(f"{url.removeprefix('memory://')}/f", b"")
    with pytest.raises(OutputError, match="is a file"):
        prepare_output(f"{url}/f", "vamos-sim terrain set", force=False, owned=[])


def test_rename_atomic_file_systems_write_a_temporary_name_then_move(
    url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """sftp / HDFS: a temporary sibling, moved onto the name; a stale one is swept up."""
    monkeypatch.setattr(_urls, "_RENAME_ATOMIC", frozenset({"memory"}))
    moves: list[tuple[str, str]] = []
    real_mv = type(MEM).mv
    monkeypatch.setattr(
        type(MEM), "mv", lambda fs, a, b, **k: (moves.append((a, b)), real_mv(fs, a, b, **k))[1]
    )
    _urls.put(f"{url}/d/shard_00000.npz", b"bytes")
    assert _bytes(f"{url}/d", "shard_00000.npz") == b"bytes"
    [(tmp, dest)] = moves
    assert dest.endswith("/d/shard_00000.npz") and tmp.rsplit("/", 1)[1].startswith(".shard_")
    assert _urls.names(f"{url}/d") == ["shard_00000.npz"]
    MEM.pipe_file(tmp, b"half")  # as a writer killed between the put and the move leaves it
    assert [u.rsplit("/", 1)[1] for u in remove_stale_temps(f"{url}/d", ["shard_*.npz"])] == [
        tmp.rsplit("/", 1)[1]
    ]


def test_bad_urls_are_one_line_errors_naming_the_scheme_and_the_package(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(UserError, match=r"'nosuch'.*install the package") as e:
        location("nosuch://bucket/x")
    assert "\n" not in str(e.value)
    if importlib.util.find_spec("s3fs") is None:  # s3 is known to fsspec, its package absent
        with pytest.raises(UserError, match=r"s3://.*pip install s3fs"):
            location("s3://bucket/x")
    with pytest.raises(UserError, match="pass the URL as a str: 's3://bucket/x'"):
        location(Path("s3://bucket/x"))  # what a Path field would have made of it
    assert location("file:///tmp/x") == Path("/tmp/x")
    # The command line keeps the URL's '//' and says which scheme needs what, in one line.
    code = cli.main(["terrains", "generate", "--out", "nosuch://b/set", "--count", "1"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "'nosuch://b/set'" in err and "'nosuch'" in err and "\n" not in err
    args = ["collect", "--robot", "hound", "--terrains", str(tmp_path), "--out", "nosuch://b/d"]
    assert cli.main(args) == 2
    err = capsys.readouterr().err.strip()
    assert "'nosuch://b/d'" in err and "\n" not in err
