"""MJX backend: the same ``PhysicsBackend`` on ``mujoco.mjx`` (JAX), for GPU machines.

``jax.vmap`` of ``nsub`` x ``mjx.step`` (a ``lax.fori_loop``) under ``jax.jit``. The batch is
padded to ``max_batch`` so that one compiled program serves every call while environments drop
out. As in the native backend the solver warm start (``qacc_warmstart``) is carried from one
control interval to the next.

**One compiled program per robot, not per terrain.** The MJX model is an *argument* of one
module-level jitted function, so JAX's cache serves every model with the same static structure.
In ``mjx.Model`` the heightfield's ``hfield_size`` (whose elevation range differs per terrain)
and ``geom_rbound_hfield`` are static (hashed into the cache key), while ``hfield_data`` is
traced; so each terrain's heightfield is re-expressed on a canonical elevation range
(``_canonical_hfield``: ``data * span / Z``, the same surface to float32 rounding) and the
heightfield geom's unused bounding radius is zeroed. Every terrain of one robot, one grid shape,
``nsub`` and batch size then shares one compile (25-30 s on a CPU) instead of paying it per
terrain.

On a CPU this backend is slow (tens of steps per second for a quadruped on a heightfield, 25-30 s
to compile) and has been seen to hang in XLA: use it on a GPU; on the CPU keep batches tiny and run
it in a subprocess with a timeout. Divergence shows up as non-finite or huge states (MJX raises no
MuJoCo warnings). JAX computes in float32 unless ``jax_enable_x64`` is set.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from vamos_sim.sim._backend import Backend
from vamos_sim.sim.state import Rows, StateLayout, StepResult, sane, state_layout

INSTALL_HINT = "the MJX backend needs jax and mujoco-mjx: pip install -e '.[mjx]'"
#: Canonical heightfield elevation range, metres: terrains up to this span share one compile
#: (the paper's terrains span < 3 m); a taller one uses the next power of two.
CANONICAL_SPAN_M = 4.0


def _canonical_hfield(model: mujoco.MjModel) -> mujoco.MjModel:
    """A copy of ``model`` whose heightfields have elevation range ``CANONICAL_SPAN_M`` (or the
    next power of two above their own) with the data rescaled: the same surface, metres for
    metres. Bounding boxes and radii stay those of the true surface."""
    if model.nhfield == 0:
        return model
    m = copy.copy(model)
    for h in range(model.nhfield):
        span = float(model.hfield_size[h, 2])
        canon = CANONICAL_SPAN_M
        if span > canon:
            canon = 2.0 ** math.ceil(math.log2(span))
        adr = int(model.hfield_adr[h])
        n = int(model.hfield_nrow[h]) * int(model.hfield_ncol[h])
        data = np.asarray(model.hfield_data[adr : adr + n], dtype=np.float64)
        m.hfield_data[adr : adr + n] = (data * (span / canon)).astype(np.float32)
        m.hfield_size[h, 2] = canon
    return m


def _canonical_names(mx: Any) -> Any:
    """``mx`` with the model's own name (``ROBOT_on_KIND``, static in ``mjx.Model``) replaced by
    ``mjx`` and every name address shifted to match: names play no part in the physics."""
    names: bytes = mx.names
    cut = names.index(b"\0") + 1
    delta = len(b"mjx\0") - cut
    shifted = {
        f.name: np.asarray(getattr(mx, f.name)) + delta
        for f in dataclasses.fields(mx)
        if f.name.startswith("name_") and f.name.endswith("adr")
    }
    return mx.replace(names=b"mjx\0" + names[cut:], **shifted)


@functools.cache
def _program(nsub: int) -> Any:
    """The jitted, vmapped ``nsub``-step program; MJX model and data are arguments."""
    jax, mjx = _import_mjx()

    def one(
        mx: Any, d0: Any, qpos: Any, qvel: Any, act: Any, time: Any, warm: Any, ctrl: Any
    ) -> Any:
        d = d0.replace(qpos=qpos, qvel=qvel, act=act, time=time, qacc_warmstart=warm, ctrl=ctrl)
        d = jax.lax.fori_loop(0, nsub, lambda _, x: mjx.step(mx, x), d)
        return d.qpos, d.qvel, d.act, d.time, d.qacc_warmstart

    return jax.jit(jax.vmap(one, in_axes=(None, None, 0, 0, 0, 0, 0, 0)))


def _import_mjx() -> tuple[Any, Any]:
    from vamos_sim.logs import quiet_mjx_import

    try:
        import jax

        with quiet_mjx_import():  # "Failed to import warp" lines: one debug message instead
            from mujoco import mjx
    except ImportError as e:
        raise ImportError(f"{INSTALL_HINT} ({e})") from e
    return jax, mjx


class MjxBackend(Backend):
    """``PhysicsBackend`` on MJX. ``max_batch``: the (padded) batch size compiled for."""

    name = "mjx"

    def __init__(self, model: mujoco.MjModel, *, max_batch: int) -> None:
        super().__init__(max_batch=max_batch)
        lay = state_layout(model)
        if lay.nstate != lay.act.stop:
            raise ValueError(
                "the MJX backend supports states of time, qpos, qvel and act only; this model "
                "also has mocap bodies, user data or plugin state."
            )
        jax, mjx = _import_mjx()
        self._jax = jax
        self.model = model
        self._layout: StateLayout = lay
        try:
            mx = mjx.put_model(_canonical_hfield(model))
        except NotImplementedError as e:
            raise ValueError(
                f"MJX cannot simulate this model ({e}); e.g. it has no cylinder-heightfield "
                "collision: use sphere or capsule colliders."
            ) from e
        impl = getattr(mx, "_impl", None)
        if model.nhfield and impl is not None and hasattr(impl, "geom_rbound_hfield"):
            # Read for the robot geom of a heightfield pair only; the heightfield's own entry
            # (its span) would make every terrain a new cache key.
            rb = np.array(impl.geom_rbound_hfield)
            rb[model.geom_type == mujoco.mjtGeom.mjGEOM_HFIELD] = 0.0
            mx = mx.replace(_impl=impl.replace(geom_rbound_hfield=rb))
        self._mx = _canonical_names(mx)
        self._d0 = mjx.make_data(mx)

    def step(self, states: Rows, warmstart: Rows, ctrl: Rows, nsub: int) -> StepResult:
        """See ``PhysicsBackend.step``."""
        n = len(states)
        self._check_batch(n)
        if n == 0:
            return states.copy(), warmstart.copy(), np.ones(0, dtype=bool)
        pad = self.max_batch - n

        def padded(a: NDArray[np.float64]) -> NDArray[np.float64]:
            return np.concatenate([a, np.repeat(a[:1], pad, axis=0)]) if pad else a

        s, w, c = padded(states), padded(warmstart), padded(ctrl)
        lay = self._layout
        qpos, qvel, act, time, warm = _program(int(nsub))(
            self._mx,
            self._d0,
            s[:, lay.qpos],
            s[:, lay.qvel],
            s[:, lay.act],
            s[:, StateLayout.TIME],
            w,
            c,
        )
        new = np.empty_like(s)
        new[:, StateLayout.TIME] = np.asarray(time)
        new[:, lay.qpos] = np.asarray(qpos)
        new[:, lay.qvel] = np.asarray(qvel)
        new[:, lay.act] = np.asarray(act)
        new = new[:n]
        return new, np.array(warm, dtype=np.float64)[:n], np.asarray(sane(new, lay))

    def close(self) -> None:
        """Refuse further steps (the compiled programs stay cached for the next model)."""
        self._closed = True
