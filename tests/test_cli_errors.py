"""Every command, given bad arguments, says what is wrong in one line and exits 2: no traceback.

Commands are driven in-process through ``vamos_sim.cli.main`` (what the console script runs).
``test_every_command_rejects_bad_options`` iterates over ``COMMANDS``, so a command added later
is checked for free.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from vamos_sim import cli
from vamos_sim._cli_errors import condense_tyro, guarded
from vamos_sim.errors import UserError


def _run(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str]:
    code = cli.main(list(args))
    err = capsys.readouterr().err
    return code, err


def _assert_one_line(code: int, err: str, *fragments: str, status: int = 2) -> None:
    assert code == status, err
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith(("INFO ", "DEBUG "))]
    assert len(lines) == 1, err
    for f in fragments:
        assert f in lines[0], lines[0]


@pytest.mark.parametrize("name", sorted(cli.COMMANDS))
def test_every_command_rejects_bad_options(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    code, err = _run(capsys, *name.split(), "--no-such-option", "7")
    _assert_one_line(code, err, f"vamos-sim {name}: error:", "--help")


@pytest.mark.parametrize("name", sorted(cli.COMMANDS))
def test_every_command_has_help(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main([*name.split(), "--help"]) == 0
    assert "usage" in capsys.readouterr().out.lower()


def test_groups_and_unknown_commands(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["terrains"]) == 0
    out = capsys.readouterr().out
    assert "terrains generate" in out and "terrains show" in out and "vlm-data" not in out
    code, err = _run(capsys, "terrains", "nope")
    _assert_one_line(code, err, "unknown command 'terrains nope'", "terrains generate")
    code, err = _run(capsys, "nope")
    _assert_one_line(code, err, "unknown command 'nope'", "vlm-data")
    assert cli.main([]) == 0 and "vlm-data" in capsys.readouterr().out


TRAIN = ["--robot", "hound", "--data", "D", "--out", "OUT"]


@pytest.mark.parametrize(
    ("args", "fragments"),
    [
        (["terrains", "generate", "--count", "abc", "--out", "x"], ["--count", "'abc'", "INT"]),
        (["terrains", "generate", "--count", "0", "--out", "OUT"], ["count", "got 0"]),
        (["terrains", "generate", "--seed", "-1", "--out", "OUT"], ["seed", "got -1"]),
        (["terrains", "generate", "--kinds", "lava", "--out", "OUT"], ["lava"]),
        (["terrains", "generate", "--preset", "nope", "--out", "OUT"], ["nope", "presets"]),
        (["terrains", "generate", "--out", "FILE"], ["is a file"]),
        (["terrains", "show"], ["missing", "PATH"]),
        (["terrains", "show", "SET"], ["--out", "--rerun-save"]),
        (["terrains", "show", "SET", "--rerun-save", "x.png"], ["x.png", ".rrd"]),
        (["terrains", "show", "FILE", "--out", "a.png"], ["FILE", "is a file, not a terrain"]),
        (["terrains", "show", "EMPTY", "--out", "a.png"], ["no terrain set"]),
        (["terrains", "show", "SET", "--out", "a.png", "--index", "-1"], ["-1", "0..0"]),
        (["terrains", "show", "SET", "--out", "a.png", "--index", "5"], ["5", "0..0"]),
        (["terrains", "sheet", "SET", "--out", "a.png", "--indices"], ["--indices", "at least"]),
        (["terrains", "sheet", "SET", "--out", "a.png", "--ncols", "0"], ["ncols", "0"]),
        (["terrains", "export", "SET", "--out", "a.xyz"], [".xyz", ".obj"]),
        (["vlm-data", "--out", "FILE"], ["is a file"]),
        (["vlm-data", "--out", "OUT", "--terrains", "0"], ["terrains", "got 0"]),
        (["vlm-data", "--out", "OUT", "--seed", "-1"], ["seed", "got -1"]),
        (["vlm-data", "--out", "OUT", "--terrains", "x"], ["--terrains", "'x'"]),
        (["vlm-data", "--out", "OUT", "--source", "nope"], ["'nope'", "pursuit"]),
        (["vlm-data", "--out", "OUT", "--robot", "spot"], ["pursuit", "rollouts"]),
        (["vlm-data", "--out", "SET"], ["terrain set", "--out"]),
        (["demo", "--out", "FILE"], ["FILE"]),
        (["scenario", "export", "nope", "--out", "a.json"], ["unknown scenario 'nope'", "valid"]),
        (["scenario", "export", "courses", "--out", "a.json"], ["'courses' is a suite"]),
        (
            ["scenario", "export", "course-long", "--out", "OUT"],
            ["'OUT' must be", "ending in .json"],
        ),
        (["scenario", "export", "course-long", "--out", "FILE"], ["ending in .json"]),
        (
            ["scenario", "export", "course-long", "--seed", "-1", "--out", "a.json"],
            ["--seed must be an integer >= 0, got -1"],
        ),
        (["scenario", "export", "--out", "a.json"], ["missing", "NAME"]),
        (["bench", "--scenario", "nope.json"], ["scenario file 'nope.json': no such file"]),
        # A config's own checks name the option typed and its valid range, not the field.
        (
            ["vlm-data", "--out", "OUT", "--trajectories-per-terrain", "0"],
            ["--trajectories-per-terrain must be a whole number >= 1, got 0"],
        ),
        (["vlm-data", "--out", "OUT", "--labels.k", "1"], ["--labels.k must be", ">= 2"]),
        (
            ["bench", "--scenario", "cross-embodiment", "--timeout-s", "-1"],
            ["--timeout-s must be a number > 0 (seconds), got -1.0"],
        ),
        (
            ["train-affordance", *TRAIN, "--max-epochs", "0"],
            ["--max-epochs must be an integer >= 1, got 0"],
        ),
        (
            ["train-affordance", *TRAIN, "--batch-size", "0"],
            ["--batch-size must be an integer >= 2"],
        ),
        (
            ["train-affordance", *TRAIN, "--val-fraction", "1.5"],
            ["--val-fraction must be a share in [0, 1), got 1.5"],
        ),
        (
            ["train-affordance", *TRAIN, "--val-fraction", "0.5", "--test-fraction", "0.5"],
            ["--val-fraction + --test-fraction must be < 1"],
        ),
        (["train-affordance", *TRAIN, "--lr", "-1"], ["--lr must be a number > 0, got -1.0"]),
        (["train-affordance", *TRAIN, "--teachers", "-1"], ["--teachers must be an integer >= 0"]),
        (
            ["train-affordance", *TRAIN, "--known-min", "0.95"],
            ["--known-min", "--known-full (0.9)"],
        ),
    ],
)
def test_bad_values_are_one_line(
    args: list[str],
    fragments: list[str],
    tmp_path: Path,
    tiny_set: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "FILE").write_text("not json")
    (tmp_path / "EMPTY").mkdir()
    subst = {"FILE": str(tmp_path / "FILE"), "SET": str(tiny_set), "EMPTY": str(tmp_path / "EMPTY")}
    code, err = _run(capsys, *[subst.get(a, a) for a in args])
    _assert_one_line(code, err, "error:", *[subst.get(f, f) for f in fragments])
    assert not (tmp_path / "OUT").exists()  # refused before anything was written
    assert "Config(" not in err and len(err) < 300, err  # no dump of a config


def test_internal_errors_and_debug(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    def bug() -> int:
        raise TypeError("unsupported operand")

    def bad() -> int:
        raise UserError("--x 3 is too big; give at most 2")

    monkeypatch.delenv("VAMOS_SIM_DEBUG", raising=False)
    assert guarded("vamos-sim t", bad) == 2
    assert capsys.readouterr().err == "vamos-sim t: error: --x 3 is too big; give at most 2\n"
    assert guarded("vamos-sim t", bug) == 1
    err = capsys.readouterr().err
    assert "internal error: TypeError: unsupported operand" in err and "VAMOS_SIM_DEBUG" in err
    monkeypatch.setenv("VAMOS_SIM_DEBUG", "1")
    with pytest.raises(UserError):
        guarded("vamos-sim t", bad)


def test_condense_tyro_box() -> None:
    box = "\n".join(
        [
            "╭─ Required options ─────────────╮",
            "│ Missing from vamos-sim x:      │",
            "│     --out PATH                 │",
            "│         Output dir. (required) │",
            "│ ────────────────────────────── │",
            "│ For full helptext, run:        │",
            "╰────────────────────────────────╯",
        ]
    )
    assert condense_tyro(box, "vamos-sim x") == (
        "missing --out PATH (`vamos-sim x --help` lists the options)"
    )


@pytest.mark.parametrize(
    ("preset", "fragment"),
    [
        ({"cell_size": "0.05"}, "cell_size must be a positive number of metres, got '0.05'"),
        ({"difficulty": "0.5"}, "difficulty must be a number in [0, 1], got '0.5'"),
        ({"kinds": "ramp"}, "kinds must be a list of kind names, got the string 'ramp'"),
        ({"count": "3"}, "count must be a whole number >= 1"),
    ],
)
def test_wrongly_typed_preset_values_are_named(
    preset: dict,
    fragment: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "p.json").write_text(json.dumps(preset))
    code, err = _run(capsys, "terrains", "generate", "--out", "o", "--preset", "p.json")
    _assert_one_line(code, err, fragment)


@pytest.mark.parametrize(
    ("override", "fragment"),
    [
        ({"size_x": "10"}, "StairsConfig.size_x must be a number, got '10'"),
        ({"cell_size": "0.05"}, "StairsConfig.cell_size must be a number, got '0.05'"),
        ({"size_y": True}, "StairsConfig.size_y must be a number, got True"),
    ],
)
def test_wrongly_typed_generator_overrides_are_value_errors(override: dict, fragment: str) -> None:
    from vamos_sim.terrain import generate

    with pytest.raises(ValueError, match=re.escape(fragment)):
        generate("stairs", seed=0, **override)


def test_load_set_of_a_non_json_file_names_it(tmp_path: Path) -> None:
    from vamos_sim.terrain import load_set

    (tmp_path / "x.txt").write_text("hello")
    with pytest.raises(ValueError, match=r"x\.txt' is a file, not a terrain set; give the dir"):
        load_set(tmp_path / "x.txt")
    (tmp_path / "manifest.json").write_text("{")
    with pytest.raises(ValueError, match=r"is not a terrain set: .* is not a JSON manifest"):
        load_set(tmp_path)
