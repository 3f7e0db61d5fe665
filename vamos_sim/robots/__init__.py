"""Robots: MJCF models, specs and their own low-level controllers.

Public API::

    get_robot(name) -> RobotSpec, robots()      the registry ("spot", "hound")
    RobotSpec, BatchController                   the engine contract (base.py)
    LocomotionPolicy, LocomotionState            Spot: velocity command -> joint targets
    DefaultPosePD, SpotController                Spot: stand-still policy, world-command wrapper
    TrotGait, TrotGaitConfig, make_trot_controller   Spot: perceptive model-based trot (default)
    make_blind_trot_controller                       Spot: the blind trot (faster, no steps)
    PurePursuitController, PurePursuitConfig     Hound: pure pursuit on a kinematic bicycle
"""

from vamos_sim.robots._registry import ASSETS, get_robot, robots
from vamos_sim.robots.base import BatchController, RobotSpec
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
    "HOUND_DRIVE",
    "HOUND_STEER",
    "SPOT_JOINTS",
    "SPOT_REST_POSE",
    "SPOT_STAND_POSE",
    "BatchController",
    "DefaultPosePD",
    "LocomotionPolicy",
    "LocomotionState",
    "PurePursuitConfig",
    "PurePursuitController",
    "RobotSpec",
    "SpotController",
    "TrotGait",
    "TrotGaitConfig",
    "get_robot",
    "make_blind_trot_controller",
    "make_trot_controller",
    "robots",
    "spot_leg_ik",
]
