"""The terrain curriculum (legged_gym's rule): levels per environment, promotion by distance.

Environment ``i`` always walks tiles of kind ``i % kinds``; its level starts uniformly in
``[0, max_init_level]``. At the end of an episode it moves up a level when it walked farther
than ``promote_fraction`` of the tile edge or 80 % of a commanded displacement over 2 m, and
down when it walked less than
``demote_fraction`` of the distance it was commanded to walk, or fell (an episode steered by
a yaw-rate command walks a curve: only a fall demotes it). An environment that
passes the top level is sent to a random level (legged_gym), so the hardest tiles never take
the whole batch. With ``adaptive`` off, every episode draws a uniformly random level
(legged_gym's ``curriculum=False``), from ``min_level`` up. Starts are uniform over the tile
(0.5 m from its rim) at a random heading.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from vamos_sim.locomotion.config import CurriculumConfig
from vamos_sim.locomotion.tiles import TerrainGrid

#: An episode that covered this fraction of a commanded displacement over 2 m is promoted too
#: (8 s episodes with a new command at 4.5 s rarely end 4 m from their start, legged_gym's bar).
PROMOTE_OF_COMMAND = 0.8
#: Starts keep this far from a tile's rim, metres.
START_MARGIN_M = 0.5


class Curriculum:
    """Levels and kinds of N environments on ``grid``."""

    def __init__(
        self, grid: TerrainGrid, cfg: CurriculumConfig, num_envs: int, rng: np.random.Generator
    ) -> None:
        self.grid = grid
        self.cfg = cfg
        self.rng = rng
        self.kinds = np.arange(num_envs) % len(grid.kinds)
        if cfg.adaptive:
            self.levels = rng.integers(0, cfg.max_init_level + 1, num_envs)
        else:
            self.levels = rng.integers(cfg.min_level, grid.num_levels, num_envs)

    def update(
        self,
        rows: NDArray[np.intp],
        walked: NDArray[np.float64],
        commanded: NDArray[np.float64],
        fell: NDArray[np.bool_],
        steered: NDArray[np.bool_] | None = None,
    ) -> None:
        """End of episode for ``rows``: walked / commanded displacements (metres), falls, and
        which episodes were steered by a yaw-rate command (curved paths: only a fall moves them)."""
        if not self.cfg.adaptive:
            self.levels[rows] = self.rng.integers(
                self.cfg.min_level, self.grid.num_levels, len(rows)
            )
            return
        far = walked > self.cfg.promote_fraction * self.grid.tile_size
        up = far | ((walked > PROMOTE_OF_COMMAND * commanded) & (commanded > 2.0))
        down = ((walked < self.cfg.demote_fraction * commanded) | fell) & ~up
        if steered is not None:
            up &= ~steered
            down &= ~steered | fell
        lv = self.levels[rows] + up.astype(np.int64) - down.astype(np.int64)
        top = self.grid.num_levels
        lv = np.where(lv >= top, self.rng.integers(0, top, len(rows)), np.clip(lv, 0, top - 1))
        self.levels[rows] = lv

    def set_levels(self, levels: NDArray[np.int64]) -> None:
        """Restore levels (from a checkpoint); clipped to the grid (and to ``min_level``)."""
        lo = 0 if self.cfg.adaptive else self.cfg.min_level
        self.levels = np.clip(np.asarray(levels, dtype=np.int64), lo, self.grid.num_levels - 1)

    def sample_starts(
        self, rows: NDArray[np.intp]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """((K, 2) terrain-frame start points, (K,) headings) on each row's tile."""
        o = self.grid.origins[self.levels[rows], self.kinds[rows]]
        span = self.grid.tile_size - 2 * START_MARGIN_M
        xy = o + START_MARGIN_M + self.rng.uniform(0.0, span, (len(rows), 2))
        return xy, self.rng.uniform(-np.pi, np.pi, len(rows))
