"""Look-ups into a compiled scene that every controller needs (addresses by name, the control
sub-step count): public, the one place for them."""

from __future__ import annotations

import math

import mujoco
import numpy as np
from numpy.typing import NDArray


def free_joint_addresses(model: mujoco.MjModel, body: str) -> tuple[int, int]:
    """(qpos address, qvel address) of the free joint carried by ``body``; a ``ValueError``
    naming the body where there is no such body or it carries no free joint."""
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
    if bid < 0:
        raise ValueError(f"model has no body named {body!r}; is the robot in this scene?")
    first = int(model.body_jntadr[bid])
    for j in range(first, first + int(model.body_jntnum[bid])):
        if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
            return int(model.jnt_qposadr[j]), int(model.jnt_dofadr[j])
    raise ValueError(f"body {body!r} does not carry a free joint (a free-floating base)")


def joint_addresses(
    model: mujoco.MjModel, names: tuple[str, ...]
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """(qpos addresses (J,), qvel addresses (J,)) of the named 1-DoF joints."""
    qadr, vadr = [], []
    for name in names:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid < 0:
            raise ValueError(f"model has no joint named {name!r}")
        qadr.append(int(model.jnt_qposadr[jid]))
        vadr.append(int(model.jnt_dofadr[jid]))
    return np.asarray(qadr, dtype=np.intp), np.asarray(vadr, dtype=np.intp)


def actuator_ids(model: mujoco.MjModel, names: tuple[str, ...]) -> NDArray[np.intp]:
    """(A,) actuator indices of the named actuators."""
    ids = []
    for name in names:
        aid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
        if aid < 0:
            raise ValueError(f"model has no actuator named {name!r}")
        ids.append(aid)
    return np.asarray(ids, dtype=np.intp)


def control_substeps(model: mujoco.MjModel, control_dt: float) -> int:
    """Physics steps per control interval; a ``ValueError`` where ``control_dt`` (seconds) is
    not a positive whole multiple of the model's timestep (to 1e-6 relative)."""
    dt = float(model.opt.timestep)
    n = round(control_dt / dt) if math.isfinite(control_dt) else 0
    if n < 1 or not math.isclose(n * dt, control_dt, rel_tol=1e-6, abs_tol=1e-12):
        raise ValueError(
            f"controller control_dt={control_dt} s is not a positive multiple of the model "
            f"timestep {dt} s; choose control_dt = k * timestep."
        )
    return n
