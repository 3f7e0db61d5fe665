"""The contract between a robot, its low-level controller and the rollout engine.

The engine (``vamos_sim.sim``) knows nothing about a particular robot: it asks the registry for a
``RobotSpec``, builds the scene from ``spec.mjcf_path``, and between physics sub-steps calls the
robot's ``BatchController`` on the whole batch at once.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import mujoco
import numpy as np
from numpy.typing import NDArray


class BatchController(Protocol):
    """A low-level controller evaluated on N environments at once.

    The engine holds the control constant for ``control_dt`` seconds of physics (an integer number
    of ``model.opt.timestep`` sub-steps) between calls.
    """

    control_dt: float
    """Seconds between controller evaluations (a multiple of the model timestep)."""

    def reset(self, qpos: NDArray[np.float64], commands: NDArray[np.float64]) -> None:
        """Start N episodes.

        qpos: (N, nq) initial generalised positions. commands: (N, 2) planar velocity command in
        the world (terrain) frame, m/s: the direction and speed the robot is asked to travel.
        """
        ...

    def __call__(
        self, qpos: NDArray[np.float64], qvel: NDArray[np.float64], time_s: float
    ) -> NDArray[np.float64]:
        """(N, nq), (N, nv), seconds since reset -> (N, nu) actuator controls."""
        ...


@dataclass(frozen=True, kw_only=True)
class RobotSpec:
    """Everything the engine needs to simulate one robot."""

    name: str
    """Registry name: ``"spot"`` or ``"hound"``."""
    mjcf_path: Path
    """The robot's MJCF (no terrain, no floor); its root body carries a free joint."""
    base_body: str
    """Name of the free-floating root body whose motion the labels read."""
    command_speed: float
    """Speed of the data-collection velocity command, m/s."""
    rest_height: float
    """Height of the root body's origin above the ground when the robot rests on flat ground, m."""
    make_controller: Callable[[mujoco.MjModel], BatchController]
    """Builds the default controller for a compiled scene containing this robot."""
    default_joint_pos: tuple[float, ...]
    """Positions of the robot's joints after its free joint (``qpos[7:]`` of the robot alone, in
    model order) in the nominal resting pose: rad for hinges, metres for slides."""
    contact_points: tuple[tuple[float, float, float], ...]
    """The lowest points of the feet / wheels in the base frame when resting on flat ground,
    metres (z = -rest_height): what ``vamos_sim.sim.initial_qpos`` sets onto the terrain."""
    fit_legs: Callable[[NDArray[np.float64]], NDArray[np.float64]] | None = None
    """Legged robots: ``(N, K) extensions -> (N, J) joint positions`` (J =
    ``len(default_joint_pos)``, same order) that
    move each contact point down along the base z axis by its extension, metres (negative =
    up), so that every foot reaches uneven ground (the base itself is tilted to the plane fitted
    through the terrain under the contact points). ``None``: the joints keep
    ``default_joint_pos`` (wheeled robots; their suspension settles the rest)."""
    placement_tilt: float = 1.0
    """Fraction of the slope of the plane fitted under the contact points that the base is
    tilted to when placed, dimensionless in [0, 1] (1: parallel to the ground, as a car rests;
    a legged robot with ``fit_legs`` leans less and reaches the ground with its legs, which
    keeps its centre of mass over its feet on steep ground)."""
    settle_s: float = 0.5
    """Seconds the robot is held by its own controller with a zero command after placement,
    before a labelled rollout's clock starts (``vamos_sim.data.label_rollouts``)."""

    def __post_init__(self) -> None:
        if not (0.0 <= self.placement_tilt <= 1.0):
            raise ValueError(
                f"RobotSpec {self.name!r}: placement_tilt={self.placement_tilt!r} must be in "
                "[0, 1]."
            )
        if not (self.settle_s >= 0.0 and self.settle_s < 60.0):
            raise ValueError(
                f"RobotSpec {self.name!r}: settle_s={self.settle_s!r} must be in [0, 60) seconds."
            )
