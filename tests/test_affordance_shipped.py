"""The shipped models (``policies/``) on hand-built scenes (issue 9, item 7).

The scenes are built here with numpy, not by the terrain generators: flat ground, a 0.6 m
wall, stairs of 0.12 m rise and 0.4 m run, a moderate ramp (0.12). Each query stands on flat
ground before the feature, heading at it: 1 m before the wall, 0.5 m before the first riser or
the foot of the ramp; "high" is above 0.6 and "low" below 0.4. The same scenes turned by 90,
180 and 270 degrees, with the query turned with them, score within 0.05.

Why 0.5 m before stairs: the default data sets start rollouts on the generated terrains' 2 m
flats or on the staircase itself, so a first riser more than ~1 m ahead occurs in almost no
training row (2 of ~2,000 stairs rows in a Hound development set); there the model
extrapolates, and it is optimistic (see the report in BENCHMARKS.md).

The held-out metrics are recomputed, not read (issue 26, item 4; slow): each shipped model's
committed data set, its terrains generated again from their preset and seed, the recorded test
split, scored through ``score``: the ROC-AUC its manifest states, overall and per kind, and the
calibrated score's ECE <= 0.05.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from vamos_sim.affordance import AffordanceModel, load
from vamos_sim.robots import get_robot

CELL = 0.05
HIGH, LOW = 0.6, 0.4


def _model(robot: str) -> AffordanceModel:
    shipped = get_robot(robot).affordance_model
    if shipped is None or not shipped.is_dir():
        pytest.skip(f"no shipped {robot} model in policies/ yet")
    return load(robot, robot=robot)


def scene(profile: np.ndarray) -> np.ndarray:
    """A 10 m (x) x 6 m (y) map whose height depends on x only: ``profile`` (200,) metres."""
    return np.tile(profile.astype(np.float32), (120, 1))


X = (np.arange(200) + 0.5) * CELL
FLAT = scene(np.zeros(200))
WALL = scene(np.where(np.abs(X - 4.15) < 0.15, 0.6, 0.0))  # 0.3 m thick, from x = 4.0 m
STAIRS = scene(np.clip(np.ceil((X - 4.0) / 0.4 - 1e-9), 0, 8) * 0.12)  # first riser at x = 4.0 m
RAMP = scene(np.clip(X - 4.0, 0.0, None) * 0.12)  # slope 0.12 from x = 4.0 m
QUERY = np.array([[3.0, 3.0]])  # 1 m before the wall, heading +x
NEAR = np.array([[3.5, 3.0]])  # 0.5 m before the first riser / the foot of the ramp


def score(model: AffordanceModel, h: np.ndarray, p: np.ndarray = QUERY, a: float = 0.0) -> float:
    return float(model.score(h, CELL, p, [a])[0])


@pytest.mark.parametrize("robot", ["spot", "hound"])
def test_flat_high_and_wall_low(robot: str) -> None:
    model = _model(robot)
    for a in np.arange(8) * math.pi / 4:
        assert score(model, FLAT, np.array([[5.0, 3.0]]), a) > HIGH
    assert score(model, WALL) < LOW
    assert score(model, WALL, a=math.pi) > HIGH  # facing away from the wall


def test_spot_climbs_stairs_and_hound_does_not() -> None:
    spot, hound = _model("spot"), _model("hound")
    assert score(spot, STAIRS, NEAR) > HIGH
    assert score(hound, STAIRS, NEAR) < LOW


def test_hound_drives_up_a_moderate_ramp() -> None:
    assert score(_model("hound"), RAMP, NEAR) > HIGH


@pytest.mark.parametrize("robot", ["spot", "hound"])
def test_turned_scenes_score_the_same(robot: str) -> None:
    model = _model(robot)
    for h, q in ((FLAT, QUERY), (WALL, QUERY), (STAIRS, NEAR), (RAMP, NEAR)):
        ref = score(model, h, q)
        hh, p, a = h, q, 0.0
        for _ in range(3):  # np.rot90 maps (x, y) to (y, width - x): the heading turns -90 deg
            p = np.array([[p[0, 1], hh.shape[1] * CELL - p[0, 0]]])
            hh, a = np.rot90(hh).copy(), a - math.pi / 2
            assert abs(score(model, hh, p, a) - ref) <= 0.05


@pytest.mark.parametrize("robot", ["spot", "hound"])
def test_dense_map_equals_score(robot: str) -> None:
    """The dense map (``model.dense``, one batched pass) of a random rough map with unknown
    cells: the shipped model's ``score`` at every cell and heading bin, within 1e-4."""
    model = _model(robot)
    rng = np.random.default_rng(5)
    h = np.cumsum(rng.normal(0, 0.04, (48, 44)), axis=1) + 0.15 * (rng.random((48, 44)) > 0.85)
    h[30:38, 5:12] = np.nan
    dense = model.dense(h, 0.1)
    assert dense.shape == (8, 48, 44) and dense.std() > 0.02
    r, c, k = np.meshgrid(np.arange(48), np.arange(44), np.arange(8), indexing="ij")
    p = np.column_stack([(c.ravel() + 0.5) * 0.1, (r.ravel() + 0.5) * 0.1])
    s = model.score(h, 0.1, p, np.arange(8)[k.ravel()] * math.pi / 4)
    np.testing.assert_allclose(dense[k.ravel(), r.ravel(), c.ravel()], s, atol=1e-4)


