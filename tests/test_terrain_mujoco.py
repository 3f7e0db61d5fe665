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


@pytest.mark.parametrize(("x", "expected"), [(0.5, 0.3), (1.6, 0.45)])
def test_sphere_rests_at_terrain_height(x: float, expected: float) -> None:
    t = _step_terrain()
    spec = to_mjspec(t)
    body = spec.worldbody.add_body()
    body.pos = [x, 1.0, 1.0]
    body.add_freejoint()
    ball = body.add_geom()
    ball.type = mujoco.mjtGeom.mjGEOM_SPHERE
    ball.size = [0.05, 0, 0]
    ball.mass = 1.0
    model = spec.compile()
    data = mujoco.MjData(model)
    for _ in range(1500):
        mujoco.mj_step(model, data)
    assert data.qpos[2] - 0.05 == pytest.approx(expected, abs=0.005)
    assert data.qpos[2] - 0.05 == pytest.approx(t.height_at([x, 1.0]), abs=0.005)
