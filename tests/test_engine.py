"""The batched engine on a tiny test robot (tests/_testbot.py): shapes, determinism, threads,
early exit and divergence detection."""

from __future__ import annotations

import sys

import mujoco
import numpy as np
import pytest
from _testbot import UNSTABLE_XML, PuckController, flat, puck_qpos, puck_scene, step_up

from vamos_sim.sim import BACKENDS, Trajectory, make_backend, make_initial_state, simulate
from vamos_sim.sim.engine import default_num_threads, state_layout

TERRAIN = flat(4.0)
MODEL = puck_scene(TERRAIN)
NSUB = 4  # control_dt 0.02 s / timestep 0.005 s


def _starts(n: int) -> tuple[np.ndarray, np.ndarray]:
    starts = np.column_stack([np.linspace(0.8, 3.2, n), np.linspace(3.0, 1.0, n)])
    cmd = np.column_stack([np.cos(np.linspace(0, 6, n)), np.sin(np.linspace(0, 6, n))]) * 0.8
    return starts, cmd


def _run(model=MODEL, terrain=TERRAIN, n=6, horizon_s=1.0, **kw) -> Trajectory:  # type: ignore[no-untyped-def]
    starts, cmd = _starts(n)
    s0 = make_initial_state(model, puck_qpos(model, terrain, starts, np.zeros(n)))
    return simulate(
        model, s0, PuckController(model), cmd, horizon_s=horizon_s, base_body="base", **kw
    )


def test_state_layout_and_initial_state() -> None:
    lay = state_layout(MODEL)
    assert lay.nstate == 1 + MODEL.nq + MODEL.nv + MODEL.na
    q = puck_qpos(MODEL, TERRAIN, np.array([[1.0, 2.0]]), np.array([0.3]))
    s = make_initial_state(MODEL, q)
    assert s.shape == (1, lay.nstate) and s[0, 0] == 0.0
    np.testing.assert_array_equal(s[0, lay.qpos], q[0])
    np.testing.assert_array_equal(s[0, lay.qvel], 0.0)
    with pytest.raises(ValueError, match="nq=7"):
        make_initial_state(MODEL, np.zeros((2, 5)))


def test_puck_reaches_the_command_velocity() -> None:
    tr = _run(n=6, horizon_s=1.0)
    _, cmd = _starts(6)
    assert tr.base_pos.shape == (6, 51, 3) and tr.base_quat.shape == (6, 51, 4)
    assert tr.valid.all() and (tr.num_steps == 50).all()
    assert tr.env_steps == 6 * 50 * NSUB
    # After 1 s (10 time constants of the P controller) the velocity matches within 3%.
    np.testing.assert_allclose(tr.base_linvel[:, -1, :2], cmd, atol=0.03 * 0.8)
    # and the base rests on the ground: z stays within 5 mm of its rest height
    assert np.abs(tr.base_pos[:, 10:, 2] - 0.09).max() < 0.005
    # distance travelled ~ speed * (1 s - 0.1 s lag)
    d = np.linalg.norm(tr.base_pos[:, -1, :2] - tr.base_pos[:, 0, :2], axis=1)
    np.testing.assert_allclose(d, 0.8 * 0.9, rtol=0.05)


def test_threads_and_batch_composition_do_not_change_results() -> None:
    one = _run(num_threads=1)
    two = _run(num_threads=2)
    np.testing.assert_array_equal(one.base_pos, two.base_pos)
    np.testing.assert_array_equal(one.base_linvel, two.base_linvel)
    np.testing.assert_array_equal(one.final_state, two.final_state)
    # an environment alone gives the same trajectory as inside the batch
    starts, cmd = _starts(6)
    s0 = make_initial_state(MODEL, puck_qpos(MODEL, TERRAIN, starts[3:4], np.zeros(1)))
    alone = simulate(MODEL, s0, PuckController(MODEL), cmd[3:4], horizon_s=1.0, base_body="base")
    np.testing.assert_array_equal(alone.base_pos[0], two.base_pos[3])


