"""Scenes: a terrain heightfield plus one robot, through ``mujoco.MjSpec``; robot placement.

``build_scene(terrain, robot)`` loads the robot's MJCF as the root spec (so its options, timestep
and integrator, and its element names are kept unchanged: ``"base"``, ``"fl_hx"``, ...) and adds
the terrain to it with ``vamos_sim.terrain.add_hfield``. World frame = terrain frame.
``SceneBuilder`` keeps one spec per robot and only swaps the heightfield between terrains, which
is the cheap path when many terrains are built for the same robot. ``make_scene(terrain, robot)``
returns a ``Scene``: the compiled model with what the code around it reads off it (the robot's
spec, the terrain, the state layout, the base's free-joint addresses), derived once.

Placement: ``initial_qpos`` reads the terrain under the robot's feet / wheels (its
``RobotSpec.contact_points``) and tilts the base to the plane fitted through it; a legged robot
then stretches or folds each leg onto the ground under it (``RobotSpec.fit_legs``). Finally the
base is moved up or down so that the deepest contact just touches the terrain (a step
under one wheel, say): nothing starts inside the ground.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from vamos_sim.robots import RobotSpec, get_robot
from vamos_sim.robots.addresses import free_joint_addresses
from vamos_sim.robots.frames import quat_from_matrix
from vamos_sim.sim.state import StateLayout, state_layout
from vamos_sim.terrain import Terrain, add_hfield, hfield_layout

#: Clearance left between the lowest contact point and the terrain at placement, metres.
PLACEMENT_CLEARANCE = 0.002


def _spec_of(robot: str | RobotSpec) -> RobotSpec:
    return get_robot(robot) if isinstance(robot, str) else robot


def _required_spec(robot: str | RobotSpec | None, what: str) -> RobotSpec:
    """The spec of ``robot``; a ``ValueError`` naming the fix where none is given (a model does
    not say which robot it holds)."""
    if robot is None:
        raise ValueError(
            f"{what} needs the robot the model holds: pass robot=<name or RobotSpec>, or use "
            "the Scene of make_scene(terrain, robot)."
        )
    return _spec_of(robot)


@functools.lru_cache(maxsize=8)
def _robot_xml(path: Path) -> str:
    return path.read_text()


def _scene_spec(terrain: Terrain, spec: RobotSpec) -> mujoco.MjSpec:
    mj = mujoco.MjSpec.from_string(_robot_xml(spec.mjcf_path))
    mj.modelname = f"{spec.name}_on_{terrain.kind}"
    light = mj.worldbody.add_light()
    light.pos = [0.5 * terrain.size[0], 0.5 * terrain.size[1], 10.0]
    light.dir = [0.0, 0.0, -1.0]
    add_hfield(mj, terrain)
    return mj


def build_scene(terrain: Terrain, robot: str | RobotSpec) -> mujoco.MjModel:
    """Compile ``terrain`` (hfield geom ``"terrain"``) with ``robot`` (a registry name or spec).

    The robot's MJCF is the root of the scene: its timestep and integrator apply, and every
    robot element keeps its MJCF name. Returns the compiled model.
    """
    return _scene_spec(terrain, _spec_of(robot)).compile()


class SceneBuilder:
    """Builds scenes of one robot on many terrains, reusing one ``MjSpec``.

    When the new terrain has the grid shape of the previous one, only the hfield data, size and
    geom position are replaced before recompiling; otherwise the spec is rebuilt. Measured on a
    200 x 200 hfield: 2.2 ms per scene against 2.7-3.0 ms for ``build_scene`` (which is already
    cheap: the robot's MJCF text is read once and cached).
    """

    def __init__(self, robot: str | RobotSpec) -> None:
        self.robot = _spec_of(robot)
        self._spec: mujoco.MjSpec | None = None
        self._shape: tuple[int, int] | None = None

    def build(self, terrain: Terrain) -> mujoco.MjModel:
        """The compiled scene of ``self.robot`` on ``terrain``."""
        if self._spec is None or self._shape != terrain.shape:
            self._spec = _scene_spec(terrain, self.robot)
            self._shape = terrain.shape
            return self._spec.compile()
        size, data, z0 = hfield_layout(terrain)
        hf = self._spec.hfield("terrain")
        hf.size = size
        hf.userdata = data.tolist()
        geom = self._spec.geom("terrain")
        rows, cols = terrain.shape
        geom.pos = [0.5 * cols * terrain.cell_size, 0.5 * rows * terrain.cell_size, z0]
        self._spec.modelname = f"{self.robot.name}_on_{terrain.kind}"
        return self._spec.compile()


@dataclass(frozen=True, eq=False)
class Scene:
    """One robot on one terrain: the compiled model and what is read off it, derived once.

    Made by ``make_scene``. World frame = terrain frame.
    """

    model: mujoco.MjModel
    """The compiled scene (``build_scene``): the terrain's hfield geom ``"terrain"`` and the
    robot, its elements under their MJCF names."""
    spec: RobotSpec
    """The robot the scene holds."""
    terrain: Terrain
    """The terrain the scene was built on (heights in metres, terrain frame)."""
    layout: StateLayout
    """Where qpos, qvel and act sit in the model's ``mjSTATE_FULLPHYSICS`` vector."""
    base_qpos: int
    """qpos address of the base's free joint (``spec.base_body``): position (3,) then
    quaternion (4,)."""
    base_qvel: int
    """qvel address of the base's free joint: linear (3,) then angular (3,) velocity."""

    def initial_qpos(self, x: ArrayLike, y: ArrayLike, yaw: ArrayLike) -> NDArray[np.float64]:
        """``initial_qpos`` of this scene's robot on its terrain: (nq,) or (*S, nq)."""
        return initial_qpos(self.model, self.terrain, self.spec, x, y, yaw)

    def standable(self, qpos: NDArray[np.float64]) -> NDArray[np.bool_]:
        """``standable`` of (N, nq) placements of this scene's robot on its terrain: (N,)."""
        return standable(self.model, self.terrain, qpos, robot=self.spec)


def make_scene(
    terrain: Terrain, robot: str | RobotSpec, *, model: mujoco.MjModel | None = None
) -> Scene:
    """The ``Scene`` of ``robot`` (a registry name or spec) on ``terrain``.

    model: the compiled scene when it is already built (``SceneBuilder.build``, a hand-written
    test scene holding ``robot``); default ``build_scene(terrain, robot)``. A model without the
    robot's base body, or whose base carries no free joint, is a ``ValueError``.
    """
    spec = _spec_of(robot)
    if model is None:
        model = build_scene(terrain, spec)
    qadr, vadr = free_joint_addresses(model, spec.base_body)
    return Scene(
        model=model,
        spec=spec,
        terrain=terrain,
        layout=state_layout(model),
        base_qpos=qadr,
        base_qvel=vadr,
    )


def _poses_on_terrain(
    terrain: Terrain, spec: RobotSpec, starts: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(base positions (N, 3), base rotations (N, 3, 3), joint positions (N, J)) at rest.

    starts: (N, 3) rows of (x, y, yaw). The base is tilted to ``spec.placement_tilt`` of the
    slope of the least-squares plane through the terrain under the contact points at the
    requested yaw. A legged robot
    (``spec.fit_legs``) then stretches or folds each leg onto the terrain under it.
    """
    pts = np.asarray(spec.contact_points, dtype=np.float64)  # (K, 3) base frame
    c, s = np.cos(starts[:, 2]), np.sin(starts[:, 2])
    # (N, K, 2) world offsets of the contacts at zero tilt.
    off = np.stack(
        [
            c[:, None] * pts[:, 0] - s[:, None] * pts[:, 1],
            s[:, None] * pts[:, 0] + c[:, None] * pts[:, 1],
        ],
        axis=-1,
    )
    h = terrain.height_at(off + starts[:, None, :2])  # (N, K)
    a = np.concatenate([np.ones((*off.shape[:2], 1)), off], axis=-1)  # (N, K, 3)
    ata = np.einsum("nki,nkj->nij", a, a)
    atb = np.einsum("nki,nk->ni", a, h)
    h0, gx, gy = np.linalg.solve(ata, atb[..., None])[..., 0].T
    k = spec.placement_tilt
    normal = np.stack([-k * gx, -k * gy, np.ones_like(gx)], axis=1)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    ahead = np.stack([c, s, np.zeros_like(c)], axis=1)
    heading = ahead - np.sum(ahead * normal, axis=1, keepdims=True) * normal
    heading /= np.linalg.norm(heading, axis=1, keepdims=True)
    rot = np.stack([heading, np.cross(normal, heading), normal], axis=2)  # columns
    base = np.column_stack([starts[:, :2], h0]) - normal * float(np.mean(pts[:, 2]))
    joints = np.broadcast_to(
        np.asarray(spec.default_joint_pos, dtype=np.float64),
        (len(starts), len(spec.default_joint_pos)),
    ).copy()
    if spec.fit_legs is not None:
        feet = base[:, None, :] + np.einsum("nij,kj->nki", rot, pts)  # (N, K, 3)
        gap = feet[..., 2] - terrain.height_at(feet[..., :2])
        joints = np.asarray(spec.fit_legs(gap), dtype=np.float64)
    return base, rot, joints


def _sphere_colliders(model: mujoco.MjModel) -> NDArray[np.intp]:
    """Indices of the robot's sphere collision geoms (feet, wheels)."""
    g = np.arange(model.ngeom)
    keep = (
        (model.geom_bodyid > 0)
        & (model.geom_contype > 0)
        & (model.geom_type == mujoco.mjtGeom.mjGEOM_SPHERE)
    )
    return g[keep]


def initial_qpos(
    model: mujoco.MjModel,
    terrain: Terrain,
    robot: str | RobotSpec,
    x: ArrayLike,
    y: ArrayLike,
    yaw: ArrayLike,
) -> NDArray[np.float64]:
    """Generalised positions with ``robot`` resting on ``terrain`` at (x, y) facing ``yaw``.

    x, y: metres, terrain frame; yaw: radians about z (0 = +x). Scalars give (nq,); arrays
    (broadcast to a common shape S) give (*S, nq). The feet / wheels end up touching the terrain
    (the deepest one ``PLACEMENT_CLEARANCE`` above it), never inside it.
    """
    spec = _required_spec(robot, "initial_qpos")
    xs, ys, yaws = np.broadcast_arrays(
        np.asarray(x, dtype=np.float64),
        np.asarray(y, dtype=np.float64),
        np.asarray(yaw, dtype=np.float64),
    )
    flat = np.column_stack([xs.ravel(), ys.ravel(), yaws.ravel()])
    if not np.all(np.isfinite(flat)):
        raise ValueError("x, y and yaw must be finite numbers")
    inside = terrain.contains(flat[:, :2])
    if not np.all(inside):
        bad = flat[~inside][0, :2]
        sx, sy = terrain.size
        raise ValueError(
            f"start ({bad[0]:g}, {bad[1]:g}) m is outside the terrain [0, {sx:g}] x [0, {sy:g}] m"
        )
    q0, _ = free_joint_addresses(model, spec.base_body)
    njoint = len(spec.default_joint_pos)
    base, rot, joints = _poses_on_terrain(terrain, spec, flat)
    out = np.zeros((len(flat), model.nq))
    out[:] = model.qpos0
    out[:, q0 : q0 + 3] = base
    out[:, q0 + 7 : q0 + 7 + njoint] = joints
    spheres = _sphere_colliders(model)
    bottoms = np.empty((len(flat), len(spheres), 3))
    data = mujoco.MjData(model)
    for i in range(len(flat)):
        out[i, q0 + 3 : q0 + 7] = quat_from_matrix(rot[i])
        data.qpos[:] = out[i]
        mujoco.mj_kinematics(model, data)
        bottoms[i] = data.geom_xpos[spheres]
    bottoms[..., 2] -= model.geom_size[spheres, 0]
    # Move each base so that its deepest foot / wheel just clears the actual terrain.
    pen = terrain.height_at(bottoms[..., :2]) - bottoms[..., 2]
    out[:, q0 + 2] += pen.max(axis=1) + PLACEMENT_CLEARANCE
    return out[0] if xs.ndim == 0 else out.reshape(*xs.shape, model.nq)


#: A foot further than this above the ground after placement does not reach it, metres.
STAND_TOUCH_TOL = 0.02
#: A wheel further than this above the ground after placement is past what the suspension and
#: the other wheels can settle, metres (Hound on generated wfc terrains: with a wheel less than
#: 0.1 m above the ground no placement fell; over the 0.4-0.8 m drops of box edges most did).
STAND_WHEEL_TOUCH_TOL = 0.1
#: A body part this far below the ground after placement is inside the terrain, metres.
STAND_PENETRATION_TOL = 0.01


def _geom_low_points(model: mujoco.MjModel, data: mujoco.MjData, g: int) -> NDArray[np.float64]:
    """(K, 3) world points that bound the bottom of geom ``g`` (box corners, capsule / cylinder
    end caps, the bottom of a sphere or ellipsoid's bounding box)."""
    pos, mat, size = data.geom_xpos[g], data.geom_xmat[g].reshape(3, 3), model.geom_size[g]
    t = model.geom_type[g]
    if t == mujoco.mjtGeom.mjGEOM_CAPSULE:
        ends = pos + np.outer([-1.0, 1.0], mat[:, 2] * size[1])
        return np.asarray(ends - np.array([0.0, 0.0, size[0]]))
    if t == mujoco.mjtGeom.mjGEOM_SPHERE:
        return np.asarray([pos - np.array([0.0, 0.0, size[0]])])
    half = np.asarray(size, dtype=np.float64)
    if t == mujoco.mjtGeom.mjGEOM_CYLINDER:
        half = np.array([size[0], size[0], size[1]])
    corners = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)]) * half
    return np.asarray(pos + corners @ mat.T)


