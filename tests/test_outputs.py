"""vamos_sim.outputs: what a directory holds, --force only on its own kind, atomic writes."""

from __future__ import annotations

import json
import os
import re
import stat
from pathlib import Path

import pytest

from vamos_sim.outputs import (
    MANIFEST,
    OutputError,
    atomic_path,
    atomic_write,
    check_manifest,
    file_mode,
    identify,
    prepare_output,
    write_manifest,
)

KIND = "vamos-sim test output"


def _snapshot(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in root.rglob("*") if p.is_file()}


def _mine(tmp_path: Path, seed: int = 1) -> Path:
    d = tmp_path / "mine"
    d.mkdir()
    write_manifest(d, KIND, 1, settings={"seed": seed})
    (d / "part_0.bin").write_bytes(b"x")
    (d / "sub").mkdir()
    (d / "sub" / "a.png").write_bytes(b"p")
    (d / "notes.txt").write_text("the user's own file")
    return d


def _changes(m: dict) -> str | None:
    return None if m.get("settings") == {"seed": 2} else f"seed: {m['settings']['seed']} -> 2"


def test_identify_each_state(tmp_path: Path) -> None:
    assert identify(tmp_path / "nope").state == "missing"
    (tmp_path / "f").write_text("x")
    assert identify(tmp_path / "f").state == "file"
    (tmp_path / "e").mkdir()
    (tmp_path / "e" / ".lock").write_text("")
    assert identify(tmp_path / "e", ignore=[".lock"]).state == "empty"
    assert identify(tmp_path / "e").state == "foreign"
    c = identify(_mine(tmp_path))
    assert (c.state, c.format, c.format_version) == ("kind", KIND, 1)
    assert c.describe() == f"a {KIND} (format 1)"
    # A manifest.json that is not JSON, or names no format, is foreign content.
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / MANIFEST).write_text("not json")
    assert identify(tmp_path / "bad").state == "foreign"
    assert "'manifest.json'" in identify(tmp_path / "bad").describe()


def test_new_and_resume(tmp_path: Path) -> None:
    p = prepare_output(tmp_path / "a" / "b", KIND, force=False, owned=[])
    assert p.state == "new" and p.path.is_dir()
    d = _mine(tmp_path, seed=2)
    before = _snapshot(d)
    assert prepare_output(d, KIND, force=True, owned=["part_*.bin"], changes=_changes).state == (
        "resume"
    )
    assert _snapshot(d) == before


def test_force_removes_only_owned_files(tmp_path: Path) -> None:
    d = _mine(tmp_path, seed=1)
    (d / ".part_1.bin.abc123.tmp").write_bytes(b"half")  # left by a killed writer
    with pytest.raises(OutputError, match=r"other settings \(seed: 1 -> 2\).*--force") as e:
        prepare_output(d, KIND, force=False, owned=["part_*.bin"], changes=_changes)
    assert "\n" not in str(e.value)
    p = prepare_output(d, KIND, force=True, owned=["part_*.bin", "sub/*.png"], changes=_changes)
    assert p.state == "replaced"
    assert sorted(_snapshot(d)) == ["notes.txt"]  # the user's own file stays
    assert (d / "sub").is_dir()


@pytest.mark.parametrize("force", [False, True])
def test_other_kinds_are_never_touched(tmp_path: Path, force: bool) -> None:
    other = tmp_path / "other"
    other.mkdir()
    write_manifest(other, "vamos-sim something else", 3)
    (other / "part_0.bin").write_bytes(b"theirs")
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "part_0.bin").write_bytes(b"theirs")
    (tmp_path / "file").write_text("x")
    for d, what in [
        (other, "holds a vamos-sim something else (format 3)"),
        (foreign, "files that no vamos-sim command wrote"),
        (tmp_path / "file", "is a file, not a directory"),
    ]:
        before = _snapshot(d) if d.is_dir() else d.read_bytes()
        with pytest.raises(OutputError, match=re.escape(what)) as e:
            prepare_output(d, KIND, force=force, owned=["part_*.bin"])
        assert "\n" not in str(e.value) and str(d) in str(e.value)
        assert (_snapshot(d) if d.is_dir() else d.read_bytes()) == before


def test_atomic_writes_share_one_mode(tmp_path: Path) -> None:
    atomic_write(tmp_path / "a.txt", "hello")
    with atomic_path(tmp_path / "b.bin") as tmp:
        tmp.write_bytes(b"\x00")
    plain = tmp_path / "c.txt"
    plain.write_text("x")
    modes = {stat.S_IMODE(os.stat(p).st_mode) for p in tmp_path.iterdir()}
    assert modes == {file_mode()}
    assert (tmp_path / "a.txt").read_text() == "hello"


def test_atomic_path_leaves_nothing_on_error(tmp_path: Path) -> None:
    (tmp_path / "a.txt").write_text("old")
    with pytest.raises(RuntimeError), atomic_path(tmp_path / "a.txt") as tmp:
        tmp.write_text("half")
        raise RuntimeError("boom")
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]
    assert (tmp_path / "a.txt").read_text() == "old"


def test_manifest_round_trip_and_check(tmp_path: Path) -> None:
    doc = write_manifest(tmp_path, KIND, 2, complete=False)
    assert json.loads((tmp_path / MANIFEST).read_text()) == doc
    assert check_manifest(doc, KIND, 2, where="x") is doc
    with pytest.raises(OutputError, match="version 2; this vamos-sim reads version 1"):
        check_manifest(doc, KIND, 1, where="x")
    with pytest.raises(OutputError, match="is not a vamos-sim other"):
        check_manifest(doc, "vamos-sim other", 2, where="x")
