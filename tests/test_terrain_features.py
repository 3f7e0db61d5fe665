"""The feature kinds of the ``affordance_mix`` preset (steps, ditches, walls, boxes, clutter):
heights as their recorded params say, drawn within their ranges, and the preset itself. (Shape,
float32, seeded determinism, frozen configs and global-RNG hygiene: test_terrain_registry.py,
for every registered kind.)"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import pytest

from vamos_sim.terrain import (
    PAPER_KINDS,
    BoxesConfig,
    ClutterConfig,
    DitchesConfig,
    StepsConfig,
    WallsConfig,
    generate,
    kinds,
    make_config,
    preset_config,
)

FEATURES = ("steps", "ditches", "walls", "boxes", "clutter")
SEEDS = range(12)


def _normal_coord(t_size: float, angle_deg: float, n: int = 200) -> np.ndarray:
    """Cell centres' coordinate along the normal at ``angle_deg`` through the centre."""
    x = (np.arange(n) + 0.5) * (t_size / n) - 0.5 * t_size
    a = math.radians(angle_deg)
    return x[None, :] * math.cos(a) + x[:, None] * math.sin(a)


def test_the_feature_kinds_come_after_the_papers() -> None:
    assert kinds()[:5] == PAPER_KINDS and kinds()[5:10] == FEATURES


@pytest.mark.parametrize("seed", SEEDS)
def test_steps_heights_are_the_sum_of_their_edges(seed: int) -> None:
    t = generate("steps", seed=seed)
    cfg = StepsConfig()
    edges = t.params["edges"]
    assert cfg.n_edges[0] <= len(edges) <= cfg.n_edges[1]
    assert cfg.angle_deg[0] <= t.params["angle_deg"] <= cfg.angle_deg[1]
    assert cfg.offset[0] <= edges[0]["offset"] <= cfg.offset[1]
    for a, b in itertools.pairwise(edges):
        assert cfg.spacing[0] <= b["offset"] - a["offset"] <= cfg.spacing[1]
    assert all(cfg.rise[0] <= abs(e["rise"]) <= cfg.rise[1] for e in edges)
    s = _normal_coord(10.0, t.params["angle_deg"])
    want = sum(np.where(s >= e["offset"], e["rise"], 0.0) for e in edges)
    np.testing.assert_allclose(t.heights, want, atol=1e-6)


def test_steps_go_up_and_down_and_span_the_rise_range() -> None:
    rises = [e["rise"] for s in range(200) for e in generate("steps", seed=s).params["edges"]]
    assert 0.4 < np.mean(np.asarray(rises) > 0) < 0.6
    mags = np.abs(rises)
    assert mags.min() < 0.06 and mags.max() > 0.35
    assert 0.11 < np.median(mags) < 0.17  # log-uniform: the median is sqrt(0.05 * 0.40)


@pytest.mark.parametrize("seed", SEEDS)
def test_ditches_are_their_recorded_trenches(seed: int) -> None:
    t = generate("ditches", seed=seed)
    cfg = DitchesConfig()
    ditches = t.params["ditches"]
    assert cfg.n_ditches[0] <= len(ditches) <= cfg.n_ditches[1]
    s = _normal_coord(10.0, t.params["angle_deg"])
    want = np.zeros_like(s)
    for d in ditches:
        assert cfg.width[0] <= d["width"] <= cfg.width[1]
        assert cfg.depth[0] <= d["depth"] <= cfg.depth[1]
        want = np.minimum(want, np.where(np.abs(s - d["offset"]) < d["width"] / 2, -d["depth"], 0))
    np.testing.assert_allclose(t.heights, want, atol=1e-6)
    assert t.heights.max() == 0.0 and t.heights.min() < 0.0


