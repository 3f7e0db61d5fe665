"""MJX compiles once per robot, not per terrain: no stepping here (no compile), just the key.

``vamos_sim/sim/_mjx.py`` passes the MJX model to one jitted program as an argument, so JAX's
cache key is the model's static structure. Two terrains of different kinds (different elevation
ranges, different model names) must give the same structure for both robots, and the canonical
heightfield must be the same surface, metres for metres (float32 rounding: < 1e-6 m).
"""

from __future__ import annotations

import numpy as np
import pytest

jax = pytest.importorskip("jax", reason="the mjx extra: pip install -e '.[mjx]'")

from vamos_sim.robots import get_robot  # noqa: E402
from vamos_sim.sim import build_scene  # noqa: E402
from vamos_sim.sim._mjx import MjxBackend  # noqa: E402
from vamos_sim.terrain import generate  # noqa: E402


@pytest.mark.mjx
@pytest.mark.parametrize("robot", ["hound", "spot"])
def test_terrains_of_one_robot_share_one_compiled_program(robot: str) -> None:
    spec = get_robot(robot)
    trees, spans = [], []
    for kind, seed in (("mounds", 1), ("wfc", 3)):
        model = build_scene(generate(kind, seed=seed, cell_size=0.1), spec)
        mx = MjxBackend(model, max_batch=2)._mx
        trees.append(jax.tree_util.tree_structure(mx))
        spans.append(float(model.hfield_size[0, 2]))
        n = int(model.hfield_nrow[0] * model.hfield_ncol[0])
        true = np.asarray(model.hfield_data[:n], np.float64) * model.hfield_size[0, 2]
        canon = np.asarray(mx.hfield_data[:n], np.float64) * mx.hfield_size[0, 2]
        np.testing.assert_allclose(canon, true, atol=1e-6)
    assert spans[0] != spans[1]  # the raw models would be two cache keys
    assert trees[0] == trees[1]
