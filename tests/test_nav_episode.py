"""The one closed-loop episode (``nav.episode``, ``nav.rules``): its termination tests by hand on
batch arrays; interventions with physics on small flat scenes (a stall against a wall, a fall
past a tilt, diverged physics: put back at the last waypoint reached or the start, facing the
goal, standable, settled again, and the failure after ``max_interventions`` ends the run with
its cause); and ``bench``'s runner and the gymnasium env agreeing on the same seeds."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

from vamos_sim.data.labels import map_bounds
from vamos_sim.nav.episode import EpisodeBatch
from vamos_sim.nav.proposer import PlannerView, ScriptedProposer
from vamos_sim.nav.rules import EpisodeConfig, StallHistory, terminations
from vamos_sim.nav.runner import RunConfig, run_batch
from vamos_sim.nav.scenarios import CELL, Scenario
from vamos_sim.nav.sensing import euler
from vamos_sim.robots import get_robot
from vamos_sim.sim import standable
from vamos_sim.terrain import Terrain

# --- the termination tests on batch arrays, by hand -------------------------------------------


def _quat(roll_deg: float = 0.0, pitch_deg: float = 0.0) -> NDArray[np.float64]:
    """(w, x, y, z) of Ry(pitch) Rx(roll)."""
    r, p = math.radians(roll_deg) / 2, math.radians(pitch_deg) / 2
    qx = np.array([math.cos(r), math.sin(r), 0.0, 0.0])
    qy = np.array([math.cos(p), 0.0, math.sin(p), 0.0])
    w1, x1, y1, z1 = qy
    w2, x2, y2, z2 = qx
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def test_stall_history_spans_the_window_in_whole_control_steps() -> None:
    # 1 s at 0.25 s: the position 4 control steps back; 0.3 s at 0.1 s is 3 steps (0.3 / 0.1 is
    # 2.9999999999999996 in floats), not 4.
    assert StallHistory(1, 1.0, 0.25).steps == 4
    assert StallHistory(1, 0.3, 0.1).steps == 3
    assert StallHistory(1, 0.35, 0.1).steps == 4  # not a multiple: the window is covered
    cfg = EpisodeConfig(stuck_window_s=1.0, stuck_m=0.3)
    lab = cfg.labels
    assert lab.wall_tau == pytest.approx(0.3) and lab.wall_grace_s == 1.0
    h = StallHistory(4, 1.0, 0.25)
    xy = np.full((4, 2), 5.0)
    # Rows: 0 moves 0.05 m a step (0.2 m in the window: stuck), 1 moves 0.1 m a step (0.4 m:
    # not), 2 as row 0 but rotates at push 3 (cleared after it), 3 stands still and is pushed 8
    # times (the ring wraps: still stuck).
    step = np.array([[0.05, 0.0], [0.0, 0.1], [0.05, 0.0], [0.0, 0.0]])
    quat = np.tile(_quat(), (4, 1))
    bounds = map_bounds((16.0, 12.0), lab)
    stuck_at = []
    for i in range(8):
        xy = xy + step
        h.push(np.arange(4), xy)
        if i == 2:
            h.clear(np.array([2]))
        _, _, stuck = terminations(
            xy=xy, vz=np.zeros(4), quat=quat, history=h, labels=lab, bounds=bounds
        )
        stuck_at.append(stuck.tolist())
    never = [False] * 4
    # Pushes 1-4 span 0, 0.25, 0.5, 0.75 s: no test yet. Push 5 spans 1 s.
    assert stuck_at[:4] == [never] * 4
    assert stuck_at[4] == [True, False, False, True]
    # Row 2 was cleared after push 3: pushes 4-8 span 1 s again at push 8.
    assert stuck_at[5] == stuck_at[6] == [True, False, False, True]
    assert stuck_at[7] == [True, False, True, True]
    speed, span = h.mean_speed()
    assert span.tolist() == [1.0, 1.0, 1.0, 1.0]
    np.testing.assert_allclose(speed, [0.2, 0.4, 0.2, 0.0])
    h.clear(np.arange(4))
    speed, span = h.mean_speed()
    assert np.isnan(speed).all() and (span == 0).all()


def test_fall_is_the_tilt_alone_and_off_map_the_margin() -> None:
    cfg = EpisodeConfig()  # 45 deg, 0.3 m
    lab = cfg.labels
    assert lab.fall_tilt_deg == 45.0 and lab.off_map_margin_m == 0.3
    quat = np.stack(
        [_quat(44, 0), _quat(46, 0), _quat(0, -46), _quat(0, 44), _quat(), _quat(10, -10)]
    )
    # A fast drop (-50 m/s) is no fall: the loop has no vertical-speed test.
    vz = np.array([0.0, 0.0, 0.0, 0.0, -50.0, 0.0])
    xy = np.array([[0.29, 5.0], [5.0, 5.0], [5.0, 11.71], [15.69, 5.0], [5.0, 0.31], [5, 6]])
    h = StallHistory(6, 8.0, 0.02)
    h.push(np.arange(6), xy)
    fall, off, stuck = terminations(
        xy=xy, vz=vz, quat=quat, history=h, labels=lab, bounds=map_bounds((16.0, 12.0), lab)
    )
    assert fall.tolist() == [False, True, True, False, False, False]
    assert off.tolist() == [True, False, True, False, False, False]
    assert not stuck.any()


def test_episode_config_is_validated() -> None:
    with pytest.raises(ValueError, match="fall_tilt_deg"):
        EpisodeConfig(fall_tilt_deg=0.0)
    with pytest.raises(ValueError, match="off_map_margin_m"):
        EpisodeConfig(off_map_margin_m=-1.0)
    with pytest.raises(ValueError, match="stuck_window_s"):
        RunConfig(stuck_window_s=0.0)


# --- interventions, with physics --------------------------------------------------------------


def _flat(wall_x: float | None = None, slope: float = 0.0) -> Terrain:
    """10 m (x) x 6 m (y), optionally a 0.8 m wall across it from ``wall_x``, or a slope in x."""
    x = (np.arange(200) + 0.5) * CELL
    h = np.tile((x * slope).astype(np.float32), (120, 1))
    if wall_x is not None:
        h[:, (x >= wall_x) & (x < wall_x + 0.3)] = 0.8
    return Terrain(h, CELL)


def _scene(terrain: Terrain, start: tuple[float, float, float]) -> Scenario:
    return Scenario(
        name="test", seed=0, terrain=terrain, start=start, goal=(9.0, 3.0), start_jitter=(0, 0)
    )


def _straight(batch: EpisodeBatch) -> object:
    """A decision: 5 waypoints 1 m apart from the robot toward the goal (+x)."""

    def decide(k: int, t: float, view: PlannerView) -> NDArray[np.float64]:
        x, y = view.pose.x, view.pose.y
        return np.array([[x + i, y] for i in range(1, 6)])

    return decide


def test_a_stall_puts_back_clear_of_the_wall_facing_the_goal_then_ends_stuck() -> None:
    spec = get_robot("hound")
    sc = _scene(_flat(wall_x=5.8), (2.0, 3.0, 0.4))
    cfg = EpisodeConfig(stuck_window_s=1.0, stuck_m=0.2, max_interventions=1, timeout_s=30.0)
    with EpisodeBatch(sc, spec, cfg, 1, num_threads=1) as b:
        b.reset(np.array([sc.start]))
        decide = _straight(b)
        while b.running[0] and b.results[0].interventions == 0:
            x_fail, y_fail = b.qpos(0)[:2]
            b.step(decide)  # type: ignore[arg-type]
        res = b.results[0]
        assert res.interventions == 1 and res.events[0][1] == "intervention (stuck)"
        t_fail = b.t[0]
        # The first plan's (3, 3), (4, 3), (5, 3), each reached from within 0.5 m (the base's
        # position is what is kept), then the next plan's first, reached at the wall (x = 5.8)
        # before the stall: back where the base stood at the last one 1 m or more from the wall.
        reached = b.machines[0].reached
        assert len(reached) >= 4 and reached[2] == pytest.approx((4.5, 3.0), abs=0.1)
        clear = [p for p in reached if np.hypot(p[0] - x_fail, p[1] - y_fail) >= 1.0]
        assert clear and clear[-1] != reached[-1]
        q = b.qpos(0)
        yaw, _, _ = euler(q)
        goal_yaw = math.atan2(3.0 - clear[-1][1], 9.0 - clear[-1][0])
        assert np.hypot(*(q[:2] - clear[-1])) < 0.02 and abs(yaw - goal_yaw) < 0.02
        assert standable(b.scene.model, sc.terrain, b.placement(0)[None], robot=spec).all()
        # It settles again (its first settle step taken with the put-back): the clock stands.
        assert b.settle_left[0] == b.settle_steps - 1
        for _ in range(b.settle_steps - 1):
            b.step(decide)  # type: ignore[arg-type]
        assert b.t[0] == t_fail and b.settle_left[0] == 0
        b.run(decide)  # type: ignore[arg-type]
    assert res.cause == "stuck" and not res.success and res.interventions == 1
    assert [e for _, e in res.events] == ["intervention (stuck)", "stuck"]
    # The second stall: from the waypoint, into the wall, and a whole window without progress.
    assert res.events[1][0] - res.events[0][0] >= cfg.stuck_window_s - 1e-9


def test_a_fall_puts_back_at_the_start_facing_the_goal_and_the_third_ends_it() -> None:
    # A 0.15 slope (8.5 deg) and a 5 deg fall tilt: the robot "falls" as soon as it is on its
    # clock; no waypoint is reached, so it goes back to its start, facing the goal (+x), not
    # its start's heading (+y).
    spec = get_robot("hound")
    sc = _scene(_flat(slope=0.15), (2.0, 3.0, math.pi / 2))
    cfg = EpisodeConfig(fall_tilt_deg=5.0, max_interventions=2, timeout_s=10.0)
    with EpisodeBatch(sc, spec, cfg, 1, num_threads=1) as b:
        b.reset(np.array([sc.start]))
        assert abs(euler(b.qpos(0))[0] - math.pi / 2) < 0.01
        yaws = []
        while b.running[0]:
            before = b.results[0].interventions
            b.step(lambda k, t, view: None)
            if b.results[0].interventions > before:
                q = b.qpos(0)
                assert np.hypot(q[0] - 2.0, q[1] - 3.0) < 0.02
                yaws.append(euler(q)[0])
        res = b.results[0]
    assert res.cause == "fall" and res.interventions == 2
    assert [e for _, e in res.events] == ["intervention (fall)"] * 2 + ["fall"]
    assert len(yaws) == 2 and np.allclose(yaws, 0.0, atol=0.02)
    assert all(t == 0.0 for t, _ in res.events)  # each failure at its first step on the clock


class _Diverging:
    """The engine, but episode 0's physics "diverges" at the given calls."""

    def __init__(self, phys: object, at: set[int]) -> None:
        self.phys, self.at, self.calls = phys, at, 0

    def step(self, *args: object) -> tuple[object, object, NDArray[np.bool_]]:
        new, warm, ok = self.phys.step(*args)  # type: ignore[attr-defined]
        self.calls += 1
        ok = np.array(ok)
        if self.calls in self.at:
            ok[0] = False
        return new, warm, ok

    def close(self) -> None:
        self.phys.close()  # type: ignore[attr-defined]


