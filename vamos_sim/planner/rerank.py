"""Re-ranking planner candidates by affordance (section "Affordance Conditional Modulation").

Each candidate world path is densified (the release samples 20 points a segment), every point is
scored by the affordance F at the path's heading there, a path's covered score is its minimum ("a
path is blocked if even one of its elements is blocked"), and one path is chosen greedily (argmax)
or by sampling from ``softmax(F / beta)``.

**A candidate cut short** (where it leaves the image, goes behind something, or leaves the
elevation map) is scored on what it leaves unknown as well as what it covers, when the goal is
given (``rerank(..., goal=...)``; the closed loop always gives it). The rest of the way is taken
as the straight line from the candidate's end to the goal, and scored as unknown cells are
scored (0: the affordance gates a mostly unknown neighbourhood to 0); the path's score is the
length-weighted mean of its covered part (scored by its minimum) and that unknown remainder,
over the first ``reach_m`` metres (6 m) of the route the candidate implies (its own points, then
the remainder)::

    score = covered * reach,   reach = min(L, reach_m) / min(L + d, reach_m) * (0.5 + 0.5 e)

with ``L`` the candidate's length from its first point, ``d`` the distance from its last point
to the goal and ``e = clip((d0 - d) / L, 0, 1)`` its efficiency, ``d0`` the distance from its
first point (:func:`reach`): a candidate that makes no progress toward the goal (along a wall's
face, away from it) counts half its length, one heading straight at it all of it, so a long
candidate sideways does not beat a shorter one that gets somewhere; a detour that must first
turn away (a corridor, a ramp's foot behind the robot) still scores half. A candidate that
ends at the goal, or covers ``reach_m`` metres heading at it, has ``reach = 1`` and scores as
the paper's minimum; a shorter one scores its minimum times the
share of the route it covers. So one that stops short cannot beat one that goes on over the same
ground merely by being shorter: its minimum is at most as high as the longer one's on that
ground would be, and its reach is lower (``tests/test_nav_loop_rules.py``). 6 m: the candidates
of the built-in scenes are 3-7 m long (the 16 m map cut 1 m inside its edge leaves 7 m ahead).

The affordance is anything with the signature of
:meth:`vamos_sim.affordance.AffordanceModel.score` (:class:`Affordance`), so a trained model is
passed as it is: ``rerank(candidates, vamos_sim.affordance.load("hound"), heights, cell_size)``.
The elevation map is ``heights`` (rows, cols) metres, row = y, column = x, origin at the corner of
cell (0, 0) (the :class:`vamos_sim.terrain.Terrain` convention; ``terrain.heights,
terrain.cell_size`` for a simulated scene), NaN = unknown; candidate points are in that map's
frame. Densified points outside the map score 0 (nothing is known there) and are not passed to
the affordance.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

RELEASE_POINTS_PER_SEGMENT = 20
"""Points sampled on each segment of a candidate by the released VAMOS re-ranker."""
REACH_M = 6.0
"""Metres of the route a candidate implies over which its reach is measured (:func:`reach`): a
candidate this long, or one that ends at the goal, is full (module docstring)."""


class Affordance(Protocol):
    """F(M, x, y, a) -> [0, 1]: how likely the robot's controller is to traverse a point."""

    def score(
        self,
        heights: NDArray[np.floating],
        cell_size: float,
        points: NDArray[np.float64],
        headings: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """heights: (rows, cols) metres, NaN = unknown (module docstring). cell_size: metres.
        points: (N, 2) metres, map frame, inside the map. headings: (N,) radians,
        counter-clockwise from the map's +x. Returns (N,) in [0, 1] (1 = traversable)."""
        ...


@dataclass(frozen=True)
class RerankResult:
    """Scores of every candidate and the one chosen. P = number of candidates."""

    chosen: int
    """Index of the chosen candidate."""
    scores: NDArray[np.float64]
    """(P,) path scores, in [0, 1]: ``covered * reach`` (module docstring); without a goal,
    ``covered``."""
    covered: NDArray[np.float64]
    """(P,) the minimum affordance along each densified path (the paper's path score)."""
    reach: NDArray[np.float64]
    """(P,) the share of its route each candidate covers, in [0, 1] (:func:`reach`; all 1
    without a goal)."""
    bound_index: NDArray[np.int64]
    """(P,) index, into the densified path, of the point that bounds each covered score (first
    argmin)."""
    bound_points: NDArray[np.float64]
    """(P, 2) metres, map frame: those bounding points."""
    probabilities: NDArray[np.float64] | None
    """(P,) ``softmax(scores / beta)`` in softmax mode; None in greedy mode."""
    dense_paths: list[NDArray[np.float64]]
    """Per candidate, (M_i, 2) metres: the densified points that were scored."""
    point_scores: list[NDArray[np.float64]]
    """Per candidate, (M_i,) affordance of each densified point."""


def densify(
    path: ArrayLike, points_per_segment: int = RELEASE_POINTS_PER_SEGMENT
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Points along a polyline and the heading of the path at each.

    path: (k, 2) metres. Each of the k - 1 segments contributes ``points_per_segment`` evenly
    spaced points starting at its first vertex; the last vertex is appended, so
    M = (k - 1) * points_per_segment + 1. Heading (radians, ``atan2(dy, dx)``) is that of the
    segment a point lies on (the last vertex takes the last segment's); zero-length segments take
    the heading of the nearest earlier segment with length, else the next; a path that never moves
    has heading 0.
    Returns (points (M, 2), headings (M,)).
    """
    p = np.asarray(path, dtype=np.float64)
    n = int(points_per_segment)
    k = len(p)
    if k == 1:
        return p.copy(), np.zeros(1)
    seg = np.diff(p, axis=0)  # (k-1, 2)
    moving = np.hypot(seg[:, 0], seg[:, 1]) > 0
    heading = np.arctan2(seg[:, 1], seg[:, 0])
    if not moving.any():
        heading[:] = 0.0
    else:
        idx = np.where(moving, np.arange(k - 1), -1)
        idx = np.maximum.accumulate(idx)  # forward fill from the last moving segment
        first = int(np.argmax(moving))
        idx[idx < 0] = first  # leading still segments take the first moving one
        heading = heading[idx]
    s = np.arange(n, dtype=np.float64) / n
    pts = (p[:-1, None, :] + s[None, :, None] * seg[:, None, :]).reshape(-1, 2)
    hd = np.repeat(heading, n)
    return np.vstack([pts, p[-1:]]), np.append(hd, heading[-1])


def reach(path: ArrayLike, goal: ArrayLike, reach_m: float = REACH_M) -> float:
    """The share, in [0, 1], of the route a candidate implies that it covers, weighed by its
    progress toward the goal (module docstring).

    path: (k, 2) metres, its first point where the robot stands; goal: (2,) metres, the same
    frame. With ``L`` the path's length, ``d`` the distance from its last point to the goal and
    ``d0`` from its first: ``min(L, reach_m) / min(L + d, reach_m) * (0.5 + 0.5 * e)``, ``e =
    clip((d0 - d) / L, 0, 1)`` its efficiency (1 heading straight at the goal, 0 making no
    progress); 1 when ``L + d`` is 0 (at the goal already).
    Hand-worked: a straight 3 m path toward a goal 10 m away, ``reach_m`` 6: 3 / 6 = 0.5; the
    same path toward a goal 4 m away: 3 / 4; a 7 m path: 1; a 6 m path square to the line to a
    goal 10 m away: 1 * (0.5 + 0.5 * (10 - 11.66) / 6 clipped to 0) = 0.5."""
    p = np.asarray(path, dtype=np.float64)[:, :2]
    g = np.asarray(goal, dtype=np.float64)[:2]
    length = float(np.hypot(*np.diff(p, axis=0).T).sum()) if len(p) > 1 else 0.0
    d = float(np.hypot(*(g - p[-1])))
    route = min(length + d, reach_m)
    if route <= 0.0:
        return 1.0
    share = min(length, reach_m) / route
    if length <= 0.0:
        return share
    e = min(max((float(np.hypot(*(g - p[0]))) - d) / length, 0.0), 1.0)
    return share * (0.5 + 0.5 * e)


def softmax_probabilities(scores: ArrayLike, beta: float) -> NDArray[np.float64]:
    """(P,) -> (P,) ``softmax(scores / beta)``, computed stably (max subtracted)."""
    z = np.asarray(scores, dtype=np.float64) / beta
    e = np.exp(z - z.max())
    out: NDArray[np.float64] = e / e.sum()
    return out


def _check_candidates(candidates: Sequence[ArrayLike]) -> list[NDArray[np.float64]]:
    if len(candidates) == 0:
        raise ValueError(
            "candidates is empty: rerank needs at least one (k, 2) world path; check that the "
            "planner output parsed and projected onto the ground."
        )
    out = []
    for i, c in enumerate(candidates):
        a = np.asarray(c, dtype=np.float64)
        if a.ndim != 2 or a.shape[1] not in (2, 3) or a.shape[0] == 0:
            raise ValueError(
                f"candidates[{i}] must have shape (k, 2) (or (k, 3), z ignored), got {a.shape}."
            )
        if not np.all(np.isfinite(a[:, :2])):
            raise ValueError(
                f"candidates[{i}] has non-finite points {a.tolist()}; drop invalid (unprojected "
                "off-map or above-horizon) points or paths before re-ranking."
            )
        out.append(a[:, :2])
    return out


def _check_map(heights: ArrayLike, cell_size: float) -> NDArray[np.floating]:
    h = np.asarray(heights)
    if h.ndim != 2 or not np.issubdtype(h.dtype, np.floating):
        raise ValueError(
            f"heights must be a 2-D float (rows, cols) elevation map in metres, got shape "
            f"{h.shape} dtype {h.dtype}; e.g. terrain.heights."
        )
    if not (math.isfinite(cell_size) and cell_size > 0):
        raise ValueError(f"cell_size must be a positive number of metres, got {cell_size!r}.")
    return h


def rerank(
    candidates: Sequence[ArrayLike],
    affordance: Affordance,
    heights: ArrayLike,
    cell_size: float,
    *,
    mode: Literal["greedy", "softmax"] = "greedy",
    beta: float = 0.1,
    rng: np.random.Generator | None = None,
    points_per_segment: int = RELEASE_POINTS_PER_SEGMENT,
    goal: ArrayLike | None = None,
    reach_m: float = REACH_M,
) -> RerankResult:
    """Score candidate paths by affordance and choose one.

    candidates: P paths, each (k_i, 2) metres, in the frame of the map.
    affordance: any :class:`Affordance` (e.g. a :class:`vamos_sim.affordance.AffordanceModel`);
    it is called once, on all densified points inside the map together.
    heights: (rows, cols) float metres, NaN = unknown; cell_size: metres (module docstring).
    mode: ``"greedy"`` chooses the argmax (first on ties); ``"softmax"`` samples from
    ``softmax(scores / beta)`` with ``rng``. beta: softmax temperature (> 0; the paper gives no
    value, 0.1 here). rng: required in softmax mode (no global random state).
    points_per_segment: densification (the release: 20).
    goal: (2,) metres, the map's frame: score each candidate on what it leaves unknown on the
    way there too (``covered * reach``, module docstring), its first point being where the robot
    stands; None: the covered score alone (the paper's). reach_m: metres (> 0), :func:`reach`.
    """
    paths = _check_candidates(candidates)
    h = _check_map(heights, cell_size)
    if mode not in ("greedy", "softmax"):
        raise ValueError(f"mode must be 'greedy' or 'softmax', got {mode!r}.")
    if int(points_per_segment) != points_per_segment or points_per_segment < 1:
        raise ValueError(
            f"points_per_segment must be a positive integer, got {points_per_segment!r}."
        )
    goal_xy: NDArray[np.float64] | None = None
    if goal is not None:
        goal_xy = np.asarray(goal, dtype=np.float64).reshape(-1)
        if goal_xy.shape != (2,) or not np.all(np.isfinite(goal_xy)):
            raise ValueError(f"goal must be a finite (x, y) in metres, got {goal!r}.")
        if not (math.isfinite(reach_m) and reach_m > 0):
            raise ValueError(f"reach_m must be a positive number of metres, got {reach_m!r}.")
    if mode == "softmax":
        if not (math.isfinite(beta) and beta > 0):
            raise ValueError(f"beta must be a positive temperature, got {beta!r}.")
        if rng is None:
            raise ValueError("softmax mode samples: pass rng=np.random.default_rng(seed).")

    dense = [densify(p, points_per_segment) for p in paths]
    sizes = [len(pts) for pts, _ in dense]
    all_pts = np.concatenate([pts for pts, _ in dense])
    all_hd = np.concatenate([hd for _, hd in dense])
    size_x, size_y = h.shape[1] * cell_size, h.shape[0] * cell_size
    inside = (all_pts[:, 0] >= 0) & (all_pts[:, 0] <= size_x)
    inside &= (all_pts[:, 1] >= 0) & (all_pts[:, 1] <= size_y)
    f = np.zeros(len(all_pts))
    if inside.any():
        n_in = int(inside.sum())
        f_in = np.asarray(
            affordance.score(h, float(cell_size), all_pts[inside], all_hd[inside]),
            dtype=np.float64,
        )
        if f_in.shape != (n_in,):
            raise ValueError(
                f"affordance.score returned shape {f_in.shape} for {n_in} points; it must "
                "return one score per point, shape (N,)."
            )
        f[inside] = f_in
    if not np.all(np.isfinite(f)) or f.min() < 0.0 or f.max() > 1.0:
        raise ValueError(
            f"affordance.score must return finite values in [0, 1], got range "
            f"[{np.nanmin(f)}, {np.nanmax(f)}]."
        )
    per_path = np.split(f, np.cumsum(sizes)[:-1])
    bound_index = np.array([int(np.argmin(s)) for s in per_path], dtype=np.int64)
    covered = np.array([s[i] for s, i in zip(per_path, bound_index, strict=True)])
    if goal_xy is None:
        share = np.ones(len(paths))
    else:
        share = np.array([reach(p, goal_xy, reach_m) for p in paths])
    scores = covered * share
    bound_points = np.stack([d[0][i] for d, i in zip(dense, bound_index, strict=True)])

    probabilities: NDArray[np.float64] | None = None
    if mode == "greedy":
        chosen = int(np.argmax(scores))
    else:
        assert rng is not None
        probabilities = softmax_probabilities(scores, beta)
        chosen = int(rng.choice(len(scores), p=probabilities))
    return RerankResult(
        chosen=chosen,
        scores=scores,
        covered=covered,
        reach=share,
        bound_index=bound_index,
        bound_points=bound_points,
        probabilities=probabilities,
        dense_paths=[d[0] for d in dense],
        point_scores=per_path,
    )