@pytest.mark.parametrize("seed", SEEDS)
def test_walls_are_too_high_to_climb_and_have_their_gaps(seed: int) -> None:
    t = generate("walls", seed=seed)
    cfg = WallsConfig()
    walls = t.params["walls"]
    assert cfg.n_walls[0] <= len(walls) <= cfg.n_walls[1]
    assert set(np.unique(t.heights)) <= {np.float32(0)} | {np.float32(w["height"]) for w in walls}
    assert t.heights.max() >= 0.6
    a = math.radians(t.params["angle_deg"])
    for w in walls:
        assert cfg.height[0] <= w["height"] <= cfg.height[1]
        assert cfg.thickness[0] <= w["thickness"] <= cfg.thickness[1]
        assert cfg.n_gaps[0] <= len(w["gaps"]) <= cfg.n_gaps[1]
        for g in w["gaps"]:
            assert abs(g["at"]) <= cfg.gap_span and cfg.gap[0] <= g["width"] <= cfg.gap[1]
            # The gap's centre on the wall's centre line is open ground unless another wall is
            # there.
            p = np.array([5.0, 5.0]) + w["offset"] * np.array([math.cos(a), math.sin(a)])
            p += g["at"] * np.array([-math.sin(a), math.cos(a)])
            if np.all((p > 0.1) & (p < 9.9)) and len(walls) == 1 and g["width"] > 0.15:
                assert t.height_at(p) < w["height"]


@pytest.mark.parametrize("seed", SEEDS)
def test_boxes_are_flat_topped_and_within_range(seed: int) -> None:
    t = generate("boxes", seed=seed)
    cfg = BoxesConfig()
    boxes = t.params["boxes"]
    assert cfg.n_boxes[0] <= len(boxes) <= cfg.n_boxes[1]
    tops = {np.float32(b["height"]) for b in boxes}
    assert set(np.unique(t.heights)) <= {np.float32(0)} | tops
    for b in boxes:
        assert cfg.height[0] <= b["height"] <= cfg.height[1]
        assert all(cfg.side[0] <= s <= cfg.side[1] for s in b["sides"])
        assert cfg.margin <= b["x"] <= 10 - cfg.margin and cfg.margin <= b["y"] <= 10 - cfg.margin
        # A box's centre is at least as high as the box (another may stand taller there).
        assert t.height_at([b["x"], b["y"]]) >= b["height"] - 1e-5 or min(b["sides"]) < 0.1


@pytest.mark.parametrize("seed", SEEDS)
def test_clutter_is_small_objects_on_flat_ground(seed: int) -> None:
    t = generate("clutter", seed=seed)
    cfg = ClutterConfig()
    p = t.params
    assert cfg.n_objects[0] <= p["objects"] <= cfg.n_objects[1]
    assert p["boxes"] + p["discs"] == p["objects"]
    assert t.heights.min() == 0.0 and 0.0 < t.heights.max() <= cfg.height[1]
    assert p["max_height"] == pytest.approx(float(t.heights.max()))
    assert np.mean(t.heights == 0.0) > 0.8  # mostly open floor


@pytest.mark.parametrize(
    ("kind", "field", "value"),
    [
        ("steps", "rise", (0.3, 0.1)),
        ("steps", "n_edges", (0, 2)),
        ("ditches", "width", (0.0, 0.5)),
        ("walls", "n_gaps", (2, 1)),
        ("boxes", "height", (0.0, 0.3)),
        ("clutter", "n_objects", (1, 10_000)),
    ],
)
def test_bad_ranges_are_refused_naming_the_field(kind: str, field: str, value: Any) -> None:
    overrides: dict[str, Any] = {field: value}
    with pytest.raises(ValueError, match=field):
        make_config(kind, **overrides)


def test_difficulty_narrows_each_feature_range() -> None:
    assert make_config("steps", difficulty=0.0).rise == (0.05, 0.05)
    assert make_config("ditches", difficulty=0.0).width == (0.1, 0.1)
    assert make_config("walls", difficulty=0.0).gap == (1.6, 1.6)  # the widest gaps only
    assert make_config("boxes", difficulty=1.0).height == BoxesConfig().height


def test_affordance_mix_preset_holds_every_kind_balanced() -> None:
    cfg = preset_config("affordance_mix", out="x")
    assert cfg.kinds == (*PAPER_KINDS, *FEATURES)
    assert cfg.count == 1500 and cfg.count % len(cfg.kinds) == 0
    assert cfg.cell_size == 0.05 and cfg.seed != preset_config("paper_1000", out="x").seed
    assert cfg.kind_overrides == preset_config("paper_1000", out="x").kind_overrides