def test_reused_backend_gives_the_same_results() -> None:
    ref = _run()
    with make_backend("native", MODEL, num_threads=2, max_batch=6) as be:
        a = _run(backend=be)
        b = _run(backend=be)
    np.testing.assert_array_equal(a.base_pos, ref.base_pos)
    np.testing.assert_array_equal(b.base_pos, ref.base_pos)


def test_early_stop_and_early_exit() -> None:
    def stop(k: int, rows: np.ndarray, traj: Trajectory) -> np.ndarray:
        # rows with an even index stop at step 3, the rest at step 7
        return (rows % 2 == 0) & (k >= 3) | (k >= 7)

    tr = _run(n=6, horizon_s=1.0, stop_fn=stop)
    np.testing.assert_array_equal(tr.num_steps, [3, 7, 3, 7, 3, 7])
    assert tr.env_steps == (3 * 3 + 3 * 7) * NSUB
    assert np.isnan(tr.base_pos[0, 4:]).all() and np.isfinite(tr.base_pos[0, :4]).all()
    full = _run(n=6, horizon_s=1.0)
    # what was simulated equals the full run's prefix, and final_state is the state at the stop
    np.testing.assert_array_equal(tr.base_pos[1, :8], full.base_pos[1, :8])
    qpos = tr.final_state[:, state_layout(MODEL).qpos]
    np.testing.assert_array_equal(qpos[1, :3], full.base_pos[1, 7])


def test_divergence_is_detected_and_isolated() -> None:
    bad_model = puck_scene(TERRAIN, xml=UNSTABLE_XML)
    tr = _run(model=bad_model, n=2, horizon_s=0.5)
    assert not tr.valid.any()
    assert (tr.num_steps == 0).all()  # no good state after the start
    # one NaN initial state among three: that one is invalid, the others are untouched
    starts, cmd = _starts(3)
    s0 = make_initial_state(MODEL, puck_qpos(MODEL, TERRAIN, starts, np.zeros(3)))
    s0[1, 3] = np.nan
    tr = simulate(MODEL, s0, PuckController(MODEL), cmd, horizon_s=0.5, base_body="base")
    np.testing.assert_array_equal(tr.valid, [True, False, True])
    ref = _run(n=3, horizon_s=0.5)
    np.testing.assert_array_equal(tr.base_pos[[0, 2]], ref.base_pos[[0, 2]])


def test_non_finite_control_marks_the_env_invalid() -> None:
    class NanAfter(PuckController):
        def __call__(self, qpos, qvel, time_s):  # type: ignore[no-untyped-def]
            u = super().__call__(qpos, qvel, time_s)
            if time_s >= 0.1:
                u[0] = np.nan
            return u

    starts, cmd = _starts(2)
    s0 = make_initial_state(MODEL, puck_qpos(MODEL, TERRAIN, starts, np.zeros(2)))
    tr = simulate(MODEL, s0, NanAfter(MODEL), cmd, horizon_s=0.5, base_body="base")
    np.testing.assert_array_equal(tr.valid, [False, True])
    assert tr.num_steps[0] == 5 and tr.num_steps[1] == 25  # control at t=0.1 s is step 6's


