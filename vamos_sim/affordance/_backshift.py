"""Back-shift augmentation: a rollout's label also holds for a start further back on flat ground.

The default data sets start rollouts on the generated terrains' 2 m flats or on the features
themselves, so a feature more than ~1 m ahead of a start is rare (2 of ~2,000 stairs rows of a
Hound development set had their first riser more than 1 m ahead), and the model extrapolates
there, optimistically. But a robot started ``d`` metres further back, on flat ground straight
behind the start, drives those ``d`` metres and then meets what the original start met: a
success stays a success (it now covers less than the horizon past the original start) and a
failure stays a failure if it still happens within the horizon (``duration + d / speed <=
horizon - margin``). Each training row is copied to every shift ``d`` of
``TrainConfig.backshift_m`` whose approach passes the flatness test (heights along the approach,
at the centre and ``lateral_m`` to either side every 0.1 m, within ``flat_tol_m`` of the start's)
and lies inside the terrain. Validation and test rows are never shifted.

The assumption is that the controller arriving at speed does what it does from rest; for Hound
on 0.08-0.15 m stairs approached from 1 m both fail (16 of 16 rollouts each, hand-built scene).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from vamos_sim.affordance._crop import crop_inputs, prepare_map
from vamos_sim.robots import get_robot
from vamos_sim.terrain import Terrain

if TYPE_CHECKING:
    from vamos_sim.affordance.train import Examples, TrainConfig

HORIZON_S = 3.0
"""The rollout horizon the labels were made with (``LabelConfig.horizon_s``), seconds."""
MARGIN_S = 0.3
"""A shifted failure must still terminate this long before the horizon, seconds."""
FLAT_TOL_M = 0.02
"""Largest height difference from the start along a flat approach, metres."""
LATERAL_M = 0.3
"""Half-width of the approach that must be flat, metres."""
EDGE_M = 0.6
"""A shifted start stays this far inside the terrain, metres."""


def backshift(
    ex: Examples, terrain: Callable[[int], Terrain], cfg: TrainConfig, *, robot: str
) -> Examples:
    """The shifted copies of the rows of ``ex`` (module doc)."""
    speed = get_robot(robot).command_speed
    keep: list[Examples] = []
    for t in np.unique(ex.terrain):
        sel = np.flatnonzero(ex.terrain == t)
        ter = terrain(int(t))
        prep = prepare_map(cfg.crop, ter.heights, ter.cell_size)
        sx, sy = ter.size
        p, a = ex.xy[sel], ex.heading[sel]
        d = np.column_stack([np.cos(a), np.sin(a)])
        side = np.column_stack([-d[:, 1], d[:, 0]])
        z0 = ter.height_at(p)
        for shift in cfg.backshift_m:
            ok = ex.success[sel] | (ex.duration[sel] + shift / speed <= HORIZON_S - MARGIN_S)
            q = p - shift * d
            ok &= (q[:, 0] >= EDGE_M) & (q[:, 0] <= sx - EDGE_M)
            ok &= (q[:, 1] >= EDGE_M) & (q[:, 1] <= sy - EDGE_M)
            s = np.arange(0.0, shift + 1e-9, 0.1)
            for lat in (-LATERAL_M, 0.0, LATERAL_M):
                path = p[:, None, :] - s[None, :, None] * d[:, None, :] + lat * side[:, None, :]
                ok &= np.abs(ter.height_at(path) - z0[:, None]).max(axis=1) <= FLAT_TOL_M
            idx = sel[ok]
            if len(idx) == 0:
                continue
            sub = ex.take(np.isin(np.arange(len(ex.success)), idx))
            x, g = crop_inputs(cfg.crop, prep, ter.cell_size, q[ok], a[ok])
            keep.append(
                type(sub)(
                    x=x,
                    gate=g,
                    success=sub.success,
                    target=sub.target,
                    terrain=sub.terrain,
                    kind=sub.kind,
                    row=np.full(len(idx), -1),
                    xy=q[ok],
                    heading=a[ok],
                    duration=sub.duration + shift / speed,
                )
            )
    if not keep:
        return ex.take(np.zeros(len(ex.success), dtype=bool))
    out = keep[0]
    for k in keep[1:]:
        out = out.concat(k)
    return out
