"""The perceptive trot as the base of a residual policy: per-environment resets and its clock.

The learned policy's action (``NUM_ACTIONS`` = 15) is a residual on the perceptive ``TrotGait``
(``vamos_sim.robots.gait``): 12 joint-target offsets added to the trot's targets, and 3 offsets
of the velocity command the trot is given (vx, vy, yaw rate: the policy can slow the trot down a
staircase or lean into a turn, coherent changes that joint offsets alone would have to learn;
policies trained with ``EnvConfig.offset_when_walking`` offset only a walking command,
``offset_command``; with ``stand_with_trot`` the joint offsets too, ``joint_offsets``).
The policy starts where the trot is (a zero residual is the trot itself) and PPO only has to
learn the corrections. ``TrotDriver`` runs one
``TrotGait`` over a persistent batch whose environments reset at different times: the gait's
clock is global (its legs' phases come from one ``time_s``), and ``reset_rows`` has
``TrotGait.restart_rows`` start the rows that begin a new episode as its first call after
``reset`` starts every row (``tests/test_locomotion_env.py`` checks that against a fresh gait).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from vamos_sim.robots.gait import TrotGait, TrotGaitConfig
from vamos_sim.robots.spot import LocomotionState
from vamos_sim.terrain import Terrain

#: Policy outputs: 12 joint-target residuals (``SPOT_JOINTS`` order), then (vx, vy, yaw rate)
#: residuals on the trot's body-frame command.
NUM_ACTIONS = 15


def split_action(
    action: NDArray[np.float64], joint_scale: float, command_scale: tuple[float, float, float]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(N, 15) actions -> ((N, 12) joint offsets, rad; (N, 3) command offsets, m/s and rad/s)."""
    return joint_scale * action[:, :12], np.asarray(command_scale) * action[:, 12:15]


def offset_command(
    command: NDArray[np.float64], offset: NDArray[np.float64], stand_speed: float
) -> NDArray[np.float64]:
    """(N, 3) the trot's command: ``command`` plus the policy's ``offset`` where the planar
    command walks (``|(vx, vy)| >= stand_speed``), ``command`` itself where it stands
    (``stand_speed`` 0: every command is offset, the policies trained before this rule). An offset
    on a standing command would make the trot walk: exploration noise of 0.07 m/s on the
    command kept a trot settling on 0.15 m stairs stepping in place: 0.669 / 0.574 of its
    episodes there ended in a fall or stall, against 0.344 / 0.385 without noise
    (``scripts/policy_noise_check.py``)."""
    return np.where(standing(command, stand_speed)[:, None], command, command + offset)


def standing(command: NDArray[np.float64], stand_speed: float) -> NDArray[np.bool_]:
    """(N,) rows of ``command`` (N, 3) whose planar speed is under ``stand_speed``."""
    return np.asarray(np.linalg.norm(command[:, :2], axis=1) < stand_speed)


def joint_offsets(
    dq: NDArray[np.float64], command: NDArray[np.float64], stand_speed: float
) -> NDArray[np.float64]:
    """(N, 12) the joint-target offsets applied: ``dq`` where the command walks, 0 where it
    stands (``stand_speed`` 0: everywhere ``dq``). With this rule (``stand_with_trot``) the trot
    alone holds a stand: the shipped policy's PPO episodes stand only for their 0.5 s settle
    phase, and its offsets over a 2 s stand on a 0.12 m staircase toppled 18 of 144 placements
    that the trot holds (BENCHMARKS.md, "Run 13")."""
    return np.where(standing(command, stand_speed)[:, None], 0.0, dq)


class TrotDriver:
    """A perceptive ``TrotGait`` on N environments with per-environment resets.

    terrain / origin: the scene's height map (``terrain_from_model``). ``targets`` advances the
    global clock by one trot step (``control_dt``) per call.
    """

    def __init__(
        self,
        terrain: Terrain,
        origin: tuple[float, float],
        num_envs: int,
        *,
        config: TrotGaitConfig | None = None,
    ) -> None:
        self.gait = TrotGait(config or TrotGaitConfig(), terrain=terrain, terrain_origin=origin)
        self.num_envs = int(num_envs)
        self.gait.reset(self.num_envs)
        self.time_s = 0.0
        self._pending = np.zeros(self.num_envs, dtype=bool)

    @property
    def control_dt(self) -> float:
        """Seconds per trot step."""
        return float(self.gait.config.control_dt)

    @property
    def phase(self) -> float:
        """The gait clock as a fraction of its period, [0, 1)."""
        return float((self.time_s / self.gait.config.period_s) % 1.0)

    def reset_rows(self, rows: NDArray[np.intp]) -> None:
        """Rows that start a new episode: re-initialised on the next ``targets`` call."""
        self._pending[rows] = True

    def targets(self, state: LocomotionState, command: NDArray[np.float64]) -> NDArray[np.float64]:
        """(N, 12) joint targets, rad, for body-frame ``command`` (N, 3); advances the clock."""
        g = self.gait
        if g.started and self._pending.any():
            g.restart_rows(state, np.flatnonzero(self._pending))
        self._pending[:] = False
        out = g(replace(state, time_s=self.time_s), command)
        self.time_s += self.control_dt
        return out
