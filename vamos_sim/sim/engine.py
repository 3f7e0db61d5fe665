"""The batched rollout engine: simulation as a function of state, for any robot and backend.

``simulate(model, initial_state, controller, commands, ...)`` steps N environments in parallel.
Every ``controller.control_dt`` seconds the robot's ``BatchController`` is evaluated once on the
whole batch (numpy), and the physics backend advances every still-running environment by
``control_dt / model.opt.timestep`` sub-steps with that control held constant. The base pose and
velocity are recorded once per control step; labels are computed from them afterwards
(``vamos_sim.data.labels``), and an optional ``stop_fn`` lets the engine stop simulating an
environment as soon as it has terminated, and return when all have.

State vectors are MuJoCo's ``mjSTATE_FULLPHYSICS`` layout, ``(N, nstate)`` with
``nstate = mj_stateSize(model, mjSTATE_FULLPHYSICS)``: ``[time, qpos, qvel, act, ...]``. The
engine also carries each environment's solver warm start (``qacc_warmstart``, ``(N, nv)``, zero at
the start) from one control interval to the next, so stepping in control intervals is
bit-identical (native backend) to one uninterrupted ``mujoco.rollout`` of the same controls.

Divergence: an environment is marked invalid (and no longer simulated) when its state becomes
non-finite or absurdly large, when its control is not finite, or (native backend) when MuJoCo
raised any warning during its sub-steps: the instability warnings ``mjWARN_BADQPOS`` /
``BADQVEL`` / ``BADQACC`` (after which MuJoCo resets the data), a full contact or constraint
arena, a bad control. The check is per environment and deterministic.
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Protocol

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from vamos_sim.robots.addresses import control_substeps, free_joint_addresses
from vamos_sim.robots.base import BatchController
from vamos_sim.sim.state import MAX_ABS_STATE, Rows, StateLayout, StepResult, state_layout

__all__ = [
    "BACKENDS",
    "MAX_ABS_STATE",
    "PhysicsBackend",
    "StateLayout",
    "StopFn",
    "Trajectory",
    "available_cpus",
    "check_num_threads",
    "default_num_threads",
    "make_backend",
    "make_initial_state",
    "simulate",
    "state_layout",
    "substeps",
]

log = logging.getLogger(__name__)

#: Backend names accepted by ``simulate`` and ``make_backend``.
BACKENDS: tuple[str, ...] = ("native", "mjx")


class PhysicsBackend(Protocol):
    """Advances a batch of full-physics states with constant controls. Context-managed."""

    name: str
    """Registry name (one of ``BACKENDS``)."""

    def step(self, states: Rows, warmstart: Rows, ctrl: Rows, nsub: int) -> StepResult:
        """Advance n environments by ``nsub`` physics steps with constant controls.

        states: (n, nstate) ``mjSTATE_FULLPHYSICS``; warmstart: (n, nv) the solver warm start
        (``qacc_warmstart``, m/s^2 or rad/s^2; zeros at a rollout's start); ctrl: (n, nu).
        Returns (new states (n, nstate), new warm starts (n, nv), ok (n,)); ``ok`` is False
        where the physics diverged. A pure function of its inputs: no state is kept between
        calls, so feeding each call's outputs to the next equals one uninterrupted rollout."""
        ...

    def close(self) -> None:
        """Release threads and buffers."""
        ...

    def __enter__(self) -> PhysicsBackend: ...

    def __exit__(self, *exc: object) -> None: ...


def make_initial_state(
    model: mujoco.MjModel, qpos: ArrayLike, qvel: ArrayLike | None = None
) -> NDArray[np.float64]:
    """(N, nq) positions [and (N, nv) velocities, default 0] -> (N, nstate) states at time 0.

    Everything else (activations, mocap, user data) takes the model's defaults.
    """
    q = np.atleast_2d(np.asarray(qpos, dtype=np.float64))
    if q.shape[1] != model.nq:
        raise ValueError(f"qpos must be (N, nq={model.nq}), got shape {q.shape}.")
    data = mujoco.MjData(model)
    base = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(model, data, base, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    lay = state_layout(model)
    states = np.tile(base, (len(q), 1))
    states[:, StateLayout.TIME] = 0.0
    states[:, lay.qpos] = q
    if qvel is not None:
        v = np.atleast_2d(np.asarray(qvel, dtype=np.float64))
        if v.shape != (len(q), model.nv):
            raise ValueError(f"qvel must be (N={len(q)}, nv={model.nv}), got shape {v.shape}.")
        states[:, lay.qvel] = v
    return states


@dataclass(frozen=True, kw_only=True, eq=False)
class Trajectory:
    """Base-body trajectories of N rollouts, one row per control step, world frame.

    Row ``k`` is the state after ``k`` control intervals (row 0: the initial state). Rows after
    ``num_steps[i]`` were not simulated and hold NaN.
    """

    control_dt: float
    """Seconds between rows."""
    base_pos: NDArray[np.float64]
    """(N, T+1, 3) base body origin, metres."""
    base_quat: NDArray[np.float64]
    """(N, T+1, 4) base orientation (w, x, y, z), body -> world."""
    base_linvel: NDArray[np.float64]
    """(N, T+1, 3) linear velocity of the base origin, m/s (the free joint's qvel[0:3])."""
    num_steps: NDArray[np.int64]
    """(N,) control steps simulated (T unless stopped early or diverged)."""
    valid: NDArray[np.bool_]
    """(N,) False where the physics diverged; ``num_steps`` is then the last good row."""
    final_state: NDArray[np.float64]
    """(N, nstate) the state at row ``num_steps`` (last good state for invalid rollouts)."""
    env_steps: int
    """Physics steps actually simulated, summed over environments."""

    @property
    def horizon_steps(self) -> int:
        """T, the number of control steps asked for."""
        return int(self.base_pos.shape[1] - 1)


StopFn = Callable[[int, NDArray[np.int64], Trajectory], NDArray[np.bool_]]
"""``(k, rows (n,), trajectory so far) -> (n,) bool``: which of ``rows`` terminate at step k."""


def available_cpus() -> int:
    """CPUs this process may run on (its affinity mask where the OS has one), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def default_num_threads(n_envs: int) -> int:
    """The CPUs this process may use (``available_cpus``), capped by the number of environments."""
    return max(1, min(available_cpus(), n_envs))


def check_num_threads(num_threads: object) -> int | None:
    """``num_threads`` if it is None or an integer >= 1, else a ``ValueError`` naming it."""
    if num_threads is None:
        return None
    if isinstance(num_threads, bool) or not isinstance(num_threads, int | np.integer):
        raise ValueError(
            f"num_threads must be None (one per available CPU) or an integer >= 1, "
            f"got {num_threads!r}."
        )
    if num_threads < 1:
        raise ValueError(
            f"num_threads={num_threads} is out of range: give an integer >= 1 (this machine has "
            f"{available_cpus()} CPU(s) available), or None for one per CPU."
        )
    return int(num_threads)


def make_backend(
    name: str, model: mujoco.MjModel, *, num_threads: int | None = None, max_batch: int
) -> PhysicsBackend:
    """Open backend ``name`` for ``model`` and batches of at most ``max_batch`` environments.

    num_threads: native worker threads (None: ``default_num_threads(max_batch)``); the MJX
    backend runs on JAX's devices and ignores it."""
    threads = check_num_threads(num_threads)
    if name == "native":
        from vamos_sim.sim._native import NativeBackend

        threads = default_num_threads(max_batch) if threads is None else threads
        return NativeBackend(model, num_threads=threads, max_batch=max_batch)
    if name == "mjx":
        from vamos_sim.sim._mjx import MjxBackend

        return MjxBackend(model, max_batch=max_batch)
    raise ValueError(f"unknown backend {name!r}; valid backends: {', '.join(BACKENDS)}.")


def substeps(model: mujoco.MjModel, control_dt: float) -> int:
    """Physics steps per control interval (``robots.addresses.control_substeps``)."""
    return control_substeps(model, control_dt)


def simulate(
    model: mujoco.MjModel,
    initial_state: ArrayLike,
    controller: BatchController,
    commands: ArrayLike,
    *,
    horizon_s: float,
    base_body: str,
    backend: str | PhysicsBackend = "native",
    num_threads: int | None = None,
    stop_fn: StopFn | None = None,
) -> Trajectory:
    """Roll N environments out for ``horizon_s`` seconds with ``controller`` in the loop.

    initial_state: (N, nstate) full-physics states (``make_initial_state``). commands: (N, 2)
    planar velocity commands, m/s world frame, handed to ``controller.reset``. base_body: the
    free-floating body whose pose is recorded. backend: a name in ``BACKENDS`` (opened and closed
    here) or an open ``PhysicsBackend`` (reused, left open). num_threads: native threads (default
    one per available CPU, capped by N; ignored by MJX). stop_fn: per-step termination test;
    terminated environments stop being simulated and the call returns early once none is left.

    The controller is always called on all N rows (its per-environment state stays aligned);
    rows of stopped or diverged environments hold their last state and their controls are unused.
    Each control step: the controls (``_Rollout.controls``), the physics of the running rows
    (``PhysicsBackend.step``), then their results (``_Rollout.advance``: divergence, the
    trajectory row, early stops).
    """
    states = np.array(initial_state, dtype=np.float64, ndmin=2)
    lay = state_layout(model)
    if states.shape[1] != lay.nstate:
        raise ValueError(
            f"initial_state must be (N, nstate={lay.nstate}) mjSTATE_FULLPHYSICS vectors, "
            f"got shape {states.shape}; build it with make_initial_state."
        )
    n = len(states)
    cmd = np.asarray(commands, dtype=np.float64)
    if cmd.shape != (n, 2):
        raise ValueError(f"commands must be (N={n}, 2) m/s, got shape {cmd.shape}.")
    if not (math.isfinite(horizon_s) and horizon_s > 0):
        raise ValueError(f"horizon_s must be a finite number of seconds > 0, got {horizon_s!r}.")
    control_dt = float(controller.control_dt)
    horizon = max(1, round(horizon_s / control_dt))
    run = _Rollout(model, states, base_body, control_dt, horizon, stop_fn)
    controller.reset(states[:, lay.qpos].copy(), cmd.copy())
    own = isinstance(backend, str)
    phys: PhysicsBackend = (
        make_backend(backend, model, num_threads=num_threads, max_batch=n)
        if isinstance(backend, str)
        else backend
    )
    try:
        for k in range(1, horizon + 1):
            u = run.controls(controller, k)
            run.advance(k, u, run.step(phys, u))
            if not len(run.active):
                break
    finally:
        if own:
            phys.close()
    log.debug(
        "simulated %d envs x %d control steps (%d physics steps, %d invalid)",
        n,
        horizon,
        run.env_steps,
        int((~run.traj.valid).sum()),
    )
    return replace(run.traj, env_steps=run.env_steps)


class _Rollout:
    """The arrays of one ``simulate`` call: states, warm starts, the trajectory so far and the
    rows still simulated (``active``)."""

    def __init__(
        self,
        model: mujoco.MjModel,
        states: NDArray[np.float64],
        base_body: str,
        control_dt: float,
        horizon: int,
        stop_fn: StopFn | None,
    ) -> None:
        n = len(states)
        self.model, self.states, self.horizon, self.stop_fn = model, states, horizon, stop_fn
        self.lay = state_layout(model)
        self.nsub = substeps(model, control_dt)
        self.qadr, self.vadr = free_joint_addresses(model, base_body)
        self.warm = np.zeros((n, model.nv))
        self.env_steps = 0
        self.active = np.arange(n, dtype=np.int64)
        self.traj = Trajectory(
            control_dt=control_dt,
            base_pos=np.full((n, horizon + 1, 3), np.nan),
            base_quat=np.full((n, horizon + 1, 4), np.nan),
            base_linvel=np.full((n, horizon + 1, 3), np.nan),
            num_steps=np.zeros(n, dtype=np.int64),
            valid=np.ones(n, dtype=bool),
            final_state=states,
            env_steps=0,
        )
        self.record(self.active, 0)

    @property
    def everyone(self) -> bool:
        """Whether every environment is still simulated."""
        return len(self.active) == len(self.states)

    def record(self, rows: NDArray[np.int64], k: int) -> None:
        """Row ``k`` of the trajectory of environments ``rows`` from their current states."""
        lay, qadr, vadr, t = self.lay, self.qadr, self.vadr, self.traj
        q = self.states[rows, lay.qpos]
        t.base_pos[rows, k] = q[:, qadr : qadr + 3]
        t.base_quat[rows, k] = q[:, qadr + 3 : qadr + 7]
        t.base_linvel[rows, k] = self.states[rows, lay.qvel][:, vadr : vadr + 3]

    def controls(self, controller: BatchController, k: int) -> NDArray[np.float64]:
        """(len(active), nu) the controls of step ``k`` (1-based) of the running rows: the
        controller evaluated on all N rows."""
        lay, s, n = self.lay, self.states, len(self.states)
        t = (k - 1) * self.traj.control_dt
        out = controller(s[:, lay.qpos].copy(), s[:, lay.qvel].copy(), t)
        ctrl = np.asarray(out, dtype=np.float64)
        if ctrl.shape != (n, self.model.nu):
            raise ValueError(
                f"controller returned controls of shape {ctrl.shape}, expected "
                f"(N={n}, nu={self.model.nu})."
            )
        return ctrl if self.everyone else ctrl[self.active]

    def step(self, phys: PhysicsBackend, u: NDArray[np.float64]) -> StepResult:
        """The physics of one control interval of the running rows under controls ``u``."""
        if self.everyone:
            return phys.step(self.states, self.warm, u, self.nsub)
        return phys.step(self.states[self.active], self.warm[self.active], u, self.nsub)

    def advance(self, k: int, u: NDArray[np.float64], result: StepResult) -> None:
        """Take step ``k``'s physics ``result`` for the running rows (controls ``u``): states,
        divergence, the trajectory row, early stops (``active`` shrinks)."""
        rows = self.active
        new, new_warm, ok = result
        self.env_steps += len(rows) * self.nsub
        ok &= np.isfinite(u).all(axis=1)
        traj = self.traj
        if ok.all():
            good = rows
            self.states[good] = new
            self.warm[good] = new_warm
        else:
            good, bad = rows[ok], rows[~ok]
            self.states[good] = new[ok]
            self.warm[good] = new_warm[ok]
            traj.valid[bad] = False
            log.debug("step %d: %d environment(s) diverged: %s", k, len(bad), bad[:8])
        traj.num_steps[good] = k
        self.record(good, k)
        if self.stop_fn is not None and len(good):
            good = good[~self.stop_fn(k, good, traj)]
        self.active = good
