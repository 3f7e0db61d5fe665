"""Seeing it: rerun recordings read back with rerun's own reader, the figures as PNGs of the
expected size, and ``--rerun`` where no viewer can be spawned.

Tiny runs only: a one-terrain set at 0.1 m cells, 4 Hound rollouts per terrain, one closed-loop
run per mode with a short time-out, 3 PPO iterations on 4 environments.
"""

from __future__ import annotations

import contextlib
import json
import logging
import struct
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from vamos_sim import cli
from vamos_sim.terrain import TerrainSetConfig, generate_set
from vamos_sim.viz import figures
from vamos_sim.viz._session import viewer_unavailable


def _entities(rrd: Path) -> set[str]:
    """The entity paths of the recording in ``rrd``, as rerun's own reader sees them."""
    from rerun.chunk import RrdReader

    reader = RrdReader(rrd)
    assert reader.recordings(), "no recording in the file"
    return set(reader.store().schema().entity_paths())


def _columns(rrd: Path, entity: str) -> set[str]:
    from rerun.chunk import RrdReader

    schema = RrdReader(rrd).store().schema()
    return {c.name.removeprefix(f"{entity}:") for c in schema.columns_for(entity_path=entity)}


def _png_size(path: Path) -> tuple[int, int]:
    """(width, height) from a PNG's IHDR, after checking the signature."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    assert data[12:16] == b"IHDR"
    w, h = struct.unpack(">II", data[16:24])
    return int(w), int(h)


def _expected(name: str) -> tuple[int, int]:
    w, h = figures.FIGURE_SIZES[name]
    return round(w * figures.DPI), round(h * figures.DPI)


@pytest.fixture(scope="module")
def tiny_set(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two terrains (ramp, stairs), 10 m at 0.1 m cells."""
    out = tmp_path_factory.mktemp("viz") / "set"
    generate_set(
        TerrainSetConfig(
            out=out,
            count=2,
            seed=5,
            kinds=("ramp", "stairs"),
            cell_size=0.1,
            workers=1,
            progress=False,
        )
    )
    return out


@pytest.fixture(scope="module")
def collected(tiny_set: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, str]:
    """``vamos-sim collect --rerun-save``: (data set, recording, what it printed)."""
    d = tmp_path_factory.mktemp("collect")
    out, rrd = d / "hound", d / "collect.rrd"
    argv = ["collect", "--robot", "hound", "--terrains", str(tiny_set), "--out", str(out)]
    argv += ["--per-terrain", "8", "--workers", "1", "--no-progress", "--rerun-save", str(rrd)]
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert cli.main(argv) == 0
    return out, rrd, buf.getvalue()


