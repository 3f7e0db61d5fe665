"""A data set's rollouts in rerun: ``vamos-sim collect --rerun`` / ``--rerun-save FILE.rrd``.

A data set keeps one row per rollout (start, heading, cause), not the path (a few MB instead of
GBs). :func:`record_dataset` rolls the rows of a few terrains out again with the same code the
data set was made with (``label_rollouts`` from the rows' own starts and headings, seed 0: the
physics is deterministic and independent of threads and batch composition), checks that every
cause comes out the same (a difference, e.g. after the controller changed, is logged as a
warning and counted), and records::

    world/terrain              Mesh3D coloured by height, one per terrain
    world/starts               Points3D: each rollout's start, coloured by its cause
    world/rollouts/<cause>     LineStrips3D: the paths of the rollouts that ended so
    world/bases                Points3D: every rollout's base as time goes on

on two timelines: ``terrain`` (the terrain's index in the set) and ``time`` (seconds; terrain
``j`` of the recorded ones occupies ``[j * slot, (j + 1) * slot)``, ``slot`` = horizon + 1 s), so
scrubbing ``time`` plays the rollouts terrain after terrain.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vamos_sim.data import load_dataset
from vamos_sim.data.labels import CAUSES
from vamos_sim.data.rollouts import label_rollouts
from vamos_sim.viz._scene import CAUSE_COLOURS, lift, log_terrain, set_up_world

log = logging.getLogger(__name__)

ENTITIES = ("world/terrain", "world/starts", "world/bases")
"""The entities every collect recording holds (plus ``world/rollouts/<cause>``)."""


@dataclass(frozen=True)
class ReplayReport:
    """What :func:`record_dataset` recorded."""

    terrains: tuple[int, ...]
    """Terrain indices recorded."""
    rollouts: int
    """Rollouts rolled out again and recorded."""
    mismatched: int
    """Rollouts whose cause came out other than the data set's (0 when the code is the same)."""
    entities: frozenset[str]
    """Entity paths logged."""


def blueprint() -> Any:
    """The layout a collect recording opens on: the 3D scene, and the time panel."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Spatial3DView(origin="world", name="rollouts"),
        collapse_panels=True,
    )


def record_dataset(
    rec: Any,
    data: str | Path,
    terrains: Sequence[int],
    *,
    every_s: float = 0.1,
) -> ReplayReport:
    """Record the rollouts of data set ``data`` on terrains ``terrains`` (module docstring).
    every_s: seconds between logged base positions."""
    import rerun as rr

    ds = load_dataset(data)
    backend = str(ds.manifest.get("settings", {}).get("backend", "native"))
    cols = ds.columns
    set_up_world(rec)
    entities: set[str] = set(ENTITIES)
    total = mismatched = 0
    done: list[int] = []
    for j, i in enumerate(terrains):
        rows = np.flatnonzero(np.asarray(cols["terrain_index"]) == i)
        if not len(rows):
            log.warning("rerun: terrain %d has no rows in %s; skipped", i, data)
            continue
        terrain = ds.terrain(int(i))
        starts = np.column_stack([cols["x"][rows], cols["y"][rows]]).astype(np.float64)
        headings = np.asarray(cols["heading"], dtype=np.float64)[rows]
        lab = label_rollouts(ds.robot, terrain, starts, headings, seed=0, backend=backend)
        want = np.asarray(cols["cause"]).astype(str)[rows]
        got = np.asarray(lab.cause).astype(str)
        bad = int((want != got).sum())
        if bad:
            log.warning(
                "rerun: %d of %d rollouts on terrain %d end otherwise than in the data set "
                "(was it made by other code?); the recording shows the new ones",
                bad,
                len(rows),
                i,
            )
        mismatched += bad
        total += len(rows)
        slot = lab.horizon_s + 1.0
        t0 = j * slot
        rec.set_time("terrain", sequence=int(i))
        rec.set_time("time", duration=t0)
        log_terrain(rec, "world/terrain", terrain, static=False)
        rec.log(
            "world/starts",
            rr.Points3D(
                lift(terrain, starts, 0.1),
                radii=0.08,
                colors=[CAUSE_COLOURS[c] for c in got],
                labels=[
                    f"{c}, {np.degrees(h):.0f} deg" for c, h in zip(got, headings, strict=True)
                ],
            ),
        )
        for cause in CAUSES:
            sel = np.flatnonzero(got == cause)
            name = f"world/rollouts/{cause}"
            strips = [lift(terrain, lab.path[r, : lab.path_len[r]], 0.05) for r in sel]
            strips = [s for s in strips if len(s) >= 2]
            if strips or name in entities:  # clear a cause the previous terrain had
                rec.log(
                    name,
                    rr.LineStrips3D(strips, colors=[CAUSE_COLOURS[cause]], radii=0.025),
                )
                entities.add(name)
        stride = max(1, round(every_s / lab.control_dt))
        for s in range(0, lab.path.shape[1], stride):
            live = np.flatnonzero(lab.path_len > s)
            rec.set_time("time", duration=t0 + s * lab.control_dt)
            rec.log(
                "world/bases",
                rr.Points3D(
                    lift(terrain, lab.path[live, s], 0.15),
                    radii=0.1,
                    colors=[CAUSE_COLOURS[c] for c in got[live]],
                ),
            )
        done.append(int(i))
    return ReplayReport(
        terrains=tuple(done),
        rollouts=total,
        mismatched=mismatched,
        entities=frozenset(entities),
    )
