"""Terrains: procedural generators -> height grids -> MuJoCo heightfields and meshes.

Public API::

    Terrain                      the height-grid type
    generate(kind, seed=...)     one terrain from a registered generator
    kinds(), get_kind(name)      the registry
    add_hfield, to_mjspec        terrain -> MuJoCo heightfield (MjSpec)
"""

from vamos_sim.terrain._mujoco import add_hfield, heights_from_model, hfield_layout, to_mjspec
from vamos_sim.terrain._registry import (
    TerrainKind,
    generate,
    get_kind,
    kinds,
    make_config,
    register,
)
from vamos_sim.terrain._terrain import Terrain

__all__ = [
    "Terrain",
    "TerrainKind",
    "add_hfield",
    "generate",
    "get_kind",
    "heights_from_model",
    "hfield_layout",
    "kinds",
    "make_config",
    "register",
    "to_mjspec",
]
