"""The loop's choice rules (issue [worlds] item 4): a candidate cut short is scored on what it
leaves unknown (``planner.rerank``'s reach, hand-worked and against a full candidate over the
same ground); the minimum score (``EpisodeConfig.min_score``): sampling again, looks, and a
scene whose every candidate is blocked never drives the robot into the wall; the gymnasium env's
mask of the candidates below the minimum."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

from vamos_sim.nav.candidates import (
    MAP_MARGIN_M,
    RESAMPLE_CANDIDATES,
    plan_step,
    resampled,
)
from vamos_sim.nav.episode import EpisodeBatch
from vamos_sim.nav.proposer import PlannerView, ScriptedProposer, ScriptedProposerConfig
from vamos_sim.nav.rules import EpisodeConfig
from vamos_sim.nav.runner import Chooser, RunConfig, RunResult
from vamos_sim.nav.scenarios import CELL, Route, Scenario
from vamos_sim.nav.sensing import SensingConfig, camera_rig, robot_pose
from vamos_sim.nav.statemachine import StateMachine, StateMachineConfig
from vamos_sim.planner.rerank import REACH_M, reach, rerank
from vamos_sim.robots import get_robot
from vamos_sim.sim import make_scene
from vamos_sim.terrain import Terrain

# --- the score of a candidate cut short ------------------------------------------------------

FLAT = np.zeros((200, 200), dtype=np.float32)  # 10 m x 10 m at 0.05 m
GOAL = np.array([9.5, 1.0])  # 9 m east of the robot at (0.5, 1.0)
HERE = np.array([0.5, 1.0])


class Field:
    """F = ``near`` below ``split`` m along ``axis`` (0: x, 1: y), ``far`` from it on (map and
    heading ignored)."""

    def __init__(self, near: float, far: float, split: float = 1e9, axis: int = 0) -> None:
        self.near, self.far, self.split, self.axis = near, far, split, axis

    def score(self, heights, cell_size, points, headings):  # type: ignore[no-untyped-def]
        return np.where(points[:, self.axis] < self.split, self.near, self.far)


def _at(dx: float, dy: float) -> NDArray[np.float64]:
    return HERE + np.array([dx, dy])


def _east(length: float, n: int = 5) -> NDArray[np.float64]:
    """A straight candidate from the robot toward the goal, ``length`` metres."""
    return HERE + np.outer(np.linspace(0.0, length, n), [1.0, 0.0])


def test_reach_hand_worked() -> None:
    assert reach(_east(3.0), GOAL) == pytest.approx(3.0 / REACH_M)  # 6 m of a 9 m route
    assert reach(_east(3.0), _at(4.0, 0.0)) == pytest.approx(3.0 / 4.0)  # goal 4 m away
    assert reach(_east(7.0), GOAL) == 1.0 and reach(_east(4.0), _at(4.0, 0.0)) == 1.0
    # A 3 m dog-leg (2 m east, 1 m north) toward a goal 9 m east: the rest is 7.07 m away,
    # 1.93 m of progress for 3 m of path (efficiency 0.64).
    leg = np.array([HERE, _at(2.0, 0.0), _at(2.0, 1.0)])
    e = (9.0 - math.sqrt(50.0)) / 3.0
    assert reach(leg, GOAL) == pytest.approx(3.0 / 6.0 * (0.5 + 0.5 * e))
    # 6 m square to the line to the goal (north): no progress, half its share.
    assert reach(np.array([HERE, _at(0.0, 6.0)]), GOAL) == pytest.approx(0.5)
    assert reach(HERE[None], HERE) == 1.0  # at the goal already
    assert reach(HERE[None], GOAL) == 0.0
    r = rerank([_east(3.0), _east(6.5)], Field(0.8, 0.8), FLAT, CELL, goal=GOAL)
    np.testing.assert_allclose(r.covered, [0.8, 0.8])
    np.testing.assert_allclose(r.reach, [0.5, 1.0])
    np.testing.assert_allclose(r.scores, [0.4, 0.8])
    # Without a goal, the paper's score (the minimum), unchanged: reach 1.
    r0 = rerank([_east(3.0), _east(6.5)], Field(0.8, 0.8), FLAT, CELL)
    np.testing.assert_allclose(r0.scores, [0.8, 0.8])
    np.testing.assert_allclose(r0.reach, [1.0, 1.0])
    with pytest.raises(ValueError, match="goal must be a finite"):
        rerank([_east(3.0)], Field(1, 1), FLAT, CELL, goal=[np.nan, 0.0])
    with pytest.raises(ValueError, match="reach_m"):
        rerank([_east(3.0)], Field(1, 1), FLAT, CELL, goal=GOAL, reach_m=0.0)


@pytest.mark.parametrize("near", [0.3, 0.7, 0.95, 1.0])
def test_a_cut_short_candidate_is_never_preferred_to_a_full_one_over_the_same_ground(
    near: float,
) -> None:
    # The full candidate goes 6.5 m east; the cut ones are its first 0.5 .. 5.5 m (cut where the
    # image ends or something hides the rest; from REACH_M, 6 m, on both count as full). The
    # full one's further ground scores as well as the near ground, or a little lower (0.9 x):
    # it wins every time.
    full = _east(6.5, 14)
    for far in (near, 0.9 * near):
        aff = Field(near, far, split=HERE[0] + 3.0)
        for cut in np.arange(0.5, REACH_M - 0.49, 0.5):
            short = full[full[:, 0] <= HERE[0] + cut + 1e-9]
            r = rerank([short, full], aff, FLAT, CELL, goal=GOAL)
            assert r.scores[0] < r.scores[1] and r.chosen == 1, (near, far, cut, r.scores)
            # The covered minimum alone (the old rule) never prefers the full one.
            assert r.covered[0] >= r.covered[1]
    # The case: stairs candidates stopped before the risers (0.99 over 3 m) against ramp
    # candidates that went on (0.6 over 6.5 m): the ramp. Reversed (the far ground blocked, 0.1)
    # the short one is right to win: it does not drive onto what is known to be blocked.
    stairs, ramp = _east(3.0), _east(6.5) + np.array([0.0, 0.5])
    by_y = Field(0.99, 0.6, split=HERE[1] + 0.25, axis=1)  # the ramp's ground 0.5 m north
    r = rerank([stairs, ramp], by_y, FLAT, CELL, goal=GOAL)
    assert r.chosen == 1 and r.covered[0] > r.covered[1]
    r = rerank([_east(3.0), full], Field(0.99, 0.1, split=HERE[0] + 3.5), FLAT, CELL, goal=GOAL)
    assert r.chosen == 0


# --- the state machine's looks --------------------------------------------------------------


def test_looks_turn_to_the_goals_side_then_the_other_then_are_spent() -> None:
    cfg = StateMachineConfig(look_deg=30.0, looks=2, look_s=3.0, look_travel_m=0.05)
    sm = StateMachine(((10.0, 0.0),), cfg)
    xy = np.zeros(2)
    yaw = math.radians(10.0)  # the goal 10 deg to the right: its side is the right
    assert sm.update(0.0, xy, yaw, True).mode == "plan"
    assert sm.look(0.0, xy, yaw)
    a = sm.update(0.0, xy, yaw, True)
    assert a.mode == "rotate" and a.turn == pytest.approx(math.radians(-40.0))
    a = sm.update(0.5, xy, math.radians(-29.0), True)  # within 3 deg of -30: looked
    assert a.mode == "plan"
    assert sm.look(0.5, xy, math.radians(-29.0))  # then 30 deg past the goal on the other side
    a = sm.update(0.5, xy, math.radians(-29.0), True)
    assert a.mode == "rotate" and a.turn == pytest.approx(math.radians(59.0))
    assert sm.update(5.0, xy, 0.0, True).mode == "plan"  # look_s passed: ends where it is
    assert not sm.look(5.0, xy, 0.0) and sm.looks == 2  # spent: the caller counts a failure
    sm.plan_failed(5.0)
    assert sm.update(5.5, xy, 0.0, True).mode == "hold"
    sm.set_plan(6.0, np.array([[1.0, 0.0]]))  # a plan resets them
    assert sm.looks == 0 and sm.look(6.0, xy, 0.0)
    assert sm.update(6.0, xy, 0.0, True).mode == "rotate"
    # A look ends once the base has travelled look_travel_m (a car turns on an arc).
    assert sm.update(6.1, np.array([0.06, 0.0]), 0.1, True).mode == "plan"
    sm.restart(7.0)  # so does a put-back
    assert sm.looks == 0 and sm.look(7.0, xy, 0.0)


def test_the_minimum_is_validated() -> None:
    with pytest.raises(ValueError, match="min_score"):
        EpisodeConfig(min_score=1.5)
    with pytest.raises(ValueError, match="min_score"):
        RunConfig(min_score=-0.1)
    with pytest.raises(ValueError, match="resample_rounds"):
        RunConfig(resample_rounds=-1)
    with pytest.raises(ValueError, match="looks"):
        StateMachineConfig(looks=-1)


# --- a wall across: every candidate blocked ---------------------------------------------------

WALL_X = 5.0


def _wall_scene() -> Scenario:
    """10 m x 6 m, a 0.8 m wall across it at x = 5.0-5.5 m; every route runs into it."""
    x = (np.arange(200) + 0.5) * CELL
    h = np.zeros((120, 200), np.float32)
    h[:, (x >= WALL_X) & (x < WALL_X + 0.5)] = 0.8
    routes = (
        Route(name="straight", points=np.array([[2.0, 3.0], [9.0, 3.0]])),
        Route(name="left", points=np.array([[2.0, 3.0], [4.0, 4.5], [9.0, 4.5]])),
        Route(name="right", points=np.array([[2.0, 3.0], [4.0, 1.5], [9.0, 1.5]])),
    )
    return Scenario(
        name="wall",
        seed=0,
        terrain=Terrain(h, CELL),
        start=(2.0, 3.0, 0.0),
        goal=(9.0, 3.0),
        routes=routes,
        start_jitter=(0.0, 0.0),
    )


class WallAffordance:
    """Affordance stand-in: 0 within 0.4 m of a cell over 0.3 m high or on an unknown cell,
    else 1."""

    def score(self, heights, cell_size, points, headings):  # type: ignore[no-untyped-def]
        r = round(0.4 / cell_size)
        high = np.nan_to_num(heights, nan=0.0) > 0.3
        pad = np.pad(high, r)
        rows = np.zeros((pad.shape[0], high.shape[1]), dtype=bool)
        for j in range(2 * r + 1):
            rows |= pad[:, j : j + high.shape[1]]
        near = np.zeros_like(high)
        for i in range(2 * r + 1):
            near |= rows[i : i + high.shape[0]]
        c = np.clip((points / cell_size).astype(int), 0, [high.shape[1] - 1, high.shape[0] - 1])
        bad = near[c[:, 1], c[:, 0]] | np.isnan(heights[c[:, 1], c[:, 0]])
        return np.where(bad, 0.0, 1.0)


def _wall_view(sc: Scenario, x: float) -> PlannerView:
    scene = make_scene(sc.terrain, get_robot("hound"))
    rig = camera_rig("hound")
    pose = robot_pose(sc.terrain, np.asarray(scene.initial_qpos(x, 3.0, 0.0)))
    uv, _ = rig.project(np.array([[*sc.goal, 0.0]]), pose)
    return PlannerView(
        rig=rig, pose=pose, goal_world=sc.goal, goal_pixel=uv[0], terrain=sc.terrain,
        routes=sc.routes,
    )  # fmt: skip


def test_a_step_below_the_minimum_samples_again_hotter_and_with_more_candidates() -> None:
    base = ScriptedProposer(ScriptedProposerConfig(temperature=0.3), mistake_rate=0.1)
    hot = resampled(base, 1)
    assert isinstance(hot, ScriptedProposer) and hot.mistake_rate == 0.1
    assert hot.config.num_candidates == RESAMPLE_CANDIDATES and hot.config.temperature == 0.6
    hottest = resampled(base, 2).config  # type: ignore[attr-defined]
    assert hottest.temperature == 1.0  # capped at the paper's highest
    sc = _wall_scene()
    view = _wall_view(sc, 2.0)
    kw = {"sensing": SensingConfig(), "map_margin_m": MAP_MARGIN_M, "resample_rounds": 2}
    blocked = plan_step(
        view, base, np.random.default_rng(0), affordance=WallAffordance(), min_score=0.2, **kw
    )
    assert blocked.rounds == 2 and not blocked.usable.any()
    assert len(blocked.candidates.world) > 6  # the last round asked for 8
    assert blocked.ranked is not None and np.all(blocked.ranked.covered == 0.0)
    # Nothing blocked (everything traversable): the first proposal is kept.
    rng = np.random.default_rng(0)
    ok = plan_step(view, base, rng, affordance=Field(1.0, 1.0), min_score=0.2, **kw)
    assert ok.rounds == 0 and ok.usable.all()
    # No minimum: one round, whatever the scores.
    none = plan_step(view, base, np.random.default_rng(0), affordance=WallAffordance(), **kw)
    assert none.rounds == 0 and none.usable.all()


def _run_wall(min_score: float) -> tuple[RunResult, float]:
    """One modulated Hound run at the wall; (its result, the base's largest x, metres)."""
    sc = _wall_scene()
    cfg = RunConfig(
        runs=1, modes=("with",), min_score=min_score, max_interventions=1, timeout_s=40.0
    )
    results = [RunResult(run=0, mode="with")]
    choose = Chooser(ScriptedProposer(mistake_rate=0.1), WallAffordance(), cfg, results)
    x_max = -math.inf
    with EpisodeBatch(sc, get_robot("hound"), cfg, 1, num_threads=1) as b:
        b.reset(np.array([sc.start]), results)
        while b.running[0]:
            b.step(choose)
            x_max = max(x_max, float(b.qpos(0)[0]))
    return results[0], x_max


def test_every_candidate_blocked_never_drives_into_the_wall() -> None:
    res, x_max = _run_wall(0.2)
    # Its base never gets nearer the wall than it started (x = 2.0) by more than a few cm: the
    # looks' travel (0.05 m: Hound turns on an arc) and its braking from the turn (~3 cm).
    assert x_max - 2.0 < 0.1, (x_max, res.events)
    assert res.plans == 0 and res.below_min >= 2 and res.looks >= 1
    # It looked, held, stalled, was put back at its start, and the next stall ended the run.
    assert res.cause == "stuck" and res.interventions == 1, res.events
    assert [e for _, e in res.events] == ["intervention (stuck)", "stuck"]
    # Without the minimum the best of the blocked candidates is driven: into the wall.
    res0, x0 = _run_wall(0.0)
    assert res0.plans >= 1 and res0.below_min == 0 and x0 > WALL_X - 1.0, (x0, res0.events)


# --- the gymnasium env's mask ------------------------------------------------------------------


def _gap_scene() -> Scenario:
    """10 m x 8 m, the wall of :func:`_wall_scene` with a 1.5 m gap at y = 4.0-5.5 m; a route
    straight into the wall and one through the gap."""
    x = (np.arange(200) + 0.5) * CELL
    y = (np.arange(160) + 0.5) * CELL
    h = np.zeros((160, 200), np.float32)
    h[np.ix_((y < 4.0) | (y >= 5.5), (x >= WALL_X) & (x < WALL_X + 0.5))] = 0.8
    routes = (
        Route(name="straight", points=np.array([[2.0, 3.0], [9.0, 3.0]])),
        Route(name="gap", points=np.array([[2.0, 3.0], [4.5, 4.75], [6.0, 4.75], [9.0, 3.0]])),
    )
    return Scenario(
        name="gap",
        seed=0,
        terrain=Terrain(h, CELL),
        start=(2.0, 3.0, 0.0),
        goal=(9.0, 3.0),
        routes=routes,
        start_jitter=(0.0, 0.0),
    )


def test_the_env_masks_out_the_candidates_below_the_minimum() -> None:
    gym = pytest.importorskip("gymnasium")
    import vamos_sim.nav.envs as envs

    sc = _gap_scene()
    # No minimum (the default): every candidate on the ground is offered, as before.
    env = gym.make(envs.NAV_ID, scenario=sc, robot="hound", timeout_s=30.0)
    obs, info = env.reset(seed=0)
    n = len(info["labels"])
    assert (
        info["outcome"] == "plan"
        and info["scores"] is None
        and {"straight", "gap"} <= set(info["labels"])
    )
    assert obs["candidate_mask"].tolist() == [1] * n + [0] * (envs.MAX_CANDIDATES - n)
    env.close()

    env = gym.make(
        envs.NAV_ID, scenario=sc, robot="hound", timeout_s=30.0, min_score=0.2,
        affordance=WallAffordance(),
    )  # fmt: skip
    obs, info = env.reset(seed=0)
    steps = 0
    while info["outcome"] == "plan":
        mask, scores, labels = obs["candidate_mask"], np.array(info["scores"]), info["labels"]
        n = len(labels)
        assert mask[:n].tolist() == (scores >= 0.2).astype(int).tolist() and mask[n:].sum() == 0
        assert mask.any()  # a decision always has a row to take
        if steps == 0:  # at the start: the wall's candidates masked out, the gap's offered
            assert {labels[i] for i in np.flatnonzero(mask)} == {"gap"}
            assert {labels[i] for i in np.flatnonzero(mask[:n] == 0)} == {"straight"}
            bad = int(np.flatnonzero(mask[:n] == 0)[0])
            t0 = env.unwrapped.t
            with pytest.raises(ValueError, match=rf"action {bad} is masked out.*below min_score"):
                env.step(bad)
            assert env.unwrapped.t == t0  # nothing was stepped
            env.action_space.seed(0)
            assert {int(env.action_space.sample()) for _ in range(100)} == set(
                np.flatnonzero(mask).tolist()
            )
        obs, _, _, _, info = env.step(int(np.flatnonzero(mask)[0]))
        steps += 1
    assert info["outcome"] == "goal" and steps >= 2  # through the gap
    env.close()


def test_the_env_with_every_candidate_below_the_minimum_offers_none_and_stays_put() -> None:
    pytest.importorskip("gymnasium")
    from vamos_sim.nav.envs import NavEnv

    env = NavEnv(_wall_scene(), "hound", timeout_s=30.0, min_score=0.2, affordance=WallAffordance())
    obs, info = env.reset(seed=0)
    # No decision is offered: it looked, held and stalled (the env's first stall ends it).
    assert info["outcome"] == "stuck" and obs["candidate_mask"].sum() == 0
    res = env.batch.results[0]
    assert res.plans == 0 and res.below_min >= 2 and res.looks >= 1
    assert env.q[0] - 2.0 < 0.1
    env.close()