def test_diverged_physics_is_a_fall_put_back_with_a_whole_settle() -> None:
    spec = get_robot("hound")
    sc = _scene(_flat(), (2.0, 3.0, 0.0))
    cfg = EpisodeConfig(max_interventions=1, timeout_s=20.0)
    with EpisodeBatch(sc, spec, cfg, 2, num_threads=1) as b:
        b.reset(np.array([sc.start, (2.0, 4.0, 0.0)]))
        s = b.settle_steps
        b.phys = _Diverging(b.phys, {s + 10, s + 40})  # type: ignore[assignment]
        decide = _straight(b)
        for _ in range(s + 10):
            b.step(decide)  # type: ignore[arg-type]
        res = b.results[0]
        assert res.events == [(pytest.approx(10 * b.control_dt), "intervention (diverged)")]
        assert b.settle_left[0] == s and b.settle_left[1] == 0  # the other episode goes on
        assert np.hypot(*(b.qpos(0)[:2] - (2.0, 3.0))) < 1e-6
        b.run(decide)  # type: ignore[arg-type]
    assert res.cause == "fall" and res.interventions == 1
    assert b.results[1].cause == "goal" and b.results[1].interventions == 0


# --- bench and the gymnasium env: one episode --------------------------------------------------


class _Flat:
    """Affordance stand-in (tests only): everything is traversable."""

    def score(self, heights, cell_size, points, headings):  # type: ignore[no-untyped-def]
        return np.ones(len(points))


def test_runner_and_env_give_the_same_run_on_the_same_seed() -> None:
    pytest.importorskip("gymnasium")
    from vamos_sim.nav.envs import NavEnv

    env = NavEnv("cross-embodiment", "hound", timeout_s=40.0)
    causes = set()
    for seed in (0, 2):  # cross-embodiment: seed 0 takes the stairs and stalls, 2 the ramp
        cfg = RunConfig(runs=1, modes=("without",), max_interventions=0, seed=seed, timeout_s=40)
        prop = ScriptedProposer(mistake_rate=env.scenario.mistake_rate)
        (run,) = run_batch(env.scenario, "hound", prop, _Flat(), cfg)
        _, info = env.reset(seed=seed)
        decisions = 0
        while info["outcome"] == "plan":
            *_, info = env.step(0)
            decisions += 1
        assert info["outcome"] == run.cause, seed
        assert decisions == run.plans and abs(env.t - run.time_s) <= env.batch.control_dt
        causes.add(run.cause)
    assert causes == {"goal", "stuck"}
    env.close()
