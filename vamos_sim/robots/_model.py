"""Look-ups into a compiled scene that every controller needs (addresses by name)."""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray


def free_joint_addresses(model: mujoco.MjModel, body: str) -> tuple[int, int]:
    """(qpos address, qvel address) of the free joint carried by ``body``."""
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
    if bid < 0:
        raise ValueError(f"model has no body named {body!r}; is the robot in this scene?")
    jid = int(model.body_jntadr[bid])
    if jid < 0 or model.jnt_type[jid] != mujoco.mjtJoint.mjJNT_FREE:
        raise ValueError(f"body {body!r} does not carry a free joint")
    return int(model.jnt_qposadr[jid]), int(model.jnt_dofadr[jid])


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
    """Number of physics steps per control period; ``control_dt`` must be a multiple of dt."""
    dt = float(model.opt.timestep)
    n = round(control_dt / dt)
    if n < 1 or abs(n * dt - control_dt) > 1e-9:
        raise ValueError(
            f"control_dt={control_dt!r} s is not a whole multiple of the timestep {dt} s; "
            f"use e.g. {max(n, 1) * dt:g} s."
        )
    return n
