"""Acceptance scenes for Spot controllers, measured through ``label_rollouts`` (issue [policy]).

Each scene is a 10 m x 10 m terrain (0.05 m cells) with a start region and a heading rule;
every rollout is ``label_rollouts(spec, ...)`` (settle phase, 1 m/s, 3 s, the paper's
terminations) with the Spot spec's controller replaced by the one under test
(``dataclasses.replace(spec, make_controller=...)``), so the learned policy and the trot go
through the same code in the same run.

Reported per scene: ``success`` (the label: no fall, no wall termination, horizon reached; over
the labelled rollouts, i.e. without ``off_map`` and ``invalid`` ones),
``success_eval`` (``success`` and at least half the commanded 3 m covered along the command),
the cause counts, and the velocity-tracking error ``|mean planar velocity - command|`` (m/s)
over the rollouts that reached the horizon.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vamos_sim.locomotion.tiles import rolling_tile
from vamos_sim.robots import get_robot
from vamos_sim.terrain import Terrain, generate

log = logging.getLogger(__name__)

#: Edge of every evaluation terrain, metres, and its cell.
SIZE_M, CELL_M = 10.0, 0.05


@dataclass(frozen=True, kw_only=True)
class Scene:
    """A terrain and how starts are drawn on it."""

    name: str
    """Row name in the report."""
    terrain: Callable[[int], Terrain]
    """seed -> terrain."""
    x: tuple[float, float]
    """Start x range, metres."""
    y: tuple[float, float] = (2.0, 8.0)
    """Start y range, metres (any-heading scenes keep 3.9 m from the edges: 3 s at up to
    1.2 m/s stays on the map, which ends ``LabelConfig.off_map_margin_m`` = 0.6 m early)."""
    heading: float | None = None
    """Mean heading (rad; the spread is +-0.5 rad), or None for uniformly random."""


def _flat(seed: int) -> Terrain:
    return Terrain(np.zeros((200, 200), np.float32), CELL_M, kind="flat")


def _stairs(rise: float) -> Callable[[int], Terrain]:
    def make(seed: int) -> Terrain:
        return generate("stairs", seed=seed, step_rise=(rise, rise))

    return make


def _ramp(slope: float) -> Callable[[int], Terrain]:
    def make(seed: int) -> Terrain:
        return generate("ramp", seed=seed, slope=(slope, slope))

    return make


def _rolling(seed: int) -> Terrain:
    # rolling_tile's steepest slope is 0.03 + 0.27 d: d = 0.815 gives 0.25.
    h = rolling_tile(0.815, 200, CELL_M, np.random.default_rng(seed))
    return Terrain(h, CELL_M, kind="rolling")


def _kind(kind: str) -> Callable[[int], Terrain]:
    def make(seed: int) -> Terrain:
        return generate(kind, seed=seed)

    return make


#: Start range of any-heading scenes, metres.
MID = (3.9, 6.1)

#: The acceptance scenes of the issue (stairs: the generator's 0.4 m treads from x = 2 m to 8 m).
SCENES: tuple[Scene, ...] = (
    Scene(name="flat", terrain=_flat, x=MID, y=MID),
    Scene(name="stairs_0.15_up", terrain=_stairs(0.15), x=(0.8, 1.2), heading=0.0),
    Scene(name="stairs_0.15_down", terrain=_stairs(0.15), x=(8.8, 9.2), heading=np.pi),
    Scene(name="stairs_0.15_on_staircase", terrain=_stairs(0.15), x=MID, y=MID),
    Scene(name="stairs_0.10_up", terrain=_stairs(0.10), x=(0.8, 1.2), heading=0.0),
    Scene(name="stairs_0.10_down", terrain=_stairs(0.10), x=(8.8, 9.2), heading=np.pi),
    Scene(name="ramp_0.3_up", terrain=_ramp(0.3), x=(0.8, 1.2), heading=0.0),
    Scene(name="ramp_0.3_down", terrain=_ramp(0.3), x=(8.8, 9.2), heading=np.pi),
    Scene(name="ramp_0.3_any", terrain=_ramp(0.3), x=MID, y=MID),
    Scene(name="rolling_0.25", terrain=_rolling, x=MID, y=MID),
    Scene(name="mounds", terrain=_kind("mounds"), x=MID, y=MID),
    Scene(name="irregular_stairs", terrain=_kind("irregular_stairs"), x=MID, y=MID),
)


def _starts(
    scene: Scene, n: int, rng: np.random.Generator
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    xy = np.column_stack([rng.uniform(*scene.x, n), rng.uniform(*scene.y, n)])
    if scene.heading is None:
        return xy, rng.uniform(-np.pi, np.pi, n)
    return xy, scene.heading + rng.uniform(-0.5, 0.5, n)


def controller_factory(name: str, policy: Path | None = None) -> Callable[[Any], Any]:
    """ "policy" (the learned policy in the folder ``policy``, default the shipped one) or
    "trot" (the perceptive trot)."""
    if name == "policy":
        from vamos_sim.robots.learned import make_policy_controller

        return lambda model: make_policy_controller(model, policy)
    if name == "trot":
        from vamos_sim.robots import make_trot_controller

        return make_trot_controller
    raise ValueError(f"unknown controller {name!r}; valid: policy, trot.")


def evaluate_scene(
    scene: Scene,
    controller: str,
    *,
    episodes: int,
    seed: int,
    terrains: int = 4,
    policy: Path | None = None,
) -> dict[str, Any]:
    """Figures of one scene: ``episodes`` rollouts over ``terrains`` seeds of its terrain
    (``policy``: the learned policy's folder, default the shipped one)."""
    from vamos_sim.data import label_rollouts

    rng = np.random.default_rng(seed)
    per = np.diff(np.linspace(0, episodes, terrains + 1).round().astype(int))
    causes: dict[str, int] = {}
    ok, ok_eval, err = 0, 0, []
    t0, physics = time.perf_counter(), 0
    spot = get_robot("spot")
    spec = dataclasses.replace(spot, make_controller=controller_factory(controller, policy))
    for t, k in enumerate(per):
        if k == 0:
            continue
        terrain = scene.terrain(seed * 100 + t)
        xy, heading = _starts(scene, int(k), rng)
        lab = label_rollouts(spec, terrain, xy, heading, seed=seed)
        physics += lab.env_steps
        for c in lab.cause:
            causes[str(c)] = causes.get(str(c), 0) + 1
        rows = np.arange(len(lab))
        last = lab.path[rows, lab.path_len - 1]
        disp = last - lab.path[:, 0]
        along = np.sum(disp * np.column_stack([np.cos(heading), np.sin(heading)]), axis=1)
        reached = lab.success
        ok += int(reached.sum())
        ok_eval += int((reached & (along >= 0.5 * lab.horizon_s * 1.0)).sum())
        vel = disp[reached] / lab.horizon_s
        err += np.linalg.norm(vel - lab.commands[reached], axis=1).tolist()
    n = int(per.sum())
    labelled = n - causes.get("off_map", 0) - causes.get("invalid", 0)
    return {
        "scene": scene.name,
        "controller": controller,
        "episodes": n,
        "labelled": labelled,
        "success": ok / max(labelled, 1),
        "success_eval": ok_eval / max(labelled, 1),
        "tracking_error_mps": float(np.mean(err)) if err else None,
        "causes": causes,
        "wall_s": round(time.perf_counter() - t0, 1),
        "physics_steps": physics,
    }


def evaluate(
    controller: str,
    *,
    episodes: int,
    seed: int = 0,
    scenes: tuple[str, ...] | None = None,
    policy: Path | None = None,
) -> dict[str, Any]:
    """Figures of every scene (or those named) for one controller (``policy``: the learned
    policy's folder, default the shipped one)."""
    rows = [
        evaluate_scene(s, controller, episodes=episodes, seed=seed, policy=policy)
        for s in SCENES
        if scenes is None or s.name in scenes
    ]
    return {"controller": controller, "episodes_per_scene": episodes, "seed": seed, "scenes": rows}


def format_table(result: dict[str, Any]) -> str:
    """A plain-text table of ``evaluate``'s result."""
    lines = [
        f"controller {result['controller']}, {result['episodes_per_scene']} rollouts per scene",
        f"{'scene':<26} {'success':>8} {'eval':>6} {'track m/s':>10} {'n':>4}  causes",
    ]
    for r in result["scenes"]:
        te = "-" if r["tracking_error_mps"] is None else f"{r['tracking_error_mps']:.3f}"
        causes = " ".join(f"{k}={v}" for k, v in sorted(r["causes"].items()))
        lines.append(
            f"{r['scene']:<26} {r['success']:>8.2f} {r['success_eval']:>6.2f} {te:>10} "
            f"{r['labelled']:>4}  {causes}"
        )
    return "\n".join(lines)
