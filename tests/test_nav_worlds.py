"""Issue [worlds] items 2 and 3: the route-free sampler proposer, the procedural worlds (their
geometry, determinism, tiling and route check) and ``bench --worlds``."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

from vamos_sim import cli
from vamos_sim.nav.metrics import barn_score, wilson_interval
from vamos_sim.nav.proposer import (
    PlannerView,
    SamplerProposer,
    SamplerProposerConfig,
)
from vamos_sim.nav.scenario_file import read_scenario
from vamos_sim.nav.scenarios import CELL, Route, check_scenario
from vamos_sim.nav.sensing import camera_rig
from vamos_sim.nav.worlds import (
    BORDER_H_M,
    FAMILIES,
    TILE_M,
    World,
    check_worlds,
    draw_world,
    sheet,
)
from vamos_sim.planner import RobotPose
from vamos_sim.terrain import Terrain

# --- the sampler -----------------------------------------------------------------------------


def _view(heights: NDArray[np.float32], goal: tuple[float, float], routes=()) -> PlannerView:  # type: ignore[no-untyped-def]
    t = Terrain(heights, CELL)
    pose = RobotPose(x=1.0, y=5.0, z=0.0, yaw=0.0)
    rig = camera_rig("spot")
    return PlannerView(
        rig=rig,
        pose=pose,
        goal_world=goal,
        goal_pixel=np.array([112.0, 100.0]),
        terrain=t,
        routes=tuple(routes),
    )


def _worlds_of(prop: SamplerProposer, view: PlannerView, seed: int) -> list[NDArray[np.float64]]:
    p = prop.propose(view, np.random.default_rng(seed))
    out = []
    for uv in p.pixel_paths:
        pts, ok = view.rig.unproject_to_ground(uv, view.terrain, view.pose)
        out.append(pts[ok, :2])
    return out


FLAT = np.zeros((200, 200), dtype=np.float32)


@pytest.mark.parametrize("seed", range(5))
def test_sampler_candidates_lead_toward_the_goal(seed: int) -> None:
    view = _view(FLAT, (9.0, 5.0))
    prop = SamplerProposer(SamplerProposerConfig(temperature=0.3))
    paths = _worlds_of(prop, view, seed)
    assert len(paths) >= 4  # most stay in view at the worlds' temperature
    here, goal = np.array([1.0, 5.0]), np.array([9.0, 5.0])
    for w in paths:
        assert np.hypot(*(w[-1] - goal)) < np.hypot(*(here - goal)) - 0.5


def test_sampler_pairs_are_mirrored_about_the_line_to_the_goal() -> None:
    view = _view(FLAT, (9.0, 5.0))
    cfg = SamplerProposerConfig(pixel_noise=0.0, mistake_rate=0.0, min_fraction=1.0)
    for seed in range(4):
        dense = SamplerProposer(cfg)
        p = dense.propose(view, np.random.default_rng(seed))
        assert len(p.pixel_paths) >= 2
        # On flat ground, a pair's two pixel paths mirror about the image's centre column when
        # the goal is dead ahead; the first two candidates are a pair.
        a, b = p.pixel_paths[0], p.pixel_paths[1]
        cam = view.rig.camera
        if len(a) == len(b):
            np.testing.assert_allclose(a[:, 0] - cam.width / 2, cam.width / 2 - b[:, 0], atol=0.6)
            np.testing.assert_allclose(a[:, 1], b[:, 1], atol=0.6)


def test_sampler_never_reads_routes() -> None:
    routes = (Route(name="ramp", points=np.array([[1.0, 5.0], [5.0, 9.0], [9.0, 5.0]])),)
    prop = SamplerProposer()
    a = prop.propose(_view(FLAT, (9.0, 5.0)), np.random.default_rng(3))
    b = prop.propose(_view(FLAT, (9.0, 5.0), routes), np.random.default_rng(3))
    assert len(a.pixel_paths) == len(b.pixel_paths)
    for x, y in zip(a.pixel_paths, b.pixel_paths, strict=True):
        np.testing.assert_array_equal(x, y)


def test_sampler_draws_on_what_it_sees_never_past_a_wall() -> None:
    h = FLAT.copy()
    h[:, 100:108] = 1.5  # a wall from x = 5.0 to 5.4 m, taller than the camera
    view = _view(h, (9.0, 5.0))
    for seed in range(5):
        for w in _worlds_of(SamplerProposer(SamplerProposerConfig(temperature=1.0)), view, seed):
            assert (w[:, 0] < 5.1).all()  # on its face at most, never behind it


def test_sampler_mistakes_are_the_straight_line() -> None:
    view = _view(FLAT, (9.0, 5.0))
    cfg = SamplerProposerConfig(mistake_rate=1.0, pixel_noise=0.0)
    p = SamplerProposer(cfg).propose(view, np.random.default_rng(0))
    assert p.labels and set(p.labels) == {"mistake"}
    for w in _worlds_of(SamplerProposer(cfg), view, 0):
        assert np.abs(w[:, 1] - 5.0).max() < 0.05


# --- the worlds ------------------------------------------------------------------------------


def _first(family: str, seed: int, index: int = 0) -> World:
    for attempt in range(40):
        w = draw_world(family, seed, index, attempt)
        if w is not None:
            return w
    raise AssertionError(f"no draw of {family} {seed} {index}")


@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("seed", [0, 11])
def test_worlds_are_seeded_scenes_with_a_passable_route(family: str, seed: int) -> None:
    w = _first(family, seed)
    again = _first(family, seed)
    np.testing.assert_array_equal(w.scenario.terrain.heights, again.scenario.terrain.heights)
    other = _first(family, seed, 1)
    assert not np.array_equal(w.scenario.terrain.heights, other.scenario.terrain.heights)
    sc = check_scenario(w.scenario, w.scenario.name)
    h = sc.terrain.heights
    assert sc.terrain.size == (TILE_M, TILE_M)
    assert (h[0] == BORDER_H_M).all() and (h[:, -1] == BORDER_H_M).all()  # walled in
    r = w.route
    np.testing.assert_allclose(r[0], sc.start[:2])
    np.testing.assert_allclose(r[-1], sc.goal)
    # Along the route no step between cells a robot's width apart in its direction of travel
    # exceeds a ramp's or a wfc riser's: the generator's route is geometry a robot can take.
    seg = np.hypot(*np.diff(r, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    at = np.arange(0.0, s[-1], CELL)
    pts = np.column_stack([np.interp(at, s, r[:, 0]), np.interp(at, s, r[:, 1])])
    z = sc.terrain.height_at(pts)
    assert np.abs(np.diff(z)).max() <= 0.075, family


@pytest.mark.parametrize("seed", range(4))
def test_wall_gap_blocks_the_straight_line_and_stairs_ramp_rise_on_it(seed: int) -> None:
    """The straight line meets the wall (0.6 m or more) or climbs to the terrace (3 risers of
    0.10 m or more)."""
    for family, least in (("wall-gap", 0.6), ("stairs-ramp", 0.30)):
        sc = _first(family, seed).scenario
        line = np.linspace(sc.start[:2], sc.goal, 400)
        assert sc.terrain.height_at(line).max() >= least - 1e-6, family


def test_sheet_tiles_the_worlds_and_moves_their_poses() -> None:
    ws = [_first("mounds", 3, i) for i in range(3)]
    whole, tiled = sheet(ws)
    cells = round(TILE_M / CELL)
    assert whole.terrain.shape == (2 * cells, 2 * cells)
    for i, (w, sc) in enumerate(zip(ws, tiled, strict=True)):
        r, c = divmod(i, 2)
        np.testing.assert_array_equal(
            whole.terrain.heights[r * cells : (r + 1) * cells, c * cells : (c + 1) * cells],
            w.scenario.terrain.heights,
        )
        assert sc.terrain is whole.terrain
        np.testing.assert_allclose(
            np.array(sc.start[:2]) - w.scenario.start[:2], [c * TILE_M, r * TILE_M]
        )
        shift = sc.routes[0].points - w.route
        np.testing.assert_allclose(shift, np.broadcast_to([c * TILE_M, r * TILE_M], shift.shape))


def test_the_route_check_is_physics_a_route_through_a_wall_fails() -> None:
    good = _first("mounds", 5)
    sc = good.scenario
    h = sc.terrain.heights.copy()
    mid = np.mean([sc.start[:2], sc.goal], axis=0)
    xs, ys = sc.terrain.cell_centres()
    near = np.hypot(xs[None, :] - mid[0], ys[:, None] - mid[1]) < 1.5
    h[near] = 0.9  # a block on the straight route
    blocked = replace(
        good, scenario=replace(sc, terrain=replace(sc.terrain, heights=h.astype(np.float32)))
    )
    ok = check_worlds([good, blocked], "hound", num_threads=1)
    assert ok.tolist() == [True, False]


def test_wilson_and_barn() -> None:
    assert wilson_interval(8, 10) == pytest.approx((0.4902, 0.9433), abs=1e-4)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == 1.0
    assert barn_score(True, 5.0, 10.0) == pytest.approx(0.5)  # faster than 2 OT counts as 2 OT
    assert barn_score(True, 40.0, 10.0) == pytest.approx(0.25)
    assert barn_score(True, 900.0, 10.0) == pytest.approx(0.125)  # clipped at 8 OT
    assert barn_score(True, 5.0, 10.0, lo=4.0) == pytest.approx(0.25)
    assert barn_score(False, 5.0, 10.0) == 0.0


# --- bench --worlds ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--worlds", "0"], "--worlds must be an integer >= 1"),
        (["--worlds", "2", "--families", "lava"], "--families: unknown 'lava'"),
        (["--worlds", "2", "--proposer", "scripted"], "worlds have no planner routes"),
        (["--worlds", "2", "--scenario", "cross-embodiment"], "give one of --scenario"),
    ],
)
def test_bench_worlds_bad_input(
    args: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main(["bench", *args]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_bench_worlds_json_and_saved_worlds(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["bench", "--worlds", "1", "--families", "mounds", "--world-seed", "2", "--robot"]
    argv += ["hound", "--timeout-s", "60", "--save-worlds", str(tmp_path / "w"), "--json"]
    assert cli.main([*argv, "--quiet"]) == 0
    doc = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert doc["robot"] == "hound" and doc["worlds"] == 1 and doc["worlds_total"] == 1
    assert doc["world_seed"] == 2 and doc["runs_per_world"] == 1
    for mode in ("with_modulation", "without_modulation"):
        s = doc[mode]
        assert s["runs"] == 1 and len(s["success_ci"]) == 2
        assert {"score", "interventions", "interventions_per_success", "timeouts"} <= set(s)
        assert doc["families"]["mounds"][mode] == s
    # Mounds are gentle: Hound reaches the goal with modulation.
    assert doc["with_modulation"]["success_rate"] == 1.0
    saved = read_scenario(tmp_path / "w" / "mounds-000.json")
    w = _first("mounds", 2)
    np.testing.assert_array_equal(saved.terrain.heights, w.scenario.terrain.heights)
    assert saved.start == pytest.approx(w.scenario.start) and math.isfinite(saved.goal[0])
