"""The affordance model's crop, score, NaN gate, rotation, dense fast path, exports and files.

Hand-worked crops on tiny maps; oracle tests (dense map and deployment graph against ``score``,
ONNX against torch); a random-weight network where only the arithmetic is under test.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from vamos_sim.affordance import HEADING_BINS, AffordanceModel, CropConfig, load
from vamos_sim.affordance._calibration import Calibration
from vamos_sim.affordance._crop import box_kernel, crop_inputs, prepare_map
from vamos_sim.affordance._net import AffordanceNet
from vamos_sim.affordance.export import (
    deploy_onnx_bytes,
    onnx_session,
    query_onnx_bytes,
    run_deploy,
)
from vamos_sim.outputs import write_manifest

TINY = CropConfig(
    resolution_m=1.0, lateral_resolution_m=1.0, forward_min_m=0.0, forward_max_m=2.0,
    lateral_half_m=1.0, footprint_radius_m=1.0, height_scale_m=1.0,
)  # fmt: skip


def random_model(
    crop: CropConfig | None = None, seed: int = 0, gain: float = 3.0
) -> AffordanceModel:
    crop = crop or CropConfig()
    torch.manual_seed(seed)
    net = AffordanceNet(2 * crop.n_samples, (32, 16))
    with torch.no_grad():
        for lin in net.linears():
            lin.weight.mul_(gain)
    return AffordanceModel(net, crop, robot="hound")


def rough_map(rows: int = 60, cols: int = 50, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    h = np.cumsum(rng.normal(0, 0.05, (rows, cols)), axis=1) + 0.3 * (
        rng.random((rows, cols)) > 0.9
    )
    return h.astype(np.float32)


def test_crop_geometry_hand_worked() -> None:
    assert (TINY.n_forward, TINY.n_lateral, TINY.n_samples) == (3, 3, 9)
    assert TINY.query_xy == (0.5, 0.0)
    np.testing.assert_allclose(TINY.offsets()[:4], [[0, -1], [0, 0], [0, 1], [1, -1]])
    d = CropConfig()
    assert (d.n_forward, d.n_lateral) == (36, 7)  # -0.625 .. 3.75 m at 0.125, +-0.75 m at 0.25
    assert d.footprint().sum() == 25


def test_crop_inputs_hand_worked_on_a_ramp() -> None:
    # h = 0.5 x on 1 m cells: cell centres at 0.5, 1.5, ...; query at the centre of cell (2, 2).
    xs = (np.arange(6) + 0.5) * 1.0
    h = np.tile(0.5 * xs, (6, 1)).astype(np.float32)
    p = np.array([[2.5, 2.5], [2.5, 2.5]])
    x, g = crop_inputs(TINY, prepare_map(TINY, h, 1.0), 1.0, p, np.array([0.0, math.pi / 2]))
    rel, known = x[:, :9].reshape(2, 3, 3), x[:, 9:].reshape(2, 3, 3)
    # Heading +x: forward f = 0, 1, 2 m climbs 0.5 f; lateral does not matter.
    np.testing.assert_allclose(rel[0], np.repeat([[0.0], [0.5], [1.0]], 3, axis=1), atol=1e-6)
    # Heading +y: "left" is -x, so lateral l = -1, 0, 1 reads x = 3.5, 2.5, 1.5: rel = -0.5 l.
    np.testing.assert_allclose(rel[1], [[0.5, 0, -0.5]] * 3, atol=1e-6)
    np.testing.assert_allclose(known, 1.0)
    np.testing.assert_allclose(g, 1.0)


def test_unknown_cells_hand_worked() -> None:
    h = np.ones((6, 6), dtype=np.float32)
    h[2, 3] = np.nan  # the sample 1 m ahead of (2.5, 2.5), heading +x
    x, g = crop_inputs(
        TINY, prepare_map(TINY, h, 1.0), 1.0, np.array([[2.5, 2.5], [3.0, 2.5]]), np.zeros(2)
    )
    rel, known = x[:, :9].reshape(2, 3, 3), x[:, 9:].reshape(2, 3, 3)
    assert known[0, 1, 1] == 0 and rel[0, 1, 1] == 0  # unknown reads as the query's ground
    assert known[0].sum() == 8
    # Query at x = 3.0, half-way between cells 2 and 3 (the unknown one): its own ground is the
    # known corner's height; the samples 0 and 1 m ahead straddle the unknown cell: known 0.5.
    assert known[1, 0, 1] == pytest.approx(0.5) and known[1, 1, 1] == pytest.approx(0.5)
    np.testing.assert_allclose(rel[1], 0.0, atol=1e-6)  # flat, so known parts read 0 too
    # Footprint (within 1 m: the 3 samples at f = 0 and the one at f = 1, l = 0). Query 1 reads
    # known 1, 0.5, 1 at f = 0 and 0.5 at (4, 2.5): k = 3 / 4; query 0 misses (3.5, 2.5) alone:
    # k = 3 / 4 too -> gate (0.75 - 0.5) / (0.9 - 0.5) = 0.625.
    np.testing.assert_allclose(g, [0.625, 0.625], atol=1e-6)


def test_mostly_unknown_never_scores_as_safe() -> None:
    model = random_model()
    with torch.no_grad():
        model.net.linears()[-1].bias.fill_(50.0)  # a network that calls everything safe
    h = np.zeros((80, 80), dtype=np.float32)
    p = np.array([[4.0, 4.0]])
    assert model.score(h, 0.1, p, [0.0])[0] > 0.99
    h_unknown = np.full_like(h, np.nan)
    h_unknown[40, 40] = 0.0  # only the query's own cell is known
    assert model.score(h_unknown, 0.1, p, [0.0])[0] == 0.0
    h_half = h.copy()
    h_half[:, :41] = np.nan  # everything behind and under the query unknown
    assert model.score(h_half, 0.1, p, [0.0])[0] < 0.7
    assert np.all(model.dense(h_unknown, 0.1) == 0.0)


def _rot90(h: np.ndarray, p: np.ndarray, a: np.ndarray, cell: float):
    """np.rot90 of the map, and the points and headings turned with it: (x, y) -> (y, W - x)."""
    width = h.shape[1] * cell
    return np.rot90(h).copy(), np.column_stack([p[:, 1], width - p[:, 0]]), a - math.pi / 2


def test_rotating_the_scene_with_the_query_keeps_the_score() -> None:
    model = random_model()
    h = rough_map()
    rng = np.random.default_rng(1)
    p = np.column_stack([rng.uniform(0, 5.0, 40), rng.uniform(0, 6.0, 40)])
    a = rng.uniform(-math.pi, math.pi, 40)
    ref = model.score(h, 0.1, p, a)
    assert ref.std() > 0.01  # the scores differ between queries: the check is not vacuous
    hh, pp, aa = h, p, a
    for _ in range(3):
        hh, pp, aa = _rot90(hh, pp, aa, 0.1)
        np.testing.assert_allclose(model.score(hh, 0.1, pp, aa), ref, atol=1e-5)


def test_any_cell_size_is_resampled() -> None:
    # The same smooth surface on 0.05 m and 0.1 m cells scores nearly the same.
    model = random_model(gain=1.0)
    xs = lambda n, c: (np.arange(n) + 0.5) * c  # noqa: E731
    surface = lambda x, y: 0.2 * np.sin(x) + 0.1 * np.cos(0.7 * y)  # noqa: E731
    fine = surface(*np.meshgrid(xs(160, 0.05), xs(160, 0.05))).astype(np.float32)
    coarse = surface(*np.meshgrid(xs(80, 0.1), xs(80, 0.1))).astype(np.float32)
    p, a = np.array([[3.0, 4.0], [5.0, 2.5]]), np.array([0.3, 2.0])
    np.testing.assert_allclose(
        model.score(fine, 0.05, p, a), model.score(coarse, 0.1, p, a), atol=0.02
    )


def test_dense_map_equals_score_at_every_cell() -> None:
    model = random_model()
    h = rough_map(40, 36)
    h[5:12, 20:30] = np.nan
    dense = model.dense(h, 0.1)
    assert dense.shape == (8, 40, 36) and dense.std() > 0.01
    r, c, k = np.meshgrid(np.arange(40), np.arange(36), np.arange(8), indexing="ij")
    p = np.column_stack([(c.ravel() + 0.5) * 0.1, (r.ravel() + 0.5) * 0.1])
    s = model.score(h, 0.1, p, HEADING_BINS[k.ravel()])
    np.testing.assert_allclose(dense[k.ravel(), r.ravel(), c.ravel()], s, atol=2e-6)
    one = model.dense(h, 0.1, headings=[0.3])
    np.testing.assert_allclose(
        one[0].ravel(), model.score(h, 0.1, p[::8], np.full(len(p) // 8, 0.3)), atol=2e-6
    )


def test_dense_map_in_bands_blocks_and_threads_equals_score(monkeypatch) -> None:
    """Headings off the bins (every sample at its own column offset), another cell size, blocks
    whose last one is short, one and two threads (one heading on two: two bands of rows): all
    ``score``."""
    from vamos_sim.affordance import _dense

    model = random_model(seed=3)
    h = rough_map(37, 23, seed=2)
    h[20:26, 3:9] = np.nan
    a = np.array([0.3, 2.1, -1.0])
    r, c, k = np.meshgrid(np.arange(37), np.arange(23), np.arange(3), indexing="ij")
    p = np.column_stack([(c.ravel() + 0.5) * 0.07, (r.ravel() + 0.5) * 0.07])
    s = model.score(h, 0.07, p, a[k.ravel()])
    whole = model.dense(h, 0.07, headings=a)
    np.testing.assert_allclose(whole[k.ravel(), r.ravel(), c.ravel()], s, atol=2e-6)
    monkeypatch.setattr(_dense, "BLOCK_QUERIES", 100)  # blocks of 4 rows: 37 = 9 x 4 + 1
    before = torch.get_num_threads()
    try:
        for threads in (1, 2):
            torch.set_num_threads(threads)
            np.testing.assert_allclose(model.dense(h, 0.07, headings=a), whole, atol=1e-6)
            one = model.dense(h, 0.07, headings=a[1:2])  # 2 threads: rows 0..18, 18..37
            assert torch.get_num_threads() == threads
            np.testing.assert_allclose(one[0], whole[1], atol=1e-6)
    finally:
        torch.set_num_threads(before)
    assert model.dense(h, 0.07, headings=[]).shape == (0, 37, 23)


def test_dense_map_known_and_unknown_blocks_equal_score(monkeypatch) -> None:
    """Blocks whose crops are all known take the shortcut (``Bm`` 1: half the operand), the
    others (the map's edges, an unknown patch inside) the whole pass; both equal ``score``."""
    from vamos_sim.affordance import _dense

    model = random_model(seed=4)
    h = rough_map(44, 40, seed=5)
    h[30:33, 20:22] = np.nan
    paths = {"known": 0, "whole": 0}
    known, whole = _dense._scores_known, _dense._scores

    def count_known(net, x, z0):
        paths["known"] += x.shape[1]
        return known(net, x, z0)

    def count_whole(cfg, net, x, here):
        paths["whole"] += x.shape[1]
        return whole(cfg, net, x, here)

    monkeypatch.setattr(_dense, "_scores_known", count_known)
    monkeypatch.setattr(_dense, "_scores", count_whole)
    monkeypatch.setattr(_dense, "BLOCK_QUERIES", 64)
    dense = model.dense(h, 0.25)
    assert paths["known"] > 0.1 * dense.size and paths["whole"] > 0.1 * dense.size, paths
    r, c, k = np.meshgrid(np.arange(44), np.arange(40), np.arange(8), indexing="ij")
    p = np.column_stack([(c.ravel() + 0.5) * 0.25, (r.ravel() + 0.5) * 0.25])
    s = model.score(h, 0.25, p, HEADING_BINS[k.ravel()])
    np.testing.assert_allclose(dense[k.ravel(), r.ravel(), c.ravel()], s, atol=2e-6)


def test_dense_map_of_a_map_far_above_zero() -> None:
    """The heights' level does not change the crop's relative heights (``rel``); the dense map
    of a map 1,000 m up equals that of the map at 0 m to float32 rounding of the scores."""
    model = random_model(seed=1)
    h = rough_map(30, 30).astype(np.float64)
    np.testing.assert_allclose(model.dense(h + 1000.0, 0.1), model.dense(h, 0.1), atol=2e-6)


def test_onnx_matches_torch() -> None:
    model = random_model()
    x = np.random.default_rng(0).normal(size=(64, model.net.n_inputs)).astype(np.float32)
    z_onnx = onnx_session(query_onnx_bytes(model)).run(None, {"inputs": x})[0]
    with torch.no_grad():
        z_torch = model.net(torch.from_numpy(x)).numpy()
    np.testing.assert_allclose(z_onnx, z_torch, atol=1e-5)
    h = rough_map()
    p, a = np.array([[1.0, 1.0], [4.0, 5.5], [2.2, 3.3]]), np.array([0.0, 1.0, -2.0])
    np.testing.assert_allclose(
        model.score(h, 0.1, p, a, backend="onnx"), model.score(h, 0.1, p, a), atol=1e-5
    )


def test_deployment_graph_runs_like_the_value_map_node() -> None:
    model = random_model()
    h = rough_map(21, 21, seed=3) + 5.0  # any vertical offset
    h[2:5, 14:19] = np.nan
    sess = onnx_session(deploy_onnx_bytes(model))
    assert sess.get_inputs()[0].shape == [1, 21, 21]
    out = run_deploy(sess, h[None].astype(np.float32))  # first input, first output
    assert out.shape == (21, 21, 8) and out.dtype == np.float32
    r, c, k = np.meshgrid(np.arange(21), np.arange(21), np.arange(8), indexing="ij")
    p = np.column_stack([(c.ravel() + 0.5) * 0.25, (r.ravel() + 0.5) * 0.25])
    s = model.score(h, 0.25, p, HEADING_BINS[k.ravel()])
    assert s.std() > 0.01
    np.testing.assert_allclose(out.ravel(), s, atol=5e-5)  # float32 sums in another order
    # On finer cells, with the box filter on, the graph filters the map first, as score does.
    boxed = random_model(dataclasses.replace(model.crop, box_filter=True))
    fine = onnx_session(deploy_onnx_bytes(boxed, size=21, cell=0.1))
    s_fine = boxed.score(h, 0.1, p * 0.4, HEADING_BINS[k.ravel()])
    np.testing.assert_allclose(run_deploy(fine, h[None]).ravel(), s_fine, atol=5e-5)


def test_bad_input_names_the_problem() -> None:
    model = random_model()
    h = np.zeros((20, 20), dtype=np.float32)
    p, a = np.array([[1.0, 1.0]]), np.zeros(1)
    with pytest.raises(ValueError, match="2-D"):
        model.score(h[None], 0.1, p, a)
    with pytest.raises(TypeError, match="floating-point"):
        model.score(h.astype(int), 0.1, p, a)
    for cs in (0.0, -0.1, math.nan):
        with pytest.raises(ValueError, match="cell_size"):
            model.score(h, cs, p, a)
    with pytest.raises(ValueError, match=r"points\[0\] = \(2.5, 1\) m is outside the map"):
        model.score(h, 0.1, np.array([[2.5, 1.0]]), a)
    with pytest.raises(ValueError, match=r"headings must be \(N=1,\)"):
        model.score(h, 0.1, p, np.zeros(2))
    with pytest.raises(ValueError, match="not finite"):
        model.score(h, 0.1, p, [math.inf])
    with pytest.raises(ValueError, match="infinite"):
        model.score(np.full((20, 20), np.inf), 0.1, p, a)
    with pytest.raises(ValueError, match="backend"):
        model.score(h, 0.1, p, a, backend="tf")  # type: ignore[arg-type]
    assert model.score(h, 0.1, np.zeros((0, 2)), np.zeros(0)).shape == (0,)


def test_save_load_round_trip_and_file_errors(tmp_path: Path) -> None:
    model = random_model()
    out = model.save(tmp_path / "m", complete=True, note="x")
    back = load(out)
    assert back.robot == "hound" and back.crop == model.crop and back.manifest["note"] == "x"
    h, p, a = rough_map(), np.array([[2.0, 2.0]]), np.array([0.4])
    assert back.score(h, 0.1, p, a) == model.score(h, 0.1, p, a)
    assert load(out, robot="hound").robot == "hound"
    with pytest.raises(ValueError, match="model of robot 'hound', not 'spot'"):
        load(out, robot="spot")
    with pytest.raises(FileNotFoundError, match="no affordance model"):
        load(tmp_path / "nothing")
    (tmp_path / "v2").mkdir()
    (tmp_path / "other").mkdir()
    write_manifest(tmp_path / "v2", "vamos-sim affordance model", 2)
    with pytest.raises(ValueError, match="format version 2"):
        load(tmp_path / "v2")
    write_manifest(tmp_path / "other", "vamos-sim terrain set", 1)
    with pytest.raises(ValueError, match="not a vamos-sim affordance model"):
        load(tmp_path / "other")
    (out / "weights.npz").write_bytes(b"garbage")
    with pytest.raises(ValueError, match="cannot read the model"):
        load(out)
    with pytest.raises(ValueError, match="inputs"):
        AffordanceModel(AffordanceNet(10, (4,)), CropConfig(), robot="spot")
    with pytest.raises(ValueError, match="resolution_m must be a number of metres > 0"):
        CropConfig(resolution_m=0.0)


def test_calibration_is_applied_alike_by_score_dense_and_both_onnx_graphs() -> None:
    """A model with a temperature and an offset: ``score`` is ``sigmoid(z / T + b) x gate`` of
    the trained network's logit z (worked here from the raw network), and ``dense``, the per-query
    ONNX graph and the deployment graph give the same numbers."""
    raw = random_model()
    cal = Calibration(temperature=2.5, offset=0.7)
    model = AffordanceModel(raw.net, raw.crop, robot="hound", calibration=cal)
    h = rough_map(40, 36)
    h[5:12, 20:30] = np.nan
    r, c, k = np.meshgrid(np.arange(40), np.arange(36), np.arange(8), indexing="ij")
    p = np.column_stack([(c.ravel() + 0.5) * 0.1, (r.ravel() + 0.5) * 0.1])
    a = HEADING_BINS[k.ravel()]
    x, g = crop_inputs(raw.crop, prepare_map(raw.crop, h, 0.1), 0.1, p, a)
    with torch.no_grad():
        z = raw.net(torch.from_numpy(x)).numpy().astype(np.float64)
    s = model.score(h, 0.1, p, a)
    np.testing.assert_allclose(s, g / (1.0 + np.exp(-(z / 2.5 + 0.7))), atol=1e-6)
    assert np.abs(s - raw.score(h, 0.1, p, a)).max() > 0.05  # it did change the scores
    dense = model.dense(h, 0.1)
    np.testing.assert_allclose(dense[k.ravel(), r.ravel(), c.ravel()], s, atol=2e-6)
    np.testing.assert_allclose(model.score(h, 0.1, p, a, backend="onnx"), s, atol=1e-5)
    z_onnx = onnx_session(query_onnx_bytes(model)).run(None, {"inputs": x[:64]})[0]
    np.testing.assert_allclose(z_onnx, z[:64] / 2.5 + 0.7, atol=1e-5)  # calibrated logits
    small = rough_map(21, 21, seed=3)
    sess = onnx_session(deploy_onnx_bytes(model))
    rr, cc, kk = np.meshgrid(np.arange(21), np.arange(21), np.arange(8), indexing="ij")
    q = np.column_stack([(cc.ravel() + 0.5) * 0.25, (rr.ravel() + 0.5) * 0.25])
    s_small = model.score(small, 0.25, q, HEADING_BINS[kk.ravel()])
    out = run_deploy(sess, small[None].astype(np.float32))
    np.testing.assert_allclose(out.ravel(), s_small, atol=5e-5)


def test_calibration_round_trips_and_a_model_without_one_loads_uncalibrated(
    tmp_path: Path,
) -> None:
    """``save`` writes the weights as trained (the same bytes with or without a calibration) and
    the calibration in the manifest; a manifest without ``calibration`` (a model from before it)
    loads as T = 1, offset 0 and scores what it scored then."""
    raw = random_model()
    cal = Calibration(temperature=0.8, offset=-0.3, fit={"fitted_on": "val"})
    model = AffordanceModel(raw.net, raw.crop, robot="hound", calibration=cal)
    a_dir, b_dir = model.save(tmp_path / "cal", complete=True), raw.save(tmp_path / "raw")
    assert (a_dir / "weights.npz").read_bytes() == (b_dir / "weights.npz").read_bytes()
    back = load(a_dir)
    assert (back.calibration.temperature, back.calibration.offset) == (0.8, -0.3)
    assert back.calibration.fit == {"fitted_on": "val"}
    h, p, a = rough_map(), np.array([[2.0, 2.0], [3.0, 1.5]]), np.array([0.4, 2.0])
    np.testing.assert_array_equal(back.score(h, 0.1, p, a), model.score(h, 0.1, p, a))
    manifest = json.loads((b_dir / "manifest.json").read_text())
    del manifest["calibration"]
    (b_dir / "manifest.json").write_text(json.dumps(manifest))
    old = load(b_dir)
    assert old.calibration.identity
    np.testing.assert_array_equal(old.score(h, 0.1, p, a), raw.score(h, 0.1, p, a))
    manifest["calibration"] = {"temperature": 0.0, "offset": 0.0}
    (b_dir / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ValueError, match="temperature > 0"):
        load(b_dir)


def test_box_filter_hand_worked() -> None:
    np.testing.assert_allclose(box_kernel(0.05, 0.2), np.array([0.5, 1, 1, 1, 0.5]) / 4)
    np.testing.assert_allclose(box_kernel(0.08, 0.2), np.array([0.75, 1, 0.75]) / 2.5)
    np.testing.assert_allclose(box_kernel(0.25, 0.2), [1.0])
    # A 0.1 m riser at x = 4 m on 0.05 m cells (cell 80 is the first high one) through the box
    # [1/8, 1/4, 1/4, 1/4, 1/8]: cell 78 sees cell 80 at 1/8 (0.0125), cell 79 sees 80 and 81
    # (3/8: 0.0375), cell 80 sees 80..82 (5/8), cell 81 7/8, cell 82 all of it.
    x = (np.arange(200) + 0.5) * 0.05
    m = prepare_map(
        CropConfig(resolution_m=0.2, box_filter=True),
        np.tile(np.where(x > 4.0, 0.1, 0.0), (10, 1)),
        0.05,
    )
    row = m.arr[m.pad + 5, m.pad :, 0]
    np.testing.assert_allclose(
        row[[77, 78, 79, 80, 81, 82]], [0, 0.0125, 0.0375, 0.0625, 0.0875, 0.1], atol=1e-7
    )


def test_rerank_takes_the_model_directly() -> None:
    from vamos_sim.planner import rerank

    model = random_model()
    h = rough_map()
    cands = [np.array([[1.0, 1.0], [3.0, 2.0]]), np.array([[1.0, 4.0], [4.0, 5.0]])]
    r = rerank(cands, model, h, 0.1)
    for pts, s in zip(r.dense_paths, r.point_scores, strict=True):
        assert s.shape == (len(pts),)
    dense0 = r.dense_paths[0]
    heading0 = math.atan2(1.0, 2.0)
    np.testing.assert_allclose(
        r.point_scores[0], model.score(h, 0.1, dense0, np.full(len(dense0), heading0))
    )
    assert r.scores[0] == r.point_scores[0].min()
