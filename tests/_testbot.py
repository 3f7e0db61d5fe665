"""A tiny robot implementing the engine contract, for engine and label tests only.

"Puck": a 2.4 kg box base on four frictionless sphere feet (condim 1, priority over the terrain),
pushed by a horizontal world-frame force on its free joint. Its controller is a velocity P
controller with a force limit, so on flat ground it reaches the command speed within ~0.3 s, a
gentle ramp slows it by ``g * sin(slope) / KV``, a steep face (a 0.15 m step over one 0.05 m
cell) stops it (the force limit cannot push 2.4 kg up a 3:1 frictionless face: that needs
m * g * 3 = 71 N > 20 N), and an edge drops it (fall). Only the feet collide, so MJX runs it.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from vamos_sim.terrain import Terrain, add_hfield

REST_HEIGHT = 0.09
"""Base origin above flat ground at rest: feet centres 0.05 m below the base, radius 0.04 m."""
KV = 10.0
"""Velocity gain, 1/s."""
F_MAX = 20.0
"""Force limit, N."""

_FEET = "".join(
    f'<geom name="foot{i}" type="sphere" size="0.04" pos="{x} {y} -0.05" mass="0.1" '
    'condim="1" priority="1"/>'
    for i, (x, y) in enumerate([(0.12, 0.08), (0.12, -0.08), (-0.12, 0.08), (-0.12, -0.08)])
)

PUCK_XML = f"""
<mujoco model="puck">
  <option timestep="0.005" integrator="implicitfast"/>
  <worldbody>
    <body name="base" pos="0 0 {REST_HEIGHT}">
      <freejoint name="root"/>
      <geom name="body" type="box" size="0.15 0.1 0.04" mass="2" contype="0" conaffinity="0"/>
      {_FEET}
    </body>
  </worldbody>
  <actuator>
    <motor name="fx" joint="root" gear="1 0 0 0 0 0" ctrlrange="-{F_MAX} {F_MAX}"/>
    <motor name="fy" joint="root" gear="0 1 0 0 0 0" ctrlrange="-{F_MAX} {F_MAX}"/>
  </actuator>
</mujoco>
"""

#: A variant that diverges: a stiff explicit spring integrated with Euler (omega * dt ~ 500).
UNSTABLE_XML = PUCK_XML.replace('integrator="implicitfast"', 'integrator="Euler"').replace(
    '<freejoint name="root"/>',
    '<freejoint name="root"/><body name="flap" pos="0 0 0.05">'
    '<joint name="flap" type="hinge" axis="0 1 0" stiffness="1e7" springref="0.5"/>'
    '<geom type="capsule" fromto="0 0 0 0.1 0 0" size="0.01" mass="0.01" contype="0" '
    'conaffinity="0"/></body>',
)


class PuckController:
    """``BatchController`` for the puck: force = mass * KV * (v_cmd - v), norm limited to F_MAX."""

    control_dt = 0.02

    def __init__(self, model: mujoco.MjModel) -> None:
        self.mass = float(model.body_subtreemass[1])
        self._cmd = np.zeros((0, 2))

    def reset(self, qpos: NDArray[np.float64], commands: NDArray[np.float64]) -> None:
        self._cmd = np.array(commands, dtype=np.float64)

    def __call__(
        self, qpos: NDArray[np.float64], qvel: NDArray[np.float64], time_s: float
    ) -> NDArray[np.float64]:
        f = self.mass * KV * (self._cmd - qvel[:, 0:2])
        norm = np.linalg.norm(f, axis=1, keepdims=True)
        return f * np.minimum(1.0, F_MAX / np.maximum(norm, 1e-12))


def puck_scene(terrain: Terrain, *, xml: str = PUCK_XML) -> mujoco.MjModel:
    """The puck on ``terrain`` (world frame = terrain frame)."""
    spec = mujoco.MjSpec.from_string(xml)
    add_hfield(spec, terrain)
    return spec.compile()


def puck_qpos(
    model: mujoco.MjModel, terrain: Terrain, starts: NDArray[np.float64], yaws: NDArray[np.float64]
) -> NDArray[np.float64]:
    """(N, nq) the puck resting at ``starts`` (N, 2) metres, facing ``yaws`` (N,) radians."""
    n = len(starts)
    q = np.tile(model.qpos0, (n, 1))
    q[:, 0:2] = starts
    q[:, 2] = terrain.height_at(starts) + REST_HEIGHT + 0.002
    q[:, 3] = np.cos(yaws / 2)
    q[:, 4:6] = 0.0
    q[:, 6] = np.sin(yaws / 2)
    return q


def flat(size: float = 4.0, cell: float = 0.05) -> Terrain:
    """A flat square terrain at height 0."""
    n = round(size / cell)
    return Terrain(np.zeros((n, n), np.float32), cell)


def step_up(height: float, *, at_x: float = 1.5, size: float = 4.0, cell: float = 0.05) -> Terrain:
    """Flat, then from ``at_x`` on a plateau ``height`` metres higher (negative: a drop)."""
    n = round(size / cell)
    xs = (np.arange(n) + 0.5) * cell
    h = np.where(xs >= at_x, height, 0.0).astype(np.float32)
    return Terrain(np.tile(h, (n, 1)), cell)


def ramp(slope: float, *, at_x: float = 1.0, size: float = 4.0, cell: float = 0.05) -> Terrain:
    """Flat, then from ``at_x`` a ramp rising ``slope`` metres per metre along +x."""
    n = round(size / cell)
    xs = (np.arange(n) + 0.5) * cell
    h = (slope * np.clip(xs - at_x, 0.0, None)).astype(np.float32)
    return Terrain(np.tile(h, (n, 1)), cell)
