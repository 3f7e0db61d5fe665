"""Terrains: procedural generators -> height grids -> MuJoCo heightfields and meshes.

Public API::

    Terrain                      the height-grid type
    generate(kind, seed=...)     one terrain from a registered generator
    kinds(), get_kind(name)      the registry
"""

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
    "generate",
    "get_kind",
    "kinds",
    "make_config",
    "register",
]
