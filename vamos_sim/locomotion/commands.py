"""Velocity commands of the training environments, held in the world frame.

Each episode starts with ``settle_s`` of zero command (the data set's settle phase), then a
planar command: ``nominal_fraction`` of them at the nominal speed (what the data set commands),
``zero_fraction`` zero for the whole episode (standing still), the rest a uniformly random
speed; ``forward_fraction`` of them along the heading at the reset (the data set's direction),
the rest in a uniformly random direction. The yaw rate either holds the heading the robot had at
the reset (``SpotController``'s rule: ``clip(gain * (yaw0 - yaw))``) or is a constant rate.
A new command is drawn every ``resample_s``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from vamos_sim.locomotion.config import CommandConfig
from vamos_sim.robots.frames import wrap_angle


class Commands:
    """Commands of N environments; ``reset`` rows at episode starts, ``advance`` the clock."""

    def __init__(self, cfg: CommandConfig, num_envs: int, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.rng = rng
        n = num_envs
        self.world = np.zeros((n, 2))
        """(N, 2) the planar command now in force, m/s, world frame."""
        self._goal = np.zeros((n, 2))
        self._rate = np.zeros(n)
        self._hold = np.ones(n, dtype=bool)
        self._yaw0 = np.zeros(n)
        self._t = np.zeros(n)
        self._next = np.zeros(n)
        self._still = np.zeros(n, dtype=bool)
        self.since_onset = np.zeros(n)
        """(N,) seconds since the planar command now in force (or the one to come) began."""
        self.steered = np.zeros(n, dtype=bool)
        """(N,) the episode had a constant yaw-rate command (its path curves: the curriculum
        does not judge it by distance)."""

    def reset(self, rows: NDArray[np.intp], yaw: NDArray[np.float64]) -> None:
        """New episodes for ``rows`` whose bases face ``yaw`` (radians)."""
        self._t[rows] = 0.0
        self.since_onset[rows] = 0.0
        self._yaw0[rows] = yaw
        self._still[rows] = self.rng.random(len(rows)) < self.cfg.zero_fraction
        self.steered[rows] = False
        self._draw(rows)
        self._next[rows] = self.cfg.settle_s + self.cfg.resample_s
        self.world[rows] = 0.0 if self.cfg.settle_s > 0 else self._goal[rows]

    def _draw(self, rows: NDArray[np.intp]) -> None:
        c, k = self.cfg, len(rows)
        if c.forward_fraction > 0:
            forward = self.rng.random(k) < c.forward_fraction
            ang = np.where(forward, self._yaw0[rows], self.rng.uniform(-np.pi, np.pi, k))
        else:  # no extra draw: seeded runs without forward commands stay as they were
            ang = self.rng.uniform(-np.pi, np.pi, k)
        speed = np.where(
            self.rng.random(k) < c.nominal_fraction,
            c.nominal_speed,
            self.rng.uniform(0.0, c.max_speed, k),
        )
        speed = np.where(self._still[rows], 0.0, speed)
        self._goal[rows] = speed[:, None] * np.column_stack([np.cos(ang), np.sin(ang)])
        self._hold[rows] = self.rng.random(k) < c.heading_fraction
        self._rate[rows] = np.where(
            self._still[rows], 0.0, self.rng.uniform(-c.max_yaw_rate, c.max_yaw_rate, k)
        )
        self.steered[rows] |= ~self._hold[rows] & ~self._still[rows]

    def advance(self, dt: float) -> None:
        """Move every environment's clock on by ``dt`` seconds; draw due commands."""
        self._t += dt
        self.since_onset += dt
        due = np.flatnonzero(self._t >= self._next)
        if len(due):
            self._draw(due)
            self._next[due] += self.cfg.resample_s
            self.since_onset[due] = 0.0
        self.since_onset[np.abs(self._t - self.cfg.settle_s) < 0.5 * dt] = 0.0
        settling = self._t < self.cfg.settle_s
        self.world = np.where(settling[:, None], 0.0, self._goal)

    def body_command(self, yaw: NDArray[np.float64]) -> NDArray[np.float64]:
        """(N, 3) body-frame (vx, vy, yaw rate) for bases facing ``yaw`` (radians), as
        ``SpotController.body_command`` turns a world command into one."""
        c, s = np.cos(yaw), np.sin(yaw)
        w = self.world
        vx = c * w[:, 0] + s * w[:, 1]
        vy = -s * w[:, 0] + c * w[:, 1]
        lim = self.cfg.max_yaw_rate
        hold = np.clip(self.cfg.heading_gain * wrap_angle(self._yaw0 - yaw), -lim, lim)
        settling = self._t < self.cfg.settle_s
        rate = np.where(self._hold, hold, np.where(settling, 0.0, self._rate))
        return np.column_stack([vx, vy, rate])
