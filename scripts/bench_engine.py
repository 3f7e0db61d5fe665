"""Engine throughput: environment (physics) steps per second, per robot, controller in the loop.

    .venv/bin/python scripts/bench_engine.py [--envs 256] [--horizon 2.0] [--no-mjx]

For each robot on a flat 10 m x 10 m heightfield (200 x 200 cells) it times, in the same run:

- ``raw zero-ctrl``: one ``mujoco.rollout.Rollout`` call over all environments for the whole
  horizon with zero control: the ceiling of native MuJoCo on this machine, as asked for; but zero
  control is different physics (Spot collapses into a heap of contacts, Hound stands still), so
- ``raw held-ctrl``: the same call with the controller's first output held for the whole horizon
  (Spot's stand-pose PD targets, Hound's straight-line drive): the same physics workload as the
  engine without the controller in the loop, the fair ceiling;
- ``raw replay``: the same call replaying, per physics step, the controls the engine applied
  (recorded in one untimed engine run). The engine carries the solver warm start across control
  steps, so the replay's trajectories are bit-identical to the engine's (asserted): exactly the
  engine's physics, and engine / replay is the engine's own overhead (controller, Python,
  thread hand-offs). This is the fair ceiling for a controller whose output changes (a gait);
- ``engine``: ``vamos_sim.sim.simulate`` with the robot's own controller evaluated every
  ``control_dt`` (same environments, same number of physics steps, no early stop);

each on 1 and 2 threads (best of ``--repeats``), and the engine/raw ratio against both ceilings
with PASS/FAIL for the issue's target (>= 75% of raw on 2 threads; the issue's baseline is zero
control). Per robot it also prints contacts, constraint rows and solver iterations per physics
step under zero and held control (``data.ncon``, ``data.nefc``, ``data.solver_niter``): the
reason the two ceilings differ. Then MJX on the CPU, tiny (``--mjx-envs`` environments, a few
control steps, in a subprocess with a timeout: it can hang), compile time apart.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from vamos_sim.robots import get_robot
from vamos_sim.sim import build_scene, initial_qpos, make_initial_state, simulate
from vamos_sim.sim.engine import make_backend, state_layout, substeps
from vamos_sim.terrain import Terrain


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(x.split(":", 1)[1].strip() for x in f if x.startswith("model name"))
    except (OSError, StopIteration):
        pass
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return (
        f"{cpu}, {os.cpu_count()} cores, load {load[0]:.2f}; python {platform.python_version()}, "
        f"mujoco {mujoco.__version__}, numpy {np.__version__}"
    )


def setup(robot: str, n: int) -> tuple[mujoco.MjModel, np.ndarray, np.ndarray, object]:
    """Scene, (N, nstate) initial states on a grid, (N, 2) commands, the robot spec."""
    spec = get_robot(robot)
    terrain = Terrain(np.zeros((200, 200), np.float32), 0.05, kind="flat")
    model = build_scene(terrain, spec)
    side = int(np.ceil(np.sqrt(n)))
    g = np.linspace(3.0, 7.0, side)
    xy = np.array([(x, y) for x in g for y in g])[:n]
    heading = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    qpos = initial_qpos(model, terrain, spec, xy[:, 0], xy[:, 1], heading)
    cmd = spec.command_speed * np.column_stack([np.cos(heading), np.sin(heading)])
    return model, make_initial_state(model, qpos), cmd, spec


def first_control(model: mujoco.MjModel, s0: np.ndarray, cmd: np.ndarray, spec) -> np.ndarray:
    """(N, nu) the controller's first output, held constant by the ``held`` ceiling."""
    ctrl = spec.make_controller(model)
    lay = state_layout(model)
    ctrl.reset(s0[:, lay.qpos].copy(), cmd.copy())
    return np.asarray(ctrl(s0[:, lay.qpos].copy(), s0[:, lay.qvel].copy(), 0.0))


class Recording:
    """Wraps a ``BatchController`` and keeps every control it returns."""

    def __init__(self, inner) -> None:
        self.inner, self.control_dt, self.log = inner, inner.control_dt, []

    def reset(self, qpos: np.ndarray, commands: np.ndarray) -> None:
        self.inner.reset(qpos, commands)

    def __call__(self, qpos: np.ndarray, qvel: np.ndarray, time_s: float) -> np.ndarray:
        u = np.asarray(self.inner(qpos, qvel, time_s))
        self.log.append(u.copy())
        return u


