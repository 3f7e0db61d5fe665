"""The Terrain type: validation and bilinear sampling with hand-worked numbers."""

import numpy as np
import pytest

from vamos_sim.terrain import Terrain, generate, kinds


def test_hand_built_terrain_and_bilinear_height() -> None:
    h = np.array([[0.0, 1.0], [2.0, 3.0]])
    t = Terrain(h, 1.0)
    assert t.heights.dtype == np.float32 and t.shape == (2, 2) and t.size == (2.0, 2.0)
    # Cell centres at 0.5 and 1.5: the midpoint is the mean of the four cells.
    assert t.height_at([1.0, 1.0]) == pytest.approx(1.5)
    # Along x at y = 0.5 (row 0): 0 -> 1; along y at x = 0.5 (col 0): 0 -> 2.
    assert t.height_at([[0.75, 0.5]]) == pytest.approx([0.25])
    assert t.height_at([0.5, 1.25]) == pytest.approx(1.5)
    # Beyond the border the surface is clamped flat.
    assert t.height_at([-3.0, 0.5]) == pytest.approx(0.0)
    assert t.height_at(np.zeros((4, 3, 2))).shape == (4, 3)


def test_heights_are_read_only_copies() -> None:
    h = np.zeros((3, 3))
    t = Terrain(h, 0.1)
    h[0, 0] = 5.0
    assert t.heights[0, 0] == 0.0
    with pytest.raises(ValueError):
        t.heights[0, 0] = 1.0


@pytest.mark.parametrize(
    ("heights", "cell", "match"),
    [
        (np.zeros(5), 0.1, "2-D"),
        (np.zeros((1, 5)), 0.1, "at least 2 x 2"),
        (np.zeros((3, 3)), 0.0, "positive"),
        (np.zeros((3, 3)), float("nan"), "positive"),
        (np.array([[0.0, np.nan], [0.0, 0.0]]), 0.1, "non-finite"),
    ],
)
def test_bad_terrain_is_refused(heights: np.ndarray, cell: float, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Terrain(heights, cell)


def test_unknown_kind_lists_the_kinds() -> None:
    with pytest.raises(ValueError, match="known kinds"):
        generate("lava", seed=0)
    assert all(isinstance(k, str) for k in kinds())
