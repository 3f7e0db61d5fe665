"""A plain serial stepping loop for the robot/scene tests (independent of the batched engine)."""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from vamos_sim.robots import BatchController


def drive(
    model: mujoco.MjModel,
    controller: BatchController,
    qpos: NDArray[np.float64],
    seconds: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Step N environments (one MjData each) under ``controller`` (already reset).

    qpos: (N, nq) initial state. Returns (times (T,), qpos (T, N, nq), qvel (T, N, nv)),
    recorded after every control step.
    """
    datas = [mujoco.MjData(model) for _ in range(qpos.shape[0])]
    for d, q in zip(datas, qpos, strict=True):
        d.qpos[:] = q
        mujoco.mj_forward(model, d)
    nsub = round(controller.control_dt / model.opt.timestep)
    times, qs, vs = [], [], []
    for k in range(round(seconds / controller.control_dt)):
        q = np.stack([d.qpos for d in datas])
        v = np.stack([d.qvel for d in datas])
        ctrl = controller(q, v, k * controller.control_dt)
        for d, c in zip(datas, ctrl, strict=True):
            d.ctrl[:] = c
            mujoco.mj_step(model, d, nsub)
        times.append((k + 1) * controller.control_dt)
        qs.append(np.stack([d.qpos for d in datas]))
        vs.append(np.stack([d.qvel for d in datas]))
    return np.asarray(times), np.asarray(qs), np.asarray(vs)