def engine_controls(model: mujoco.MjModel, s0: np.ndarray, cmd: np.ndarray, spec, horizon: float):
    """(N, T * nsub, nu) the controls the engine applies, per physics step (one untimed run)."""
    rec = Recording(spec.make_controller(model))
    simulate(model, s0, rec, cmd, horizon_s=horizon, base_body=spec.base_body)
    return np.repeat(np.stack(rec.log, axis=1), substeps(model, rec.control_dt), axis=1)


def bench_threads(
    model: mujoco.MjModel,
    s0: np.ndarray,
    cmd: np.ndarray,
    spec,
    horizon: float,
    threads: int,
    reps: int,
    replay: np.ndarray,
) -> dict[str, float]:
    """Best steps/s of raw rollouts (zero / held / replayed control) and of the engine, runs
    interleaved so that load from other processes hits all of them alike."""
    n = len(s0)
    dt = spec.make_controller(model).control_dt
    nstep = round(horizon / dt) * substeps(model, dt)
    datas = [mujoco.MjData(model) for _ in range(threads)]
    zero = np.zeros((n, nstep, model.nu))
    held = np.repeat(first_control(model, s0, cmd, spec)[:, None, :], nstep, axis=1)
    assert replay.shape == zero.shape, (replay.shape, zero.shape)
    state = np.empty((n, nstep, s0.shape[1]))
    best = {"raw_zero": 0.0, "raw_held": 0.0, "raw_replay": 0.0, "engine": 0.0}
    with (
        mj_rollout.Rollout(nthread=0 if threads == 1 else threads) as pool,
        make_backend("native", model, num_threads=threads, max_batch=n) as be,
    ):
        for _ in range(reps):
            for key, control in (("raw_zero", zero), ("raw_held", held), ("raw_replay", replay)):
                t = time.perf_counter()
                pool.rollout(
                    [model] * n, datas, s0, control, state=state, skip_checks=True, nstep=nstep
                )
                best[key] = max(best[key], n * nstep / (time.perf_counter() - t))
            ctrl = spec.make_controller(model)
            t = time.perf_counter()
            tr = simulate(
                model, s0, ctrl, cmd, horizon_s=horizon, base_body=spec.base_body, backend=be
            )
            best["engine"] = max(best["engine"], tr.env_steps / (time.perf_counter() - t))
            assert tr.env_steps == n * nstep, (tr.env_steps, n * nstep)
            # the replay is the engine's physics exactly (the engine carries the warm start)
            assert np.array_equal(tr.final_state, state[:, -1])
    return best


def physics_profile(
    model: mujoco.MjModel, s0: np.ndarray, control: np.ndarray, steps: int = 200
) -> tuple[float, float, float]:
    """Mean (contacts, constraint rows, solver iterations) per physics step over the first
    environments of ``s0`` with their ``control`` (N, nu) held, after 0.25 s of settling."""
    d = mujoco.MjData(model)
    ncon, nefc, nit = [], [], []
    for e in range(min(8, len(s0))):
        mujoco.mj_setState(model, d, s0[e], mujoco.mjtState.mjSTATE_FULLPHYSICS)
        d.qacc_warmstart[:] = 0.0
        d.ctrl[:] = control[e]
        for t in range(steps):
            mujoco.mj_step(model, d)
            if t * model.opt.timestep >= 0.25:
                ncon.append(d.ncon)
                nefc.append(d.nefc)
                nit.append(d.solver_niter[0])
    return float(np.mean(ncon)), float(np.mean(nefc)), float(np.mean(nit))


def verdict(ratio: float, target: float = 0.75) -> str:
    return f"{ratio:6.1%} {'PASS' if ratio >= target else 'FAIL'}"


MJX_CHILD = r"""
import json, sys, time
import numpy as np
sys.path.insert(0, "scripts")
from bench_engine import setup
from vamos_sim.sim import simulate
from vamos_sim.sim.engine import make_backend
robot, n, k = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
model, s0, cmd, spec = setup(robot, n)
dt = spec.make_controller(model).control_dt
def run(horizon, be):
    ctrl = spec.make_controller(model)
    return simulate(model, s0, ctrl, cmd, horizon_s=horizon, base_body="base", backend=be)
with make_backend("mjx", model, max_batch=n) as be:
    t = time.perf_counter()
    run(dt, be)
    compile_s = time.perf_counter() - t
    t = time.perf_counter()
    tr = run(k * dt, be)
    el = time.perf_counter() - t
print("RESULT" + json.dumps({"compile_s": compile_s, "steps_per_s": tr.env_steps / el,
                             "steps": tr.env_steps, "valid": int(tr.valid.sum())}))
"""


