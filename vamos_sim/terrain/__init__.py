"""Terrains: procedural generators -> height grids -> MuJoCo heightfields and meshes.

Public API::

    Terrain                      the height-grid type
    generate(kind, seed=...)     one terrain from a registered generator
    kinds(), get_kind(name)      the registry
    StairsConfig, RampConfig,    generator configs (frozen; pass overrides to generate())
    MoundsConfig, IrregularStairsConfig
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

# The generator modules register their kinds on import, so this order is the order of kinds():
# stairs, ramp, wfc, mounds, irregular_stairs. Keep isort away from it.
# isort: off
from vamos_sim.terrain._stairs_ramp import RampConfig, StairsConfig

# (wfc: import vamos_sim.terrain._wfc here, between ramp and mounds)
from vamos_sim.terrain._mounds import IrregularStairsConfig, MoundsConfig
# isort: on

__all__ = [
    "IrregularStairsConfig",
    "MoundsConfig",
    "RampConfig",
    "StairsConfig",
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
