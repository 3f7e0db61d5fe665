"""The candidates of a planning step, as both faces of the loop get them: the planner's pixel
paths walked onto the ground and cut to the robot's elevation map, scored, and sampled again
when none reaches the minimum score.

``bench`` (``runner.run_batch``) scores them with the robot's affordance model and picks one by
its selection mode; the gymnasium env (``envs.NavEnv``) offers them to its agent. Both take them
from :func:`plan_step` (:func:`ground_candidates`, :func:`score`), so the two choose among the
same world paths, scored by the same rule.

**The score** is ``planner.rerank``'s with the goal given: the minimum affordance along the
candidate from where the robot stands (the paper's) times its reach, the share of the route it
implies that it covers (its points, then the straight line on to the current goal, over
``rerank.REACH_M``, 6 m; the unknown remainder scores 0, as unknown cells do). A candidate cut
short where it leaves the image, goes behind something or leaves the map scores what it covers
times that share, so it cannot beat one that goes on over the same ground by being shorter.

**The minimum** (``EpisodeConfig.min_score``, with modulation): when no candidate of a step
reaches it, :func:`plan_step` samples again, ``resample_rounds`` times (:func:`resampled`: the
scripted planner with more candidates, ``RESAMPLE_CANDIDATES``, at twice the temperature each
round, up to 1.0 or the base's if higher; the route-free sampler likewise; any other proposer:
another draw); the step's
candidates are those of the first round with one at the minimum (or of the last). If still none
reaches it the caller decides ``episode.LOOK``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vamos_sim.nav.proposer import PlannerView, Proposal, Proposer
from vamos_sim.nav.sensing import SensingConfig, elevation_map, map_origin
from vamos_sim.planner import Affordance, RerankResult, rerank

MAP_MARGIN_M = 1.0
"""Candidates are cut this far inside the elevation map's edge, metres (the affordance crop
reaching past the map sees unknown cells there): ``RunConfig.map_margin_m``'s default and the
gymnasium env's."""
RESAMPLE_CANDIDATES = 8
"""Candidates the scripted planner is asked for when a step samples again (at least its own
count): the gymnasium env's ``MAX_CANDIDATES`` rows, so both faces see every one."""
RESAMPLE_TEMPERATURE = 1.0
"""The highest temperature a resampled scripted planner reaches (the paper's highest, the
obstacle experiments'), unless its own is higher."""


@dataclass(frozen=True, kw_only=True, eq=False)
class Candidates:
    """One planning step's candidates."""

    proposal: Proposal
    """What the planner proposed: every pixel path, in its order, and its labels."""
    keep: list[int]
    """Indices into ``proposal.pixel_paths`` of the paths that reach the ground ahead, in order."""
    world: list[NDArray[np.float64]]
    """Per kept path, (k, 2) world (x, y) metres, k >= 1, cut to the map less its margin (the
    robot's position not included)."""
    origin: NDArray[np.float64]
    """(2,) world (x, y) of the elevation map's corner, metres."""

    @property
    def labels(self) -> list[str]:
        """Per kept path, its route (``"mistake"`` for a planner mistake)."""
        return [self.proposal.labels[i] for i in self.keep]

    @property
    def pixel_paths(self) -> list[NDArray[np.float64]]:
        """Per kept path, (k, 2) pixels (u, v)."""
        return [self.proposal.pixel_paths[i] for i in self.keep]


def ground_candidates(
    view: PlannerView, proposal: Proposal, sensing: SensingConfig, map_margin_m: float
) -> Candidates:
    """``proposal``'s paths that reach the ground (:func:`on_ground`), each cut where it leaves
    the ``sensing`` map around the robot less ``map_margin_m`` metres (:func:`inside`)."""
    here = np.array([view.pose.x, view.pose.y])
    world, keep = on_ground(view, proposal.pixel_paths)
    origin = map_origin(view.terrain, here, sensing)
    size = round(sensing.map_size_m / view.terrain.cell_size) * view.terrain.cell_size
    world = [inside(w, origin, size, map_margin_m) for w in world]
    return Candidates(proposal=proposal, keep=keep, world=world, origin=origin)


def on_ground(
    view: PlannerView, pixel_paths: list[NDArray[np.float64]]
) -> tuple[list[NDArray[np.float64]], list[int]]:
    """Unproject pixel paths onto the heightfield; keep each path's leading valid points that
    lead away from the robot (at least 2). Returns ((k, 2) world metres per path kept, indices
    of the paths kept)."""
    out, keep = [], []
    here = np.array([view.pose.x, view.pose.y])
    for i, uv in enumerate(pixel_paths):
        pts, ok = view.rig.unproject_to_ground(uv, view.terrain, view.pose)
        n = len(ok) if ok.all() else int(np.argmin(ok))
        # A hidden point's pixel lands on what hides it, nearer than the points before: drop
        # every point that is not farther from the robot than all before it.
        d = np.hypot(*(pts[:n, :2] - here).T)
        ahead = d > np.maximum.accumulate(np.concatenate([[0.0], d[:-1]]))
        if ahead.sum() >= 2:
            out.append(pts[:n][ahead, :2])
            keep.append(i)
    return out, keep


