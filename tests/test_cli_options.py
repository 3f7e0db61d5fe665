"""Options the user gives are used or refused: an option that does nothing with the others given is
a one-line error (exit 2, nothing written), and a path that is not what a command wants is named
for what it is, once."""

from __future__ import annotations

from pathlib import Path

import pytest

from vamos_sim import cli


def _one_line(capsys: pytest.CaptureFixture[str], code: int, *fragments: str) -> str:
    printed = capsys.readouterr()
    assert code == 2, printed
    lines = [ln for ln in printed.err.splitlines() if not ln.startswith(("INFO ", "DEBUG "))]
    assert len(lines) == 1 and "Traceback" not in printed.err, printed.err
    for f in fragments:
        assert f in lines[0], lines[0]
    assert printed.out == ""
    return lines[0]


@pytest.mark.parametrize(
    ("args", "fragments"),
    [
        (["bench", "--scenario", "cross-embodiment", "--out", "OUT"], ["--out belongs to --all"]),
        (["bench", "--scenario", "cross-embodiment", "--force"], ["--force belongs to --all"]),
        (["bench", "--all", "--out", "OUT", "--json"], ["--json does nothing with --all"]),
        (["bench", "--all", "--out", "OUT", "--robot", "spot"], ["--robot spot", "with --all"]),
        (["bench", "--all", "--out", "OUT", "--affordance", "m"], ["--affordance m", "--all"]),
        (
            ["bench", "--scenario", "cross-embodiment", "--rerun-camera-runs", "5"],
            ["--rerun-camera-runs 5 does nothing without --rerun"],
        ),
        (
            ["terrains", "show", "SET", "--out", "OUT.png", "--affordance", "hound"],
            ["--affordance hound", "rerun recording only", "--rerun"],
        ),
        (
            ["collect", "--robot", "hound", "--terrains", "SET", "--out", "OUT"],
            ["--rerun-terrains 2 does nothing without --rerun"],
        ),
        (
            ["affordance-map", "--out", "OUT.png", "--seed", "3"],
            ["--seed 3 is for a generator kind", "'stairs_ramp' is a scene"],
        ),
        (
            ["affordance-map", "--out", "OUT.png", "--terrain", "SET", "--seed", "3"],
            ["--seed 3", "is a terrain-set directory", "--index"],
        ),
        (
            ["figures", "affordance", "--out", "OUT.png", "--terrain", "stairs", "--index", "2"],
            ["--index 2 is for a terrain-set directory", "'stairs' is a generator kind"],
        ),
        (
            ["vlm-data", "--out", "OUT", "--unicycle-speed-mps", "2"],
            ["--unicycle-speed-mps 2.0 is for --source 'unicycle' alone", "'pursuit'"],
        ),
        (
            ["vlm-data", "--out", "OUT", "--source", "rollouts", "--pursuit-max-curvature", "0.2"],
            ["--pursuit-max-curvature 0.2 is for --source 'pursuit' alone"],
        ),
        (
            ["vlm-data", "--out", "OUT", "--source", "unicycle", "--robot", "spot"],
            ["--robot 'spot' does nothing with --source 'unicycle'", "--source rollouts"],
        ),
    ],
)
def test_an_option_that_would_do_nothing_is_an_error(
    args: list[str],
    fragments: list[str],
    tmp_path: Path,
    tiny_set: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.chdir(tmp_path)
    subst = {"SET": str(tiny_set)}
    argv = [subst.get(a, a) for a in args]
    if argv[0] == "collect":
        argv += ["--rerun-terrains", "2"]
    _one_line(capsys, cli.main(argv), *[subst.get(f, f) for f in fragments])
    assert not list(tmp_path.iterdir())  # refused before anything was written


def test_paths_are_named_for_what_they_are_and_said_once(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    nowhere = str(tmp_path / "no" / "such" / "dir")
    line = _one_line(
        capsys,
        cli.main(["bench", "--scenario", "cross-embodiment", "--affordance", nowhere]),
        f"no affordance model at {nowhere!r}: it does not exist",
        "train-affordance --robot hound --data DIR --out DIR",
    )
    assert f"--robot {nowhere}" not in line
    _one_line(
        capsys,
        cli.main(["figures", "bench", nowhere]),
        f"no benchmark report at {nowhere!r}: it does not exist",
    )
    assert "results.json" not in capsys.readouterr().err
    _one_line(capsys, cli.main(["figures", "training", nowhere]), f"{nowhere!r}: it does not exist")
    # Every model missing: the error alone, not a warning saying it first.
    out = str(tmp_path / "a.png")
    line = _one_line(
        capsys, cli.main(["figures", "affordance", "--model", "robodog", "--out", out])
    )
    assert line.count("no affordance model at 'robodog'") == 1
    assert "is not a registered robot (spot, hound" in line


def test_a_terrain_sets_manifest_given_for_the_set_names_its_directory(
    tiny_set: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    manifest = str(tiny_set / "manifest.json")
    fix = f"{manifest!r} is a terrain set's manifest, not the set; give its directory"
    png = str(tmp_path / "a.png")
    for argv in (
        ["terrains", "show", manifest, "--out", png],
        ["terrains", "sheet", manifest, "--out", png],
        ["collect", "--robot", "hound", "--terrains", manifest, "--out", str(tmp_path / "d")],
    ):
        line = _one_line(capsys, cli.main(argv), fix, repr(str(tiny_set)))
        assert "not a directory" not in line
    assert not list(tmp_path.iterdir())
