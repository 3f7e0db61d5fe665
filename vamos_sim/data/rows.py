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
from vamos_sim.robots import RobotSpec, get_robot
from vamos_sim.sim import build_scene, initial_qpos, standable


def controller_identity(spec: RobotSpec) -> dict[str, str]:
    """Name and hash of the controller a robot's data describes: the factory's qualified name,
    and a sha256 over what decides how it drives: the code reachable from the factory
    (``vamos_sim.code_identity.code_hash``: syntax trees without docstrings, so a docstring or
    comment edit, or a definition moved unchanged, leaves it as it was), the robot's MJCF in
    canonical form (comments and layout dropped) and the factory's ``artifact_sha256`` if it has
    one (a learned policy's ``policy_identity``: its weights' contents and action block)."""
    factory = spec.make_controller
    name = f"{factory.__module__}.{getattr(factory, '__qualname__', repr(factory))}"
    h = hashlib.sha256()
    h.update(code_hash(factory).encode())
    h.update(_canonical_mjcf(spec.mjcf_path))
    h.update(str(getattr(factory, "artifact_sha256", "")).encode())
    return {"name": name, "hash": h.hexdigest()}


def _canonical_mjcf(path: str | Path) -> bytes:
    """The MJCF as canonical XML (C14N 2.0, comments and whitespace-only text dropped)."""
    return ElementTree.canonicalize(from_file=str(path), strip_text=True).encode()


@functools.cache
def rows_code_hash() -> str:
    """``code_hash`` of the code that decides a data set's rows besides its controller: the
    rows of a terrain (``shard_rows``, ``terrain_rows``, ``terrain_starts``) and all they
    reach (sampling, placement, the engine, the labels). Not ``collect.py``: how the work is
    spread and reported does not change a row. A data set made by other code is another data
    set (a resume would mix the two), even at the same package version."""
    return code_hash(shard_rows, terrain_rows, terrain_starts)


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