@pytest.mark.parametrize("robot", ["spot", "hound"])
def test_manifest_records_what_it_describes(robot: str) -> None:
    m = _model(robot).manifest
    assert m["robot"] == robot and m["complete"]
    keys = ("training_command", "seed", "data_manifest_sha256", "controller", "test", "calibration")
    for key in keys:
        assert key in m, key
    assert m["calibration"]["fitted_on"] == "val" and m["calibration"]["temperature"] > 0


REPO = Path(__file__).resolve().parents[1]
AUC_TOLERANCE = 0.002
"""How far below its manifest's ROC-AUC a recomputed one may come out (the same model, rows and
terrains give the same number; this leaves room for float32 summation order only)."""
ECE_MAX = 0.05
"""Issue 26's bar on the calibrated score's ECE on the test split."""


def _terrain_set_for(data: Path, tmp: Path, made: dict[str, Path]) -> Path:
    """The terrain set the data set's rows refer to, generated afresh into ``tmp``: its preset
    (tried first: the one named like the directory ``collect`` was given, from the data set's
    ``run.json``; then the other shipped presets) with the preset's seed, until one has the
    content hash the data set's manifest records. ``made``: the sets made so far, by preset."""
    from vamos_sim.data.dataset import terrain_set_hash
    from vamos_sim.terrain import generate_set, preset_config

    want = json.loads((data / "manifest.json").read_text())["terrain_set"]["hash"]
    run = json.loads((data / "run.json").read_text()) if (data / "run.json").is_file() else {}
    named = Path(str((run.get("terrain_set") or {}).get("path", ""))).name
    presets = sorted(p.stem for p in (REPO / "terrains").glob("*.json"))
    for name in sorted(presets, key=lambda n: n != named):
        if name not in made:
            out = tmp / name
            generate_set(preset_config(name, out=out, workers=2, progress=False))
            made[name] = out
        if terrain_set_hash(json.loads((made[name] / "manifest.json").read_text())) == want:
            return made[name]
    pytest.fail(f"no shipped preset ({', '.join(presets)}) regenerates {data}'s terrain set")


Sets = tuple[Path, dict[str, Path]]


