"""Native MuJoCo backend: ``mj_step`` over a thread pool, one ``MjData`` per thread.

One ``step`` call advances the active batch by one control interval (``nsub`` physics steps per
environment). Per environment it is three calls into C MuJoCo, each of which releases the GIL
for the physics: ``mj_setState`` of the full physics state *plus the solver warm start and the
control* (``mjSTATE_FULLPHYSICS | mjSTATE_WARMSTART | mjSTATE_CTRL``), ``mj_step(model, data,
nsub)``, and ``mj_getState`` of the full physics state plus the warm start. Carrying
``qacc_warmstart`` (``nv`` numbers, outside ``mjSTATE_FULLPHYSICS``) across control intervals is
what makes chunked stepping bit-identical to one uninterrupted ``mujoco.rollout`` of the same
controls: ``mujoco.rollout`` cannot do that itself, since it returns only ``mjSTATE_FULLPHYSICS``
states (no warm start) and sets every trajectory's initial warm start from ``initial_warmstart``
or to zero, so a rollout call per control interval restarts the solver cold every ``nsub`` steps.

Threads pull small slices of environments from a shared counter (load balancing between easy and
contact-heavy environments); the calling thread works too. The warning counters are checked once
per slice; a slice that warned is stepped again one environment at a time to find which (the
step is a pure function of its input row, so the re-run is exact). Each environment's physics is
independent of which thread runs it and of its batch neighbours (its whole integration state is
set before it is stepped), so results are bit-identical for any thread count and batch
composition.

Divergence: any MuJoCo warning during an environment's sub-steps (``mjWARN_BADQPOS`` /
``BADQVEL`` / ``BADQACC`` instability, which also resets the data; a full contact or constraint
arena; a bad control), or a non-finite or absurdly large state, marks it not ``ok``.
"""

from __future__ import annotations

import threading
from concurrent.futures import Future, ThreadPoolExecutor

import mujoco
import numpy as np

from vamos_sim.sim._backend import Backend
from vamos_sim.sim.state import Rows, StateLayout, StepResult, sane, state_layout

_S = mujoco.mjtState
#: State elements that come before the warm start in a MuJoCo state vector (bit order).
_BEFORE_WARMSTART = int(_S.mjSTATE_TIME | _S.mjSTATE_QPOS | _S.mjSTATE_QVEL | _S.mjSTATE_ACT)
_BEFORE_WARMSTART |= int(_S.mjSTATE_HISTORY)
_SPEC_OUT = int(_S.mjSTATE_FULLPHYSICS | _S.mjSTATE_WARMSTART)
_SPEC_IN = _SPEC_OUT | int(_S.mjSTATE_CTRL)
#: Environments handed to a thread at a time.
_SLICE = 4


class NativeBackend(Backend):
    """``PhysicsBackend`` on C MuJoCo. ``num_threads`` >= 1; ``max_batch``: largest batch."""

    name = "native"

    def __init__(self, model: mujoco.MjModel, *, num_threads: int, max_batch: int) -> None:
        if isinstance(num_threads, bool) or int(num_threads) != num_threads or num_threads < 1:
            raise ValueError(f"num_threads must be an integer >= 1, got {num_threads!r}.")
        super().__init__(max_batch=max_batch)
        self.model = model
        self.num_threads = int(num_threads)
        self._layout: StateLayout = state_layout(model)
        nstate, nv, nu = self._layout.nstate, model.nv, model.nu
        # Column layout of the in/out buffers (MuJoCo orders state elements by their bit):
        # [time qpos qvel act history | warmstart | (ctrl) | plugin plastic]
        self._split = mujoco.mj_stateSize(model, _BEFORE_WARMSTART)
        assert mujoco.mj_stateSize(model, _SPEC_OUT) == nstate + nv
        assert mujoco.mj_stateSize(model, _SPEC_IN) == nstate + nv + nu
        self._in = np.zeros((self.max_batch, nstate + nv + nu))
        self._out = np.zeros((self.max_batch, nstate + nv))
        self._bad = np.zeros(self.max_batch, dtype=bool)
        self._datas = [mujoco.MjData(model) for _ in range(self.num_threads)]
        # Live views of each data's warning counters.
        self._warnings = [d.warning.number for d in self._datas]
        self._pool: ThreadPoolExecutor | None = (
            ThreadPoolExecutor(self.num_threads - 1, thread_name_prefix="vamos-native")
            if self.num_threads > 1
            else None
        )
        self._lock = threading.Lock()
        self._next = 0

    def step(self, states: Rows, warmstart: Rows, ctrl: Rows, nsub: int) -> StepResult:
        """See ``PhysicsBackend.step``."""
        n = len(states)
        self._check_batch(n)
        nv, nu, sp = self.model.nv, self.model.nu, self._split
        buf, out, bad = self._in[:n], self._out[:n], self._bad[:n]
        buf[:, :sp] = states[:, :sp]
        buf[:, sp : sp + nv] = warmstart
        buf[:, sp + nv : sp + nv + nu] = ctrl
        buf[:, sp + nv + nu :] = states[:, sp:]
        bad[:] = False
        self._run(n, int(nsub))
        new = np.empty_like(states)
        new[:, :sp] = out[:, :sp]
        new[:, sp:] = out[:, sp + nv :]
        return new, out[:, sp : sp + nv].copy(), np.asarray(sane(new, self._layout) & ~bad)

    def _run(self, n: int, nsub: int) -> None:
        """Step environments 0..n-1 of the buffers on all threads."""
        self._next = 0
        futures: list[Future[None]] = []
        if self._pool is not None and n > _SLICE:
            helpers = min(self.num_threads - 1, (n - 1) // _SLICE)
            futures = [self._pool.submit(self._work, j, n, nsub) for j in range(1, helpers + 1)]
        try:
            self._work(0, n, nsub)
        finally:
            for f in futures:
                f.result()

    def _work(self, j: int, n: int, nsub: int) -> None:
        """Thread body: take slices of environments until none is left, with data ``j``."""
        m, d, warn = self.model, self._datas[j], self._warnings[j]
        buf, out, bad, lock = self._in, self._out, self._bad, self._lock
        set_state, get_state, step = mujoco.mj_setState, mujoco.mj_getState, mujoco.mj_step
        while True:
            with lock:
                lo = self._next
                self._next = lo + _SLICE
            if lo >= n:
                return
            hi = min(lo + _SLICE, n)
            for i in range(lo, hi):
                set_state(m, d, buf[i], _SPEC_IN)
                step(m, d, nsub)
                get_state(m, d, out[i], _SPEC_OUT)
            if warn.any():
                # Rare: find which environment(s) of the slice warned. Stepping is a pure
                # function of the buffer row, so re-running one gives the same result.
                warn[:] = 0
                for i in range(lo, hi):
                    set_state(m, d, buf[i], _SPEC_IN)
                    step(m, d, nsub)
                    get_state(m, d, out[i], _SPEC_OUT)
                    if warn.any():
                        bad[i] = True
                        warn[:] = 0

    def close(self) -> None:
        """Shut the thread pool down (idempotent)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
        self._closed = True