@pytest.fixture(scope="module")
def bench_report(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A cross-embodiment report (Hound: 1 run per mode, 6 s; Spot with its shipped model taken
    away: not run) and the rerun recording of its runs."""
    from vamos_sim.nav.report import write_report
    from vamos_sim.nav.runner import observe
    from vamos_sim.viz import BenchRecorder, open_recording

    d = tmp_path_factory.mktemp("bench")
    rrd = d / "bench.rrd"
    rec = open_recording("test bench", spawn=False, save=rrd)
    assert rec is not None
    with rec, observe(BenchRecorder(rec.stream, camera_runs=1)), _without_model("spot", d):
        write_report(
            d / "report",
            runs=1,
            seed=0,
            force=False,
            timeout_s=6.0,
            which=(("cross-embodiment", "hound"), ("cross-embodiment", "spot")),
        )
    return d / "report", rrd


@contextlib.contextmanager
def _without_model(robot: str, tmp: Path) -> Iterator[None]:
    """Within the block, ``robot``'s shipped affordance model is missing (a robot before its
    model ships)."""
    from vamos_sim.robots import _registry

    old = _registry.get_robot(robot)
    _registry._ROBOTS[robot] = replace(old, affordance_model=tmp / "no_model")
    try:
        yield
    finally:
        _registry._ROBOTS[robot] = old


# -- rerun ------------------------------------------------------------------------------------


def test_terrain_recording_holds_the_mesh_and_affordance_layers(
    tiny_set: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rrd = tmp_path / "t.rrd"
    argv = ["terrains", "show", str(tiny_set), "--index", "1", "--rerun-save", str(rrd)]
    assert cli.main([*argv, "--affordance", "hound", "--out", str(tmp_path / "t.png")]) == 0
    assert f"wrote {rrd}" in capsys.readouterr().out
    names = _entities(rrd)
    assert "/world/terrain" in names
    assert {f"/world/affordance/heading_{d:03d}" for d in range(0, 360, 45)} <= names
    assert "/world/affordance/min_over_headings" in names
    cols = _columns(rrd, "/world/terrain")
    assert {"Mesh3D:vertex_positions", "Mesh3D:vertex_colors", "Mesh3D:triangle_indices"} <= cols
    assert _png_size(tmp_path / "t.png")[0] > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.png", "t.rrd"]  # no temporary left


def test_collect_recording_replays_the_rows_with_the_same_causes(
    collected: tuple[Path, Path, str],
) -> None:
    _, rrd, printed = collected
    assert "rerun: 16 rollouts on terrains [0, 1] recorded" in printed
    assert "ended otherwise" not in printed  # the replay gave every row's cause again
    names = _entities(rrd)
    assert {"/world/terrain", "/world/starts", "/world/bases"} <= names
    assert any(n.startswith("/world/rollouts/") for n in names)
    assert "LineStrips3D:colors" in _columns(rrd, next(n for n in names if "rollouts/" in n))


def test_bench_recording_holds_runs_candidates_scores_and_camera(
    bench_report: tuple[Path, Path],
) -> None:
    _, rrd = bench_report
    names = _entities(rrd)
    scene = "/world/cross_embodiment_hound"
    assert {f"{scene}/terrain", f"{scene}/goal", f"{scene}/affordance/heading_000"} <= names
    for mode in ("with", "without"):
        run = f"{scene}/{mode}/run_00"
        for part in ("base", "path", "candidates", "chosen", "scores", "camera"):
            assert f"{run}/{part}" in names, (run, part)
        for part in ("image", "goal", "candidates"):
            assert f"{run}/camera/{part}" in names, (run, part)
    assert "LineStrips3D:labels" in _columns(rrd, f"{scene}/with/run_00/candidates")
    assert "Pinhole:image_from_camera" in _columns(rrd, f"{scene}/with/run_00/camera")
    assert not any("spot" in n for n in names)  # Spot has no model: not run, not recorded


def test_rerun_without_a_display_says_so_and_the_job_still_runs(
    tiny_set: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    caplog: pytest.LogCaptureFixture,
) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.delenv("CI", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    assert "no display" in (viewer_unavailable() or "")
    png = tmp_path / "a.png"
    argv = ["terrains", "show", str(tiny_set), "--out", str(png), "--rerun"]
    assert cli.main(argv) == 0
    assert _png_size(png)[0] > 0
    warn = [r.getMessage() for r in caplog.records if "--rerun" in r.getMessage()]
    assert len(warn) == 1 and "cannot open the rerun viewer" in warn[0], warn
    assert "--rerun-save FILE.rrd" in warn[0]
    monkeypatch.setenv("CI", "true")
    assert "CI" in (viewer_unavailable() or "")


# -- figures ----------------------------------------------------------------------------------


def test_dataset_heat_map(collected: tuple[Path, Path, str], tmp_path: Path) -> None:
    data, _, _ = collected
    assert cli.main(["figures", "dataset", str(data)]) == 0
    png = data / figures.DATASET_PNG
    assert _png_size(png) == _expected(figures.DATASET_PNG)
    from vamos_sim.data import load_dataset

    kinds, rates = figures.success_by_kind_heading(dict(load_dataset(data).columns))
    assert kinds == ["ramp", "stairs"] and rates.shape == (2, 8)
    assert np.all(np.isnan(rates) | ((rates >= 0) & (rates <= 1)))
    # The figure is written by `figures dataset`, not by collect: a resumed collect keeps it,
    # and so does --force (new settings), which removes only collect's own files and says the
    # figure is stale (on a copy: the module's data set stays as it is).
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(data, copy)
    run = json.loads((data / "run.json").read_text())
    argv = ["collect", "--robot", "hound", "--terrains", run["terrain_set"]["path"], "--out"]
    argv += [str(copy), "--workers", "1", "--no-progress", "--quiet"]
    figure = (copy / figures.DATASET_PNG).read_bytes()
    assert cli.main([*argv, "--per-terrain", "8"]) == 0
    assert cli.main([*argv, "--per-terrain", "2", "--force"]) == 0
    assert (copy / figures.DATASET_PNG).read_bytes() == figure


def test_bench_table_and_path_choice_bars(bench_report: tuple[Path, Path]) -> None:
    report, _ = bench_report
    assert cli.main(["figures", "bench", str(report)]) == 0
    w, h = _png_size(report / figures.SUCCESS_TABLE_PNG)
    rows = 3  # hound with, hound without, spot not run
    assert (w, h) == (1100, round((0.6 + 0.28 * (rows + 1)) * figures.DPI))
    assert _png_size(report / figures.PATH_CHOICE_PNG) == _expected(figures.PATH_CHOICE_PNG)
    res = json.loads((report / "results.json").read_text())
    assert "error" in res["cross-embodiment/spot"]


def test_affordance_maps_side_by_side_say_which_model_is_missing(tmp_path: Path) -> None:
    out = tmp_path / "maps.png"
    with _without_model("spot", tmp_path):
        path, missing = figures.affordance_figure(out, ["spot", "hound"], terrain="stairs_ramp")
        assert path == out and list(missing) == ["spot"] and "train-affordance" in missing["spot"]
        assert _png_size(out) == (3 * 360, 640)
        from vamos_sim.errors import UserError

        with pytest.raises(UserError, match="no affordance model could be loaded"):
            figures.affordance_figure(tmp_path / "none.png", ["spot"])
    # Both shipped: the paper's figure, scene | Spot | Hound.
    path, missing = figures.affordance_figure(out, ["spot", "hound"], terrain="stairs_ramp")
    assert not missing and _png_size(out) == (3 * 360, 640)


def test_training_curves_of_an_affordance_model_and_a_policy_run(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.INFO, logger="vamos_sim")  # as the CLI: train.log gets INFO lines
    from vamos_sim.affordance.devdata import geometric_columns
    from vamos_sim.affordance.train import TrainConfig, build_examples, train_on_examples
    from vamos_sim.terrain import generate

    terrains = [generate(k, seed=i) for i, k in enumerate(("stairs", "ramp") * 2)]
    cols, ter = geometric_columns(terrains, 60, seed=0)
    cfg = TrainConfig(max_epochs=3, patience=3, hidden=(8,))
    res = train_on_examples(build_examples(cols, ter, cfg.crop), cfg, robot="hound")
    model = tmp_path / "model"
    res.model.save(model)
    from vamos_sim.outputs import write_json

    write_json(model / "metrics.json", {"metrics": res.metrics, "history": res.history})

    from vamos_sim.locomotion._cli import TrainPolicyConfig, run_train
    from vamos_sim.locomotion.config import (
        CommandConfig,
        CurriculumConfig,
        EnvConfig,
        PPOConfig,
        RandomizationConfig,
    )

    flat = CurriculumConfig(
        kinds=("rolling",), num_levels=1, tile_size_m=6.0, border_m=1.0, max_init_level=0
    )
    env = EnvConfig(
        num_envs=4,
        episode_s=0.4,
        num_threads=1,
        curriculum=flat,
        commands=CommandConfig(settle_s=0.2, zero_fraction=0.0),
        randomization=RandomizationConfig(num_buckets=1, push_vel=0.0, friction=(1.0, 1.0)),
    )
    run = tmp_path / "run"
    pcfg = TrainPolicyConfig(
        out=run,
        iterations=3,
        num_envs=4,
        num_threads=1,
        env=env,
        ppo=PPOConfig(num_steps_per_env=4),
        state_dir=tmp_path / "state",
    )
    assert run_train(replace(pcfg)) == 0
    hist = figures.policy_history((run / "train.log").read_text())
    assert hist["it"].tolist() == [1.0, 2.0, 3.0]
    assert cli.main(["figures", "training", str(model), str(run)]) == 0
    for d in (model, run):
        assert _png_size(d / figures.TRAINING_PNG) == _expected(figures.TRAINING_PNG)
    from vamos_sim.errors import UserError

    (tmp_path / "empty").mkdir()
    with pytest.raises(UserError, match="neither an affordance model"):
        figures.training_figure(tmp_path / "empty")
