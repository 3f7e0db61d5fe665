"""Terrains: procedural generators -> height grids -> MuJoCo heightfields and meshes.

Public API::

    Terrain                      the height-grid type
    cell_grid(size_x, size_y, h) cell-centre coordinates (X, Y) of a hand-built grid
    generate(kind, seed=...)     one terrain from a registered generator
    kinds(), get_kind(name)      the registry (the paper's five, then the feature kinds)
    PAPER_KINDS                  the paper's five kinds: a set's default
    StairsConfig, RampConfig,    generator configs (frozen; pass overrides to generate())
    WfcConfig, MoundsConfig,
    IrregularStairsConfig,
    StepsConfig, DitchesConfig,  the feature kinds of the affordance_mix preset: isolated
    WallsConfig, BoxesConfig,    steps and kerbs, ditches, walls with gaps, boxes, clutter
    ClutterConfig
    add_hfield, to_mjspec        terrain -> MuJoCo heightfield (MjSpec)
    to_mesh, export_mesh         terrain -> trimesh.Trimesh / .obj .ply .stl
    save_preview,                PNG previews (hillshade, cast shadows, contours)
    save_contact_sheet
    generate_set, load_set,      terrain sets on disk (sharded, resumable, lazy, one writer
    regenerate, TerrainSetConfig at a time: TerrainSetBusy)
    preset_config(name, out=...) a TerrainSetConfig from a preset (terrains/*.json)
"""

from vamos_sim._lock import TerrainSetBusy
from vamos_sim.terrain._mesh import export_mesh, to_mesh
from vamos_sim.terrain._mujoco import add_hfield, heights_from_model, hfield_layout, to_mjspec
from vamos_sim.terrain._preview import save_contact_sheet, save_preview
from vamos_sim.terrain._registry import (
    PAPER_KINDS,
    TerrainKind,
    generate,
    get_kind,
    kinds,
    make_config,
    register,
)
from vamos_sim.terrain._set_load import TerrainSet, load_set, read_manifest, regenerate
from vamos_sim.terrain._sets import TerrainSetConfig, generate_set, preset_config, terrain_seed
from vamos_sim.terrain._terrain import Terrain, cell_grid

# The generator modules register their kinds on import, so this order is the order of kinds():
# stairs, ramp, wfc, mounds, irregular_stairs, then steps, ditches, walls, boxes, clutter.
# Keep isort away from it.
# isort: off
from vamos_sim.terrain._stairs_ramp import RampConfig, StairsConfig

from vamos_sim.terrain._wfc import WfcConfig
from vamos_sim.terrain._mounds import IrregularStairsConfig, MoundsConfig
from vamos_sim.terrain._lines import DitchesConfig, StepsConfig, WallsConfig
from vamos_sim.terrain._objects import BoxesConfig, ClutterConfig
# isort: on

__all__ = [
    "PAPER_KINDS",
    "BoxesConfig",
    "ClutterConfig",
    "DitchesConfig",
    "IrregularStairsConfig",
    "MoundsConfig",
    "RampConfig",
    "StairsConfig",
    "StepsConfig",
    "Terrain",
    "TerrainKind",
    "TerrainSet",
    "TerrainSetBusy",
    "TerrainSetConfig",
    "WallsConfig",
    "WfcConfig",
    "add_hfield",
    "cell_grid",
    "export_mesh",
    "generate",
    "generate_set",
    "get_kind",
    "heights_from_model",
    "hfield_layout",
    "kinds",
    "load_set",
    "make_config",
    "preset_config",
    "read_manifest",
    "regenerate",
    "register",
    "save_contact_sheet",
    "save_preview",
    "terrain_seed",
    "to_mesh",
    "to_mjspec",
]