def test_bad_arguments() -> None:
    starts, cmd = _starts(2)
    s0 = make_initial_state(MODEL, puck_qpos(MODEL, TERRAIN, starts, np.zeros(2)))
    with pytest.raises(ValueError, match="native, mjx"):
        simulate(
            MODEL, s0, PuckController(MODEL), cmd, horizon_s=1, base_body="base", backend="gpu"
        )
    with pytest.raises(ValueError, match="no body named 'torso'"):
        simulate(MODEL, s0, PuckController(MODEL), cmd, horizon_s=1, base_body="torso")
    for h in (0.0, float("nan")):
        with pytest.raises(ValueError, match="horizon_s must be a finite number of seconds > 0"):
            simulate(MODEL, s0, PuckController(MODEL), cmd, horizon_s=h, base_body="base")
    with pytest.raises(ValueError, match=r"num_threads=0 is out of range"):
        simulate(
            MODEL, s0, PuckController(MODEL), cmd, horizon_s=1, base_body="base", num_threads=0
        )
    with pytest.raises(ValueError, match="commands must be"):
        simulate(MODEL, s0, PuckController(MODEL), cmd[:1], horizon_s=1, base_body="base")

    class Odd(PuckController):
        control_dt = 0.013

    with pytest.raises(ValueError, match="multiple of the model timestep"):
        simulate(MODEL, s0, Odd(MODEL), cmd, horizon_s=1, base_body="base")
    assert BACKENDS == ("native", "mjx")
    assert default_num_threads(1) == 1


def test_missing_mjx_says_how_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "jax", None)  # makes `import jax` raise ImportError
    with pytest.raises(ImportError, match=r"pip install -e '\.\[mjx\]'"):
        make_backend("mjx", MODEL, max_batch=2)


def test_wall_stops_the_puck_at_the_step() -> None:
    ter = step_up(0.15, at_x=1.5)
    model = puck_scene(ter)
    s0 = make_initial_state(model, puck_qpos(model, ter, np.array([[0.5, 2.0]]), np.zeros(1)))
    tr = simulate(
        model, s0, PuckController(model), np.array([[1.0, 0.0]]), horizon_s=2.0, base_body="base"
    )
    x_end = tr.base_pos[0, -1, 0]
    # the front feet (0.12 + 0.04 m ahead of the base) touch the face near x = 1.5 m
    assert 1.5 - 0.16 - 0.06 < x_end < 1.5 - 0.16 + 0.03
    assert abs(tr.base_linvel[0, -1, 0]) < 0.05


class _Recording:
    """Wraps a controller and keeps every control it returns: (T, N, nu)."""

    def __init__(self, inner) -> None:  # type: ignore[no-untyped-def]
        self.inner, self.control_dt, self.log = inner, inner.control_dt, []

    def reset(self, qpos, commands) -> None:  # type: ignore[no-untyped-def]
        self.inner.reset(qpos, commands)

    def __call__(self, qpos, qvel, time_s):  # type: ignore[no-untyped-def]
        u = np.asarray(self.inner(qpos, qvel, time_s))
        self.log.append(u.copy())
        return u


def _hound_setup(n: int) -> tuple:  # type: ignore[type-arg]
    from vamos_sim.robots import get_robot
    from vamos_sim.sim import build_scene, initial_qpos

    spec, ter = get_robot("hound"), step_up(0.15, at_x=2.0, size=3.0)
    model = build_scene(ter, spec)
    xy = np.column_stack([np.full(n, 1.0), np.linspace(1.0, 2.0, n)])
    h = np.linspace(-0.3, 0.3, n)
    q = np.asarray(initial_qpos(model, ter, spec, xy[:, 0], xy[:, 1], h)).reshape(n, model.nq)
    cmd = spec.command_speed * np.column_stack([np.cos(h), np.sin(h)])
    return model, make_initial_state(model, q), spec.make_controller(model), cmd


