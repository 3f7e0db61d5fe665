"""The candidates of a planning step, as both faces of the loop get them: the planner's pixel
paths walked onto the ground and cut to the robot's elevation map.

``bench`` (``runner.run_batch``) scores them with the robot's affordance model and picks one by
its selection mode; the gymnasium env (``envs.NavEnv``) offers them to its agent. Both take them
from :func:`ground_candidates`, so the two choose among the same world paths.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vamos_sim.nav.proposer import PlannerView, Proposal
from vamos_sim.nav.sensing import SensingConfig, map_origin

MAP_MARGIN_M = 1.0
"""Candidates are cut this far inside the elevation map's edge, metres (the affordance crop
reaching past the map sees unknown cells there): ``RunConfig.map_margin_m``'s default and the
gymnasium env's."""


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
