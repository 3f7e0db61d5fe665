"""Dense affordance maps of a scene and the paper's side-by-side figure (scene | Spot | Hound).

``vamos-sim affordance-map --robot spot hound --terrain stairs_ramp --out map.png`` computes,
for each model, the affordance at every cell for each of the 8 heading bins
(``AffordanceModel.dense``), reduces them over headings (minimum: "safe whichever way it
faces"; or mean), and draws one column per model next to the scene geometry: top row the
reduction, bottom row heading +x. The maps themselves go to ``map.npz`` beside the PNG
(``affordance_<robot>`` (8, rows, cols), ``headings`` (8,) radians, ``heights``, ``cell_size``).

``--terrain`` is a hand-built scene (:data:`SCENES`: the paper's cross-embodiment scene, stairs
and a ramp side by side up to one elevated floor, and simpler ones), a generator kind
(``stairs``, ``mounds``, ... with ``--seed``) or a terrain-set directory (with ``--index``).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from vamos_sim.affordance._dense import HEADING_BINS
from vamos_sim.affordance._model import AffordanceModel, load
from vamos_sim.outputs import atomic_path
from vamos_sim.robots import BUILTIN_ROBOTS, robots
from vamos_sim.terrain import Terrain, cell_grid, generate, kinds, load_set

log = logging.getLogger(__name__)


def stairs_ramp_scene(
    rise_m: float = 0.12, run_m: float = 0.4, ramp_slope: float = 0.15, cell: float = 0.05
) -> Terrain:
    """The paper's cross-embodiment scene: 10 m x 8 m, flat for x < 2 m, then for y < 4 m six
    stairs (``rise_m`` / ``run_m``) and for y >= 4 m a ramp of ``ramp_slope`` (rise per metre),
    both up to one elevated floor six steps high (0.72 m by default)."""
    x, y = cell_grid(10.0, 8.0, cell)
    top = 6 * rise_m
    s = np.clip(x - 2.0, 0.0, 6 * run_m)
    stairs = np.minimum(np.ceil(s / run_m - 1e-9), 6) * rise_m
    ramp = np.minimum((x - 2.0).clip(0.0) * ramp_slope, top)
    return Terrain(
        heights=np.where(y < 4.0, stairs, ramp).astype(np.float32),
        cell_size=cell,
        kind="stairs_ramp",
    )


def wall_scene(height_m: float = 0.6, cell: float = 0.05) -> Terrain:
    """8 m x 6 m flat ground with a wall ``height_m`` tall, 0.3 m thick, across x = 4 m."""
    x, _ = cell_grid(8.0, 6.0, cell)
    return Terrain(
        heights=np.where(np.abs(x - 4.15) < 0.15, height_m, 0.0).astype(np.float32),
        cell_size=cell,
        kind="wall",
    )


def flat_scene(cell: float = 0.05) -> Terrain:
    """8 m x 6 m of flat ground."""
    return Terrain(
        heights=np.zeros((round(6.0 / cell), round(8.0 / cell)), np.float32),
        cell_size=cell,
        kind="flat",
    )


SCENES: dict[str, Callable[[], Terrain]] = {
    "stairs_ramp": stairs_ramp_scene,
    "wall": wall_scene,
    "flat": flat_scene,
}
"""Hand-built scenes by name."""


def resolve_terrain(terrain: str, *, seed: int = 0, index: int = 0) -> Terrain:
    """A scene name, a generator kind or a terrain-set directory -> the terrain (module doc).
    A ``seed`` other than 0 is for a kind alone, an ``index`` other than 0 for a set alone:
    given with another ``terrain`` it would do nothing, so it is a ``ValueError``."""
    p = Path(terrain)
    what = (
        "a scene"
        if terrain in SCENES
        else "a generator kind"
        if terrain in kinds()
        else "a terrain-set directory"
        if p.is_dir()
        else None
    )
    if seed != 0 and what not in (None, "a generator kind"):
        raise ValueError(
            f"--seed {seed} is for a generator kind, and --terrain {terrain!r} is {what}; "
            "drop --seed" + (" (give --index I for a terrain of the set)" if p.is_dir() else "")
        )
    if index != 0 and what not in (None, "a terrain-set directory"):
        raise ValueError(
            f"--index {index} is for a terrain-set directory, and --terrain {terrain!r} is "
            f"{what}; drop --index" + (" (give --seed S instead)" if terrain in kinds() else "")
        )
    if terrain in SCENES:
        return SCENES[terrain]()
    if terrain in kinds():
        return generate(terrain, seed=seed)
    if p.is_dir():
        ts = load_set(p)
        if not 0 <= index < len(ts):
            raise IndexError(
                f"--index {index} is outside the terrain set {terrain!r} (0..{len(ts) - 1})."
            )
        return ts[index]
    raise ValueError(
        f"--terrain {terrain!r} is neither a scene ({', '.join(SCENES)}), a generator kind "
        f"({', '.join(kinds())}) nor a terrain-set directory."
    )


def resample(terrain: Terrain, cell: float) -> Terrain:
    """The terrain on ``cell``-metre cells (bilinear at the new cell centres, same extent)."""
    if abs(cell - terrain.cell_size) < 1e-12:
        return terrain
    sx, sy = terrain.size
    x, y = cell_grid(sx, sy, cell)
    h = terrain.height_at(np.stack([x, y], axis=-1)).astype(np.float32)
    return Terrain(
        heights=h, cell_size=cell, kind=terrain.kind, params=terrain.params, seed=terrain.seed
    )


def reduce_headings(maps: NDArray[np.float32], how: Literal["min", "mean"]) -> NDArray[np.float32]:
    """(H, rows, cols) -> (rows, cols), the minimum or the mean over headings."""
    out: NDArray[np.float32] = maps.min(axis=0) if how == "min" else maps.mean(axis=0)
    return out


def save_figure(
    path: Path,
    terrain: Terrain,
    maps: Mapping[str, NDArray[np.float32] | None],
    how: Literal["min", "mean"],
    *,
    missing: Mapping[str, str] | None = None,
    dpi: int = 110,
) -> None:
    """The side-by-side figure: scene geometry | one column per model (module doc). A model
    whose map is None gets a grey panel with ``missing[name]`` (why it is absent) instead."""
    import textwrap

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = 1 + len(maps)
    fig, axes = plt.subplots(2, n, figsize=(3.6 * n, 6.4), squeeze=False, constrained_layout=True)
    sx, sy = terrain.size
    ext = (0.0, sx, 0.0, sy)
    im = axes[0, 0].imshow(terrain.heights, origin="lower", extent=ext, cmap="terrain")
    axes[0, 0].set_title(f"scene: {terrain.kind} (height, m)")
    fig.colorbar(im, ax=axes[0, 0], shrink=0.8)
    gy, gx = np.gradient(terrain.heights.astype(np.float64), terrain.cell_size)
    im = axes[1, 0].imshow(np.hypot(gx, gy), origin="lower", extent=ext, cmap="magma", vmax=1.0)
    axes[1, 0].set_title("slope (rise per metre)")
    fig.colorbar(im, ax=axes[1, 0], shrink=0.8)
    for ax in axes[:, 0]:
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    for j, (name, m) in enumerate(maps.items(), start=1):
        label = Path(name).name
        if m is None:
            for ax in axes[:, j]:
                ax.set_xticks([])
                ax.set_yticks([])
                ax.set_facecolor("0.93")
            axes[0, j].set_title(f"{label}: no model")
            why = "\n".join(textwrap.wrap((missing or {}).get(name, "not loaded"), 34))
            axes[0, j].text(
                0.5, 0.5, why, ha="center", va="center", fontsize=8, transform=axes[0, j].transAxes
            )
            continue
        for i, (img, title) in enumerate(
            [
                (reduce_headings(m, how), f"{label}: {how} over 8 headings"),
                (m[0], f"{label}: heading +x"),
            ]
        ):
            im = axes[i, j].imshow(
                img, origin="lower", extent=ext, cmap="RdYlGn", vmin=0.0, vmax=1.0
            )
            axes[i, j].set_title(title)
            axes[i, j].set_xlabel("x (m)")
            axes[i, j].set_ylabel("y (m)")
            fig.colorbar(im, ax=axes[i, j], shrink=0.8)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    plt.close(fig)


@dataclass(frozen=True)
class AffordanceMapConfig:
    """``vamos-sim affordance-map``: dense affordance maps of one scene, side by side."""

    out: Path
    """PNG to write (the maps go to the same name with ``.npz``)."""
    robot: tuple[str, ...] = BUILTIN_ROBOTS
    """Models to compare: registered robots' names (the model each ships; ``vamos-sim robots
    list``) or model directories (``vamos-sim train-affordance --out``)."""
    terrain: str = "stairs_ramp"
    """A scene (stairs_ramp, wall, flat), a generator kind, or a terrain-set directory."""
    seed: int = 0
    """Generator seed (when ``terrain`` is a kind)."""
    index: int = 0
    """Terrain index (when ``terrain`` is a terrain-set directory)."""
    cell_size: float = 0.1
    """Cell size of the dense maps, metres (the scene is resampled to it)."""
    reduce: Literal["min", "mean"] = "min"
    """How the 8 headings are reduced in the top row."""


def write_affordance_map(cfg: AffordanceMapConfig) -> Path:
    """Compute the dense maps and write the figure (``cfg.out``) and the ``.npz`` beside it;
    returns the ``.npz``'s path."""
    if cfg.out.suffix.lower() != ".png":
        raise ValueError(f"--out {str(cfg.out)!r} must end in .png (the figure).")
    if not cfg.robot:
        raise ValueError(
            f"--robot needs at least one model ({', '.join(robots())} or a model directory)."
        )
    if not (np.isfinite(cfg.cell_size) and cfg.cell_size > 0):
        raise ValueError(f"--cell-size must be a positive number of metres, got {cfg.cell_size}.")
    models: dict[str, AffordanceModel] = {r: load(r) for r in cfg.robot}
    terrain = resample(resolve_terrain(cfg.terrain, seed=cfg.seed, index=cfg.index), cfg.cell_size)
    maps = {}
    for name, model in models.items():
        maps[f"{model.robot}" if name in robots() else name] = model.dense(
            terrain.heights, terrain.cell_size
        )
        log.info("%s: dense map %s", name, maps[list(maps)[-1]].shape)
    cfg.out.parent.mkdir(parents=True, exist_ok=True)
    save_figure(cfg.out, terrain, maps, cfg.reduce)
    with atomic_path(cfg.out.with_suffix(".npz")) as tmp, open(tmp, "wb") as f:
        savez: Any = np.savez_compressed  # numpy's stub types **kwds as its own options
        savez(
            f,
            headings=HEADING_BINS,
            heights=terrain.heights,
            cell_size=np.float64(terrain.cell_size),
            **{f"affordance_{Path(k).name}": v for k, v in maps.items()},
        )
    return cfg.out.with_suffix(".npz")
