"""The one sharded job (``vamos_sim.shards.run_sharded``) on a toy output of bytes: the order of
its steps, resume by sha256, rebuild of a damaged or unrecorded shard, the manifest last."""

from __future__ import annotations

import hashlib
import json
import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pytest

from vamos_sim.outputs import LOCK_NAME, OutputError, Prepared, read_manifest, read_run
from vamos_sim.shards import Done, Shard, ShardedJob, ShardProblem, ShardReport, run_sharded

BUILT: list[str] = []
"""The shards ``_build`` made, in order (workers=1: in this process)."""
SEEN: list[dict[str, Any]] = []
"""What ``_build`` saw of the output while it ran."""


def _build(job: dict[str, Any]) -> dict[str, Any]:
    out = Path(job["out"])
    SEEN.append({"locked": (out / LOCK_NAME).exists(), "manifest": read_manifest(out)})
    BUILT.append(job["file"])
    if job["file"] == job.get("dies_on"):
        raise KeyboardInterrupt
    return {"file": job["file"], "payload": f"shard {job['n']} of seed {job['seed']}".encode()}


class _Toy(ShardedJob):
    kind, version, command = "vamos-sim toy", 1, "vamos-sim toy"
    owned = ("part_*.txt", "run.json")

    def __init__(self, out: Path, *, seed: int = 0, dies_on: str | None = None) -> None:
        self.out, self.seed, self.dies_on = out, seed, dies_on
        self.finished: list[str] = []
        self.interrupted_at: tuple[int, int] | None = None

    def changes(self, found: dict[str, Any]) -> str | None:
        old = found.get("seed")
        return None if old == self.seed else f"seed: {old} -> {self.seed}"

    def plan(self, prep: Prepared) -> list[Shard]:
        return [Shard(f"part_{n}.txt", {"n": n}) for n in range(4)]

    def inputs(self, shard: Shard, *, parallel: bool) -> dict[str, Any]:
        assert not parallel  # one process
        return {**shard.job, "file": shard.file, "out": str(self.out), "seed": self.seed,
                "dies_on": self.dies_on}  # fmt: skip

    def accept(self, shard: Shard, result: Mapping[str, Any]) -> tuple[bytes, Any]:
        return result["payload"], len(result["payload"])

    def record(self, shard: Shard, value: Any, sha256: str) -> dict[str, Any]:
        return {"file": shard.file, "size": value, "sha256": sha256}

    def reuse(self, shard: Shard, path: Any, record: Mapping[str, Any]) -> Any:
        if Path(path).read_bytes().startswith(b"stale"):
            raise ShardProblem("it says it is stale")
        return record["size"]

    def manifest(self, done: Sequence[Done], *, complete: bool) -> dict[str, Any]:
        return {"complete": complete, "seed": self.seed, "shards": [d.record for d in done]}

    def finish(self, done: Sequence[Done]) -> dict[str, Any]:
        self.finished = [d.shard.file for d in done]
        return {**self.manifest(done, complete=True), "bytes": sum(d.value for d in done)}

    def run_record(self, report: ShardReport) -> dict[str, Any]:
        return {"built": report.built, "reused": report.reused, "workers": report.workers}

    def interrupted(self, written: int, total: int) -> None:
        self.interrupted_at = (written, total)


def _run(job: _Toy, **kw: Any) -> ShardReport:
    BUILT.clear()
    SEEN.clear()
    return run_sharded(job, job.out, force=kw.pop("force", False), build=_build, workers=1, **kw)


def test_a_run_interrupted_then_resumed_builds_each_shard_once(tmp_path: Path) -> None:
    out = tmp_path / "toy"
    job = _Toy(out, dies_on="part_2.txt")
    with pytest.raises(KeyboardInterrupt):
        _run(job, show_progress=False)
    assert BUILT == ["part_0.txt", "part_1.txt", "part_2.txt"] and job.interrupted_at == (2, 4)
    # Built under the lock, each shard recorded (with its digest) before the next one is built.
    assert all(s["locked"] for s in SEEN)
    assert [len(s["manifest"]["shards"]) for s in SEEN] == [0, 1, 2]
    m = read_manifest(out)
    assert m is not None and m["complete"] is False
    assert [s["file"] for s in m["shards"]] == ["part_0.txt", "part_1.txt"]
    assert not (out / "part_2.txt").exists() and not (out / LOCK_NAME).exists()

    job = _Toy(out)
    rep = _run(job, show_progress=False)
    assert BUILT == ["part_2.txt", "part_3.txt"] and (rep.built, rep.reused) == (2, 2)
    assert job.finished == [f"part_{n}.txt" for n in range(4)]  # every shard, in plan order
    m = read_manifest(out)
    assert m is not None and m["complete"] is True and m["bytes"] == 4 * len(b"shard 0 of seed 0")
    run = read_run(out)
    assert run is not None and run["command"] == "vamos-sim toy"
    assert (run["built"], run["reused"], run["workers"]) == (2, 2, 1)

    rep = _run(_Toy(out), show_progress=False)  # finished: every shard verified, none built
    assert BUILT == [] and (rep.built, rep.reused) == (0, 4)
    assert json.loads((out / "manifest.json").read_text()) == m


def test_damaged_unrecorded_and_unusable_shards_are_named_and_rebuilt(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    out = tmp_path / "toy"
    _run(_Toy(out), show_progress=False)
    want = {p.name: p.read_bytes() for p in out.glob("part_*.txt")}
    (out / "part_0.txt").write_bytes(b"shard 0 of seed 9")  # other bytes: digest differs
    (out / "part_1.txt").unlink()  # recorded, missing
    m = read_manifest(out)
    assert m is not None
    m["shards"] = [s for s in m["shards"] if s["file"] != "part_2.txt"]  # present, unrecorded
    (out / "manifest.json").write_text(json.dumps(m))
    with caplog.at_level(logging.WARNING, logger="vamos_sim.shards"):
        rep = _run(_Toy(out), show_progress=False)
    assert BUILT == ["part_0.txt", "part_1.txt", "part_2.txt"] and rep.reused == 1
    assert f"rebuilding shard {out / 'part_0.txt'}: its sha256 differs" in caplog.text
    assert f"rebuilding shard {out / 'part_1.txt'}: missing" in caplog.text
    assert f"rebuilding shard {out / 'part_2.txt'}: the manifest does not record it" in caplog.text
    assert {p.name: p.read_bytes() for p in out.glob("part_*.txt")} == want

    # A shard whose digest matches but that the command cannot use (``reuse`` says why).
    (out / "part_3.txt").write_bytes(b"stale")
    m = read_manifest(out)
    assert m is not None
    m["shards"][3]["sha256"] = hashlib.sha256(b"stale").hexdigest()
    (out / "manifest.json").write_text(json.dumps(m))
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="vamos_sim.shards"):
        _run(_Toy(out), show_progress=False)
    assert BUILT == ["part_3.txt"] and "part_3.txt: it says it is stale" in caplog.text
    assert (out / "part_3.txt").read_bytes() == want["part_3.txt"]


def test_other_settings_are_refused_before_anything_is_built(tmp_path: Path) -> None:
    out = tmp_path / "toy"
    _run(_Toy(out), show_progress=False)
    (out / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match=r"other settings \(seed: 0 -> 1\)"):
        _run(_Toy(out, seed=1), show_progress=False)
    assert BUILT == []
    rep = _run(_Toy(out, seed=1), force=True, show_progress=False)
    assert rep.built == 4 and (out / "notes.txt").read_text() == "mine"  # only its own files
