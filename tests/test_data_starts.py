"""Honest starts: every rollout begins where the robot stands, and the map's edge is no cliff.

Physics checks through ``label_rollouts``, the way the data sets are made: a settle phase of
2 s (``settle_s``) with a near-zero horizon counts the placements that do not stand
(``start_fall``); starts heading off the map end as ``off_map``, never ``fall``.
"""

from __future__ import annotations

import numpy as np
import pytest

from vamos_sim.data import label_rollouts
from vamos_sim.terrain import Terrain, generate

#: A staircase of 0.12 m rises, 0.4 m treads from x = 2 m to x = 8 m, up along +x.
STAIRS = generate("stairs", seed=0, step_rise=(0.12, 0.12), direction="+x")
#: Heading up, down and both ways sideways, radians.
HEADINGS = (0.0, np.pi, np.pi / 2, -np.pi / 2)


def _standing_fraction(robot: str, terrain: Terrain, starts: np.ndarray, yaw: np.ndarray) -> float:
    lab = label_rollouts(robot, terrain, starts, yaw, seed=0, settle_s=2.0, horizon_s=0.02)
    return float(np.mean(lab.cause != "start_fall"))


def _stair_placements() -> tuple[np.ndarray, np.ndarray]:
    """(N, 2), (N,): base on a tread's middle and right over a riser edge (x = 2 + 0.4 k),
    facing up, down and sideways, at three lateral positions."""
    treads = 2.0 + 0.4 * np.arange(2, 13) + 0.2
    risers = 2.0 + 0.4 * np.arange(2, 13)
    xs = np.concatenate([treads[::2], risers[::2]])
    pts = [(x, y, h) for x in xs for y in (3.0, 5.0, 7.0) for h in HEADINGS]
    arr = np.asarray(pts)
    return arr[:, :2], arr[:, 2]


@pytest.mark.parametrize(("robot", "least"), [("spot", 0.95), ("hound", 0.9)])
def test_robots_stand_on_a_staircase_on_treads_and_riser_edges(robot: str, least: float) -> None:
    """Placements on a 0.12 m staircase that stand for 2 s (144 placements): Spot at least 95%.
    Hound at least 90%: a car placed mid-tread facing along the stairs has its bumper (0.26 m
    ahead of its centre, 0.07 m up) inside the next riser, a start no car can stand on (8 of
    144 here; none of 24 random placements)."""
    starts, yaw = _stair_placements()
    assert _standing_fraction(robot, STAIRS, starts, yaw) >= least


def test_spot_stands_on_a_ramp_and_on_mounds() -> None:
    """A slope-0.25 ramp (on the ramp itself, any yaw) and the generator's smooth mounds
    (slopes 0.3-0.4 over most of the area, where the stand pose tilted with the ground tips
    over in most placements): at least 95% stand for 2 s."""
    rng = np.random.default_rng(0)
    ramp = generate("ramp", seed=0, slope=(0.25, 0.25), direction="+x")
    starts = np.column_stack([rng.uniform(2.6, 7.4, 24), rng.uniform(1.5, 8.5, 24)])
    assert _standing_fraction("spot", ramp, starts, rng.uniform(-np.pi, np.pi, 24)) >= 0.95
    mounds = generate("mounds", seed=11)
    starts = rng.uniform(1.5, 8.5, (40, 2))
    assert _standing_fraction("spot", mounds, starts, rng.uniform(-np.pi, np.pi, 40)) >= 0.95


def test_settle_is_not_on_the_label_clock() -> None:
    """The horizon and the wall grace period start after the settle phase: a robot that walks
    into a wall right after settling is a wall only after 0.5 s of the label's own time, and
    every success lasted the full horizon after settling."""
    flat = Terrain(np.zeros((200, 200), np.float32), 0.05, kind="flat")
    starts = np.array([[5.0, 3.0], [5.0, 5.0], [5.0, 7.0]])
    for robot in ("spot", "hound"):
        lab = label_rollouts(robot, flat, starts, np.zeros(3), seed=0)
        assert lab.settle_s == pytest.approx(0.5)
        assert (lab.cause == "timeout").all()
        np.testing.assert_allclose(lab.duration_s, 3.0)
        # The path starts where the robot stood after settling (it did not walk meanwhile).
        assert np.all(np.linalg.norm(lab.path[:, 0] - starts, axis=1) < 0.1)
        assert np.all(lab.settle_drift_m < 0.1)


@pytest.mark.parametrize("robot", ["spot", "hound"])
def test_starts_heading_off_the_map_are_off_map_not_falls(robot: str) -> None:
    """On flat ground, started 0.5 m and 1.5 m inside each edge and heading out: ``off_map``
    (no label, return NaN), never ``fall``; heading inwards from 1.5 m: success (0.5 m is
    inside the 0.6 m margin: off_map from the start, whatever the heading)."""
    flat = Terrain(np.zeros((160, 160), np.float32), 0.05, kind="flat")
    starts, out, inward = [], [], []
    for d in (0.5, 1.5):
        for s, h in (((d, 4.0), np.pi), ((8.0 - d, 4.0), 0.0), ((4.0, d), -np.pi / 2)):
            starts.append(s)
            out.append(h)
            inward.append(h + np.pi)
    lab = label_rollouts(robot, flat, np.asarray(starts), np.asarray(out), seed=0)
    assert (lab.cause == "off_map").all(), lab.cause
    assert not lab.labelled.any() and np.isnan(lab.returns).all() and not lab.success.any()
    back = label_rollouts(robot, flat, np.asarray(starts), np.asarray(inward), seed=0)
    assert (back.cause[3:] == "timeout").all() and (back.cause[:3] == "off_map").all(), back.cause
