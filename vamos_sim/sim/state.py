"""Where things sit in a MuJoCo ``mjSTATE_FULLPHYSICS`` state vector: shared by the engine and
every physics backend (its own module, so the backends need not import the engine that opens
them)."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

#: |qpos| or |qvel| entries beyond this mean the simulation blew up (MuJoCo's own limit is 1e10).
MAX_ABS_STATE = 1e6

Rows = NDArray[np.float64]
"""(n, k) float64: a row per environment (states, warm starts, controls)."""
StepResult = tuple[Rows, Rows, NDArray[np.bool_]]
"""What ``PhysicsBackend.step`` returns: (new states (n, nstate), new warm starts (n, nv),
ok (n,))."""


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


def sane(states: Rows, layout: StateLayout) -> NDArray[np.bool_]:
    """(n,) False where a state's qpos or qvel is not finite or beyond ``MAX_ABS_STATE``: the
    physics blew up."""
    physics = states[:, layout.qpos.start : layout.qvel.stop]
    ok: NDArray[np.bool_] = np.all(np.abs(physics) < MAX_ABS_STATE, axis=1)  # False for NaN too
    return ok