def time_mjx(robot: str, n: int, k: int, timeout: float) -> str:
    try:
        p = subprocess.run(
            [sys.executable, "-c", MJX_CHILD, robot, str(n), str(k)],
            capture_output=True,
            text=True,
            timeout=timeout,
            cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
        )
    except subprocess.TimeoutExpired:
        return f"timed out after {timeout:.0f} s"
    line = next((x for x in p.stdout.splitlines() if x.startswith("RESULT")), None)
    if line is None:
        return "failed: " + p.stderr.strip().splitlines()[-1] if p.stderr else "failed"
    r = json.loads(line[6:])
    return (
        f"{r['steps_per_s']:10,.0f} steps/s  ({n} envs x {r['steps'] // n} steps, compile "
        f"{r['compile_s']:.1f} s, {r['valid']}/{n} valid)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--envs", type=int, default=256, help="environments per batch")
    ap.add_argument("--horizon", type=float, default=2.0, help="seconds simulated")
    ap.add_argument("--repeats", type=int, default=3, help="best of this many runs")
    ap.add_argument("--robots", nargs="+", default=["spot", "hound"])
    ap.add_argument("--no-mjx", action="store_true", help="skip the MJX rows")
    ap.add_argument("--mjx-envs", type=int, default=4)
    ap.add_argument("--mjx-steps", type=int, default=5, help="control steps timed for MJX")
    ap.add_argument("--mjx-timeout", type=float, default=300.0)
    a = ap.parse_args()
    print(f"machine: {machine()}")
    print(f"{a.envs} envs x {a.horizon} s on a flat 200 x 200 heightfield; best of {a.repeats}")
    print(
        "ceilings: 'raw zero' = one mujoco.rollout call, zero control (the issue's baseline);\n"
        "          'raw held' = the same call with the controller's first output held (the same\n"
        "          physics as the engine only while the controller's output stays constant:\n"
        "          Hound driving straight, not a walking Spot, whose gait changes every step);\n"
        "          'raw replay' = the same call replaying the controls the engine applied, step\n"
        "          by step (bit-identical trajectories: exactly the engine's physics, so\n"
        "          engine/replay is the engine's own overhead: controller, Python, threads).\n"
        "targets on 2 threads: engine+controller >= 75% of raw zero / held; >= 90% of raw\n"
        "         replay (issue 27: the controller off the physics' critical path)."
    )
    for robot in a.robots:
        model, s0, cmd, spec = setup(robot, a.envs)
        dt = spec.make_controller(model).control_dt
        nsub = substeps(model, dt)
        print(f"\n{robot}: timestep {model.opt.timestep} s, control_dt {dt} s ({nsub} sub-steps)")
        held = first_control(model, s0, cmd, spec)
        for name, u in (("zero", np.zeros_like(held)), ("held", held)):
            c, r, it = physics_profile(model, s0, u)
            print(
                f"  physics with {name} control: {c:5.2f} contacts, {r:5.1f} constraint rows, "
                f"{it:5.2f} solver iterations per step"
            )
        replay = engine_controls(model, s0, cmd, spec, a.horizon)
        for threads in (1, 2):
            b = bench_threads(model, s0, cmd, spec, a.horizon, threads, a.repeats, replay)
            e = b["engine"]
            print(
                f"  {threads} thread(s): engine+controller {e:8,.0f} steps/s | raw zero "
                f"{b['raw_zero']:8,.0f} -> {verdict(e / b['raw_zero'])} | raw held "
                f"{b['raw_held']:8,.0f} -> {verdict(e / b['raw_held'])} | raw replay "
                f"{b['raw_replay']:8,.0f} -> {verdict(e / b['raw_replay'], 0.9)}"
                + ("" if threads == 2 else "   (target is for 2 threads)")
            )
        if not a.no_mjx:
            print(f"  mjx (CPU):   {time_mjx(robot, a.mjx_envs, a.mjx_steps, a.mjx_timeout)}")
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    print(f"\nload average at the end: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")


if __name__ == "__main__":
    main()
