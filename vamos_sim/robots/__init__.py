"""Robots: MJCF models, specs and their own low-level controllers.

Public API::

    get_robot(name) -> RobotSpec, robots()       the registry: built-ins ("spot", "hound") and
    robot_sources(), refused_robots()            plugins (entry-point group "vamos_sim.robots")
    check_robot(name), reload_robots()           validation at a command's boundary; rediscovery
    RobotSpec, BatchController, NavDriver,       the robot contract (base.py: every part and who
    RobotCamera, DriveMode                       uses it), checked by validate_robot
    HoundDriver, SpotDriver                      the built-in robots' closed-loop drivers
    LocomotionPolicy, LocomotionState            Spot: velocity command -> joint targets
    DefaultPosePD, SpotController                Spot: stand-still policy, world-command wrapper
    make_policy_controller                           Spot: the learned PPO policy (the default)
    TrotGait, TrotGaitConfig, make_trot_controller   Spot: perceptive model-based trot (its base)
    make_blind_trot_controller                       Spot: the blind trot (faster, no steps)
    PurePursuitController, PurePursuitConfig     Hound: pure pursuit on a kinematic bicycle
"""

from vamos_sim.robots._checks import RobotCheckError, validate_robot
from vamos_sim.robots._plugins import GROUP as ENTRY_POINT_GROUP
from vamos_sim.robots._registry import (
    ASSETS,
    BUILTIN_ROBOTS,
    check_robot,
    get_robot,
    refused_robots,
    reload_robots,
    robot_sources,
    robots,
)
from vamos_sim.robots.base import BatchController, DriveMode, NavDriver, RobotCamera, RobotSpec
from vamos_sim.robots.drivers import HoundDriver, SpotDriver
from vamos_sim.robots.gait import (
    TrotGait,
    TrotGaitConfig,
    make_blind_trot_controller,
    make_trot_controller,
)
from vamos_sim.robots.hound import (
    HOUND_DRIVE,
    HOUND_STEER,
    PurePursuitConfig,
    PurePursuitController,
)
from vamos_sim.robots.learned import make_policy_controller
from vamos_sim.robots.spot import (
    SPOT_JOINTS,
    SPOT_REST_POSE,
    SPOT_STAND_POSE,
    DefaultPosePD,
    LocomotionPolicy,
    LocomotionState,
    SpotController,
    spot_leg_ik,
)

__all__ = [
    "ASSETS",
    "BUILTIN_ROBOTS",
    "ENTRY_POINT_GROUP",
    "HOUND_DRIVE",
    "HOUND_STEER",
    "SPOT_JOINTS",
    "SPOT_REST_POSE",
    "SPOT_STAND_POSE",
    "BatchController",
    "DefaultPosePD",
    "DriveMode",
    "HoundDriver",
    "LocomotionPolicy",
    "LocomotionState",
    "NavDriver",
    "PurePursuitConfig",
    "PurePursuitController",
    "RobotCamera",
    "RobotCheckError",
    "RobotSpec",
    "SpotController",
    "SpotDriver",
    "TrotGait",
    "TrotGaitConfig",
    "check_robot",
    "get_robot",
    "make_blind_trot_controller",
    "make_policy_controller",
    "make_trot_controller",
    "refused_robots",
    "reload_robots",
    "robot_sources",
    "robots",
    "spot_leg_ik",
    "validate_robot",
]
