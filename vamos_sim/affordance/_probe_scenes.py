"""The probe suite's scenes: one primitive feature on flat ground each, built in code.

Every scene is an 8 m x 8 m tile at 0.05 m cells. Its feature's face is the line ``x = FACE_X``
(3.8 m), across the whole tile, and the robot approaches it along +x (turned by the probe's
heading) towards the point ``(FACE_X, CROSS_Y)`` on it; ``s = x - FACE_X`` is the distance past
the face. Heights (metres, ground 0 before the face unless said):

==================  =========================================================================
``flat``            nothing (the control: far from anything, every probe succeeds)
``step_up_H``       ``H`` for ``s >= 0``: an isolated step or kerb up
``ledge_down_H``    ``H`` for ``s < 0`` (the robot starts on the ledge), 0 beyond
``box_H``           ``H`` for ``0 <= s < 1`` m within 1.5 m of ``CROSS_Y``: a box to climb over
``wall``            0.6 m for ``0 <= s < 0.3`` m: too high for either robot
``ditch_W``         -0.3 m for ``0 <= s < W``: a ditch 0.3 m deep
``slope_up_G``      ``G * s`` for ``s >= 0`` (rise per metre)
``slope_down_G``    ``-G * s`` for ``s >= 0``
``slope_across_G``  ``G * (y - CROSS_Y)``, blended in over the first metre past the face: ground
                    tilted across the direction of travel
``stairs_up_R``     a flight of 10 rises ``R`` on 0.3 m treads, the first riser at ``s = 0``
``stairs_down_R``   the same flight down from a landing 10 ``R`` high
==================  =========================================================================

These are not terrains of any generator or preset (``vamos_sim.terrain``): no training set holds
them. ``FEATURES`` lists the suite, by name, in order; ``family(name)`` is the part before the
size (``step_up``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from vamos_sim.terrain import Terrain, cell_grid

#: Tile size (x, y), metres, and cell size, metres.
TILE_M: tuple[float, float] = (8.0, 8.0)
CELL_M = 0.05
#: Where the face lies (x) and where a probe's path meets it (y), metres, tile frame.
FACE_X = 3.8
CROSS_Y = 4.0
#: The ditches' depth, the wall's height and thickness, metres.
DITCH_DEPTH_M = 0.3
WALL_HEIGHT_M, WALL_THICKNESS_M = 0.6, 0.3
#: A box's length along the approach and half-width across it, metres.
BOX_LENGTH_M, BOX_HALF_WIDTH_M = 1.0, 1.5
#: Stair flights: rises and tread length, metres.
STAIR_RISES, STAIR_RUN_M = 10, 0.3

Heights = Callable[[NDArray[np.float64], NDArray[np.float64]], NDArray[np.float64]]
"""``(s, y) -> heights``: (rows, cols) metres from the distance past the face and y, metres."""


def _step_up(h: float) -> Heights:
    return lambda s, y: np.where(s >= 0.0, h, 0.0)


def _ledge_down(h: float) -> Heights:
    return lambda s, y: np.where(s < 0.0, h, 0.0)


def _box(h: float) -> Heights:
    return lambda s, y: np.where(
        (s >= 0.0) & (s < BOX_LENGTH_M) & (np.abs(y - CROSS_Y) < BOX_HALF_WIDTH_M), h, 0.0
    )


def _wall(s: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.where((s >= 0.0) & (s < WALL_THICKNESS_M), WALL_HEIGHT_M, 0.0)


def _ditch(w: float) -> Heights:
    return lambda s, y: np.where((s >= 0.0) & (s < w), -DITCH_DEPTH_M, 0.0)


def _slope(g: float) -> Heights:
    return lambda s, y: g * np.maximum(s, 0.0)


def _slope_across(g: float) -> Heights:
    return lambda s, y: g * (y - CROSS_Y) * np.clip(s, 0.0, 1.0)


def _stairs(r: float, *, down: bool) -> Heights:
    def heights(s: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
        up = np.where(s >= 0.0, np.minimum(np.floor(s / STAIR_RUN_M) + 1, STAIR_RISES), 0.0)
        return r * ((STAIR_RISES - up) if down else up)

    return heights


def _features() -> dict[str, Heights]:
    f: dict[str, Heights] = {"flat": lambda s, y: np.zeros_like(s)}
    f |= {f"step_up_{h:.2f}": _step_up(h) for h in (0.05, 0.10, 0.15, 0.20, 0.30, 0.40)}
    f |= {f"ledge_down_{h:.2f}": _ledge_down(h) for h in (0.05, 0.10, 0.20, 0.30, 0.40)}
    f |= {f"box_{h:.2f}": _box(h) for h in (0.10, 0.20, 0.30)}
    f["wall"] = _wall
    f |= {f"ditch_{w:.1f}": _ditch(w) for w in (0.2, 0.4, 0.6, 0.8)}
    for g in (0.1, 0.2, 0.3, 0.4, 0.5):
        f[f"slope_up_{g:.1f}"] = _slope(g)
        f[f"slope_down_{g:.1f}"] = _slope(-g)
        f[f"slope_across_{g:.1f}"] = _slope_across(g)
    for r in (0.06, 0.10, 0.14, 0.17, 0.20):
        f[f"stairs_up_{r:.2f}"] = _stairs(r, down=False)
        f[f"stairs_down_{r:.2f}"] = _stairs(r, down=True)
    return f


FEATURES: dict[str, Heights] = _features()
"""The suite's features by name, in order (module doc)."""


def family(name: str) -> str:
    """A feature's family: its name without the size (``step_up_0.15`` -> ``step_up``)."""
    head, _, tail = name.rpartition("_")
    return head if head and tail.replace(".", "").isdigit() else name


def families() -> tuple[str, ...]:
    """The families of ``FEATURES``, in order."""
    return tuple(dict.fromkeys(family(n) for n in FEATURES))


def scene(name: str) -> Terrain:
    """The tile of feature ``name`` (a key of ``FEATURES``): (160, 160) heights, metres."""
    x, y = cell_grid(*TILE_M, CELL_M)
    h = FEATURES[name](x - FACE_X, y)
    return Terrain(np.asarray(h, dtype=np.float32), CELL_M, kind=f"probe:{name}")
