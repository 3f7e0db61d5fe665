"""vamos-sim-jackal: a Clearpath-Jackal-sized skid-steer robot for vamos-sim, as a plugin.

Registered under the entry-point group ``vamos_sim.robots`` (``pyproject.toml``)::

    [project.entry-points."vamos_sim.robots"]
    jackal = "vamos_sim_jackal:robot"

``robot()`` returns the ``RobotSpec``: the MJCF shipped in this package (found with
importlib.resources), the unicycle pure-pursuit controller and driver of ``controller.py``, the
camera mount. vamos-sim checks it when it registers it (``vamos_sim.robots.validate_robot``).
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path

from vamos_sim.robots import RobotCamera, RobotSpec
from vamos_sim_jackal.controller import (
    JackalDriver,
    UnicycleConfig,
    UnicycleController,
    make_controller,
    make_driver,
)

__all__ = [
    "JackalDriver",
    "UnicycleConfig",
    "UnicycleController",
    "jackal_mjcf",
    "robot",
]

#: Base origin (the axle height) above flat ground at rest: the wheel radius, metres.
REST_HEIGHT = 0.098
#: Wheel centres in the base frame, metres: wheelbase 0.262 m, track 0.376 m.
_WHEELS = ((0.131, 0.188), (0.131, -0.188), (-0.131, 0.188), (-0.131, -0.188))


def jackal_mjcf() -> Path:
    """The Jackal's MJCF, shipped as package data."""
    return Path(str(resources.files("vamos_sim_jackal") / "jackal.xml"))


def robot() -> RobotSpec:
    """The Jackal's ``RobotSpec`` (the entry point's object)."""
    return RobotSpec(
        name="jackal",
        mjcf_path=jackal_mjcf(),
        base_body="base",
        # A walking pace, as Hound's; the Jackal's top speed is 2 m/s.
        command_speed=1.0,
        rest_height=REST_HEIGHT,
        make_controller=make_controller,
        # 4 wheel spins (model joint order).
        default_joint_pos=(0.0,) * 4,
        contact_points=tuple((x, y, -REST_HEIGHT) for x, y in _WHEELS),
        # A rigid chassis on four wheels rests parallel to the ground (placement_tilt 1); the
        # settle phase lets it find its four contacts.
        placement_tilt=1.0,
        settle_s=0.5,
        make_driver=make_driver,
        # The Jackal's front camera sits on its top plate, ~0.3 m above the ground.
        camera=RobotCamera(position=(0.2, 0.0, 0.32), pitch=math.radians(15.0)),
        affordance_model=None,
        description="Jackal-sized skid-steer UGV, 0.51 m x 0.43 m, 17 kg (unicycle pursuit)",
    )
