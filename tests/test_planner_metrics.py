"""Path metrics: hand-worked values and oracles (plain double loops) on random paths."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vamos_sim.planner.metrics import dtw, frechet, last_point_error, max_l2, mean_l2


def ref_frechet(p: np.ndarray, q: np.ndarray) -> float:
    n, m = len(p), len(q)
    ca = np.zeros((n, m))
    for i in range(n):
        for j in range(m):
            d = math.dist(p[i], q[j])
            if i == 0 and j == 0:
                ca[i, j] = d
            elif i == 0:
                ca[i, j] = max(ca[i, j - 1], d)
            elif j == 0:
                ca[i, j] = max(ca[i - 1, j], d)
            else:
                ca[i, j] = max(min(ca[i - 1, j], ca[i - 1, j - 1], ca[i, j - 1]), d)
    return float(ca[-1, -1])


def ref_dtw(p: np.ndarray, q: np.ndarray) -> float:
    n, m = len(p), len(q)
    acc = np.full((n + 1, m + 1), np.inf)
    acc[0, 0] = 0.0
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            acc[i, j] = math.dist(p[i - 1], q[j - 1]) + min(
                acc[i - 1, j], acc[i - 1, j - 1], acc[i, j - 1]
            )
    return float(acc[n, m]) / max(n, m)


def test_hand_worked() -> None:
    a = np.array([[0.0, 0.0], [1.0, 0.0]])
    b = np.array([[0.0, 1.0], [1.0, 1.0]])
    assert frechet(a, b) == 1.0
    assert dtw(a, b) == 1.0  # constant offset c = 1 -> exactly c
    assert mean_l2(a, b) == 1.0 and max_l2(a, b) == 1.0
    one = np.array([[0.0, 0.0]])
    line = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    assert frechet(one, line) == 2.0
    assert dtw(one, line) == 1.0  # (0 + 1 + 2) / max(1, 3)
    assert dtw(one, line, normalise=False) == 3.0
    assert last_point_error(one, line) == 2.0
    p = np.array([[0.0, 0.0], [3.0, 4.0]])
    q = np.array([[0.0, 0.0], [0.0, 0.0]])
    assert mean_l2(p, q) == 2.5 and max_l2(p, q) == 5.0
    # Frechet is symmetric and zero on identical paths.
    assert frechet(line, line) == 0.0 and dtw(line, line) == 0.0


@pytest.mark.parametrize("seed", range(5))
def test_against_reference_on_random_paths(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n, m, b = int(rng.integers(1, 9)), int(rng.integers(1, 30)), 7
    pred = rng.normal(size=(b, n, 2))
    target = rng.normal(size=(b, m, 2))
    got_f = frechet(pred, target)
    got_d = dtw(pred, target)
    assert isinstance(got_f, np.ndarray) and got_f.shape == (b,)
    for i in range(b):
        assert got_f[i] == pytest.approx(ref_frechet(pred[i], target[i]), abs=1e-12)
        assert got_d[i] == pytest.approx(ref_dtw(pred[i], target[i]), abs=1e-12)
        assert frechet(pred[i], target[i]) == pytest.approx(got_f[i], abs=1e-12)
        assert frechet(target[i], pred[i]) == pytest.approx(got_f[i], abs=1e-12)
    same = rng.normal(size=(b, n, 2))
    ml = mean_l2(pred, same)
    mx = max_l2(pred, same)
    lp = last_point_error(pred, target)
    for i in range(b):
        d = [math.dist(pred[i, k], same[i, k]) for k in range(n)]
        assert ml[i] == pytest.approx(sum(d) / n, abs=1e-12)
        assert mx[i] == pytest.approx(max(d), abs=1e-12)
        assert lp[i] == pytest.approx(math.dist(pred[i, -1], target[i, -1]), abs=1e-12)
        # Frechet bounds the pointwise max from below; DTW (normalised) bounds the mean.
        assert frechet(pred[i], same[i]) <= mx[i] + 1e-12
        assert dtw(pred[i], same[i]) <= ml[i] + 1e-12


def test_broadcast_and_errors() -> None:
    rng = np.random.default_rng(0)
    pred = rng.normal(size=(5, 2))
    targets = rng.normal(size=(4, 5, 2))
    got = mean_l2(pred, targets)
    assert isinstance(got, np.ndarray) and got.shape == (4,)
    assert got[2] == pytest.approx(mean_l2(pred, targets[2]))
    with pytest.raises(ValueError, match="same number of points"):
        mean_l2(np.zeros((5, 2)), np.zeros((6, 2)))
    with pytest.raises(ValueError, match=r"got \(5,\)"):
        frechet(np.zeros(5), np.zeros((5, 2)))
    with pytest.raises(ValueError, match="batches differ: 3 and 4"):
        frechet(np.zeros((3, 5, 2)), np.zeros((4, 7, 2)))
    np.testing.assert_allclose(dtw(targets[:1], targets), [dtw(targets[0], t) for t in targets])
    with pytest.raises(ValueError, match="dimension"):
        dtw(np.zeros((5, 2)), np.zeros((5, 3)))
