"""Native MuJoCo backend: ``mujoco.rollout.Rollout`` over a thread pool, one ``MjData`` per thread.

One ``step`` call is one ``Rollout.rollout`` call over the whole active batch for a full control
interval (``n x nsub`` physics steps), with the thread pool, the model list, the ``MjData`` per
thread and the control/state buffers reused between calls, so Python costs a few microseconds per
control step against milliseconds of physics. Each environment's physics is independent of which
thread runs it and of its batch neighbours (``mujoco.rollout`` sets the full state and zeroes the
solver warm start per environment), so results are bit-identical for any thread count.
"""

from __future__ import annotations

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout
from numpy.typing import NDArray

from vamos_sim.sim.engine import MAX_ABS_STATE, StateLayout, state_layout


class NativeBackend:
    """``PhysicsBackend`` on C MuJoCo. ``num_threads`` >= 1; ``max_batch``: largest batch."""

    name = "native"

    def __init__(self, model: mujoco.MjModel, *, num_threads: int, max_batch: int) -> None:
        if num_threads < 1:
            raise ValueError(f"num_threads must be >= 1, got {num_threads}.")
        if max_batch < 1:
            raise ValueError(f"max_batch must be >= 1, got {max_batch}.")
        self.model = model
        self.num_threads = int(num_threads)
        self.max_batch = int(max_batch)
        self._layout: StateLayout = state_layout(model)
        # nthread=0 runs on the calling thread: no pool hand-off for a single thread.
        self._pool: mj_rollout.Rollout | None = mj_rollout.Rollout(
            nthread=0 if self.num_threads == 1 else self.num_threads
        )
        self._datas = [mujoco.MjData(model) for _ in range(self.num_threads)]
        self._models = [model] * self.max_batch
        self._nsub = 0
        self._ctrl = np.empty((0, 0, model.nu))
        self._out = np.empty((0, 0, self._layout.nstate))

    def _buffers(self, nsub: int) -> None:
        if nsub != self._nsub:
            self._ctrl = np.empty((self.max_batch, nsub, self.model.nu))
            self._out = np.empty((self.max_batch, nsub, self._layout.nstate))
            self._nsub = nsub

    def step(
        self, states: NDArray[np.float64], ctrl: NDArray[np.float64], nsub: int
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """See ``PhysicsBackend.step``."""
        if self._pool is None:
            raise RuntimeError("NativeBackend.step called after close().")
        n = len(states)
        if n == 0:
            return states.copy(), np.ones(0, dtype=bool)
        if n > self.max_batch:
            raise ValueError(f"batch of {n} exceeds max_batch={self.max_batch}.")
        self._buffers(nsub)
        control, out = self._ctrl[:n], self._out[:n]
        control[:] = ctrl[:, None, :]
        s0 = np.ascontiguousarray(states, dtype=np.float64)
        self._pool.rollout(
            self._models[:n],
            self._datas,
            s0,
            control,
            skip_checks=True,
            nstep=nsub,
            state=out,
        )
        new = out[:, -1].copy()
        return new, self._healthy(s0, new, nsub)

    def _healthy(
        self, before: NDArray[np.float64], after: NDArray[np.float64], nsub: int
    ) -> NDArray[np.bool_]:
        """(n,) True where the state is finite, bounded and its clock advanced ``nsub`` steps.

        A MuJoCo warning freezes the rollout (``mujoco.rollout``) and an instability warning
        resets the data to ``qpos0`` at time 0: both leave the clock behind.
        """
        dt = float(self.model.opt.timestep)
        t = StateLayout.TIME
        clock = np.abs(after[:, t] - (before[:, t] + nsub * dt)) < 0.5 * dt
        lay = self._layout
        physics = after[:, lay.qpos.start : lay.qvel.stop]
        sane = np.all(np.abs(physics) < MAX_ABS_STATE, axis=1)  # False for NaN too
        return np.asarray(clock & sane)

    def close(self) -> None:
        """Shut the thread pool down (idempotent)."""
        if self._pool is not None:
            self._pool.close()
            self._pool = None

    def __enter__(self) -> NativeBackend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
