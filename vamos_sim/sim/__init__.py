"""Scenes and batched simulation.

Public API::

    build_scene(terrain, robot) -> MjModel      terrain hfield + robot, through MjSpec
    SceneBuilder(robot).build(terrain)           the same, reusing one spec across terrains
    initial_qpos(model, terrain, robot, x, y, yaw), place_robot(...)   rest a robot on terrain
"""

from vamos_sim.sim.scene import SceneBuilder, build_scene, initial_qpos, place_robot, robot_in

__all__ = [
    "SceneBuilder",
    "build_scene",
    "initial_qpos",
    "place_robot",
    "robot_in",
]
