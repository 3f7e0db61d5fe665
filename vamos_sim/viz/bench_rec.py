"""Closed-loop runs in rerun: ``vamos-sim bench --rerun`` / ``--rerun-save FILE.rrd``.

:class:`BenchRecorder` is a ``vamos_sim.nav.runner.RunObserver``: inside
``nav.runner.observe(recorder)`` every batch of runs is recorded. Entities, under
``world/<scenario>_<robot>`` (``S`` below; its origin is the scene's terrain frame)::

    S/terrain                         Mesh3D, coloured by height (static)
    S/affordance/heading_DDD          Image per heading bin: the robot's dense affordance map of
                                      the whole scene (static); S/affordance/min_over_headings
                                      drapes the minimum over the terrain in 3D
    S/goal                            Points3D (static)
    S/<mode>/run_NN/base              Points3D, the base every 0.5 s (timeline ``time``, s)
    S/<mode>/run_NN/path              LineStrips3D at the end: the whole path, coloured by the
                                      run's outcome (goal / timeout / fall / stuck), labelled
    S/<mode>/run_NN/candidates        LineStrips3D per planning step: every scored candidate,
                                      coloured by its affordance score, labelled "route 0.87"
    S/<mode>/run_NN/chosen            LineStrips3D per planning step: the one taken
    S/<mode>/run_NN/camera            Transform3D + Pinhole of the robot's camera per planning
                                      step; camera/image (a ray-cast view of the ground, first
                                      ``camera_runs`` runs of each mode), camera/goal,
                                      camera/candidates (pixel paths)
    S/<mode>/run_NN/scores            Scalars: the chosen candidate's score (timeline ``time``)

``<mode>`` is ``with`` or ``without`` (modulation). Runs of one batch share the ``time``
timeline (each run's own clock, settle phases excluded).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vamos_sim.nav.runner import PlanStep, RunResult, Selection
from vamos_sim.nav.scenarios import Scenario
from vamos_sim.viz._scene import (
    CAUSE_COLOURS,
    CHOSEN_COLOUR,
    GOAL_COLOUR,
    ground_view,
    lift,
    log_affordance_layers,
    log_camera,
    log_terrain,
    score_colours,
    set_up_world,
)

log = logging.getLogger(__name__)

TIMELINE = "time"
"""The timeline of closed-loop runs: seconds of each run's own clock."""


def blueprint(scenes: Sequence[str] = ()) -> Any:
    """The layout a bench recording opens on: the 3D scene, the camera of the first run with
    modulation, the affordance layers and the chosen candidates' scores over time, for the first
    of ``scenes`` (entity paths from :func:`scene_entity`)."""
    import rerun.blueprint as rrb

    first = scenes[0] if scenes else None
    views: list[Any] = [rrb.Spatial3DView(origin="world", name="scene")]
    side: list[Any] = []
    if first is not None:
        side.append(rrb.Spatial2DView(origin=f"{first}/with/run_00/camera", name="camera (with)"))
        side.append(
            rrb.Grid(
                *(
                    rrb.Spatial2DView(origin=f"{first}/affordance/heading_{d:03d}", name=f"{d} deg")
                    for d in range(0, 360, 45)
                ),
                name="affordance per heading",
            )
        )
    side.append(rrb.TimeSeriesView(origin="world", name="chosen score", contents="+ /**/scores"))
    views.append(rrb.Vertical(*side))
    return rrb.Blueprint(rrb.Horizontal(*views, column_shares=[3, 2]), collapse_panels=True)


def scene_entity(scenario: str, robot: str) -> str:
    """The entity path of one (scenario, robot) batch: ``world/<scenario>_<robot>``."""
    return f"world/{scenario}_{robot}".replace("-", "_")


