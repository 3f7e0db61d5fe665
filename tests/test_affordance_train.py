"""Affordance training: metrics by hand, labels and the split, a real learning test, the command.

The learning test uses ``devdata.geometric_columns``: generated terrains labelled by a known
geometric rule (no physics), so it runs in seconds and has a ground truth to beat.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from vamos_sim import cli
from vamos_sim.affordance import load, model_dir
from vamos_sim.affordance._calibration import calibrate, fit_temperature, nll, prior_offset
from vamos_sim.affordance.devdata import geometric_columns, geometric_success
from vamos_sim.affordance.metrics import brier, calibration_error, report, roc_auc, summary
from vamos_sim.affordance.train import (
    TrainConfig,
    _fit,
    build_examples,
    labelled_rows,
    split_terrains,
    train_affordance,
)
from vamos_sim.terrain import PAPER_KINDS, Terrain, generate

FAST = TrainConfig(max_epochs=15, patience=4, hidden=(32, 32))


def test_metrics_hand_worked() -> None:
    y = np.array([True, True, False, False])
    p = np.array([0.9, 0.4, 0.6, 0.1])
    # Success/failure pairs ordered right: (0.9, 0.6), (0.9, 0.1), (0.4, 0.1); wrong: (0.4, 0.6).
    assert roc_auc(y, p) == pytest.approx(0.75)
    assert roc_auc(y, np.full(4, 0.3)) == pytest.approx(0.5)  # ties count a half
    assert math.isnan(roc_auc(np.ones(3, bool), np.ones(3)))
    assert brier(y, p) == pytest.approx((0.01 + 0.36 + 0.36 + 0.01) / 4)
    # Each score alone in its bin: |0.9 - 1|, |0.4 - 1|, |0.6 - 0|, |0.1 - 0|, a quarter each.
    assert calibration_error(y, p) == pytest.approx(0.35)
    s = summary(y, p)
    assert s["accuracy"] == pytest.approx(0.5) and s["balanced_accuracy"] == pytest.approx(0.5)
    y2 = np.array([True, True, True, False])
    p2 = np.array([0.9, 0.8, 0.7, 0.8])  # accuracy 3/4; recalls 1 and 0 -> balanced 0.5
    s2 = summary(y2, p2)
    assert s2["accuracy"] == pytest.approx(0.75) and s2["balanced_accuracy"] == pytest.approx(0.5)
    r = report(y, p, ["a", "a", "b", "b"])
    assert set(r["per_kind"]) == {"a", "b"} and r["per_kind"]["a"]["n"] == 2


def test_calibration_hand_worked_and_a_known_temperature_recovered() -> None:
    assert prior_offset(0.8) == pytest.approx(math.log(4.0))  # odds 0.8 / 0.2
    assert prior_offset(1.0) == pytest.approx(math.log((1 - 1e-4) / 1e-4))  # clipped, finite
    y = np.array([True, False])
    assert nll(np.zeros(2), np.ones(2), y) == pytest.approx(math.log(2.0))
    # A gate of 0.5 on a success at logit 0: p = 0.25; on a failure: 1 - 0.25.
    assert nll(np.zeros(2), np.full(2, 0.5), y) == pytest.approx(
        -(math.log(0.25) + math.log(0.75)) / 2
    )
    # Labels drawn from sigmoid(z / 2 + 0.5): the fit finds T = 2 given the offset 0.5.
    rng = np.random.default_rng(0)
    z = rng.normal(0.0, 4.0, 200_000)
    labels = rng.random(len(z)) < 1.0 / (1.0 + np.exp(-(z / 2.0 + 0.5)))
    gate = np.ones(len(z))
    assert fit_temperature(z, gate, labels, offset=0.5) == pytest.approx(2.0, abs=0.03)
    # calibrate: the offset is the training prior's log odds, T fitted on "val", ECE reported on
    # every split, better after than before.
    half = len(z) // 2
    cal = calibrate(
        {
            "val": (z[:half], gate[:half], labels[:half]),
            "test": (z[half:], gate[half:], labels[half:]),
        },
        success_rate=1.0 / (1.0 + math.exp(-0.5)),
    )
    assert cal.offset == pytest.approx(0.5) and cal.temperature == pytest.approx(2.0, abs=0.05)
    assert cal.fit["fitted_on"] == "val" and cal.fit["ece_bins"] == 15
    for split in ("val", "test"):
        e = cal.fit["ece"][split]
        assert e["calibrated"] < 0.01 < e["uncalibrated"], e
    one_class = calibrate({"val": (z[:10], gate[:10], np.ones(10, bool))}, success_rate=0.9)
    assert one_class.identity and one_class.fit["fitted_on"] is None


def _columns(n: int = 8) -> dict[str, np.ndarray]:
    return {
        "terrain_index": np.array([0, 0, 1, 1, 2, 2, 3, 3])[:n],
        "kind": np.array(["stairs"] * 4 + ["ramp"] * 4)[:n],
        "x": np.full(n, 2.0),
        "y": np.full(n, 2.0),
        "heading": np.zeros(n),
        "success": np.array([1, 0, 1, 0, 1, 0, 0, 0], bool)[:n],
        "valid": np.array([1, 1, 1, 0, 1, 1, 1, 1], bool)[:n],
        "cause": np.array(
            ["timeout", "wall", "timeout", "invalid", "timeout", "off_map", "start_fall", "fall"]
        )[:n],
        "returns": np.array([0, -0.5, 0, np.nan, 0, -1, -1, -0.9])[:n],
    }


def test_labelled_rows_and_start_fall() -> None:
    cols = _columns()
    assert labelled_rows(cols, "exclude").tolist() == [1, 1, 1, 0, 1, 0, 0, 1]
    assert labelled_rows(cols, "negative").tolist() == [1, 1, 1, 0, 1, 0, 1, 1]
    with pytest.raises(ValueError, match="no column"):
        labelled_rows({"x": np.zeros(1)}, "exclude")
    flat = Terrain(heights=np.zeros((80, 80), np.float32), cell_size=0.05)
    ex = build_examples(cols, lambda i: flat, FAST.crop, start_fall="negative")
    assert ex.row.tolist() == [0, 1, 2, 4, 6, 7]
    np.testing.assert_allclose(ex.target, [1.0, 0.5, 1.0, 1.0, 0.0, 0.1], atol=1e-6)
    assert ex.success.tolist() == [True, False, True, True, False, False]


def test_split_is_by_terrain_and_stratified() -> None:
    t = np.repeat(np.arange(40), 5)
    k = np.array([PAPER_KINDS[i % 5] for i in range(40)])[t]
    s = split_terrains(t, k, TrainConfig(seed=3))
    sets = [set(v.tolist()) for v in s.values()]
    assert (
        sets[0].isdisjoint(sets[1]) and sets[0].isdisjoint(sets[2]) and sets[1].isdisjoint(sets[2])
    )
    assert set().union(*sets) == set(range(40))
    for part in ("val", "test"):  # 8 terrains a kind: round(8 * 0.15) = 1 of each kind
        assert sorted(k[np.isin(t, s[part])][::5].tolist()) == sorted(PAPER_KINDS)
    assert {k: v.tolist() for k, v in s.items()} == {
        k: v.tolist() for k, v in split_terrains(t, k, TrainConfig(seed=3)).items()
    }


def test_geometric_rule_hand_worked() -> None:
    x = (np.arange(100) + 0.5) * 0.1
    step = Terrain(
        heights=np.tile(np.where(x > 5.0, 0.1, 0.0), (40, 1)).astype(np.float32), cell_size=0.1
    )
    ok = geometric_success(
        step, np.array([[3.0, 2.0], [3.0, 2.0], [1.0, 2.0]]), np.array([0.0, math.pi, 0.0])
    )
    assert ok.tolist() == [False, True, True]  # towards the step within 3 m; away; too far


@pytest.fixture(scope="module")
def learned() -> Any:
    terrains = [generate(k, seed=s) for s in range(4) for k in PAPER_KINDS]
    cols, terrain = geometric_columns(terrains, 300, seed=0, max_rise_m=0.06)
    return cols, terrain, train_affordance(cols, terrain, FAST, robot="hound")


def test_learning_happens_on_held_out_terrains(learned: Any) -> None:
    _cols, _, result = learned
    test = result.metrics["test"]
    assert result.metrics["rows"] == {"train": 3000, "val": 1500, "test": 1500}
    assert set(result.split["test"]).isdisjoint(result.split["train"])
    assert set(test["per_kind"]) == set(PAPER_KINDS)
    assert test["all"]["roc_auc"] >= 0.75, test["all"]  # 0.83 when written
    # Within a kind, where knowing the kind alone ranks nothing (ROC-AUC 0.5), the model ranks
    # by the geometry it sees (kinds whose test terrain holds both labels).
    per_kind = [v["roc_auc"] for v in test["per_kind"].values() if v["roc_auc"] is not None]
    per_kind = [a for a in per_kind if not math.isnan(a)]
    assert len(per_kind) >= 3 and np.mean(per_kind) >= 0.85, test["per_kind"]  # 0.92 when written
    assert result.history[0]["train_loss"] > result.history[-1]["train_loss"]


def test_same_seed_same_model(learned: Any) -> None:
    cols, terrain, _result = learned
    cfg = dataclasses.replace(FAST, max_epochs=2)
    a = train_affordance(cols, terrain, cfg, robot="hound").model.net.to_arrays()
    b = train_affordance(cols, terrain, cfg, robot="hound").model.net.to_arrays()
    assert all(np.array_equal(a[k], b[k]) for k in a)
    reg = train_affordance(
        cols, terrain, dataclasses.replace(cfg, objective="regression"), robot="hound"
    )
    assert 0.0 <= reg.metrics["test"]["all"]["brier"] <= 1.0


def test_distilled_student_learns_its_teachers_targets(learned: Any) -> None:
    """With a teacher, the labels pick the batches but the targets are the teacher's: against a
    teacher that says 0.8 everywhere the training loss falls to the entropy of 0.8 (0.500), the
    least any model can reach on those targets; on the labels it ends elsewhere."""
    cols, terrain, _result = learned
    ex = build_examples(cols, terrain, FAST.crop, start_fall="exclude")
    split = split_terrains(ex.terrain, ex.kind, FAST)
    tr, va = (ex.take(np.isin(ex.terrain, split[k])) for k in ("train", "val"))

    class Constant(torch.nn.Module):
        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return torch.full((x.shape[0],), math.log(0.8 / 0.2))

    cfg = dataclasses.replace(FAST, max_epochs=8, patience=8)
    entropy = -(0.8 * math.log(0.8) + 0.2 * math.log(0.2))
    _, taught = _fit(tr, va, cfg, Constant())
    _, labelled = _fit(tr, va, cfg)
    assert abs(taught[-1]["train_loss"] - entropy) < 0.015, (taught[-1], labelled[-1])
    assert abs(labelled[-1]["train_loss"] - entropy) > 0.05, labelled[-1]  # 0.58 when written


def test_teachers_are_reported_and_the_student_is_one_plain_model(learned: Any) -> None:
    cols, terrain, _result = learned
    cfg = dataclasses.replace(FAST, max_epochs=2)
    plain = train_affordance(cols, terrain, cfg, robot="hound")
    distilled = train_affordance(cols, terrain, dataclasses.replace(cfg, teachers=2), robot="hound")
    t = distilled.metrics["teachers"]
    assert len(t["val"]["roc_auc"]) == len(t["test"]["roc_auc"]) == 2
    assert 0.5 < t["test"]["ensemble_roc_auc"] <= 1.0
    assert "teachers" not in plain.metrics
    a, b = plain.model.net.to_arrays(), distilled.model.net.to_arrays()
    assert {k: v.shape for k, v in a.items()} == {k: v.shape for k, v in b.items()}
    assert not all(np.array_equal(a[k], b[k]) for k in a)


class FakeDataset:
    def __init__(self, cols: dict[str, np.ndarray], terrain: Any, robot: str) -> None:
        self.columns, self.terrain = cols, terrain
        self.manifest = {
            "robot": robot,
            "controller": {"id": "pure_pursuit"},
            "counts": {"rows": 6000},
        }


def test_train_command_writes_a_loadable_model(
    learned: Any,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    cols, terrain, _ = learned
    monkeypatch.setattr(model_dir, "_load", lambda path: FakeDataset(cols, terrain, "hound"))
    out = tmp_path / "model"
    argv = [
        "train-affordance",
        "--robot",
        "hound",
        "--data",
        "D",
        "--out",
        str(out),
        "--max-epochs",
        "2",
    ]
    assert cli.main(argv) == 0
    m = json.loads((out / "manifest.json").read_text())
    assert (
        m["format"] == "vamos-sim affordance model" and m["format_version"] == 1 and m["complete"]
    )
    assert m["comparison"]["objective"] == "regression" and m["test"]["all"]["roc_auc"] > 0.5
    assert (
        m["controller"] == {"controller": {"id": "pure_pursuit"}}
        and len(m["data_manifest_sha256"]) == 64
    )
    assert {p.name for p in out.iterdir()} >= {
        "weights.npz",
        "model.onnx",
        "deploy_21x21.onnx",
        "metrics.json",
        "README.md",
    }
    cal = m["calibration"]
    assert cal["fitted_on"] == "val" and cal["temperature"] > 0 and "test" in cal["ece"]
    assert m["comparison"]["calibration"]["fitted_on"] == "val"
    readme = (out / "README.md").read_text()
    assert m["training_command"] in readme and f"T = {cal['temperature']:.4f}" in readme
    for kind, s in m["test"]["per_kind"].items():  # the per-kind table, ROC-AUC column
        auc = "-" if s["roc_auc"] is None else f"{s['roc_auc']:.3f}"
        assert f"| {kind} | {s['n']} | {s['positive_rate']:.2f} | {auc} |" in readme
    model = load(out, robot="hound")
    assert model.calibration.temperature == cal["temperature"]
    assert model.score(np.zeros((50, 50), np.float32), 0.1, [[2.0, 2.0]], [0.0]).shape == (1,)
    capsys.readouterr()
    assert cli.main([*argv, "--seed", "1"]) == 2  # another model is not replaced without --force
    assert "train.seed: 0 -> 1" in (err := capsys.readouterr().err) and "--force" in err
    code = cli.main(
        ["train-affordance", "--robot", "spot", "--data", "D", "--out", str(tmp_path / "x")]
    )
    assert code == 2 and "robot 'hound', not --robot 'spot'" in capsys.readouterr().err
    png = tmp_path / "map.png"
    assert (
        cli.main(["affordance-map", "--robot", str(out), "--terrain", "wall", "--out", str(png)])
        == 0
    )
    with np.load(png.with_suffix(".npz")) as z:
        assert z["affordance_model"].shape == (8, 60, 80)
    assert png.stat().st_size > 1000


def test_difference_features_fold_into_the_first_layer() -> None:
    import torch

    from vamos_sim.affordance._features import _DiffNet, difference_transform

    crop = FAST.crop
    t = difference_transform(crop).numpy()
    s = crop.n_samples
    f, lat = crop.n_forward, crop.n_lateral
    assert t.shape == (2 * s + (f - 1) * lat + (f - 2) * lat + f * (lat - 1), 2 * s)  # lags 1, 2
    # The first difference: sample (1, 0) minus sample (0, 0), times 2.
    assert t[2 * s, crop.n_lateral] == 2.0 and t[2 * s, 0] == -2.0 and np.abs(t[2 * s]).sum() == 4.0
    torch.manual_seed(0)
    net = _DiffNet(crop, (16, 8))
    x = torch.randn(50, 2 * s)
    with torch.no_grad():
        np.testing.assert_allclose(net.fold()(x).numpy(), net(x).numpy(), atol=1e-5)


def test_backshift_hand_worked() -> None:
    from vamos_sim.affordance._backshift import backshift

    # 10 m x 4 m, flat but for a 0.3 m box at x in [1.0, 1.5] m, y < 2 m.
    x = (np.arange(200) + 0.5) * 0.05
    h = np.zeros((80, 200), np.float32)
    h[:40, (x >= 1.0) & (x < 1.5)] = 0.3
    ter = Terrain(heights=h, cell_size=0.05)
    cols = {
        "terrain_index": np.zeros(4, np.int64),
        "kind": np.full(4, "custom"),
        "x": np.array([5.0, 5.0, 5.0, 2.5]),
        "y": np.array([3.0, 3.0, 3.0, 1.0]),
        "heading": np.zeros(4),
        "success": np.array([True, False, False, True]),
        "valid": np.ones(4, bool),
        "cause": np.array(["timeout", "wall", "wall", "timeout"]),
        "duration_s": np.array([3.0, 1.0, 2.0, 3.0]),
    }
    ex = build_examples(cols, lambda i: ter, FAST.crop)
    out = backshift(ex, lambda i: ter, FAST, robot="hound")  # Hound: 1 m/s
    got = sorted(zip(out.xy[:, 0].round(3), out.success, out.duration.round(3), strict=True))
    # Row 0 (success): 0.5, 1.0, 1.5 m back; row 1 (wall at 1 s): the same, ending by 2.5 s;
    # row 2 (wall at 2 s): only 0.5 m (1.0 m would end at 3.0 s > 3 - 0.3); row 3: only 0.5 m
    # (x = 2.0); 1.0 m back reaches x = 1.5, the box's edge (bilinear height 0.15 m: not flat).
    assert got == [
        (2.0, True, 3.5),
        (3.5, False, 2.5), (3.5, True, 4.5), (4.0, False, 2.0), (4.0, True, 4.0),
        (4.5, False, 1.5), (4.5, False, 2.5), (4.5, True, 3.5),
    ]  # fmt: skip
    assert (out.row == -1).all() and np.all(out.heading == 0.0)


def _tiny_dataset(per_kind: int) -> FakeDataset:
    """``per_kind`` stairs and ramp terrains, 40 geometric labels each (seconds to train)."""
    terrains = [generate(k, seed=i) for i, k in enumerate(("stairs", "ramp") * per_kind)]
    cols, terrain = geometric_columns(terrains, 40, seed=0)
    return FakeDataset(cols, terrain, "hound")


def _train_argv(out: Path, *extra: str, epochs: int = 2) -> list[str]:
    return ["train-affordance", "--robot", "hound", "--data", "D", "--out", str(out),
            "--max-epochs", str(epochs), "--hidden", "8", "--no-compare", *extra]  # fmt: skip


def test_a_same_settings_rerun_has_nothing_to_do_and_other_settings_are_named(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(model_dir, "_load", lambda path: _tiny_dataset(3))
    out = tmp_path / "model"
    assert cli.main(_train_argv(out)) == 0
    weights = (out / "weights.npz").stat().st_mtime_ns
    capsys.readouterr()
    assert cli.main(_train_argv(out)) == 0  # the same settings: finished, nothing to do
    said = capsys.readouterr()
    assert "already holds this model" in said.out and "nothing to do" in said.out, said
    assert (out / "weights.npz").stat().st_mtime_ns == weights
    assert cli.main(_train_argv(out, epochs=3)) == 2
    err = capsys.readouterr().err
    assert "train.max_epochs: 2 -> 3" in err and "cannot be resumed" not in err, err
    assert cli.main(_train_argv(out, "--force")) == 0  # --force trains it again, same settings
    assert (out / "weights.npz").stat().st_mtime_ns != weights


def test_the_training_curve_is_the_models_own_and_force_replaces_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(model_dir, "_load", lambda path: _tiny_dataset(3))
    out = tmp_path / "model"
    assert cli.main(_train_argv(out)) == 0
    assert (out / "training_curve.png").read_bytes()[:4] == b"\x89PNG"  # the command draws it
    (out / "training_curve.png").write_bytes(b"the replaced model's curve")
    (out / "notes.txt").write_text("mine")
    assert cli.main(_train_argv(out, "--force", epochs=3)) == 0
    assert (out / "training_curve.png").read_bytes()[:4] == b"\x89PNG"  # not the old one
    assert (out / "notes.txt").read_text() == "mine"  # not a file train-affordance writes
    assert json.loads((out / "manifest.json").read_text())["settings"]["train"]["max_epochs"] == 3
    # The library's writer draws no curve, and --force leaves no stale one behind either.
    (out / "training_curve.png").write_bytes(b"stale")
    one_epoch = dataclasses.replace(FAST, max_epochs=1)
    kw: dict[str, Any] = {"robot": "hound", "data": "D", "command": "test", "compare": False}
    model_dir.write_model(out, _tiny_dataset(3), one_epoch, force=True, **kw)
    assert not (out / "training_curve.png").exists()


def test_a_data_set_too_small_to_split_warns_once_naming_the_sizes(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    caplog: pytest.LogCaptureFixture,
) -> None:
    monkeypatch.setattr(model_dir, "_load", lambda path: _tiny_dataset(2))
    out = tmp_path / "model"
    argv = [a for a in _train_argv(out) if a != "--no-compare"]  # both objectives: one warning
    assert cli.main(argv) == 0
    warnings = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert len(warnings) == 1, warnings
    sizes = "train 4 terrains (160 rows), val 0 terrains (0 rows), test 0 terrains (0 rows)"
    assert warnings[0].startswith(f"too few terrains to split: {sizes}"), warnings
    assert "early stopping watches the training rows" in warnings[0]
    assert "no test metrics" in warnings[0] and "(here 2 ramp, 2 stairs)" in warnings[0]
    assert "no test terrains" in capsys.readouterr().out
    metrics = json.loads((out / "metrics.json").read_text())["metrics"]
    assert metrics["stopped_on"] == "train" and "val" not in metrics and "test" not in metrics