def standable(
    model: mujoco.MjModel,
    terrain: Terrain,
    qpos: NDArray[np.float64],
    *,
    robot: str | RobotSpec | None = None,
) -> NDArray[np.bool_]:
    """(N,) whether each placement (``initial_qpos`` output, (N, nq)) is a pose the robot can
    stand in: no part of the robot more than ``STAND_PENETRATION_TOL`` inside the terrain (a
    bumper in a riser, a body across a wall), and every foot within ``STAND_TOUCH_TOL`` (a
    legged robot, ``fit_legs``: its leg reaches the ground) or wheel within
    ``STAND_WHEEL_TOUCH_TOL`` (the suspension settles the rest) of the ground under it,
    the lowest one touching by construction. Geometry only: whether the pose
    also holds up is for the physics (the settle phase) to say. robot: the robot in ``model``
    (a registry name or spec; required, or use ``Scene.standable``)."""
    spec = _required_spec(robot, "standable")
    q = np.atleast_2d(np.asarray(qpos, dtype=np.float64))
    spheres = set(_sphere_colliders(model).tolist())
    touch = STAND_TOUCH_TOL if spec.fit_legs is not None else STAND_WHEEL_TOUCH_TOL
    robot_geoms = [
        g for g in range(model.ngeom) if model.geom_bodyid[g] > 0 and model.geom_contype[g] > 0
    ]
    data = mujoco.MjData(model)
    ok = np.ones(len(q), dtype=bool)
    for i in range(len(q)):
        data.qpos[:] = q[i]
        mujoco.mj_kinematics(model, data)
        for g in robot_geoms:
            pts = _geom_low_points(model, data, g)
            gap = pts[:, 2] - terrain.height_at(pts[:, :2])
            if gap.min() < -STAND_PENETRATION_TOL or (g in spheres and gap.min() > touch):
                ok[i] = False
                break
    return ok


def place_robot(
    model: mujoco.MjModel,
    data_or_qpos: mujoco.MjData | NDArray[np.float64],
    terrain: Terrain,
    x: float,
    y: float,
    yaw: float,
    *,
    robot: str | RobotSpec | None = None,
) -> None:
    """Put the robot of ``model`` at rest on ``terrain`` at (x, y, yaw), in place.

    ``data_or_qpos``: an ``MjData`` (qpos set, qvel zeroed, ``mj_forward`` run) or an (nq,) array
    (overwritten). ``robot``: the robot in ``model`` (a registry name or spec; required).
    """
    spec = _required_spec(robot, "place_robot")
    q = initial_qpos(model, terrain, spec, x, y, yaw)
    if isinstance(data_or_qpos, mujoco.MjData):
        data_or_qpos.qpos[:] = q
        data_or_qpos.qvel[:] = 0.0
        mujoco.mj_forward(model, data_or_qpos)
    else:
        data_or_qpos[:] = q