class BenchRecorder:
    """Records closed-loop batches (module docstring) to ``rec`` (a rerun RecordingStream).

    affordance: robot -> model directory for the per-heading maps (default: the shipped one;
    a robot without one gets no map layers). camera_runs: runs per mode whose camera image is
    ray-cast and logged (each costs about 50 ms per planning step)."""

    def __init__(
        self,
        rec: Any,
        *,
        affordance: dict[str, str] | None = None,
        camera_runs: int = 2,
        map_cell_m: float = 0.1,
    ) -> None:
        self.rec = rec
        self.affordance = affordance or {}
        self.camera_runs = camera_runs
        self.map_cell_m = map_cell_m
        self.entities: set[str] = set()
        self._scene: Scenario | None = None
        self._robot = ""
        self._jobs: list[tuple[Selection, int]] = []
        self._root = "world"
        set_up_world(rec)

    def _log(self, entity: str, archetype: Any, *, static: bool = False) -> None:
        self.rec.log(entity, archetype, static=static)
        self.entities.add(entity)

    def _run(self, k: int) -> str:
        mode, i = self._jobs[k]
        return f"{self._root}/{mode}/run_{i:02d}"

    # RunObserver ----------------------------------------------------------------------------
    def start(self, scenario: Scenario, robot: str, jobs: Sequence[tuple[Selection, int]]) -> None:
        """Log the scene: terrain, goal, the robot's affordance layers."""
        import rerun as rr

        self._scene, self._robot, self._jobs = scenario, robot, list(jobs)
        self._root = scene_entity(scenario.name, robot)
        t = scenario.terrain
        log_terrain(self.rec, f"{self._root}/terrain", t)
        self.entities.add(f"{self._root}/terrain")
        goals = np.array([*scenario.waypoints, scenario.goal], dtype=np.float64)
        self._log(
            f"{self._root}/goal",
            rr.Points3D(lift(t, goals, 0.3), radii=0.15, colors=[GOAL_COLOUR], labels=["goal"]),
            static=True,
        )
        self._affordance_layers(t, robot)

    def _affordance_layers(self, terrain: Any, robot: str) -> None:
        from vamos_sim import affordance as aff
        from vamos_sim.affordance.maps import resample

        try:
            model = aff.load(self.affordance.get(robot, robot))
        except (FileNotFoundError, ValueError) as e:
            log.warning("rerun: no affordance layers for %s (%s)", robot, e)
            return
        coarse = resample(terrain, self.map_cell_m)
        maps = model.dense(coarse.heights, coarse.cell_size)
        names = log_affordance_layers(
            self.rec,
            f"{self._root}/affordance",
            maps,
            [b * 360 / len(maps) for b in range(len(maps))],
            terrain=coarse,
        )
        self.entities.update([*names, f"{self._root}/affordance/min_over_headings"])

    def pose(self, k: int, t: float, qpos: NDArray[np.float64]) -> None:
        """The base of job ``k`` at run time ``t``."""
        import rerun as rr

        self.rec.set_time(TIMELINE, duration=t)
        self._log(f"{self._run(k)}/base", rr.Points3D([qpos[:3]], radii=0.12))

    def plan(self, k: int, t: float, step: PlanStep) -> None:
        """Candidates with scores, the chosen one, the camera view with goal and paths."""
        import rerun as rr

        assert self._scene is not None
        terrain = self._scene.terrain
        run = self._run(k)
        self.rec.set_time(TIMELINE, duration=t)
        scored = [step.labels[i] for i in step.keep]
        self._log(
            f"{run}/candidates",
            rr.LineStrips3D(
                [lift(terrain, c) for c in step.candidates],
                colors=score_colours(step.scores),
                labels=[f"{lab} {s:.2f}" for lab, s in zip(scored, step.scores, strict=True)],
                radii=0.03,
            ),
        )
        self._log(
            f"{run}/chosen",
            rr.LineStrips3D(
                [lift(terrain, step.candidates[step.chosen], 0.08)],
                colors=[CHOSEN_COLOUR],
                labels=[f"chosen: {scored[step.chosen]} {step.scores[step.chosen]:.2f}"],
                radii=0.06,
            ),
        )
        self._log(f"{run}/scores", rr.Scalars(float(step.scores[step.chosen])))
        # Pixel paths: scored ones by score, the chosen one thick, unscored grey.
        score_of = dict(zip(step.keep, step.scores, strict=True))
        chosen_px = step.keep[step.chosen]
        colours, radii, labels = [], [], []
        for i, lab in enumerate(step.labels):
            if i in score_of:
                rgb = score_colours(np.array([score_of[i]]))[0]
                colours.append((int(rgb[0]), int(rgb[1]), int(rgb[2])))
                labels.append(f"{lab} {score_of[i]:.2f}" + (" (chosen)" if i == chosen_px else ""))
            else:
                colours.append((128, 128, 128))
                labels.append(f"{lab} (not on the ground)")
            radii.append(3.0 if i == chosen_px else 1.5)
        _, i_run = self._jobs[k]
        image = (
            ground_view(step.view.rig, step.view.pose, terrain)
            if i_run < self.camera_runs
            else None
        )
        log_camera(
            self.rec,
            f"{run}/camera",
            step.view.rig,
            step.view.pose,
            image=image,
            goal_pixel=step.view.goal_pixel,
            pixel_paths=step.pixel_paths,
            labels=labels,
            colours=colours,
            radii=radii,
        )
        self.entities.update(
            [f"{run}/camera", f"{run}/camera/goal", f"{run}/camera/candidates"]
            + ([f"{run}/camera/image"] if image is not None else [])
        )

    def end(self, results: Sequence[RunResult]) -> None:
        """Each run's whole path, coloured by its outcome."""
        import rerun as rr

        assert self._scene is not None
        terrain = self._scene.terrain
        for k, r in enumerate(results):
            if len(r.path) < 2:
                continue
            self.rec.set_time(TIMELINE, duration=r.time_s)
            self._log(
                f"{self._run(k)}/path",
                rr.LineStrips3D(
                    [lift(terrain, np.asarray(r.path), 0.04)],
                    colors=[CAUSE_COLOURS.get(r.cause, CAUSE_COLOURS["running"])],
                    labels=[f"run {r.run} ({r.mode}): {r.cause}, {r.time_s:.0f} s, {r.choice}"],
                    radii=0.04,
                ),
            )
