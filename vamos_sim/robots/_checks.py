"""``validate_robot``: is a ``RobotSpec`` a whole robot? Checked when a robot is registered.

Each check names the missing or broken part, so that a plugin is refused with a message its
author can act on. The checks compile the robot on a small flat terrain and call its controller
and its driver once on rest poses: cheap (milliseconds), and what every later layer relies on.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from vamos_sim.robots.addresses import control_substeps
from vamos_sim.robots.base import RobotCamera, RobotSpec
from vamos_sim.terrain import Terrain, add_hfield

#: What a robot's registry name may look like (it is a command-line word and a file name).
NAME_PATTERN = re.compile(r"^[a-z][a-z0-9_-]{0,31}$")

#: Environments the controller is called on in the shape check.
_N_CHECK = 2


class RobotCheckError(ValueError):
    """A ``RobotSpec`` lacks a required part; the message names it (one line)."""


def _fail(part: str, why: str) -> RobotCheckError:
    return RobotCheckError(f"{part}: {why}")


def _flat_scene(spec: RobotSpec) -> mujoco.MjModel:
    """The robot on a 4 m x 4 m flat heightfield (as ``vamos_sim.sim.build_scene`` builds it)."""
    try:
        mj = mujoco.MjSpec.from_file(str(spec.mjcf_path))
        mj.compile()
    except Exception as e:  # MuJoCo raises ValueError; anything else is as fatal here
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise _fail("MJCF", f"{str(spec.mjcf_path)!r} does not compile ({first})") from None
    add_hfield(mj, Terrain(np.zeros((40, 40), np.float32), 0.1))
    try:
        return mj.compile()
    except Exception as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise _fail("MJCF", f"does not compile with a terrain added ({first})") from None


def _rest_qpos(model: mujoco.MjModel, spec: RobotSpec, q0: int) -> np.ndarray:
    """(N, nq) the robot level at (2, 2) m, its origin ``rest_height`` above the flat ground."""
    q = np.tile(model.qpos0, (_N_CHECK, 1))
    q[:, q0 : q0 + 3] = [2.0, 2.0, spec.rest_height + 0.002]
    q[:, q0 + 3 : q0 + 7] = [1.0, 0.0, 0.0, 0.0]
    q[:, q0 + 7 : q0 + 7 + len(spec.default_joint_pos)] = spec.default_joint_pos
    return q


def _check_numbers(spec: RobotSpec) -> None:
    if not isinstance(spec.name, str) or not NAME_PATTERN.match(spec.name):
        raise _fail(
            "name",
            f"{spec.name!r} is not a robot name: use 1-32 lower-case letters, digits, '-' or '_', "
            "starting with a letter",
        )
    for field, value in (("command_speed", spec.command_speed), ("rest_height", spec.rest_height)):
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise _fail(field, f"{value!r} must be a positive finite number")
    pts = np.asarray(spec.contact_points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[0] < 3 or pts.shape[1] != 3 or not np.all(np.isfinite(pts)):
        raise _fail(
            "contact_points",
            f"need K >= 3 finite (x, y, z) points under the feet / wheels (base frame, metres), "
            f"got shape {pts.shape}",
        )
    if not isinstance(spec.camera, RobotCamera):
        raise _fail("camera", f"give a RobotCamera (position, pitch), got {spec.camera!r}")
    for field in ("make_controller", "make_driver"):
        if not callable(getattr(spec, field)):
            raise _fail(field, f"must be a callable, got {getattr(spec, field)!r}")


def _check_model(spec: RobotSpec, model: mujoco.MjModel) -> int:
    """The base body and its free joint, the joints and the colliders; returns the qpos address."""
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, spec.base_body)
    if bid < 0:
        bodies = [model.body(i).name for i in range(1, min(model.nbody, 6))]
        raise _fail(
            "base body", f"no body {spec.base_body!r} in the MJCF (its bodies: {', '.join(bodies)})"
        )
    jid = int(model.body_jntadr[bid])
    if jid < 0 or model.jnt_type[jid] != mujoco.mjtJoint.mjJNT_FREE:
        raise _fail("base body", f"{spec.base_body!r} carries no free joint")
    q0 = int(model.jnt_qposadr[jid])
    if q0 != 0 or len(spec.default_joint_pos) != model.nq - 7:
        raise _fail(
            "default_joint_pos",
            f"has {len(spec.default_joint_pos)} positions; the robot's free joint must come "
            f"first and its other joints need nq - 7 = {model.nq - 7}",
        )
    spheres = (
        (model.geom_bodyid > 0)
        & (model.geom_contype > 0)
        & (model.geom_type == mujoco.mjtGeom.mjGEOM_SPHERE)
    )
    if not spheres.any():
        raise _fail(
            "feet / wheels", "no sphere collision geoms (placement sets them onto the ground)"
        )
    if model.nu < 1:
        raise _fail("actuators", "the MJCF has no actuators")
    return q0


def _check_controller(spec: RobotSpec, model: mujoco.MjModel, q: np.ndarray) -> None:
    try:
        ctrl: Any = spec.make_controller(model)
        dt = float(ctrl.control_dt)
    except Exception as e:
        raise _fail("controller", f"make_controller failed ({type(e).__name__}: {e})") from None
    try:
        control_substeps(model, dt)
    except ValueError:
        raise _fail(
            "controller",
            f"control_dt={dt!r} s is not a positive multiple of the timestep "
            f"{model.opt.timestep} s",
        ) from None
    qvel = np.zeros((_N_CHECK, model.nv))
    cmd = np.array([[spec.command_speed, 0.0], [0.0, spec.command_speed]])
    try:
        ctrl.reset(q.copy(), cmd)
        out = np.asarray(ctrl(q.copy(), qvel, 0.0), dtype=np.float64)
    except Exception as e:
        raise _fail(
            "controller",
            f"reset((N, nq), (N, 2)) then __call__((N, nq), (N, nv), t) failed "
            f"({type(e).__name__}: {e})",
        ) from None
    if out.shape != (_N_CHECK, model.nu):
        raise _fail(
            "controller",
            f"wrong shape: returned controls of shape {out.shape} for {_N_CHECK} environments, "
            f"expected (N, nu) = ({_N_CHECK}, {model.nu})",
        )
    if not np.all(np.isfinite(out)):
        raise _fail("controller", "returned non-finite controls on a rest pose")


def _check_driver(spec: RobotSpec, model: mujoco.MjModel, q: np.ndarray) -> None:
    assert spec.make_driver is not None
    wp = q[0, :2] + np.array([[0.5, 0.0], [1.0, 0.0]])
    try:
        drv: Any = spec.make_driver(model, spec)
        drv.reset(q[0].copy())
        drv.command(q[0].copy(), "track", waypoints=wp)
        out = np.asarray(drv(q[0].copy(), np.zeros(model.nv)), dtype=np.float64)
        drv.command(q[0].copy(), "rotate", turn=1.0)
        rot = np.asarray(drv(q[0].copy(), np.zeros(model.nv)), dtype=np.float64)
    except Exception as e:
        raise _fail(
            "driver",
            f"reset / command(hold|track|rotate) / __call__ failed ({type(e).__name__}: {e})",
        ) from None
    if out.shape != (model.nu,) or rot.shape != (model.nu,):
        raise _fail(
            "driver",
            f"wrong shape: returned {out.shape} for one robot, expected (nu,) = ({model.nu},)",
        )


def validate_robot(spec: RobotSpec) -> None:
    """Raise ``RobotCheckError`` naming the first missing or broken part of ``spec``.

    Checks: the name; positive ``command_speed`` / ``rest_height``; K >= 3 contact points; a
    ``RobotCamera``; an MJCF that compiles, alone and with a terrain; a base body with a free
    joint (first in the model); ``default_joint_pos`` for every other joint; sphere colliders
    (feet / wheels) and at least one actuator; a controller whose ``control_dt`` is a multiple
    of the timestep and that maps (N, nq), (N, nv) to finite (N, nu) controls after
    ``reset((N, nq), (N, 2))``; a driver that maps (nq,), (nv,) to (nu,) in track and rotate.
    """
    if not isinstance(spec, RobotSpec):
        raise _fail("spec", f"expected a vamos_sim.robots.RobotSpec, got {type(spec).__name__}")
    _check_numbers(spec)
    if not Path(spec.mjcf_path).is_file():
        raise _fail("MJCF", f"{str(spec.mjcf_path)!r} is not a file")
    model = _flat_scene(spec)
    q0 = _check_model(spec, model)
    q = _rest_qpos(model, spec, q0)
    _check_controller(spec, model, q)
    _check_driver(spec, model, q)
