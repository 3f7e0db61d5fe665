"""Terrains: procedural generators -> height grids -> MuJoCo heightfields and meshes.

Public API::

    Terrain                      the height-grid type
    generate(kind, seed=...)     one terrain from a registered generator
    kinds(), get_kind(name)      the registry
    StairsConfig, RampConfig,    generator configs (frozen; pass overrides to generate())
    WfcConfig, MoundsConfig,
    IrregularStairsConfig
    add_hfield, to_mjspec        terrain -> MuJoCo heightfield (MjSpec)
    to_mesh, export_mesh         terrain -> trimesh.Trimesh / .obj .ply .stl
    save_preview,                PNG previews (hillshade + contours)
    save_contact_sheet
"""

from vamos_sim.terrain._mesh import export_mesh, to_mesh
from vamos_sim.terrain._mujoco import add_hfield, heights_from_model, hfield_layout, to_mjspec
from vamos_sim.terrain._preview import save_contact_sheet, save_preview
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

from vamos_sim.terrain._wfc import WfcConfig
from vamos_sim.terrain._mounds import IrregularStairsConfig, MoundsConfig
# isort: on

__all__ = [
    "IrregularStairsConfig",
    "MoundsConfig",
    "RampConfig",
    "StairsConfig",
    "Terrain",
    "TerrainKind",
    "WfcConfig",
    "add_hfield",
    "export_mesh",
    "generate",
    "get_kind",
    "heights_from_model",
    "hfield_layout",
    "kinds",
    "make_config",
    "register",
    "save_contact_sheet",
    "save_preview",
    "to_mesh",
    "to_mjspec",
]
