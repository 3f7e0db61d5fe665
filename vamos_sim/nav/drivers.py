"""Each robot driven by its own controller toward the loop's waypoints: the robot's
``RobotSpec.make_driver`` (the ``NavDriver`` contract of ``vamos_sim.robots``).

One driver per environment (batch size 1 for the controller), so that an intervention can reset
one robot's controller without touching the others; the physics of all environments is stepped
together by the engine's backend (``vamos_sim.nav.episode``). The built-in drivers (Hound's pure
pursuit, Spot's body-frame commands) live beside their robots in ``vamos_sim.robots.drivers``.
"""

from __future__ import annotations

import mujoco

from vamos_sim.errors import UserError
from vamos_sim.robots import DriveMode, HoundDriver, NavDriver, RobotSpec, SpotDriver

Driver = NavDriver
"""The loop's view of a robot (``vamos_sim.robots.NavDriver``)."""

__all__ = ["DriveMode", "Driver", "HoundDriver", "SpotDriver", "make_driver"]


def make_driver(model: mujoco.MjModel, spec: RobotSpec) -> NavDriver:
    """The driver of ``spec``'s robot in ``model`` (its ``RobotSpec.make_driver``)."""
    if spec.make_driver is None:
        raise UserError(
            f"robot {spec.name!r} has no closed-loop driver (RobotSpec.make_driver is None); "
            "give its spec a make_driver to run it in the loop."
        )
    return spec.make_driver(model, spec)
