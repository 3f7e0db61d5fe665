"""One registry of robots: ``name -> RobotSpec``."""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Callable, Iterator
from typing import Any

from vamos_sim._resources import resource
from vamos_sim.robots.base import RobotSpec
from vamos_sim.robots.gait import make_trot_controller
from vamos_sim.robots.hound import make_hound_controller
from vamos_sim.robots.spot import SPOT_REST_POSE, spot_leg_ik

#: The robots' MJCF files: the repository's ``assets/`` folder, shipped in the package as
#: ``vamos_sim/assets`` (found with importlib.resources, so an installed wheel has them too).
ASSETS = resource("assets", must_exist=False)

_ROBOTS: dict[str, RobotSpec] = {
    "spot": RobotSpec(
        name="spot",
        mjcf_path=ASSETS / "spot_proxy.xml",
        base_body="base",
        # The paper's Spot data: "a uniformly random unit vector as our velocity target".
        command_speed=1.0,
        rest_height=0.518,
        # The model-based trot (robots/gait.py) until the learned policy of [policy] ships;
        # make_spot_controller(model, DefaultPosePD()) gives a robot that only stands.
        make_controller=make_trot_controller,
        default_joint_pos=SPOT_REST_POSE,
        # Foot-sphere bottoms at SPOT_REST_POSE with a level base (the settled base pitches
        # about 0.1 deg nose-down).
        contact_points=(
            (0.3045, 0.1731, -0.5207),
            (0.3045, -0.1731, -0.5207),
            (-0.2968, 0.1750, -0.5195),
            (-0.2968, -0.1750, -0.5195),
        ),
        fit_legs=spot_leg_ik,
        # Placed level, legs stretched or folded onto the ground: the trot stands that way
        # (TrotGaitConfig.stand_attitude_gain), and the centre of mass stays over the feet on
        # steep ground (scripts/stand_check.py: tilted with the ground, 60% of placements on
        # mounds tip over; level, none).
        placement_tilt=0.0,
    ),
    "hound": RobotSpec(
        name="hound",
        mjcf_path=ASSETS / "hound.xml",
        base_body="base",
        # Not given by the paper; a walking pace for a 1/10-scale car (HOUND itself is far faster).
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


@contextlib.contextmanager
def use_controller(name: str, make_controller: Callable[[Any], Any]) -> Iterator[RobotSpec]:
    """Within the block, robot ``name`` is built with ``make_controller`` (a ``RobotSpec.
    make_controller`` factory) by everything that looks it up (``label_rollouts``, ``collect``):
    how a controller that is not the default, e.g. a learned policy under evaluation, is measured
    through the same code. Restored on exit; not thread-safe."""
    old = get_robot(name)
    _ROBOTS[name] = dataclasses.replace(old, make_controller=make_controller)
    try:
        yield _ROBOTS[name]
    finally:
        _ROBOTS[name] = old
