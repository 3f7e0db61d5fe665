"""The rows of one terrain: what decides a data set's content, apart from how it is collected.

``terrain_rows(robot, i, terrain, per_terrain=K, seed=S)`` draws terrain ``i``'s starts from
``SeedSequence([S, i])`` (``sampling.sample_starts``, only where ``sim.standable`` holds) and rolls
them out through ``label_rollouts``; ``shard_rows`` does the same for a shard's terrains in one
batch (``label_rollouts_batch``). ``controller_identity`` and ``rows_code_hash`` name the code
that decides those rows, so that a data set made by other code is never resumed as if it were
the same (``vamos_sim.data.collect``).
"""

from __future__ import annotations

import functools
import hashlib
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

import numpy as np
from numpy.typing import NDArray

from vamos_sim.code_identity import code_hash
from vamos_sim.data.labels import LabelConfig
from vamos_sim.data.rollouts import concat_labels, label_rollouts, label_rollouts_batch
from vamos_sim.data.sampling import heading_of_bin, sample_starts, travel_distance
from vamos_sim.robots import RobotSpec, get_robot, robots
from vamos_sim.sim import build_scene, initial_qpos, standable


def controller_identity(spec: RobotSpec) -> dict[str, str]:
    """Name and hash of the robot a data set's rows describe: the controller factory's
    qualified name, and a sha256 over what decides its rows: the code reachable from the
    controller factory and the leg-fitting placement rule (``vamos_sim.code_identity.code_hash``:
    syntax trees without docstrings, so a docstring or comment edit, or a definition moved
    unchanged, leaves it as it was), the robot's MJCF in canonical form (comments and layout
    dropped), the spec's values that place and command it (``_SPEC_FIELDS``) and the factory's
    ``artifact_sha256`` if it has one (a learned policy's ``policy_identity``: its weights'
    contents and action block). Not the spec's closed-loop parts (driver, camera, model)."""
    factory = spec.make_controller
    name = f"{factory.__module__}.{getattr(factory, '__qualname__', repr(factory))}"
    code = [factory] + ([spec.fit_legs] if spec.fit_legs is not None else [])
    values = {f: getattr(spec, f) for f in _SPEC_FIELDS}
    h = hashlib.sha256()
    h.update(code_hash(*code).encode())
    h.update(_canonical_mjcf(spec.mjcf_path))
    h.update(json.dumps(values, sort_keys=True, default=list).encode())
    h.update(str(getattr(factory, "artifact_sha256", "")).encode())
    return {"name": name, "hash": h.hexdigest()}


#: The ``RobotSpec`` values that decide a robot's rows besides its controller and MJCF.
_SPEC_FIELDS = (
    "name",
    "base_body",
    "command_speed",
    "rest_height",
    "default_joint_pos",
    "contact_points",
    "placement_tilt",
    "settle_s",
)


def _canonical_mjcf(path: str | Path) -> bytes:
    """The MJCF as canonical XML (C14N 2.0, comments and whitespace-only text dropped)."""
    return ElementTree.canonicalize(from_file=str(path), strip_text=True).encode()


@functools.cache
def rows_code_hash() -> str:
    """``code_hash`` of the code that decides a data set's rows besides its robot: the rows of a
    terrain (``shard_rows``, ``terrain_rows``, ``terrain_starts``) and all they reach
    (sampling, placement, the engine, the labels), the robot registry excepted (each robot is
    named by ``controller_identity``, so a change to another robot, or to a robot's closed-loop
    driver, is not a change of these rows). Not ``collect.py``: how the work is spread and
    reported does not change a row. A data set made by other code is another data set (a
    resume would mix the two), even at the same package version."""
    return code_hash(shard_rows, terrain_rows, terrain_starts, opaque=_REGISTRY)


#: The registry's look-ups: opaque to ``rows_code_hash`` (``controller_identity`` names robots).
_REGISTRY = (get_robot, robots)


def terrain_starts(
    robot: str, terrain_index: int, terrain: Any, count: int, *, seed: int
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """The seeded starts of one terrain's rows: ((count, 2) points, metres, (count,) heading
    bins), standable for ``robot``, drawn from ``SeedSequence([seed, terrain_index])``."""
    spec = get_robot(robot)
    label = LabelConfig()
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), int(terrain_index)]))
    model = build_scene(terrain, spec)

    def accept(xy: NDArray[np.float64], yaw: NDArray[np.float64]) -> NDArray[np.bool_]:
        q = initial_qpos(model, terrain, spec, xy[:, 0], xy[:, 1], yaw)
        return standable(model, terrain, q.reshape(len(xy), model.nq), robot=spec)

    return sample_starts(
        terrain.size,
        count,
        rng,
        margin_m=label.off_map_margin_m,
        travel_m=travel_distance(spec.command_speed, label.horizon_s),
        accept=accept,
    )


def terrain_rows(
    robot: str,
    terrain_index: int,
    terrain: Any,
    *,
    per_terrain: int,
    seed: int,
    backend: str = "native",
    num_threads: int | None = 1,
) -> tuple[dict[str, NDArray[Any]], int]:
    """The rows of one terrain: ``per_terrain`` rollouts from its own seeded starts.

    Returns (columns of ``COLUMNS``, physics steps simulated)."""
    return shard_rows(
        robot,
        [terrain_index],
        [terrain],
        per_terrain=per_terrain,
        seed=seed,
        backend=backend,
        num_threads=num_threads,
    )


def shard_rows(
    robot: str,
    terrain_indices: Sequence[int],
    terrains: Sequence[Any],
    *,
    per_terrain: int,
    seed: int,
    backend: str = "native",
    num_threads: int | None = 1,
) -> tuple[dict[str, NDArray[Any]], int]:
    """The rows of several terrains, in order, each from its own seeded starts; on the native
    backend all in one batch (``label_rollouts_batch``: the controller evaluated once per step
    for all of them), on MJX one ``label_rollouts`` per terrain.

    Returns (columns of ``COLUMNS``, physics steps simulated)."""
    drawn = [
        terrain_starts(robot, i, t, per_terrain, seed=seed)
        for i, t in zip(terrain_indices, terrains, strict=True)
    ]
    starts = [d[0] for d in drawn]
    headings = [heading_of_bin(d[1]) for d in drawn]
    if backend == "native":
        lab = label_rollouts_batch(
            robot, terrains, starts, headings, seed=0, num_threads=num_threads
        )
    else:
        lab = concat_labels(
            [
                label_rollouts(robot, t, s, h, seed=0, backend=backend, num_threads=num_threads)
                for t, s, h in zip(terrains, starts, headings, strict=True)
            ]
        )
    cols = {
        "terrain_index": np.repeat(np.asarray(terrain_indices, dtype=np.int64), per_terrain),
        "x": lab.starts[:, 0],
        "y": lab.starts[:, 1],
        "heading_bin": np.concatenate([d[1] for d in drawn]),
        "heading": lab.headings,
        "success": lab.success,
        "valid": lab.valid,
        "cause": lab.cause,
        "returns": lab.returns,
        "duration_s": lab.duration_s,
        "settle_drift_m": lab.settle_drift_m,
    }
    return cols, lab.env_steps
