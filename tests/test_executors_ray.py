"""The Ray executor on a local Ray cluster started here (2 CPUs, one for the whole module).

The cluster starts in ~4 s on the 2-core CI machine; every test shares it. Tiny sets: five
10 m terrains at 0.1 m cells (one per kind), Hound, a few rollouts each.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import textwrap
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

ray = pytest.importorskip("ray", reason="the ray extra: pip install -e '.[ray]'")

from vamos_sim.data import load_dataset  # noqa: E402
from vamos_sim.data.collect import CollectConfig, collect  # noqa: E402
from vamos_sim.errors import UserError  # noqa: E402
from vamos_sim.executors import make_executor  # noqa: E402
from vamos_sim.executors._ray import check_workers  # noqa: E402
from vamos_sim.terrain import TerrainSetConfig, generate_set  # noqa: E402

pytestmark = pytest.mark.ray
CONSOLE = Path(sys.executable).with_name("vamos-sim")


@pytest.fixture(scope="module")
def cluster() -> Iterator[None]:
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    try:
        yield
    finally:
        ray.shutdown()


@pytest.fixture(scope="module")
def terrains(tmp_path_factory: pytest.TempPathFactory) -> Path:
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
        shard_terrains=1,
        progress=False,
    )
    base.update(kw)
    return CollectConfig(**base)  # type: ignore[arg-type]


def _files(d: Path) -> dict[str, str]:
    return {f.name: hashlib.sha256(f.read_bytes()).hexdigest() for f in sorted(d.glob("shard_*"))}


def test_ray_collect_and_terrains_equal_the_local_executor(
    cluster: None, terrains: Path, tmp_path: Path
) -> None:
    """The same shards, byte for byte, and the same manifest records (sha256, rows, counts)."""
    local = collect(_cfg(terrains, tmp_path / "local"))
    remote = collect(_cfg(terrains, tmp_path / "ray", executor="ray"))
    assert (remote.rows, remote.shards_built) == (local.rows, local.shards_built) == (20, 5)
    assert _files(tmp_path / "ray") == _files(tmp_path / "local")
    ml, mr = (json.loads((tmp_path / d / "manifest.json").read_text()) for d in ("local", "ray"))
    assert mr["shards"] == ml["shards"] and mr["complete"]
    assert (
        json.loads((tmp_path / "ray" / "run.json").read_text())["collection"]["executor"] == "ray"
    )
    assert len(load_dataset(tmp_path / "ray")) == 20
    # Terrain sets too (the shards' bytes are built in the task, written here).
    kw = dict(count=6, seed=5, cell_size=0.1, shard_size=2, progress=False)
    generate_set(TerrainSetConfig(out=tmp_path / "tl", workers=1, **kw))  # type: ignore[arg-type]
    rep = generate_set(TerrainSetConfig(out=tmp_path / "tr", executor="ray", **kw))  # type: ignore[arg-type]
    assert rep.shards_built == 3 and _files(tmp_path / "tr") == _files(tmp_path / "tl")
    # A resumed Ray run checks what is there (here, in this process) and builds the rest.
    (tmp_path / "tr" / "shard_00001.npz").unlink()
    rep = generate_set(TerrainSetConfig(out=tmp_path / "tr", executor="ray", **kw))  # type: ignore[arg-type]
    assert (rep.shards_built, rep.shards_reused) == (1, 2)
    assert _files(tmp_path / "tr") == _files(tmp_path / "tl")


def _ray_workers_running(task: str) -> list[int]:
    """Pids of this machine's Ray workers executing ``task`` (Ray titles them ``ray::NAME``)."""
    pids = []
    for p in Path("/proc").iterdir():
        if p.name.isdigit():
            try:
                title = (p / "cmdline").read_bytes().split(b"\0", 1)[0]
            except OSError:
                continue
            if title == f"ray::{task}".encode():
                pids.append(int(p.name))
    return pids


