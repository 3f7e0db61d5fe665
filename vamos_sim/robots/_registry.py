"""One registry of robots: ``name -> RobotSpec``, the built-in ones and those of plugins.

The built-in robots are defined here; robots from other packages come from the entry-point
group ``vamos_sim.robots`` (``vamos_sim.robots._plugins``), discovered the first time the
registry is read (not on import) and checked by ``validate_robot`` when they are registered. A
plugin that fails a check, or that takes a name already taken (a built-in's or another
plugin's), is refused: the name is not registered, using it raises the refusal (naming the plugin
and the part), and ``vamos-sim robots list`` shows it.
"""

from __future__ import annotations

import math

from vamos_sim._resources import resource
from vamos_sim.errors import UserError
from vamos_sim.robots.base import RobotCamera, RobotSpec
from vamos_sim.robots.drivers import make_hound_driver, make_spot_driver
from vamos_sim.robots.hound import make_hound_controller
from vamos_sim.robots.learned import make_policy_controller
from vamos_sim.robots.spot import SPOT_REST_POSE, spot_leg_ik

#: The robots' MJCF files: the repository's ``assets/`` folder, shipped in the package as
#: ``vamos_sim/assets`` (found with importlib.resources, so an installed wheel has them too).
ASSETS = resource("assets", must_exist=False)
#: Shipped trained artefacts (``policies/``): the built-in robots' affordance models.
_POLICIES = resource("policies", must_exist=False)

BUILTIN = "built-in"
"""The source of the robots defined in this module (``robot_sources``)."""

_BUILTIN_ROBOTS: dict[str, RobotSpec] = {
    "spot": RobotSpec(
        name="spot",
        mjcf_path=ASSETS / "spot_proxy.xml",
        base_body="base",
        # The paper's Spot data: "a uniformly random unit vector as our velocity target".
        command_speed=1.0,
        rest_height=0.518,
        # The learned PPO policy (policies/spot_proxy, a residual on the perceptive trot); the
        # trot itself is make_trot_controller (dataclasses.replace(spec, make_controller=...)).
        # make_spot_controller(model, DefaultPosePD()) gives a robot that only stands.
        make_controller=make_policy_controller,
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
        make_driver=make_spot_driver,
        camera=RobotCamera(position=(0.35, 0.0, 0.55), pitch=math.radians(15.0)),
        affordance_model=_POLICIES / "spot_affordance",
        description="Spot-proxy quadruped, 1.1 m x 0.45 m, 32 kg (learned PPO policy)",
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
        make_driver=make_hound_driver,
        camera=RobotCamera(position=(0.2, 0.0, 0.3), pitch=math.radians(15.0)),
        affordance_model=_POLICIES / "hound_affordance",
        description="Hound 1/10-scale 4WD car, 0.52 m x 0.42 m, 4 kg (pure pursuit)",
    ),
}
#: The built-in robots' names, in registry order.
BUILTIN_ROBOTS: tuple[str, ...] = tuple(_BUILTIN_ROBOTS)

#: Registered robots (built-ins first, then plugins by name), their sources, and the refused
#: names with the reason; filled by ``_discover`` on first use.
_ROBOTS: dict[str, RobotSpec] = {}
_SOURCES: dict[str, str] = {}
_REFUSED: dict[str, str] = {}
_DISCOVERED = False


def _discover() -> None:
    """Fill the registry once: the built-ins, then every plugin that passes its checks."""
    global _DISCOVERED
    if _DISCOVERED:
        return
    from vamos_sim.robots._plugins import load_plugins

    robots_, sources, refused = load_plugins(dict(_BUILTIN_ROBOTS), BUILTIN)
    _ROBOTS.clear()
    _ROBOTS.update(robots_)
    _SOURCES.clear()
    _SOURCES.update(sources)
    _REFUSED.clear()
    _REFUSED.update(refused)
    _DISCOVERED = True


def reload_robots() -> None:
    """Discover the plugins again (after installing one into a running interpreter, or in tests
    that change the entry points)."""
    global _DISCOVERED
    _DISCOVERED = False
    _discover()


def robot_sources() -> dict[str, str]:
    """Registered name -> where it came from: ``"built-in"`` or ``"plugin DIST VERSION
    (ENTRY-POINT VALUE)"``."""
    _discover()
    return dict(_SOURCES)


def refused_robots() -> dict[str, str]:
    """Name -> why the plugin robot of that name was refused (one line naming the plugin and
    the part)."""
    _discover()
    return dict(_REFUSED)


def robots() -> tuple[str, ...]:
    """The registered robot names: the built-ins, then the plugins' (by name)."""
    _discover()
    return tuple(_ROBOTS)


def get_robot(name: str) -> RobotSpec:
    """Look up a robot by name. An unknown name is a ``UserError`` listing the registered
    robots; a refused plugin's name raises its refusal."""
    _discover()
    if name in _REFUSED:
        raise UserError(_REFUSED[name])
    try:
        return _ROBOTS[name]
    except KeyError:
        raise UserError(
            f"unknown robot {name!r}; valid robots: {', '.join(_ROBOTS)} "
            "(`vamos-sim robots list`; to add one, see examples/jackal_plugin)"
        ) from None


def check_robot(name: str, *, flag: str = "--robot") -> str:
    """``name`` if it is a registered robot, else a one-line ``UserError`` naming ``flag`` and
    the registered robots (for the commands' validation at their boundary)."""
    try:
        get_robot(name)
    except UserError as e:
        raise UserError(f"{flag}: {e}") from None
    return name
