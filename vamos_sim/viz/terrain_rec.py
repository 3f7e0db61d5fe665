"""One terrain in rerun: ``vamos-sim terrains show DIR --index I --rerun`` / ``--rerun-save``.

Entities::

    world/terrain                          Mesh3D coloured by height (static)
    world/affordance/heading_DDD           with ``affordance``: the model's dense map for each
                                           of the 8 heading bins (Image, +y up)
    world/affordance/min_over_headings     and the minimum over headings draped over the terrain
"""

from __future__ import annotations

from typing import Any

from vamos_sim.terrain import Terrain
from vamos_sim.viz._scene import log_affordance_layers, log_terrain, set_up_world


def blueprint(with_affordance: bool) -> Any:
    """The 3D terrain; with ``with_affordance``, a grid of the 8 heading layers beside it."""
    import rerun.blueprint as rrb

    view3d = rrb.Spatial3DView(origin="world", name="terrain")
    if not with_affordance:
        return rrb.Blueprint(view3d, collapse_panels=True)
    grid = rrb.Grid(
        *(
            rrb.Spatial2DView(origin=f"world/affordance/heading_{d:03d}", name=f"{d} deg")
            for d in range(0, 360, 45)
        ),
        name="affordance per heading",
    )
    return rrb.Blueprint(rrb.Horizontal(view3d, grid, column_shares=[3, 2]), collapse_panels=True)


def record_terrain(
    rec: Any, terrain: Terrain, *, affordance: str | None = None, cell_m: float = 0.1
) -> set[str]:
    """Log ``terrain`` (module docstring); returns the entity paths logged."""
    set_up_world(rec)
    log_terrain(rec, "world/terrain", terrain)
    names = {"world/terrain"}
    if affordance is not None:
        from vamos_sim import affordance as aff
        from vamos_sim.affordance.maps import resample

        model = aff.load(affordance)
        coarse = resample(terrain, cell_m)
        maps = model.dense(coarse.heights, coarse.cell_size)
        names.update(
            log_affordance_layers(
                rec,
                "world/affordance",
                maps,
                [b * 360 / len(maps) for b in range(len(maps))],
                terrain=coarse,
            )
        )
        names.add("world/affordance/min_over_headings")
    return names
