"""Scenes and batched simulation.

Public API::

    build_scene(terrain, robot) -> MjModel      terrain hfield + robot, through MjSpec
    SceneBuilder(robot).build(terrain)           the same, reusing one spec across terrains
    initial_qpos(model, terrain, robot, x, y, yaw), place_robot(...)   rest a robot on terrain
    standable(model, terrain, qpos)              is a placement a pose it can stand in
    simulate(model, states, controller, commands, ...) -> Trajectory   the batched engine
    make_initial_state, make_backend, BACKENDS, PhysicsBackend          its state and backends
"""

from vamos_sim.sim.engine import (
    BACKENDS,
    PhysicsBackend,
    Trajectory,
    make_backend,
    make_initial_state,
    simulate,
)
from vamos_sim.sim.scene import (
    SceneBuilder,
    build_scene,
    initial_qpos,
    place_robot,
    robot_in,
    standable,
)

__all__ = [
    "BACKENDS",
    "PhysicsBackend",
    "SceneBuilder",
    "Trajectory",
    "build_scene",
    "initial_qpos",
    "make_backend",
    "make_initial_state",
    "place_robot",
    "robot_in",
    "simulate",
    "standable",
]
