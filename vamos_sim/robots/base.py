"""The robot contract: everything vamos-sim knows about a robot is one ``RobotSpec``.

Nothing above ``vamos_sim.robots`` (sim, data, affordance, nav) names a robot or branches on
one: each asks the registry (``get_robot(name)``) for a ``RobotSpec`` and uses its parts.

=====================  =========================================================================
part                   used by
=====================  =========================================================================
``mjcf_path``          ``sim.build_scene``: the robot's MJCF is the scene's root (options, names)
``base_body``          the engine and the labels: the free-floating body whose motion is recorded
``command_speed``      ``data.label_rollouts``: the data-collection speed along the heading, m/s
``rest_height``,       ``sim.initial_qpos``: placement on a terrain (tilt to the ground under the
``contact_points``,    contact points, legs fitted onto it), then ``settle_s`` seconds held by its
``default_joint_pos``, own controller at a zero command before a rollout's clock starts
``fit_legs``,
``placement_tilt``,
``settle_s``
``make_controller``    the engine: a ``BatchController`` for N environments at once, taking an
                       (N, 2) world-frame velocity command (m/s) at ``reset``
``make_driver``        ``nav``: a ``NavDriver`` for one robot in the closed loop (hold, track
                       waypoints, rotate: how this robot turns is the driver's business)
``camera``             ``nav`` / ``planner``: where the front camera sits (``RobotCamera``)
``affordance_model``   ``affordance.load(name)``: the robot's shipped model, if any
=====================  =========================================================================

A robot from outside the package is a ``RobotSpec`` published under the entry-point group
``vamos_sim.robots`` (``vamos_sim.robots._plugins``); it is checked (``validate_robot``) when it
is registered. ``examples/jackal_plugin`` is a worked example.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Protocol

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


#: The three commands of the closed loop (``vamos_sim.nav``): stand still, follow waypoints, turn.
DriveMode = Literal["hold", "track", "rotate"]


class NavDriver(Protocol):
    """One robot's controller behind the closed loop's three commands; (nq,), (nv,) -> (nu,).

    One driver per environment (batch size 1), so that an intervention can reset one robot
    without touching the others. How the robot follows waypoints and how it turns (in place, on
    its tightest arc, walking slowly) is the driver's: the loop only says what it wants.
    """

    control_dt: float
    """Seconds between calls (a multiple of the model timestep)."""

    def reset(self, qpos: NDArray[np.float64]) -> None:
        """A new episode (or an intervention) from (nq,) ``qpos``; holds still."""
        ...

    def command(
        self,
        qpos: NDArray[np.float64],
        mode: DriveMode,
        *,
        waypoints: NDArray[np.float64] | None = None,
        turn: float = 0.0,
    ) -> None:
        """Set the command: ``hold``; ``track`` the (W, 2) world-frame waypoints (metres); or
        ``rotate`` toward the sign of ``turn`` (positive: left, counter-clockwise)."""
        ...

    def __call__(self, qpos: NDArray[np.float64], qvel: NDArray[np.float64]) -> NDArray[np.float64]:
        """(nq,), (nv,) -> (nu,) actuator controls for this control step."""
        ...


@dataclass(frozen=True, kw_only=True)
class RobotCamera:
    """The robot's front camera: where it sits and how it looks down."""

    position: tuple[float, float, float]
    """(x forward, y left, z up) of the optical centre, metres, robot frame (origin at the
    footprint on the ground under the base, x along the base's heading)."""
    pitch: float
    """Downward tilt, radians (positive looks down)."""

    def __post_init__(self) -> None:
        pos = tuple(float(v) for v in self.position)
        if len(pos) != 3 or not all(np.isfinite([*pos, self.pitch])):
            raise ValueError(
                f"RobotCamera: position must be 3 finite metres and pitch a finite angle, got "
                f"position={self.position!r}, pitch={self.pitch!r}."
            )
        object.__setattr__(self, "position", pos)


@dataclass(frozen=True, kw_only=True)
class RobotSpec:
    """Everything the engine needs to simulate one robot."""

    name: str
    """Registry name (``vamos-sim robots list``): lower-case letters, digits, ``-`` and ``_``."""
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
    make_driver: Callable[[mujoco.MjModel, RobotSpec], NavDriver] | None = None
    """Builds the closed-loop driver of one robot in a compiled scene, ``(model, spec) ->
    NavDriver`` (the spec is passed so that the driver can build on ``spec.make_controller``,
    which may be another than the registry's: ``dataclasses.replace(spec, make_controller=...)``).
    Required of a registered robot; ``None`` only for robots built in tests that never drive
    the loop."""
    camera: RobotCamera | None = None
    """The front camera the planner sees through. Required of a registered robot."""
    affordance_model: Path | None = None
    """Directory of the affordance model shipped with the robot (``affordance.load(name)``; it
    may be missing until one is trained and shipped), or ``None``: none ships; train one with
    ``vamos-sim train-affordance`` and pass its directory."""
    description: str = ""
    """One line for ``vamos-sim robots list``: what the robot is, its size and mass."""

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
