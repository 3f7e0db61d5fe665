"""Terrain -> MuJoCo hfield: the compiled model reproduces the heights; contact is right."""

import mujoco
import numpy as np
import pytest

from vamos_sim.terrain import Terrain
from vamos_sim.terrain._mujoco import heights_from_model, to_mjspec


def _step_terrain() -> Terrain:
    h = np.zeros((40, 40), dtype=np.float32)
    h[:, 20:] = 0.15  # a 0.15 m step at x = 1.0 m
    return Terrain(h + 0.3, 0.05)


def test_hfield_round_trip() -> None:
    rng = np.random.default_rng(0)
    t = Terrain(rng.uniform(-0.5, 2.0, size=(31, 47)), 0.1)
    model = to_mjspec(t).compile()
    back = heights_from_model(model)
    # float32 storage of normalised data: error ~ 2.5 m * 6e-8.
    np.testing.assert_allclose(back, t.heights, atol=1e-5)


def test_flat_terrain_compiles() -> None:
    model = to_mjspec(Terrain(np.full((5, 5), 0.2), 0.5)).compile()
    np.testing.assert_allclose(heights_from_model(model), 0.2, atol=1e-6)


def _add_ball(spec: mujoco.MjSpec, pos: list[float]) -> None:
    """A free 1 kg sphere of radius 0.05 m at ``pos`` (metres, world frame)."""
    body = spec.worldbody.add_body()
    body.pos = pos
    body.add_freejoint()
    ball = body.add_geom()
    ball.type = mujoco.mjtGeom.mjGEOM_SPHERE
    ball.size = [0.05, 0, 0]
    ball.mass = 1.0


@pytest.mark.parametrize(("x", "expected"), [(0.5, 0.3), (1.6, 0.45)])
def test_sphere_rests_at_terrain_height(x: float, expected: float) -> None:
    t = _step_terrain()
    spec = to_mjspec(t)
    _add_ball(spec, [x, 1.0, 1.0])
    model = spec.compile()
    data = mujoco.MjData(model)
    for _ in range(1500):
        mujoco.mj_step(model, data)
    assert data.qpos[2] - 0.05 == pytest.approx(expected, abs=0.005)
    assert data.qpos[2] - 0.05 == pytest.approx(t.height_at([x, 1.0]), abs=0.005)


@pytest.mark.parametrize("kind", ["stairs", "ramp", "wfc", "mounds", "irregular_stairs"])
def test_generated_terrain_round_trip(kind: str) -> None:
    from vamos_sim.terrain import generate

    t = generate(kind, seed=11)
    back = heights_from_model(to_mjspec(t).compile())
    # float32 normalised data: the error is ~ the elevation range * 2**-24, well under 1 um.
    span = float(t.heights.max() - t.heights.min())
    np.testing.assert_allclose(back, t.heights, atol=max(span, 1e-3) * 2.0**-22)


def test_spheres_rest_on_a_generated_staircase_at_its_heights() -> None:
    from vamos_sim.terrain import generate

    t = generate(
        "stairs", seed=5, direction="+x"
    )  # rise drawn from U(0.05, 0.15) m, 0.4 m treads from x = 2 m
    rise = t.params["step_rise"]
    # Bottom flat, the middle of treads 1, 5 and 15, and the top flat.
    xs = [1.0, 2.2, 3.8, 7.8, 9.0]
    spec = to_mjspec(t)
    for i, x in enumerate(xs):
        _add_ball(spec, [x, 1.0 + 2.0 * i, float(t.height_at([x, 1.0])) + 0.3])
    model = spec.compile()
    data = mujoco.MjData(model)
    for _ in range(1500):
        mujoco.mj_step(model, data)
    rest = data.qpos.reshape(len(xs), 7)[:, 2] - 0.05
    expected = [0.0, rise, 5 * rise, 15 * rise, 16 * rise]
    np.testing.assert_allclose(rest, expected, atol=0.005)
    np.testing.assert_allclose(rest, t.height_at([[x, 1.0] for x in xs]), atol=0.005)
    assert np.abs(data.qvel).max() < 1e-2  # at rest