def inside(
    path: NDArray[np.float64], origin: NDArray[np.float64], size: float, margin: float
) -> NDArray[np.float64]:
    """The leading points of a (k, 2) world path inside the map square of side ``size`` metres
    at ``origin``, ``margin`` metres in from its edge (at least the first point)."""
    p = path - origin
    ok = np.all((p >= margin) & (p <= size - margin), axis=1)
    n = len(ok) if ok.all() else max(1, int(np.argmin(ok)))
    return path[:n]


@dataclass(frozen=True, kw_only=True, eq=False)
class PlanningStep:
    """One planning step's candidates (of the round it settled on) and their scores."""

    candidates: Candidates
    """The round's candidates (:func:`ground_candidates`)."""
    scores: NDArray[np.float64] | None
    """(len(candidates.world),) their scores in [0, 1] (module docstring); None when no
    affordance was given."""
    ranked: RerankResult | None
    """The whole re-ranking (covered minima, reaches, point scores); None without candidates or
    without an affordance."""
    heights: NDArray[np.float32] | None
    """(rows, cols) the elevation map scored on, metres (NaN: unknown); None when nothing was
    scored."""
    rounds: int
    """Rounds of sampling again it took (0: the first proposal)."""
    min_score: float
    """The minimum it was held to (0: none)."""

    @property
    def usable(self) -> NDArray[np.bool_]:
        """(len(candidates.world),) the candidates at the minimum score (all, without one)."""
        n = len(self.candidates.world)
        if self.scores is None or self.min_score <= 0:
            return np.ones(n, dtype=bool)
        return np.asarray(self.scores >= self.min_score)


def score(
    view: PlannerView,
    cands: Candidates,
    affordance: Affordance,
    heights: NDArray[np.floating],
) -> RerankResult:
    """Score ``cands`` (at least one) on ``heights``, the elevation map at ``cands.origin``
    (module docstring): each from where the robot stands, toward ``view.goal_world``."""
    here = np.array([view.pose.x, view.pose.y])
    paths = [np.vstack([here, w]) - cands.origin for w in cands.world]
    goal = np.asarray(view.goal_world, dtype=np.float64) - cands.origin
    return rerank(paths, affordance, heights, view.terrain.cell_size, mode="greedy", goal=goal)


def resampled(proposer: Proposer, round_: int) -> Proposer:
    """The proposer of sampling round ``round_`` (>= 1; module docstring): one with a
    ``resampled(temperature, num_candidates)`` method (the scripted planner, the sampler) with
    more candidates at a higher temperature; any other, itself (another draw)."""
    again = getattr(proposer, "resampled", None)
    if again is None:
        return proposer  # another draw from its own sampler
    c = proposer.config  # type: ignore[attr-defined]
    hottest = max(RESAMPLE_TEMPERATURE, c.temperature)
    out: Proposer = again(
        temperature=min(c.temperature * 2.0**round_, hottest),
        num_candidates=max(c.num_candidates, RESAMPLE_CANDIDATES),
    )
    return out


def plan_step(
    view: PlannerView,
    proposer: Proposer,
    rng: np.random.Generator,
    *,
    sensing: SensingConfig,
    map_margin_m: float,
    affordance: Affordance | None = None,
    map_rng: np.random.Generator | None = None,
    min_score: float = 0.0,
    resample_rounds: int = 0,
) -> PlanningStep:
    """Propose, walk onto the ground, score (with ``affordance``; the elevation map drawn once,
    with ``map_rng``, when there is something to score) and, while no candidate reaches
    ``min_score`` (> 0), sample again up to ``resample_rounds`` times (module docstring)."""
    heights: NDArray[np.float32] | None = None
    for r in range(resample_rounds + 1 if min_score > 0 else 1):
        prop = proposer if r == 0 else resampled(proposer, r)
        cands = ground_candidates(view, prop.propose(view, rng), sensing, map_margin_m)
        ranked = None
        if affordance is not None and cands.world:
            if heights is None:
                here = np.array([view.pose.x, view.pose.y])
                heights, _ = elevation_map(view.terrain, here, sensing, map_rng)
            ranked = score(view, cands, affordance, heights)
        step = PlanningStep(
            candidates=cands,
            scores=None if ranked is None else np.asarray(ranked.scores, dtype=np.float64),
            ranked=ranked,
            heights=heights,
            rounds=r,
            min_score=min_score if affordance is not None else 0.0,
        )
        if step.usable.any() or affordance is None:
            return step
    return step
