"""Stairs, ramp, mounds and irregular stairs: the paper's numbers, measured from the heights."""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from vamos_sim.terrain import (
    IrregularStairsConfig,
    MoundsConfig,
    RampConfig,
    StairsConfig,
    Terrain,
    generate,
    get_kind,
    make_config,
)
from vamos_sim.terrain._mounds import (
    nearest_seed_heights,
    resample_bilinear,
    smooth,
    smooth_pass,
    whole_steps,
)

SEEDS = range(50)
CELL = 0.05


#: Heights of a stairs / ramp terrain going up along ``direction`` -> the same going up along +x.
_TO_PLUS_X: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "+x": lambda h: h,
    "-x": lambda h: h[:, ::-1],
    "+y": lambda h: h.T,
    "-y": lambda h: h[::-1, :].T,
}


def _profile(t: Terrain) -> np.ndarray:
    """The height profile along the direction of travel (the terrain turned to +x), after
    checking every row across it (the full width) is the same."""
    h = t.heights.astype(np.float64)
    if "direction" in t.params:
        h = _TO_PLUS_X[t.params["direction"]](h)
    assert np.array_equal(h, np.broadcast_to(h[0], h.shape)), "not constant across the width"
    return h[0]


def _risers(profile: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(x of each riser edge in metres, rise of each riser in metres) of a stepped profile."""
    d = np.diff(profile)
    idx = np.flatnonzero(np.abs(d) > 1e-6)
    return (idx + 1) * CELL, d[idx]


# --- stairs -------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def stairs() -> list[Terrain]:
    return [generate("stairs", seed=s) for s in SEEDS]


def test_stairs_rises_runs_and_flats_measured_from_heights(stairs: list[Terrain]) -> None:
    for t in stairs:
        p = _profile(t)
        edges, rises = _risers(p)
        rise = rises[0]
        assert 0.05 <= rise <= 0.15
        np.testing.assert_allclose(rises, rise, atol=1e-5)  # one rise per staircase, all up
        assert len(edges) == 16  # 15 treads between 16 risers
        np.testing.assert_allclose(np.diff(edges), 0.4, atol=1e-9)  # 0.4 m runs
        assert edges[0] == pytest.approx(2.0)  # 2 m bottom flat
        assert 10.0 - edges[-1] == pytest.approx(2.0)  # 2 m top flat
        assert edges[-1] - edges[0] == pytest.approx(6.0)  # 6 m of stairs
        assert rise == pytest.approx(t.params["step_rise"], abs=1e-5)
        # Every height is a whole number of rises above the bottom flat.
        k = p / t.params["step_rise"]
        np.testing.assert_allclose(k, np.round(k), atol=1e-4)
        assert p.max() == pytest.approx(t.params["top_height"], abs=1e-5)
    rises_drawn = [t.params["step_rise"] for t in stairs]
    assert max(rises_drawn) - min(rises_drawn) > 0.05  # the rise really is drawn per staircase


def test_stairs_cell_belongs_to_the_step_containing_its_centre() -> None:
    # 0.1 m cells, 0.25 m runs: the riser at x = 2.25 m passes through the centre of the cell
    # [2.2, 2.3), which starts the new step; the riser at x = 2.5 m is a cell edge.
    cfg = StairsConfig(cell_size=0.1, step_run=0.25, step_rise=(0.1, 0.1))
    p = _profile(get_kind("stairs").generate(cfg, np.random.default_rng(0)))
    # Cell centres 1.95, 2.05, 2.15, 2.25, 2.35, 2.45, 2.55 m -> levels 0, 1, 1, 2, 2, 2, 3.
    np.testing.assert_allclose(p[19:26], [0.0, 0.1, 0.1, 0.2, 0.2, 0.2, 0.3], atol=1e-6)
    assert p[-1] == pytest.approx(0.1 * 25)  # 24 treads, 25 risers


@pytest.mark.parametrize(
    ("direction", "turn"),
    [
        ("-x", lambda h: h[:, ::-1]),
        ("+y", lambda h: h.T),
        ("-y", lambda h: h.T[::-1, :]),
    ],
)
def test_stairs_and_ramp_directions_are_the_plus_x_terrain_turned(
    direction: str, turn: Callable[[np.ndarray], np.ndarray]
) -> None:
    for kind in ("stairs", "ramp"):
        gen, cfg = get_kind(kind).generate, make_config(kind, direction="+x")
        ref = gen(cfg, np.random.default_rng(5)).heights
        cfg_turned = dataclasses.replace(cfg, direction=direction)
        np.testing.assert_array_equal(gen(cfg_turned, np.random.default_rng(5)).heights, turn(ref))


def test_random_direction_draws_all_four_after_the_rise_or_slope() -> None:
    """``direction="random"`` is drawn per terrain (all four over 40 seeds), after the rise or
    slope: the same seed gives the same rise as a fixed direction, on the terrain turned."""
    for kind, key in (("stairs", "step_rise"), ("ramp", "slope")):
        seen = set()
        for seed in range(40):
            t = generate(kind, seed=seed, direction="random")
            d = t.params["direction"]
            seen.add(d)
            fixed = generate(kind, seed=seed, direction=d)
            assert fixed.params[key] == t.params[key]
            np.testing.assert_array_equal(fixed.heights, t.heights)
            plus_x = generate(kind, seed=seed, direction="+x")
            assert plus_x.params[key] == t.params[key]
            np.testing.assert_array_equal(_TO_PLUS_X[d](t.heights), plus_x.heights)
        assert seen == {"+x", "-x", "+y", "-y"}


def test_longer_terrain_gets_a_longer_top_flat() -> None:
    for kind in ("stairs", "ramp"):
        t = generate(kind, seed=0, size_x=12.0, size_y=4.0, direction="+x")
        assert t.shape == (80, 240) and t.size == pytest.approx((12.0, 4.0))
        p = _profile(t)
        assert np.count_nonzero(p == p[0]) * CELL == pytest.approx(2.0)
        assert np.count_nonzero(p == p[-1]) * CELL == pytest.approx(4.0)


# --- ramp ---------------------------------------------------------------------------------------


def test_ramp_slopes_and_flats_measured_from_heights() -> None:
    slopes = []
    for s in SEEDS:
        t = generate("ramp", seed=s)
        p = _profile(t)
        x = (np.arange(p.size) + 0.5) * CELL
        inside = (x > 2.0) & (x < 8.0)
        pairs = inside[1:] & inside[:-1]
        measured = np.diff(p)[pairs] / CELL
        slope = float(np.median(measured))
        np.testing.assert_allclose(measured, slope, atol=1e-4)  # a plane
        assert 0.01 <= slope <= 0.3
        assert slope == pytest.approx(t.params["slope"], abs=1e-4)
        assert np.count_nonzero(p == p[0]) * CELL == pytest.approx(2.0)  # bottom flat
        assert np.count_nonzero(p == p[-1]) * CELL == pytest.approx(2.0)  # top flat
        assert p[-1] - p[0] == pytest.approx(6.0 * slope, abs=1e-4)  # over 6 m
        slopes.append(slope)
    assert max(slopes) - min(slopes) > 0.1


# --- mounds -------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def mounds() -> list[Terrain]:
    return [generate("mounds", seed=s) for s in SEEDS]


def test_mound_seeds_and_heights(mounds: list[Terrain]) -> None:
    for t in mounds:
        hs = np.asarray(t.params["seed_heights"])
        xy = np.asarray(t.params["seed_xy"])
        assert hs.shape == (30,) and xy.shape == (30, 2)
        assert np.all((hs >= 1.0) & (hs <= 3.0))
        assert len({tuple(p) for p in xy.tolist()}) == 30  # distinct seed cells
        assert np.all((xy > 0.0) & (xy < 10.0))
        # Nearest-seed copies and smoothing (means of neighbours) and bilinear sampling are all
        # convex combinations of seed heights.
        assert hs.min() - 1e-5 <= t.heights.min() and t.heights.max() <= hs.max() + 1e-5
    assert sum(t.params["settled"] for t in mounds) >= 45  # the default budget settles them


def test_literal_automaton_on_the_output_grid() -> None:
    # automaton_cell_size = cell_size: the paper's automaton on the output cells themselves,
    # with no resampling: the raw grid is the nearest-seed copy of the seed heights, and the
    # smoothed grid is exactly smooth() of it.
    kw = dict(size_x=4.0, size_y=3.0, cell_size=0.05, automaton_cell_size=0.05, n_seeds=12)
    raw = generate("mounds", seed=4, max_passes=0, **kw)
    hs, xy = np.asarray(raw.params["seed_heights"]), np.asarray(raw.params["seed_xy"])
    cells = np.floor(xy / 0.05).astype(int)[:, ::-1]  # (row, col)
    assert raw.shape == (60, 80) and raw.params["automaton_cell_size"] == 0.05
    np.testing.assert_array_equal(
        raw.heights, nearest_seed_heights((60, 80), cells, hs).astype(np.float32)
    )
    np.testing.assert_array_equal(raw.heights[cells[:, 0], cells[:, 1]], hs.astype(np.float32))
    done = generate("mounds", seed=4, max_passes=2000, **kw)
    want, passes, settled = smooth(
        nearest_seed_heights((60, 80), cells, hs), threshold=0.1, max_passes=2000, settle_tol=1e-3
    )
    np.testing.assert_array_equal(done.heights, want.astype(np.float32))
    assert done.params["passes"] == passes and done.params["settled"] == settled


def test_smoothing_reduces_neighbour_differences(mounds: list[Terrain]) -> None:
    for s, smoothed in zip(SEEDS, mounds, strict=True):
        raw = generate("mounds", seed=s, max_passes=0).heights.astype(np.float64)
        h = smoothed.heights.astype(np.float64)
        for axis in (0, 1):
            d_raw, d_smooth = np.abs(np.diff(raw, axis=axis)), np.abs(np.diff(h, axis=axis))
            assert d_smooth.max() < 0.6 * d_raw.max()
            assert d_smooth.mean() <= d_raw.mean() + 1e-9


def test_smooth_pass_hand_worked() -> None:
    h = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    # Cells next to the 1 m corner see neighbours 0 and 1 (range 1 > 0.5) -> 0.5; the corner's
    # own neighbours are all 0 so it stays; cells that do not touch it stay 0.
    expected = [[0.0, 0.0, 0.0], [0.0, 0.5, 0.5], [0.0, 0.5, 1.0]]
    np.testing.assert_array_equal(smooth_pass(h, 0.5), expected)
    np.testing.assert_array_equal(smooth_pass(h, 1.0), h)  # range 1 is not > 1


def _smooth_pass_brute(h: np.ndarray, threshold: float) -> np.ndarray:
    rows, cols = h.shape
    out = h.copy()
    for r, c in itertools.product(range(rows), range(cols)):
        nb = [
            h[r + dr, c + dc]
            for dr, dc in itertools.product((-1, 0, 1), repeat=2)
            if (dr, dc) != (0, 0) and 0 <= r + dr < rows and 0 <= c + dc < cols
        ]
        if max(nb) - min(nb) > threshold:
            out[r, c] = 0.5 * (max(nb) + min(nb))
    return out


def test_smooth_pass_matches_brute_force() -> None:
    rng = np.random.default_rng(3)
    for shape in ((2, 2), (5, 7), (9, 4)):
        h = rng.uniform(0.0, 3.0, size=shape)
        for threshold in (0.0, 0.5, 2.0):
            np.testing.assert_array_equal(
                smooth_pass(h, threshold), _smooth_pass_brute(h, threshold)
            )


def test_smooth_settles_to_a_fixed_point() -> None:
    rng = np.random.default_rng(1)
    h0 = rng.uniform(1.0, 3.0, size=(20, 20))
    h, passes, settled = smooth(h0, threshold=0.1, max_passes=5000, settle_tol=1e-4)
    assert settled and 1 <= passes < 5000
    assert np.abs(smooth_pass(h, 0.1) - h).max() <= 1e-4
    _, passes_cut, settled_cut = smooth(h0, threshold=0.1, max_passes=3, settle_tol=1e-4)
    assert (passes_cut, settled_cut) == (3, False)


def test_smooth_is_repeated_smooth_pass() -> None:
    rng = np.random.default_rng(4)
    h0 = rng.uniform(1.0, 3.0, size=(9, 12))
    for threshold in (0.0, 0.3, 1.0):
        h, passes, _ = smooth(h0, threshold=threshold, max_passes=40, settle_tol=1e-6)
        ref = h0
        for _ in range(passes):
            ref = smooth_pass(ref, threshold)
        np.testing.assert_array_equal(h, ref)


def test_resample_bilinear_matches_terrain_height_at() -> None:
    rng = np.random.default_rng(6)
    coarse = rng.uniform(1.0, 3.0, size=(8, 10))
    fine = resample_bilinear(coarse, 0.25, (40, 50), 0.05)
    xs, ys = (np.arange(50) + 0.5) * 0.05, (np.arange(40) + 0.5) * 0.05
    pts = np.stack(np.meshgrid(xs, ys), axis=-1)  # (40, 50, 2) x, y
    np.testing.assert_allclose(fine, Terrain(coarse, 0.25).height_at(pts), atol=1e-6)
    np.testing.assert_array_equal(resample_bilinear(coarse, 0.25, (8, 10), 0.25), coarse)


def test_nearest_seed_matches_brute_force() -> None:
    rng = np.random.default_rng(2)
    shape = (13, 17)
    cells = np.stack(np.divmod(rng.choice(13 * 17, 6, replace=False), 17), axis=1)
    heights = rng.uniform(1.0, 3.0, 6)
    got = nearest_seed_heights(shape, cells, heights)
    rr, cc = np.mgrid[0:13, 0:17]
    dist = np.hypot(rr[..., None] - cells[:, 0], cc[..., None] - cells[:, 1])  # (13, 17, 6)
    # The seed whose height a cell took is one of the nearest (ties allowed either way).
    took = np.argmax(got[..., None] == heights, axis=-1)
    np.testing.assert_allclose(np.take_along_axis(dist, took[..., None], -1)[..., 0], dist.min(-1))
    assert np.array_equal(got[cells[:, 0], cells[:, 1]], heights)  # seeds keep their height


# --- irregular stairs ---------------------------------------------------------------------------


def test_irregular_stairs_are_whole_steps_of_the_mounds(mounds: list[Terrain]) -> None:
    for s, mound in zip(SEEDS, mounds, strict=True):
        t = generate("irregular_stairs", seed=s)
        step = t.params["step_height"]
        assert 0.05 * (1 - 1e-5) <= step <= 0.15 * (1 + 1e-5)
        # Exactly whole multiples: no float32 residue (the step is a short binary fraction).
        k = t.heights.astype(np.float64) / step
        assert np.array_equal(k, np.round(k))
        assert np.array_equal(t.heights, (np.round(k) * step).astype(np.float32))
        assert len(np.unique(np.round(k))) >= 3  # real terraces
        # Same seed, same mounds underneath: rounding moves no cell by more than half a step.
        assert t.params["seed_heights"] == mound.params["seed_heights"]
        assert np.abs(t.heights - mound.heights).max() <= step / 2 + 1e-5


# --- difficulty and overrides -------------------------------------------------------------------

DIFFICULTIES = np.linspace(0.0, 1.0, 6)


@pytest.mark.parametrize(("kind", "field"), [("stairs", "step_rise"), ("ramp", "slope")])
def test_difficulty_raises_the_upper_bound(kind: str, field: str) -> None:
    default = getattr(make_config(kind), field)
    bounds = [getattr(make_config(kind, difficulty=d), field) for d in DIFFICULTIES]
    assert all(b[0] == default[0] for b in bounds)
    assert bounds[0][1] == default[0] and bounds[-1][1] == pytest.approx(default[1])
    assert np.all(np.diff([b[1] for b in bounds]) > 0)
    for s in range(10):  # the same seed draws a value that grows with d
        values = [generate(kind, seed=s, difficulty=d).params[field] for d in DIFFICULTIES]
        assert np.all(np.diff(values) >= 0) and values[0] == default[0]
        assert all(v <= b[1] + 1e-12 for v, b in zip(values, bounds, strict=True))


@pytest.mark.parametrize("kind", ["mounds", "irregular_stairs"])
def test_difficulty_grows_the_relief(kind: str) -> None:
    spreads = [make_config(kind, difficulty=d).seed_height for d in DIFFICULTIES]
    widths = [hi - lo for lo, hi in spreads]
    assert widths[0] == 0.0 and widths[-1] == pytest.approx(2.0) and np.all(np.diff(widths) > 0)
    assert all(lo + hi == pytest.approx(4.0) for lo, hi in spreads)  # about the 2 m midpoint
    relief = np.zeros((5, DIFFICULTIES.size))
    for i, s in enumerate(range(5)):
        for j, d in enumerate(DIFFICULTIES):
            h = generate(kind, seed=s, difficulty=float(d)).heights
            relief[i, j] = h.max() - h.min()
    assert np.all(relief[:, 0] == 0.0)  # d = 0: flat ground
    assert np.all(np.diff(relief.mean(axis=0)) > 0)
    if kind == "irregular_stairs":
        steps = [make_config(kind, difficulty=d).step_height[1] for d in DIFFICULTIES]
        assert np.all(np.diff(steps) > 0) and steps[0] == 0.05 and steps[-1] == pytest.approx(0.15)


def test_overrides_win_over_difficulty() -> None:
    t = generate("stairs", seed=3, difficulty=0.0, step_rise=(0.12, 0.12))
    assert _risers(_profile(t))[1] == pytest.approx(0.12, abs=1e-6)
    t = generate("ramp", seed=3, difficulty=0.0, slope=(0.25, 0.25))
    assert t.params["slope"] == 0.25
    t = generate("mounds", seed=3, difficulty=0.0, seed_height=(1.0, 3.0))
    assert np.ptp(t.heights) > 0.5
    t = generate("irregular_stairs", seed=3, difficulty=1.0, step_height=(0.3, 0.3))
    assert t.params["step_height"] == pytest.approx(0.3, rel=1e-5)
    k = t.heights.astype(np.float64) / t.params["step_height"]
    assert np.array_equal(k, np.round(k))


@pytest.mark.parametrize("step", [0.05, 0.1, 0.3, 0.123456789, 1.7])
def test_whole_steps_are_exact_in_float32(step: float) -> None:
    rng = np.random.default_rng(0)
    for span in (3.0, 300.0, 1000.0):  # up to 20000 steps: the step keeps fewer bits
        h = rng.uniform(-span, span, size=(50, 50))
        q, k = whole_steps(h, step)
        assert abs(q - step) <= step * 2.0 ** -(24 - int(np.abs(k).max()).bit_length())
        h32 = (k * q).astype(np.float32)
        assert np.array_equal(h32.astype(np.float64), k * q)  # no rounding in float32
        assert np.array_equal(h32.astype(np.float64) / q, k)
        assert np.abs(k * q - h).max() <= q / 2 + 1e-9  # nearest multiple


def test_at_difficulty_returns_a_new_config() -> None:
    cfg = StairsConfig()
    harder = get_kind("stairs").at_difficulty(cfg, 0.5)
    assert cfg == StairsConfig() and harder.step_rise == pytest.approx((0.05, 0.10))
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.step_rise = (0.1, 0.1)  # type: ignore[misc]
    with pytest.raises(ValueError, match=r"difficulty must be a number in \[0, 1\]"):
        get_kind("mounds").at_difficulty(MoundsConfig(), 1.5)


# --- bad input ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kind", "override", "match"),
    [
        (
            "stairs",
            {"step_rise": (0.1, 0.9)},
            r"StairsConfig\.step_rise .*0\.0 <= low <= high <= 0\.5 m, got \(0\.1, 0\.9\)",
        ),
        ("stairs", {"step_rise": (0.15, 0.05)}, r"StairsConfig\.step_rise .*low <= high"),
        ("stairs", {"step_rise": 0.1}, r"StairsConfig\.step_rise must be a \(low, high\) pair"),
        ("stairs", {"stairs_length": 6.1}, r"stairs_length \(6\.1 m\) must be a whole"),
        (
            "stairs",
            {"flat_length": 3.0},
            r"2 \* flat_length \+ stairs_length = 12\.0 m does not fit in size_x = 10\.0",
        ),
        ("stairs", {"direction": "up"}, r"StairsConfig\.direction must be one of \+x, -x, \+y, -y"),
        ("stairs", {"cell_size": 0.03}, r"StairsConfig\.size_x \(10\.0 m\) must be a whole"),
        ("stairs", {"step_run": -0.4}, r"StairsConfig\.step_run must be a positive number"),
        ("ramp", {"slope": (0.0, 1.5)}, r"RampConfig\.slope .*<= high <= 1\.0 rise per metre"),
        ("ramp", {"base_height": float("nan")}, r"base_height must be in \[-1000\.0, 1000\.0\] m"),
        ("mounds", {"n_seeds": 0}, r"MoundsConfig\.n_seeds must be in \[1, 1600\], got 0"),
        ("mounds", {"n_seeds": 2.5}, r"MoundsConfig\.n_seeds must be an integer"),
        ("mounds", {"threshold": -0.1}, r"MoundsConfig\.threshold must be in \[0\.0, 10\.0\] m"),
        ("mounds", {"seed_height": (3.0, 1.0)}, r"MoundsConfig\.seed_height .*low <= high"),
        ("mounds", {"automaton_cell_size": 0.3}, r"MoundsConfig\.size_x \(10\.0 m\) must be a"),
        (
            "irregular_stairs",
            {"step_height": (0.0, 0.1)},
            r"IrregularStairsConfig\.step_height .*0\.01 <= low",
        ),
        (
            "irregular_stairs",
            {"max_passes": -1},
            r"IrregularStairsConfig\.max_passes must be in \[0, 100000\]",
        ),
    ],
)
def test_out_of_range_parameter_names_itself_and_its_range(
    kind: str, override: dict[str, Any], match: str
) -> None:
    with pytest.raises(ValueError, match=match):
        generate(kind, seed=0, **override)


def test_config_types_are_distinct_and_keyword_only() -> None:
    assert issubclass(IrregularStairsConfig, MoundsConfig)
    for cfg_type in (StairsConfig, RampConfig, MoundsConfig, IrregularStairsConfig):
        with pytest.raises(TypeError):
            cfg_type(10.0)  # type: ignore[call-arg]
