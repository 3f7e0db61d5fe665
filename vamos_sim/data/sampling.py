"""Where a data set's rollouts start: positions and headings drawn for one terrain.

``sample_starts(size, count, rng, ...)`` gives ``count`` starts on a terrain of ``size`` metres:
headings over the paper's 8 bins of 45 deg, as evenly as ``count`` allows (every bin ``count //
8`` or one more times, the extra bins drawn at random), and positions uniform over the part of
the terrain from which a rollout along its heading stays clear of the edge:

- at least ``margin_m`` (``LabelConfig.off_map_margin_m``) from every edge, and
- at least ``margin_m + travel_m`` from the edge ahead, along the heading, where ``travel_m``
  is how far the robot can go in one horizon (command speed x horizon x a 15% allowance).

Optionally only where the robot can be placed at all (``accept``): a start must be a place the
robot stands on, as after a reset in Isaac Lab or legged_gym, not the top of a wall.

For a heading ``(c, s)`` that region is a box, so drawing uniformly in it needs no rejection:
``x in [m + max(0, -c) t, X - m - max(0, c) t]`` and the same for ``y``. On the paper's 10 m
terrains with a 3 s horizon at 1 m/s this keeps every start 0.6 m from every edge and 4.05 m
from the edge it heads for, so no rollout that follows its heading leaves the map.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

#: ``(starts (n, 2) metres, headings (n,) rad) -> (n,) bool``: which starts to keep.
Accept = Callable[[NDArray[np.float64], NDArray[np.float64]], NDArray[np.bool_]]
#: Rounds of redrawing the rejected starts before the rest are kept as they are.
MAX_REDRAWS = 50

#: Heading bins: bin b is ``b * 45`` degrees (0 = +x, counter-clockwise).
HEADING_BINS = 8
#: Allowance on the distance a robot travels in one horizon (speed overshoot, drift).
TRAVEL_ALLOWANCE = 1.15


def heading_of_bin(bins: NDArray[np.integer] | int) -> NDArray[np.float64]:
    """Bin index -> heading, radians in [0, 2 pi)."""
    return np.asarray(bins, dtype=np.float64) * (2.0 * math.pi / HEADING_BINS)


def travel_distance(command_speed: float, horizon_s: float) -> float:
    """How far ahead of a start the edge must be, metres: speed x horizon x the allowance."""
    return float(command_speed) * float(horizon_s) * TRAVEL_ALLOWANCE


def sample_starts(
    size: tuple[float, float],
    count: int,
    rng: np.random.Generator,
    *,
    margin_m: float,
    travel_m: float,
    accept: Accept | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """``count`` starts on a terrain of ``size`` = (x, y) metres (origin at its corner).

    accept: keeps only starts it accepts (e.g. where the robot can be placed, see
    ``vamos_sim.sim.standable``): a rejected start is drawn again, in the same heading bin and
    region, up to ``MAX_REDRAWS`` times, after which it is kept as it is (and its rollout shows
    what happens there). Returns (starts (count, 2) metres, terrain frame; heading bins
    (count,) in 0..7).
    Raises ``ValueError`` if the terrain is too small for a rollout of ``travel_m`` in some
    heading (it needs ``2 * margin_m + travel_m`` along each axis).
    """
    sx, sy = float(size[0]), float(size[1])
    need = 2.0 * margin_m + travel_m
    if min(sx, sy) < need:
        raise ValueError(
            f"a {sx:g} m x {sy:g} m terrain is too small for rollouts of {travel_m:.2f} m with a "
            f"{margin_m:g} m edge margin (each side needs >= {need:.2f} m); use larger terrains "
            "or a shorter horizon"
        )
    reps = -(-count // HEADING_BINS)
    bins = np.tile(np.arange(HEADING_BINS), reps)[:count]
    extra = count % HEADING_BINS
    if extra:  # which bins get the one extra start: drawn, so no bin is favoured overall
        full = (count // HEADING_BINS) * HEADING_BINS
        bins[full:] = np.sort(rng.choice(HEADING_BINS, size=extra, replace=False))
    bins = rng.permutation(bins).astype(np.int64)
    theta = heading_of_bin(bins)
    c, s = np.cos(theta), np.sin(theta)
    lo_x = margin_m + np.maximum(0.0, -c) * travel_m
    hi_x = sx - margin_m - np.maximum(0.0, c) * travel_m
    lo_y = margin_m + np.maximum(0.0, -s) * travel_m
    hi_y = sy - margin_m - np.maximum(0.0, s) * travel_m
    lo, span = np.column_stack([lo_x, lo_y]), np.column_stack([hi_x - lo_x, hi_y - lo_y])
    starts = lo + rng.random((count, 2)) * span
    if accept is not None:
        todo = np.flatnonzero(~accept(starts, theta))
        for _ in range(MAX_REDRAWS):
            if not len(todo):
                break
            starts[todo] = lo[todo] + rng.random((len(todo), 2)) * span[todo]
            todo = todo[~accept(starts[todo], theta[todo])]
    return starts, bins
