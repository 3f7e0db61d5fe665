"""Test-session setup shared by every test module."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from vamos_sim.logs import route_mujoco_warnings

# MuJoCo's warnings (diverging test rollouts) go to the ``mujoco`` logger, which pytest captures,
# as the CLI does; otherwise MuJoCo appends them to ./MUJOCO_LOG.TXT in the checkout.
route_mujoco_warnings()


@pytest.fixture(scope="module")
def tiny_set(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A one-terrain set (a ramp), made once per module: the commands' CLI tests' --terrains."""
    from vamos_sim.terrain import TerrainSetConfig, generate_set

    out = tmp_path_factory.mktemp("tiny") / "set"
    generate_set(TerrainSetConfig(out=out, count=1, kinds=("ramp",), workers=1, progress=False))
    assert json.loads((out / "manifest.json").read_text())["complete"]
    return out
