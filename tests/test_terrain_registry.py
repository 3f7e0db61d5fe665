"""Properties every registered terrain kind must have (a new kind is tested here for free)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from vamos_sim.terrain import Terrain, generate, get_kind, kinds, make_config

KINDS = kinds()


def test_the_papers_kinds_are_registered_in_order() -> None:
    paper = ("stairs", "ramp", "wfc", "mounds", "irregular_stairs")
    assert [k for k in paper if k in KINDS] == [k for k in KINDS if k in paper]
    assert {"stairs", "ramp", "mounds", "irregular_stairs"} <= set(KINDS)


@pytest.mark.parametrize("kind", KINDS)
def test_same_seed_bit_identical_other_seed_differs(kind: str) -> None:
    a, b = generate(kind, seed=7), generate(kind, seed=7)
    assert a.heights.tobytes() == b.heights.tobytes()
    assert a.params == b.params and a.seed == 7
    c = generate(kind, seed=8)
    assert not np.array_equal(a.heights, c.heights)
    # The generator itself, from a fresh Generator with the same seed, gives the same bytes.
    spec = get_kind(kind)
    cfg = spec.config_type()
    d = spec.generate(cfg, np.random.default_rng(7))
    assert d.heights.tobytes() == a.heights.tobytes()
    assert cfg == spec.config_type()  # the config was not touched


@pytest.mark.parametrize("kind", KINDS)
def test_default_terrain_is_10_by_10_m_float32_finite(kind: str) -> None:
    t = generate(kind, seed=0)
    assert isinstance(t, Terrain) and t.kind == kind
    assert t.heights.dtype == np.float32 and np.all(np.isfinite(t.heights))
    assert t.cell_size == 0.05 and t.shape == (200, 200)
    assert t.size == pytest.approx((10.0, 10.0))


@pytest.mark.parametrize("kind", KINDS)
def test_params_are_json_serialisable(kind: str) -> None:
    t = generate(kind, seed=1)
    assert t.params  # the drawn parameters are recorded
    assert json.loads(json.dumps(t.params, allow_nan=False)) == t.params


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("difficulty", [0.0, 1.0])
def test_difficulty_ends_work(kind: str, difficulty: float) -> None:
    cfg = make_config(kind, difficulty=difficulty)
    assert type(cfg) is get_kind(kind).config_type
    t = generate(kind, seed=2, difficulty=difficulty)
    assert t.shape == (200, 200) and np.all(np.isfinite(t.heights))
    again = generate(kind, seed=2, difficulty=difficulty)
    assert t.heights.tobytes() == again.heights.tobytes()


@pytest.mark.parametrize("kind", KINDS)
def test_generators_leave_global_numpy_random_alone(kind: str) -> None:
    # If a generator drew from the legacy global RNG, the next global draw would change.
    np.random.seed(1234)  # noqa: NPY002
    expected = np.random.random_sample(4)  # noqa: NPY002
    np.random.seed(1234)  # noqa: NPY002
    generate(kind, seed=3)
    assert np.array_equal(np.random.random_sample(4), expected)  # noqa: NPY002


@pytest.mark.parametrize("kind", KINDS)
def test_configs_are_frozen_and_keyword_only(kind: str) -> None:
    cfg_type = get_kind(kind).config_type
    cfg = cfg_type()
    fields = dataclasses.fields(cfg)
    assert fields and all(f.kw_only for f in fields)
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(cfg, fields[0].name, getattr(cfg, fields[0].name))
    with pytest.raises(ValueError, match="unknown parameter"):
        generate(kind, seed=0, no_such_field=1)


def test_bad_seed_and_difficulty_name_themselves() -> None:
    with pytest.raises(ValueError, match="seed must be a whole number >= 0, got -1"):
        generate("stairs", seed=-1)
    with pytest.raises(ValueError, match=r"seed must be a whole number >= 0, got 1\.5"):
        generate("stairs", seed=1.5)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"difficulty must be a number in \[0, 1\], got 'hard'"):
        generate("ramp", seed=0, difficulty="hard")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"difficulty must be a number in \[0, 1\], got -0.5"):
        make_config("wfc", difficulty=-0.5)
    assert generate("stairs", seed=np.int64(3)).seed == 3
