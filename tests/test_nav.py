"""Closed-loop navigation without physics: the state machine on hand-built cases, the scripted
proposer's properties over random seeds, the scenario registry, sensing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vamos_sim.nav.proposer import (
    PATH_POINTS,
    PlannerView,
    ScriptedProposer,
    ScriptedProposerConfig,
    route_candidate,
)
from vamos_sim.nav.scenarios import SCENARIOS, expand, get_scenario, scenarios
from vamos_sim.nav.sensing import SensingConfig, camera_rig, elevation_map
from vamos_sim.nav.statemachine import StateMachine, StateMachineConfig
from vamos_sim.planner import pose_on_terrain
from vamos_sim.sim import build_scene, initial_qpos, standable

# --- state machine -----------------------------------------------------------------------------


def _sm(**kw: float) -> StateMachine:
    return StateMachine(((10.0, 0.0),), StateMachineConfig(**kw))  # type: ignore[arg-type]


def test_rotates_toward_an_unseen_goal_then_plans() -> None:
    sm = StateMachine(((0.0, 5.0),))  # goal straight to the left of a robot facing +x
    a = sm.update(0.0, np.zeros(2), 0.0, goal_in_view=False)
    assert a.mode == "rotate" and a.turn == pytest.approx(math.pi / 2)
    sm2 = StateMachine(((0.0, -5.0),))
    assert sm2.update(0.0, np.zeros(2), 0.0, goal_in_view=False).turn < 0  # to the right
    assert sm.update(0.1, np.zeros(2), math.pi / 2, goal_in_view=True).mode == "plan"


def test_in_view_is_asked_only_before_planning() -> None:
    sm = _sm()
    sm.set_plan(0.0, np.array([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]]))

    def never() -> bool:
        raise AssertionError("asked while tracking")

    assert sm.update(1.0, np.zeros(2), 0.0, never).mode == "track"


def test_tracks_the_first_m_waypoints_then_replans() -> None:
    sm = _sm(track_m=3, reach_m=0.3)
    wp = np.array([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [4.0, 0.0], [5.0, 0.0]])
    sm.set_plan(0.0, wp)
    a = sm.update(0.1, np.zeros(2), 0.0, True)
    assert a.mode == "track" and a.waypoints is not None and len(a.waypoints) == 3
    a = sm.update(1.0, np.array([1.1, 0.0]), 0.0, True)  # first reached: two left
    assert a.mode == "track" and a.waypoints is not None and len(a.waypoints) == 2
    assert sm.reached == [(1.1, 0.0)]  # where the base stood when it reached it
    assert sm.update(2.0, np.array([2.0, 0.1]), 0.0, True).mode == "track"
    assert sm.update(3.0, np.array([2.9, 0.0]), 0.0, True).mode == "plan"  # m = 3 reached


def test_replans_after_the_timeout_even_short_of_the_waypoints() -> None:
    sm = _sm(replan_s=20.0)
    sm.set_plan(5.0, np.array([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]]))
    assert sm.update(24.9, np.zeros(2), 0.0, True).mode == "track"
    assert sm.update(25.0, np.zeros(2), 0.0, True).mode == "plan"


def test_failed_plan_holds_then_replans_and_course_waypoints_advance() -> None:
    sm = StateMachine(((5.0, 0.0), (10.0, 0.0)), StateMachineConfig(retry_s=1.0, waypoint_m=1.0))
    sm.plan_failed(0.0)
    assert sm.update(0.5, np.zeros(2), 0.0, True).mode == "hold"
    assert sm.update(1.0, np.zeros(2), 0.0, True).mode == "plan"
    assert sm.goal == (5.0, 0.0)
    sm.update(2.0, np.array([4.5, 0.0]), 0.0, True)
    assert sm.goal == (10.0, 0.0)  # the course waypoint was passed
    assert sm.update(3.0, np.array([9.5, 0.0]), 0.0, True).mode == "done"


def test_final_approach_drives_straight_to_the_goal() -> None:
    sm = _sm(approach_m=1.5, goal_m=0.8)
    a = sm.update(0.0, np.array([8.8, 0.0]), math.pi, goal_in_view=False)  # facing away
    assert a.mode == "track" and a.waypoints is not None
    assert a.waypoints.tolist() == [[10.0, 0.0]]
    assert sm.update(0.1, np.array([9.3, 0.0]), 0.0, False).mode == "done"


def test_state_machine_config_is_validated() -> None:
    with pytest.raises(ValueError, match="track_m"):
        StateMachineConfig(track_m=6)
    with pytest.raises(ValueError, match="replan_s"):
        StateMachineConfig(replan_s=0.0)


# --- scenarios ---------------------------------------------------------------------------------


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_scenarios_build_and_are_reproducible(name: str) -> None:
    a, b = get_scenario(name, 3), get_scenario(name, 3)
    assert np.array_equal(a.terrain.heights, b.terrain.heights)
    t = a.terrain
    assert t.contains(np.array([a.start[:2], a.goal])).all()
    for r in a.routes:
        assert t.contains(r.points).all(), r.name
    for robot in ("hound", "spot"):
        model = build_scene(t, robot)
        q = initial_qpos(model, t, robot, *a.start)
        assert standable(model, t, q[None], robot=robot)[0], (name, robot)


def test_cross_embodiment_geometry() -> None:
    for seed in range(6):
        sc = get_scenario("cross-embodiment", seed)
        assert 0.12 <= sc.terrain.params["rise"] <= 0.15
        assert set(sc.regions) == {"stairs", "ramp"}
    sides = {get_scenario("cross-embodiment", s).regions["stairs"][2] for s in range(8)}
    assert len(sides) == 2  # mirrored between seeds


def test_unknown_scenarios_list_the_valid_ones() -> None:
    with pytest.raises(ValueError, match="valid scenarios: cross-embodiment"):
        expand("nope")
    assert len(expand("courses")) == 6 and "courses" in scenarios()


# --- proposer ----------------------------------------------------------------------------------


def _view(robot: str = "hound", seed: int = 0) -> PlannerView:
    sc = get_scenario("cross-embodiment", seed)
    rig = camera_rig(robot)
    pose = pose_on_terrain(sc.terrain, *sc.start, tilt=False)
    g = np.array([[*sc.goal, float(sc.terrain.height_at(np.array(sc.goal)))]])
    uv, _ = rig.project(g, pose)
    return PlannerView(
        rig=rig,
        pose=pose,
        goal_world=sc.goal,
        goal_pixel=uv[0],
        terrain=sc.terrain,
        routes=sc.routes,
    )


@pytest.mark.parametrize("seed", range(8))
def test_proposer_properties_over_seeds(seed: int) -> None:
    view = _view(seed=seed % 2)
    cam = view.rig.camera
    prop = ScriptedProposer().propose(view, np.random.default_rng(seed))
    assert 1 <= len(prop.pixel_paths) <= 6 and len(prop.labels) == len(prop.pixel_paths)
    for p in prop.pixel_paths:
        assert p.shape == (PATH_POINTS, 2)
        assert cam.in_image(p).all()
    assert set(prop.labels) <= {"stairs", "ramp"}  # no mistakes in this scene
    again = ScriptedProposer().propose(view, np.random.default_rng(seed))
    pairs = zip(prop.pixel_paths, again.pixel_paths, strict=True)
    assert all(np.array_equal(a, b) for a, b in pairs)


def test_proposer_mistakes_and_routes_over_many_samples() -> None:
    view = _view()
    rng = np.random.default_rng(0)
    bad = ScriptedProposer(ScriptedProposerConfig(mistake_rate=1.0)).propose(view, rng)
    assert set(bad.labels) == {"mistake"}
    labels = [lab for s in range(40) for lab in _pl(ScriptedProposer(), s)[1]]
    share = labels.count("ramp") / len(labels)
    assert 0.3 < share < 0.7  # equal route weights: neither route is favoured

    # A low temperature spreads less: the far points of one route's candidates scatter less.
    def spread(t: float) -> float:
        cfg = ScriptedProposerConfig(temperature=t, mistake_rate=0.0)
        far = [
            p[-1]
            for s in range(20)
            for p, lab in zip(*_pl(ScriptedProposer(cfg), s), strict=True)
            if lab == "ramp"
        ]
        return float(np.std(np.asarray(far), axis=0).sum())

    assert spread(0.1) < spread(1.0)


def _pl(prop: ScriptedProposer, seed: int) -> tuple[list[np.ndarray], list[str]]:
    out = prop.propose(_view(), np.random.default_rng(seed))
    return out.pixel_paths, out.labels


def test_route_candidate_joins_its_route() -> None:
    route = np.array([[0.0, 0.0], [10.0, 0.0]])
    c = route_candidate(route, np.array([0.0, 1.0]), 5.0)
    assert c.shape == (5, 2)
    assert c[-1] == pytest.approx([5.0, 0.0])
    assert np.all(np.diff(np.abs(c[:, 1])) <= 1e-12)  # converges onto the route


def test_proposer_config_is_validated() -> None:
    with pytest.raises(ValueError, match="mistake_rate"):
        ScriptedProposerConfig(mistake_rate=1.5)
    with pytest.raises(ValueError, match="temperature"):
        ScriptedProposerConfig(temperature=0.0)


# --- sensing -----------------------------------------------------------------------------------


def test_elevation_map_crops_the_terrain_exactly_with_unknown_outside() -> None:
    sc = get_scenario("cross-embodiment", 0)
    t = sc.terrain
    h, origin = elevation_map(t, np.array([3.0, 6.0]), SensingConfig())
    assert h.shape == (320, 320)
    r0, c0 = round(origin[1] / t.cell_size), round(origin[0] / t.cell_size)
    assert c0 < 0 and np.isnan(h[:, :-c0]).all()  # beyond the terrain: unknown
    assert np.array_equal(h[-r0 : -r0 + 10, -c0 : -c0 + 10], t.heights[:10, :10])
    rng = np.random.default_rng(0)
    cfg = SensingConfig(unknown_fraction=0.3, noise_std_m=0.01)
    noisy, _ = elevation_map(t, np.array([3.0, 6.0]), cfg, rng)
    known = np.isfinite(h)
    hidden = known & np.isnan(noisy)
    assert 0.2 < hidden.sum() / known.sum() < 0.4
