"""Scenes and batched simulation.

Public API::

    build_scene(terrain, robot) -> MjModel      terrain hfield + robot, through MjSpec
    SceneBuilder(robot).build(terrain)           the same, reusing one spec across terrains
    make_scene(terrain, robot) -> Scene          the model with its robot, terrain, state layout
                                                 and base addresses (Scene.initial_qpos, ...)
    initial_qpos(model, terrain, robot, x, y, yaw), place_robot(...)   rest a robot on terrain
    standable(model, terrain, qpos, robot=...)   is a placement a pose it can stand in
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
    Scene,
    SceneBuilder,
    build_scene,
    initial_qpos,
    make_scene,
    place_robot,
    standable,
)
from vamos_sim.sim.state import StateLayout, state_layout

__all__ = [
    "BACKENDS",
    "PhysicsBackend",
    "Scene",
    "SceneBuilder",
    "StateLayout",
    "Trajectory",
    "build_scene",
    "initial_qpos",
    "make_backend",
    "make_initial_state",
    "make_scene",
    "place_robot",
    "simulate",
    "standable",
    "state_layout",
]
