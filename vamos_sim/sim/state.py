"""Where things sit in a MuJoCo ``mjSTATE_FULLPHYSICS`` state vector: shared by the engine and
every physics backend (its own module, so the backends need not import the engine that opens
them)."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco

#: |qpos| or |qvel| entries beyond this mean the simulation blew up (MuJoCo's own limit is 1e10).
MAX_ABS_STATE = 1e6


@dataclass(frozen=True)
class StateLayout:
    """Where things sit in a ``mjSTATE_FULLPHYSICS`` vector."""

    nstate: int
    """Length of the state vector."""
    qpos: slice
    """Generalised positions (nq,)."""
    qvel: slice
    """Generalised velocities (nv,)."""
    act: slice
    """Actuator activations (na,)."""

    TIME = 0
    """Index of the simulation time, seconds."""


def state_layout(model: mujoco.MjModel) -> StateLayout:
    """The ``mjSTATE_FULLPHYSICS`` layout of ``model``."""
    nq, nv, na = model.nq, model.nv, model.na
    return StateLayout(
        nstate=mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS),
        qpos=slice(1, 1 + nq),
        qvel=slice(1 + nq, 1 + nq + nv),
        act=slice(1 + nq + nv, 1 + nq + nv + na),
    )