@pytest.fixture(scope="module")
def terrain_sets(tmp_path_factory: pytest.TempPathFactory) -> Sets:
    """A scratch directory and the terrain sets generated in it so far (shared by the robots)."""
    return tmp_path_factory.mktemp("terrains"), {}


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["hound", "spot"])
def test_held_out_roc_auc_recomputed(
    robot: str, terrain_sets: tuple[Path, dict[str, Path]]
) -> None:
    """The shipped model, on its committed data set's held-out test terrains (the split its
    ``metrics.json`` records, which ``split_terrains`` gives again), regenerated from their preset
    and seed: ``score`` (the deployed, calibrated path) reaches the ROC-AUC its manifest states,
    overall and per kind, within ``AUC_TOLERANCE``, and an ECE of at most ``ECE_MAX``."""
    from vamos_sim.affordance.metrics import calibration_error, roc_auc
    from vamos_sim.affordance.train import TrainConfig, labelled_rows, split_terrains
    from vamos_sim.data import load_dataset

    model = _model(robot)
    data = REPO / model.manifest["settings"]["data"]  # as train-affordance was given it
    if not (data / "manifest.json").is_file():
        pytest.skip(f"no committed {robot} data set")
    ds = load_dataset(data, terrains=_terrain_set_for(data, *terrain_sets))  # checks the hash
    model_dir = get_robot(robot).affordance_model
    assert model_dir is not None
    recorded = json.loads((model_dir / "metrics.json").read_text())["split"]
    train = model.manifest["settings"]["train"]
    cfg = TrainConfig(
        seed=train["seed"], val_fraction=train["val_fraction"], test_fraction=train["test_fraction"]
    )
    cols = ds.columns
    rows = np.flatnonzero(labelled_rows(cols, train["start_fall"]))
    terrain = np.asarray(cols["terrain_index"], dtype=np.int64)[rows]
    kind = np.asarray(cols["kind"]).astype(str)[rows]
    split = split_terrains(terrain, kind, cfg)
    assert {k: v.tolist() for k, v in split.items()} == recorded  # the recorded split, again

    test_rows = rows[np.isin(terrain, recorded["test"])]
    y = np.asarray(cols["success"], dtype=bool)[test_rows] & (
        np.asarray(cols["cause"]).astype(str)[test_rows] == "timeout"
    )
    p = np.empty(len(test_rows))
    t_of = np.asarray(cols["terrain_index"], dtype=np.int64)[test_rows]
    for t in np.unique(t_of):
        sel = np.flatnonzero(t_of == t)
        ter = ds.terrain(int(t))
        pts = np.column_stack([cols["x"][test_rows[sel]], cols["y"][test_rows[sel]]])
        p[sel] = model.score(ter.heights, ter.cell_size, pts, cols["heading"][test_rows[sel]])
    stated = model.manifest["test"]
    assert len(y) == stated["all"]["n"]
    auc = roc_auc(y, p)
    assert auc >= stated["all"]["roc_auc"] - AUC_TOLERANCE, (auc, stated["all"]["roc_auc"])
    assert auc >= 0.90  # [affordance]'s bar for every shipped model
    k_of = np.asarray(cols["kind"]).astype(str)[test_rows]
    for k, s in stated["per_kind"].items():
        if s["roc_auc"] is not None:
            got = roc_auc(y[k_of == k], p[k_of == k])
            assert got >= s["roc_auc"] - AUC_TOLERANCE, (k, got, s["roc_auc"])
    assert calibration_error(y, p) <= ECE_MAX


def test_spot_default_data_and_model_name_the_shipped_policy() -> None:
    """The registry's Spot default is the learned policy, and the default Spot data set and the
    shipped Spot model say they are of those very weights."""
    import json
    from pathlib import Path

    from vamos_sim.robots import make_policy_controller
    from vamos_sim.robots.learned import load_actor, policy_dir, policy_identity

    spec = get_robot("spot")
    if not (policy_dir() / "manifest.json").is_file():
        pytest.skip("no shipped Spot policy")
    assert spec.make_controller is make_policy_controller
    _, manifest = load_actor(policy_dir())  # checks the weights against the manifest
    weights = policy_identity(manifest)
    assert make_policy_controller.artifact_sha256 == weights  # type: ignore[attr-defined]
    data = Path(__file__).resolve().parents[1] / "datasets" / "spot_policy_mix"
    assert (
        json.loads((data / "manifest.json").read_text())["controller"]["artifact_sha256"] == weights
    )
    model = _model("spot").manifest
    assert model["controller"]["controller"]["artifact_sha256"] == weights
