"""MJX backend: the same ``PhysicsBackend`` on ``mujoco.mjx`` (JAX), for GPU machines.

``jax.vmap`` of ``nsub`` x ``mjx.step`` (a ``lax.fori_loop``) under ``jax.jit``. The batch is
padded to ``max_batch`` so that one compiled program serves every call while environments drop
out. As in the native backend the solver warm start (``qacc_warmstart``) is carried from one
control interval to the next.

On a CPU this backend is slow (tens of steps per second for a quadruped on a heightfield, 25-30 s
to compile) and has been seen to hang in XLA: use it on a GPU; on the CPU keep batches tiny and run
it in a subprocess with a timeout. Divergence shows up as non-finite or huge states (MJX raises no
MuJoCo warnings). JAX computes in float32 unless ``jax_enable_x64`` is set.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from vamos_sim.sim.state import MAX_ABS_STATE, StateLayout, state_layout

INSTALL_HINT = "the MJX backend needs jax and mujoco-mjx: pip install -e '.[mjx]'"


def _import_mjx() -> tuple[Any, Any]:
    from vamos_sim.logs import quiet_mjx_import

    try:
        import jax

        with quiet_mjx_import():  # "Failed to import warp" lines: one debug message instead
            from mujoco import mjx
    except ImportError as e:
        raise ImportError(f"{INSTALL_HINT} ({e})") from e
    return jax, mjx


class MjxBackend:
    """``PhysicsBackend`` on MJX. ``max_batch``: the (padded) batch size compiled for."""

    name = "mjx"

    def __init__(self, model: mujoco.MjModel, *, max_batch: int) -> None:
        if max_batch < 1:
            raise ValueError(f"max_batch must be >= 1, got {max_batch}.")
        lay = state_layout(model)
        if lay.nstate != lay.act.stop:
            raise ValueError(
                "the MJX backend supports states of time, qpos, qvel and act only; this model "
                "also has mocap bodies, user data or plugin state."
            )
        jax, mjx = _import_mjx()
        self._jax = jax
        self.model = model
        self.max_batch = int(max_batch)
        self._layout: StateLayout = lay
        try:
            self._mx = mjx.put_model(model)
        except NotImplementedError as e:
            raise ValueError(
                f"MJX cannot simulate this model ({e}); e.g. it has no cylinder-heightfield "
                "collision: use sphere or capsule colliders."
            ) from e
        self._d0 = mjx.make_data(self._mx)
        self._compiled: dict[int, Any] = {}
        self._closed = False

    def _program(self, nsub: int) -> Any:
        if nsub not in self._compiled:
            jax = self._jax
            from mujoco import mjx

            mx, d0 = self._mx, self._d0

            def one(qpos: Any, qvel: Any, act: Any, time: Any, warm: Any, ctrl: Any) -> Any:
                d = d0.replace(
                    qpos=qpos, qvel=qvel, act=act, time=time, qacc_warmstart=warm, ctrl=ctrl
                )
                d = jax.lax.fori_loop(0, nsub, lambda _, x: mjx.step(mx, x), d)
                return d.qpos, d.qvel, d.act, d.time, d.qacc_warmstart

            self._compiled[nsub] = jax.jit(jax.vmap(one))
        return self._compiled[nsub]

    def step(
        self,
        states: NDArray[np.float64],
        warmstart: NDArray[np.float64],
        ctrl: NDArray[np.float64],
        nsub: int,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
        """See ``PhysicsBackend.step``."""
        if self._closed:
            raise RuntimeError("MjxBackend.step called after close().")
        n = len(states)
        if n == 0:
            return states.copy(), warmstart.copy(), np.ones(0, dtype=bool)
        if n > self.max_batch:
            raise ValueError(f"batch of {n} exceeds max_batch={self.max_batch}.")
        pad = self.max_batch - n

        def padded(a: NDArray[np.float64]) -> NDArray[np.float64]:
            return np.concatenate([a, np.repeat(a[:1], pad, axis=0)]) if pad else a

        s, w, c = padded(states), padded(warmstart), padded(ctrl)
        lay = self._layout
        qpos, qvel, act, time, warm = self._program(nsub)(
            s[:, lay.qpos], s[:, lay.qvel], s[:, lay.act], s[:, StateLayout.TIME], w, c
        )
        new = np.empty_like(s)
        new[:, StateLayout.TIME] = np.asarray(time)
        new[:, lay.qpos] = np.asarray(qpos)
        new[:, lay.qvel] = np.asarray(qvel)
        new[:, lay.act] = np.asarray(act)
        new = new[:n]
        ok = np.all(np.abs(new[:, lay.qpos.start : lay.qvel.stop]) < MAX_ABS_STATE, axis=1)
        return new, np.array(warm, dtype=np.float64)[:n], np.asarray(ok)

    def close(self) -> None:
        """Drop the compiled programs."""
        self._compiled.clear()
        self._closed = True

    def __enter__(self) -> MjxBackend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