@pytest.mark.parametrize("robot", ["puck", "hound"])
def test_chunked_engine_equals_one_uninterrupted_rollout(robot: str) -> None:
    """The engine steps one control interval at a time; carrying the solver warm start across
    intervals makes that bit-identical to a single ``mujoco.rollout`` call of the same controls
    (which warm-starts every physics step from the previous one). Hound drives into a 0.15 m
    step: rolling friction contacts, the bumper hitting the face."""
    from mujoco import rollout as mj_rollout

    if robot == "puck":
        starts, cmd = _starts(3)
        model = MODEL
        s0 = make_initial_state(model, puck_qpos(model, TERRAIN, starts, np.zeros(3)))
        ctrl, base = _Recording(PuckController(model)), "base"
    else:
        model, s0, inner, cmd = _hound_setup(3)
        ctrl, base = _Recording(inner), "base"
    horizon = 1.5
    tr = simulate(model, s0, ctrl, cmd, horizon_s=horizon, base_body=base, num_threads=2)
    nsub = round(ctrl.control_dt / model.opt.timestep)
    u = np.repeat(np.stack(ctrl.log, axis=1), nsub, axis=1)  # (N, T * nsub, nu)
    states, _ = mj_rollout.rollout(model, mujoco.MjData(model), s0, u)
    rows = states[:, nsub - 1 :: nsub]  # the state after each control interval
    lay = state_layout(model)
    assert tr.valid.all() and (tr.num_steps == len(ctrl.log)).all()
    np.testing.assert_array_equal(tr.base_pos[:, 1:], rows[:, :, lay.qpos][:, :, 0:3])
    np.testing.assert_array_equal(tr.base_linvel[:, 1:], rows[:, :, lay.qvel][:, :, 0:3])
    np.testing.assert_array_equal(tr.final_state, states[:, -1])
    if robot == "hound":
        # it drove into the step: stopped with the bumper (0.26 m ahead of the base) at the face
        assert (tr.base_pos[:, -1, 0] > 1.65).all() and (tr.base_pos[:, -1, 0] < 1.8).all()
        assert (np.abs(tr.base_linvel[:, -1, 0]) < 0.1).all()

        # restarting the solver cold every interval (what one rollout call per interval does)
        # is measurably different physics: the test above would catch a dropped warm start
        class Cold:
            def __init__(self, be) -> None:  # type: ignore[no-untyped-def]
                self.be = be

            def step(self, states, warm, u, nsub):  # type: ignore[no-untyped-def]
                return self.be.step(states, np.zeros_like(warm), u, nsub)

        ctrl2 = _Recording(_hound_setup(3)[2])
        with make_backend("native", model, num_threads=1, max_batch=3) as be:
            cold = simulate(
                model, s0, ctrl2, cmd, horizon_s=horizon, base_body=base, backend=Cold(be)
            )  # type: ignore[arg-type]
        assert not np.array_equal(cold.final_state, tr.final_state)


def test_native_backend_flags_mujoco_warnings_even_when_the_state_looks_fine() -> None:
    """A NaN position makes MuJoCo warn (mjWARN_BADQPOS) and reset the data to qpos0, whose
    state after the sub-steps is finite and sane: only the warning tells it diverged."""
    starts, _ = _starts(3)
    s0 = make_initial_state(MODEL, puck_qpos(MODEL, TERRAIN, starts, np.zeros(3)))
    s0[1, 2] = np.nan
    with make_backend("native", MODEL, num_threads=2, max_batch=3) as be:
        new, warm, ok = be.step(s0, np.zeros((3, MODEL.nv)), np.zeros((3, MODEL.nu)), NSUB)
        np.testing.assert_array_equal(ok, [True, False, True])
        assert np.isfinite(new).all() and warm.shape == (3, MODEL.nv)
        # the warning counters were cleared: the next call on good states is ok everywhere
        s0[1] = s0[0]
        _, _, ok = be.step(s0, warm, np.zeros((3, MODEL.nu)), NSUB)
        assert ok.all()
    with pytest.raises(RuntimeError, match="after close"):
        be.step(s0, warm, np.zeros((3, MODEL.nu)), NSUB)


def test_backends_do_not_import_the_engine() -> None:
    """The arrows run one way: the engine opens the backends, the backends share only the
    state layout (``sim/state.py``), never the engine module itself."""
    import ast
    from pathlib import Path

    import vamos_sim.sim as sim_pkg

    root = Path(sim_pkg.__file__).parent
    for name in ("_native.py", "_mjx.py", "state.py"):
        tree = ast.parse((root / name).read_text())
        imported = {
            n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module
        } | {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        assert "vamos_sim.sim.engine" not in imported, name
        assert "vamos_sim.sim" not in imported, name
