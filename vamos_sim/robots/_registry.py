"""One registry of robots: ``name -> RobotSpec``."""

from __future__ import annotations

from pathlib import Path

from vamos_sim.robots.base import RobotSpec
from vamos_sim.robots.hound import make_hound_controller
from vamos_sim.robots.spot import SPOT_STAND_POSE, make_spot_controller

#: The robots' MJCF files live in the repository's ``assets/`` folder.
ASSETS = Path(__file__).resolve().parents[2] / "assets"

_ROBOTS: dict[str, RobotSpec] = {
    "spot": RobotSpec(
        name="spot",
        mjcf_path=ASSETS / "spot_proxy.xml",
        base_body="base",
        command_speed=0.5,
        rest_height=0.509,
        make_controller=make_spot_controller,
        default_joint_pos=SPOT_STAND_POSE,
        contact_points=(
            (0.286, 0.166, -0.509),
            (0.286, -0.166, -0.509),
            (-0.309, 0.166, -0.509),
            (-0.309, -0.166, -0.509),
        ),
    ),
    "hound": RobotSpec(
        name="hound",
        mjcf_path=ASSETS / "hound.xml",
        base_body="base",
        command_speed=1.0,
        rest_height=0.10,
        make_controller=make_hound_controller,
        # 4 suspension slides, 2 steering hinges and 4 wheel spins (model joint order).
        default_joint_pos=(0.0,) * 10,
        contact_points=(
            (0.165, 0.15, -0.10),
            (0.165, -0.15, -0.10),
            (-0.165, 0.15, -0.10),
            (-0.165, -0.15, -0.10),
        ),
    ),
}


def robots() -> tuple[str, ...]:
    """The registered robot names."""
    return tuple(_ROBOTS)


def get_robot(name: str) -> RobotSpec:
    """Look up a robot by name; an unknown name is an error listing the known robots."""
    try:
        return _ROBOTS[name]
    except KeyError:
        raise ValueError(f"unknown robot {name!r}; known robots: {', '.join(_ROBOTS)}") from None
