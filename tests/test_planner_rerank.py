"""Re-ranking: densification, hand-worked scores with analytic affordances, greedy and softmax."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vamos_sim.planner.rerank import densify, rerank, softmax_probabilities
from vamos_sim.terrain import Terrain

CELL = 0.1


FLAT = np.zeros((100, 100), dtype=np.float32)  # 10 m x 10 m at CELL


class WestIsSafe:
    """F = 1 - x / 10 (clipped): the further east, the worse. Ignores map and heading."""

    def score(
        self, heights: np.ndarray, cell_size: float, points: np.ndarray, headings: np.ndarray
    ) -> np.ndarray:
        return np.clip(1.0 - points[:, 0] / 10.0, 0.0, 1.0)


class SlopeAffordance:
    """F = clip(1 - |slope along the heading| / max_slope): climbing is hard, traversing easy."""

    def __init__(self, max_slope: float = 0.4, probe: float = 0.2) -> None:
        self.max_slope, self.probe = max_slope, probe

    def score(
        self, heights: np.ndarray, cell_size: float, points: np.ndarray, headings: np.ndarray
    ) -> np.ndarray:
        t = Terrain(heights=heights, cell_size=cell_size)
        step = self.probe * np.column_stack([np.cos(headings), np.sin(headings)])
        dh = t.height_at(points + step) - t.height_at(points - step)
        slope = np.abs(dh) / (2 * self.probe)
        return np.clip(1.0 - slope / self.max_slope, 0.0, 1.0)


def ramp(slope: float) -> Terrain:
    xs = (np.arange(100) + 0.5) * CELL
    return Terrain(heights=np.tile(slope * xs, (100, 1)).astype(np.float32), cell_size=CELL)


def test_densify_hand_worked() -> None:
    pts, hd = densify([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]], points_per_segment=2)
    np.testing.assert_allclose(pts, [[0, 0], [0.5, 0], [1, 0], [1, 0.5], [1, 1]])
    np.testing.assert_allclose(hd, [0, 0, math.pi / 2, math.pi / 2, math.pi / 2])
    pts, hd = densify([[0, 0], [0, 0], [0, -1], [0, -1]], points_per_segment=20)
    assert pts.shape == (61, 2)
    np.testing.assert_allclose(hd, -math.pi / 2)  # still segments take the moving one's heading
    _, hd = densify([[2.0, 2.0], [2.0, 2.0]])
    assert hd.tolist() == [0.0] * 21
    pts, hd = densify([[3.0, 4.0]])
    assert pts.tolist() == [[3.0, 4.0]] and hd.tolist() == [0.0]


def test_greedy_hand_worked() -> None:
    cands = [
        np.array([[0.0, 0.0], [2.0, 0.0]]),  # reaches x = 2 -> 0.8
        np.array([[0.0, 0.0], [1.0, 1.0], [0.0, 3.0]]),  # max x = 1 -> 0.9
        np.array([[0.0, 0.0], [5.0, 0.0], [0.0, 1.0]]),  # max x = 5 -> 0.5, at its vertex 1
    ]
    r = rerank(cands, WestIsSafe(), FLAT, CELL)
    np.testing.assert_allclose(r.scores, [0.8, 0.9, 0.5])
    assert r.chosen == 1 and r.probabilities is None
    assert r.bound_index.tolist() == [20, 20, 20]
    np.testing.assert_allclose(r.bound_points, [[2, 0], [1, 1], [5, 0]])
    assert [len(d) for d in r.dense_paths] == [21, 41, 41]


def test_slope_affordance_uses_the_path_heading() -> None:
    t = ramp(0.2)
    up = np.array([[2.0, 5.0], [6.0, 5.0]])  # climbs: slope 0.2 -> 1 - 0.5
    across = np.array([[4.0, 2.0], [4.0, 8.0]])  # level: 1
    diagonal = np.array([[2.0, 2.0], [6.0, 6.0]])  # 0.2 cos 45 -> 1 - 0.3536
    r = rerank([up, across, diagonal], SlopeAffordance(), t.heights, t.cell_size)
    np.testing.assert_allclose(r.scores, [0.5, 1.0, 1 - 0.2 * math.sqrt(0.5) / 0.4], atol=1e-6)
    assert r.chosen == 1


def test_softmax_probabilities_and_sampling() -> None:
    cands = [np.array([[0.0, 0.0], [2.0, 0.0]]), np.array([[0.0, 0.0], [1.0, 0.0]])]
    r = rerank(
        cands, WestIsSafe(), FLAT, CELL, mode="softmax", beta=0.1, rng=np.random.default_rng(0)
    )
    # scores 0.8 and 0.9; softmax([8, 9]) = [1, e] / (1 + e)
    e = math.e
    assert r.probabilities is not None
    np.testing.assert_allclose(r.probabilities, [1 / (1 + e), e / (1 + e)])
    draws = [
        rerank(cands, WestIsSafe(), FLAT, CELL, mode="softmax", rng=np.random.default_rng(s)).chosen
        for s in range(2000)
    ]
    freq = np.mean(np.array(draws) == 1)
    p1 = e / (1 + e)
    assert abs(freq - p1) < 4 * math.sqrt(p1 * (1 - p1) / 2000)
    # Same seed, same choice; a large beta flattens the distribution.
    a = [
        rerank(cands, WestIsSafe(), FLAT, CELL, mode="softmax", rng=np.random.default_rng(7)).chosen
    ]
    b = [
        rerank(cands, WestIsSafe(), FLAT, CELL, mode="softmax", rng=np.random.default_rng(7)).chosen
    ]
    assert a == b
    np.testing.assert_allclose(softmax_probabilities([0.8, 0.9], 1e6), [0.5, 0.5], atol=1e-6)
    np.testing.assert_allclose(softmax_probabilities([1000.0, 0.0], 1.0), [1.0, 0.0])


def test_bad_input_names_the_value() -> None:
    with pytest.raises(ValueError, match="candidates is empty"):
        rerank([], WestIsSafe(), FLAT, CELL)
    with pytest.raises(ValueError, match=r"candidates\[1\]"):
        rerank([np.zeros((2, 2)), np.zeros((2, 4))], WestIsSafe(), FLAT, CELL)
    with pytest.raises(ValueError, match=r"candidates\[0\] has non-finite"):
        rerank([np.array([[0.0, np.nan], [1.0, 1.0]])], WestIsSafe(), FLAT, CELL)
    with pytest.raises(ValueError, match="rng"):
        rerank([np.zeros((2, 2))], WestIsSafe(), FLAT, CELL, mode="softmax")
    with pytest.raises(ValueError, match="beta"):
        rerank(
            [np.zeros((2, 2))],
            WestIsSafe(),
            FLAT,
            CELL,
            mode="softmax",
            beta=0.0,
            rng=np.random.default_rng(0),
        )
    with pytest.raises(ValueError, match="mode"):
        rerank([np.zeros((2, 2))], WestIsSafe(), FLAT, CELL, mode="best")  # type: ignore[arg-type]

    class Broken:
        def score(self, m: object, c: float, p: np.ndarray, h: np.ndarray) -> np.ndarray:
            return np.full(len(p), 1.5)

    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        rerank([np.zeros((2, 2))], Broken(), FLAT, CELL)


def test_points_off_the_map_score_zero_and_are_not_queried() -> None:
    seen: list[np.ndarray] = []

    class Spy:
        def score(self, m: np.ndarray, c: float, p: np.ndarray, h: np.ndarray) -> np.ndarray:
            seen.append(p.copy())
            return np.ones(len(p))

    # 10 m map; the second path leaves it at x > 10 m.
    r = rerank(
        [np.array([[1.0, 1.0], [3.0, 1.0]]), np.array([[8.0, 1.0], [12.0, 1.0]])], Spy(), FLAT, CELL
    )
    np.testing.assert_allclose(r.scores, [1.0, 0.0])
    assert r.chosen == 0
    np.testing.assert_allclose(r.bound_points[1], [10.2, 1.0])  # first point past the edge
    assert (seen[0][:, 0] <= 10.0).all() and len(seen[0]) == 21 + 11


def test_bad_map_names_the_value() -> None:
    with pytest.raises(ValueError, match="heights must be a 2-D float"):
        rerank([np.zeros((2, 2))], WestIsSafe(), np.zeros(5), CELL)
    with pytest.raises(ValueError, match="heights must be a 2-D float"):
        rerank([np.zeros((2, 2))], WestIsSafe(), np.zeros((4, 4), dtype=int), CELL)
    with pytest.raises(ValueError, match="cell_size"):
        rerank([np.zeros((2, 2))], WestIsSafe(), FLAT, 0.0)