#: The kill test's body, run in its own Python process (the Ray driver there): see the test.
_KILL_SCRIPT = textwrap.dedent(
    """
    import json, os, signal, sys, threading, time
    from pathlib import Path
    import ray
    sys.path.insert(0, sys.argv[3])
    from test_executors_ray import _cfg, _ray_workers_running
    from vamos_sim.data.collect import collect

    terrains, out = Path(sys.argv[1]), Path(sys.argv[2])
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    killed, stop = [], threading.Event()

    def killer():
        while not stop.is_set() and not killed:
            pids = _ray_workers_running("_shard_job")
            if pids:
                time.sleep(0.05)  # well inside the task (each runs ~0.3 s or more)
                try:
                    os.kill(pids[0], signal.SIGKILL)
                    killed.append(pids[0])
                except ProcessLookupError:
                    continue
            time.sleep(0.01)

    t = threading.Thread(target=killer, daemon=True)
    t.start()
    try:
        rep = collect(_cfg(terrains, out / "ray", executor="ray", per_terrain=8))
    finally:
        stop.set()
        t.join(timeout=10)
    ray.shutdown()
    print(json.dumps({"killed": len(killed), "shards_built": rep.shards_built}))
    """
)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_task_killed_mid_run_is_retried_nothing_duplicated_or_lost(
    terrains: Path, tmp_path: Path
) -> None:
    """SIGKILL the worker running a shard while it runs: Ray runs the task again, and the data
    set has every shard once, with the bytes of an uninterrupted local run.

    The Ray driver runs in a child process: killing a worker mid-task sometimes trips a check
    inside Ray 2.61's task manager ("Tried to complete task that was not pending", the race of
    ray-project/ray#54798), which aborts the driver process. In pytest's own process that
    killed the whole suite without a word; here a driver killed by a signal is run once more,
    and anything else fails the test."""
    for attempt in range(2):
        out = tmp_path / f"attempt{attempt}"
        run = subprocess.run(
            [
                sys.executable,
                "-c",
                _KILL_SCRIPT,
                str(terrains),
                str(out),
                str(Path(__file__).parent),
            ],
            capture_output=True,
            text=True,
            timeout=300,
        )
        if run.returncode >= 0:
            break
    assert run.returncode == 0, run.stdout + run.stderr
    report = json.loads(run.stdout.strip().splitlines()[-1])
    assert report["killed"] >= 1, "no running shard task was seen to kill"
    m = json.loads((out / "ray" / "manifest.json").read_text())
    files = [s["file"] for s in m["shards"]]
    assert m["complete"] and files == [f"shard_{i:05d}.npz" for i in range(5)]
    assert m["rows_done"] == m["rows_planned"] == 40 and report["shards_built"] == 5
    assert sorted(p.name for p in (out / "ray").iterdir()) == ["manifest.json", "run.json", *files]
    collect(_cfg(terrains, tmp_path / "local", per_terrain=8))
    assert _files(out / "ray") == _files(tmp_path / "local")


def test_workers_without_the_package_are_named(cluster: None, tmp_path: Path) -> None:
    """The start-up probe names a package the workers lack; a job whose module the workers
    cannot import fails with the module's name, not a traceback."""
    with pytest.raises(UserError, match=r"lack the package 'vamos-sim-not-installed'.*install"):
        check_workers(ray, "vamos-sim-not-installed")
    # A module only this process can import stands for a vamos_sim missing on the workers.
    (tmp_path / "only_here.py").write_text(
        textwrap.dedent(
            """
            def job(x):
                return x + 1
            """
        )
    )
    sys.path.insert(0, str(tmp_path))
    try:
        import only_here  # type: ignore[import-not-found]

        with make_executor("ray") as ex:
            with pytest.raises(UserError, match=r"cannot import 'only_here'.*every node"):
                list(ex.map_unordered(only_here.job, [1, 2]))
    finally:
        sys.path.remove(str(tmp_path))
        sys.modules.pop("only_here", None)


def test_unreachable_address_fails_fast_and_writes_nothing(terrains: Path, tmp_path: Path) -> None:
    """A fresh process (not connected to the module's cluster): port 1 of the loopback
    answers nothing, so the command fails in seconds with the address and `ray start --head`."""
    out = tmp_path / "never"
    for cmd in (
        ["collect", "--robot", "hound", "--terrains", str(terrains), "--out", str(out)],
        ["terrains", "generate", "--count", "2", "--out", str(out)],
    ):
        t0 = time.monotonic()
        r = subprocess.run(
            [str(CONSOLE), *cmd, "--executor", "ray", "--address", "127.0.0.1:1"],
            capture_output=True,
            text=True,
            timeout=120,
            check=False,
        )
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        assert r.returncode == 2, r.stderr
        assert len(lines) == 1 and "'127.0.0.1:1'" in lines[0], r.stderr
        assert "ray start --head" in lines[0], r.stderr
        assert time.monotonic() - t0 < 60
        assert not out.exists()
    r = subprocess.run(
        [str(CONSOLE), "collect", "--robot", "hound", "--terrains", str(terrains), "--out",
         str(out), "--address", "127.0.0.1:1"],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert r.returncode == 2 and "is for --executor ray" in r.stderr
