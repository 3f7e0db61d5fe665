"""No command damages another command's output: ``--force`` on every other kind is refused.

Each command that writes an output directory is run with ``--force`` on a directory of every
other kind (a terrain set, a vlm-data set, a demo output, a made-up future kind, files of your
own, a directory made by an older vlm-data with no format in its manifest, a file). It must exit
2 with one line naming what is there, and leave every byte (and every name) untouched.
``test_every_out_force_command_refuses_foreign_outputs`` covers commands added to
``COMMANDS`` later, when ``--out DIR --force`` is all they need.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import os
import socket
import typing
from pathlib import Path

import pytest

from vamos_sim import _lock, cli
from vamos_sim.outputs import LOCK_NAME, write_manifest
from vamos_sim.planner.vlm_data import FORMAT as VLM_FORMAT
from vamos_sim.planner.vlm_data import VlmDataConfig
from vamos_sim.planner.vlm_data import run as vlm_run
from vamos_sim.terrain import TerrainSetConfig, generate_set
from vamos_sim.terrain._sets import MANIFEST_FORMAT as SET_FORMAT
from vamos_sim.viz._cli_probe import FORMAT as PROBE_FORMAT

#: Command line (after ``--out DIR``) of each command that writes a directory, small and fast.
COMMANDS = {
    "terrains generate": ["--count", "1", "--kinds", "ramp", "--workers", "1", "--no-progress"],
    "vlm-data": ["--source", "unicycle", "--terrains", "1", "--trajectories-per-terrain", "1"],
    "demo": ["--count", "1", "--rollouts-per-terrain", "0", "--no-progress"],
}
OWN = {"terrains generate": SET_FORMAT, "vlm-data": VLM_FORMAT, "demo": "vamos-sim demo"}
#: The demo owns its ``out`` (no --force: it always reuses its own output).
FORCE = {"terrains generate": ["--force"], "vlm-data": ["--force"], "demo": []}


def _snapshot(root: Path) -> dict[str, bytes | None]:
    if root.is_file():
        return {"": root.read_bytes()}
    return {
        str(p.relative_to(root)): (p.read_bytes() if p.is_file() else None)
        for p in sorted(root.rglob("*"))
    }


@pytest.fixture(scope="module")
def outputs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One directory of every kind of output (and a file), made once."""
    root = tmp_path_factory.mktemp("kinds")
    made: dict[str, Path] = {}
    made[SET_FORMAT] = root / "set"
    generate_set(
        TerrainSetConfig(out=made[SET_FORMAT], count=1, kinds=("ramp",), workers=1, progress=False)
    )
    made[VLM_FORMAT] = root / "vlm"
    vlm_run(
        VlmDataConfig(out=made[VLM_FORMAT], source="unicycle", terrains=1, images=False, seed=3)
    )
    made[PROBE_FORMAT] = probe = root / "probe"
    probe.mkdir()
    write_manifest(probe, PROBE_FORMAT, 1, complete=True, settings={"robot": "hound"})
    (probe / "report.json").write_text("{}")
    made["vamos-sim demo"] = demo = root / "demo"
    demo.mkdir()
    write_manifest(demo, "vamos-sim demo", 1)
    (demo / "labels.json").write_text("{}")
    made["future kind"] = future = root / "future"
    future.mkdir()
    write_manifest(future, "vamos-sim affordance model", 1, complete=True)
    (future / "model.onnx").write_bytes(b"weights")
    (future / "shard_00000.npz").write_bytes(b"same name as a terrain shard")
    (future / "data.jsonl").write_text("{}\n")
    made["your files"] = mine = root / "mine"
    (mine / "trajectories").mkdir(parents=True)
    (mine / "trajectories" / "terrain_0000.npz").write_bytes(b"mine")
    (mine / "shard_00000.npz").write_bytes(b"mine")
    (mine / "settings.json").write_text("{}")
    made["old vlm-data"] = old = root / "old_vlm"
    old.mkdir()
    (old / "settings.json").write_text("{}")
    (old / "manifest.json").write_text(json.dumps({"complete": True, "records": 3}))
    (old / "data.jsonl").write_text("{}\n")
    made["a file"] = root / "file.txt"
    made["a file"].write_text("a file")
    return made


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_force_never_touches_another_kind(
    command: str, outputs: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    for kind, path in outputs.items():
        if kind == OWN[command]:
            continue
        before = _snapshot(path)
        code = cli.main([*command.split(), "--out", str(path), *COMMANDS[command], *FORCE[command]])
        err = capsys.readouterr().err
        lines = [ln for ln in err.splitlines() if "error:" in ln]
        assert code == 2, (kind, err)
        assert len(lines) == 1 and "Traceback" not in err, err
        assert str(path) in lines[0], lines[0]
        if kind not in ("a file", "your files", "old vlm-data"):
            assert kind.removeprefix("future kind") in lines[0] or "affordance" in lines[0]
        assert _snapshot(path) == before, f"{command} --force changed {kind}"


def test_force_replaces_its_own_kind(
    outputs: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "set"
    argv = ["terrains", "generate", "--out", str(out), *COMMANDS["terrains generate"]]
    assert cli.main(argv) == 0
    (out / "notes.txt").write_text("mine")
    assert cli.main([*argv[:-1], "--seed", "9", "--no-progress"]) == 2  # other settings
    assert cli.main([*argv, "--seed", "9", "--force"]) == 0
    assert (out / "notes.txt").read_text() == "mine"
    capsys.readouterr()


def _out_force_commands() -> dict[str, list[str]]:
    """Commands whose config has ``out`` and ``force``, with a value for every other required
    field: ``robot`` -> hound, a path -> the terrain set (a valid input where a set is wanted;
    elsewhere refused as an input, which must not touch ``--out`` either)."""
    found = {}
    for name, (module, cfg_name, _, _) in sorted(cli.COMMANDS.items()):
        try:
            cfg_type = getattr(importlib.import_module(module), cfg_name)
        except ImportError:  # an optional extra that is not installed
            continue
        hints = typing.get_type_hints(cfg_type)
        fields = {f.name: f for f in dataclasses.fields(cfg_type)}
        if not {"out", "force"} <= set(fields):
            continue
        extra: list[str] = []
        for n, f in fields.items():
            if n == "out" or f.default is not dataclasses.MISSING:
                continue
            if f.default_factory is not dataclasses.MISSING:
                continue
            flag = f"--{n.replace('_', '-')}"
            if n == "robot":
                extra += [flag, "hound"]
            elif hints[n] is Path:
                extra += [flag, "SET"]
            else:
                break  # a required option this test cannot fill in
        else:
            found[name] = extra
    return found


@pytest.mark.timeout(300)
@pytest.mark.parametrize("command", sorted(_out_force_commands()))
def test_every_out_force_command_refuses_foreign_outputs(
    command: str, outputs: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    extra = [str(outputs[SET_FORMAT]) if a == "SET" else a for a in _out_force_commands()[command]]
    for kind in ("your files", "old vlm-data", "future kind", "a file", SET_FORMAT, VLM_FORMAT):
        path = outputs[kind]
        if command == "terrains generate" and kind == SET_FORMAT:
            continue  # its own kind
        if command == "vlm-data" and kind == VLM_FORMAT:
            continue
        before = _snapshot(path)
        code = cli.main([*command.split(), *extra, "--out", str(path), "--force"])
        err = capsys.readouterr().err
        assert code == 2 and "Traceback" not in err, (kind, err)
        assert _snapshot(path) == before, f"{command} --force changed {kind}"


@pytest.mark.parametrize("command", ["terrains generate", "vlm-data"])
def test_force_into_an_output_being_written_removes_nothing(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The writer lock comes before ``--force`` removes anything: an output a live writer holds
    (here this process, by its lock file) is refused in one line naming that writer's command,
    every byte left as it was."""
    out = tmp_path / "out"
    if command == "vlm-data":
        vlm_run(VlmDataConfig(out=out, source="unicycle", terrains=1, images=False, seed=3))
        argv = ["vlm-data", "--out", str(out), "--source", "unicycle", "--terrains", "1"]
        argv += ["--no-images"]
    else:
        argv = ["terrains", "generate", "--out", str(out), *COMMANDS[command]]
        assert cli.main(argv) == 0
    holder = {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "started": "now",
        "proc_start": _lock._proc_start(os.getpid()),
        "command": f"vamos-sim {command}",
    }
    (out / LOCK_NAME).write_text(json.dumps(holder))
    before = _snapshot(out)
    capsys.readouterr()
    code = cli.main([*argv, "--seed", "9", "--force"])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if "error:" in ln]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert f"being written by another `vamos-sim {command}` (pid {os.getpid()}" in lines[0]
    assert _snapshot(out) == before
