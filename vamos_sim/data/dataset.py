"""Labelled data sets on disk: sharded rows, a manifest, and ``load_dataset``.

A data set is a directory::

    DIR/manifest.json          format "vamos-sim data set", robot, controller (name + hash),
                               terrain set (content hash + count), settings, shards, counts
    DIR/run.json               the last run that rolled out shards: the paths it was given
                               (terrain_set.path, terrain_set.from_out), executor, workers,
                               machine, last_run_env_steps, last_run_seconds
    DIR/shard_00000.npz        the rows of a run of consecutive terrains (one row per rollout)

The manifest is what the data set is, and nothing of where or how it was made: the same
settings give the same manifest, byte for byte (``run.json`` differs). Manifests written before
``run.json`` existed hold the terrain set's absolute ``path`` in ``terrain_set`` and the run in
``collection``; they load as before, and ``Dataset.run`` gives the same record for both.

**Why ``.npz`` shards.** The rows are small (a few dozen bytes each; the default sets are a few
MB in all) and are read whole for training, so a chunked array store (zarr, HDF5) would add a
dependency and buy nothing: an ``.npz`` per shard is numpy's own format, needs no extra package,
is written atomically and byte-reproducibly (``vamos_sim.outputs.npz_bytes``: the same rows give
the same sha256, recorded in the manifest), and each shard is verified as it loads. The terrain
heights are not copied: rows refer to the terrain set by index, and local maps are cropped from
it at training time.

Columns (every shard holds all of them, one entry per rollout; ``load_dataset`` returns them
concatenated in terrain order):

========================  ========  ======================================================
``terrain_index``         int64     index of the terrain in the terrain set
``x``, ``y``              float64   start of the rollout, metres, terrain frame
``heading_bin``           int64     0..7: heading ``bin * 45`` degrees
``heading``               float64   direction of travel, radians (0 = +x, counter-clockwise)
``success``               bool      timed out without terminating
``valid``                 bool      the physics did not diverge
``cause``                 str       ``vamos_sim.data.CAUSES`` (stored as int8 codes)
``returns``               float64   discounted return (NaN where there is no label)
``duration_s``            float64   seconds from the end of the settle phase to the end
``settle_drift_m``        float64   how far the base slid while settling, metres
========================  ========  ======================================================

``load_dataset`` adds ``kind`` (str, the terrain's kind) from the terrain set's manifest.

``DIR`` (and the terrain set) may be an fsspec URL (``s3://bucket/data/x``): ``load_dataset``
reads it the same way, every shard checked against the manifest's sha256.
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vamos_sim.data.labels import CAUSES, LABEL_CAUSES
from vamos_sim.outputs import (
    MANIFEST,
    RUN,
    Location,
    OutputError,
    check_manifest,
    exists,
    file_sha256,
    is_dir,
    is_file,
    is_url,
    join,
    location,
    npz_bytes,
    npz_source,
    read_bytes,
    read_run,
)
from vamos_sim.terrain import Terrain, TerrainSet, load_set

log = logging.getLogger(__name__)

FORMAT = "vamos-sim data set"
"""The ``format`` of a data set's manifest."""
FORMAT_VERSION = 1
"""Version of the layout described above."""
FIGURE_PNG = "success_by_kind_heading.png"
"""The data set's figure (``vamos-sim figures dataset``), written beside its shards: a data set
owns it, so ``collect --force`` removes it with the shards."""

#: Stored columns and their dtypes (``cause`` is stored as ``cause_code``, int8).
COLUMNS: dict[str, str] = {
    "terrain_index": "int64",
    "x": "float64",
    "y": "float64",
    "heading_bin": "int64",
    "heading": "float64",
    "success": "bool",
    "valid": "bool",
    "cause": "str",
    "returns": "float64",
    "duration_s": "float64",
    "settle_drift_m": "float64",
}


def shard_name(index: int) -> str:
    """File name of shard ``index``."""
    return f"shard_{index:05d}.npz"


def terrain_set_hash(manifest: Mapping[str, Any]) -> str:
    """Content hash of a terrain set: sha256 over its shards' sha256 digests, in order (the
    same terrains give the same hash, wherever and whenever they were generated)."""
    h = hashlib.sha256()
    for shard in manifest["shards"]:
        h.update(str(shard["sha256"]).encode())
    return h.hexdigest()


def shard_bytes(rows: Mapping[str, NDArray[Any]]) -> bytes:
    """The bytes of the shard file of ``rows`` (every column of ``COLUMNS``): an ``.npz`` of
    ``vamos_sim.outputs.npz_bytes`` (the same rows give the same bytes), written by
    ``collect``."""
    members: dict[str, NDArray[Any]] = {}
    for name, dtype in COLUMNS.items():
        col = np.asarray(rows[name])
        if name == "cause":
            members["cause_code"] = np.asarray([CAUSES.index(str(c)) for c in col], dtype=np.int8)
        else:
            members[name] = col.astype(dtype)
    meta = {"format_version": FORMAT_VERSION, "causes": list(CAUSES)}
    members["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    return npz_bytes(members)


def read_shard(path: Location | io.BytesIO) -> dict[str, NDArray[Any]]:
    """The columns of one shard file, URL or its bytes (``cause`` decoded to str)."""
    src = path if isinstance(path, io.BytesIO) else npz_source(path)
    with np.load(src, allow_pickle=False) as npz:
        meta = json.loads(npz["meta"].tobytes().decode())
        causes = tuple(meta["causes"])
        out = {name: np.asarray(npz[name]) for name in COLUMNS if name != "cause"}
        out["cause"] = np.asarray(causes, dtype="<U10")[npz["cause_code"].astype(np.int64)]
    return out


@dataclass(frozen=True, eq=False)
class Dataset:
    """A data set read back: its rows as columns, its manifest, and its terrains."""

    root: Location
    """The data set's directory (or URL)."""
    manifest: Mapping[str, Any]
    """Its manifest (robot, controller, terrain set, settings, shards, counts)."""
    columns: dict[str, NDArray[Any]]
    """Column name -> (N,) array; the columns of the module docstring plus ``kind``."""
    terrains: TerrainSet = field(repr=False)
    """The terrain set the rows refer to (lazy; ``terrain(i)`` reads one terrain)."""
    run: Mapping[str, Any] = field(default_factory=dict, repr=False)
    """The run record (``run_record``): ``terrain_set`` (``path``, ``from_out``) and
    ``collection`` (``executor``, ``workers``, ``machine``, ``last_run_env_steps``,
    ``last_run_seconds``); {} if there is none."""

    def __len__(self) -> int:
        return len(self.columns["terrain_index"])

    @property
    def robot(self) -> str:
        """The robot the rollouts are of."""
        return str(self.manifest["robot"])

    @property
    def labelled(self) -> NDArray[np.bool_]:
        """(N,) rows that are traversability labels (cause timeout, wall or fall)."""
        return np.isin(self.columns["cause"], LABEL_CAUSES)

    def terrain(self, index: int) -> Terrain:
        """Terrain ``index`` of the terrain set."""
        return self.terrains[int(index)]


def read_manifest(path: str | PathLike[str]) -> dict[str, Any]:
    """The manifest of the data set in directory (or URL) ``path``; a one-line error if there is
    none."""
    p = location(path, option="data set")
    where = f"{str(p)!r}"
    if not is_dir(p):
        what = "a file" if is_file(p) else "missing"
        raise OutputError(
            f"no data set at {where} ({what}); make one with `vamos-sim collect --robot ROBOT "
            "--terrains DIR --out DIR`"
        )
    try:
        m = json.loads(read_bytes(join(p, MANIFEST)).decode("utf-8"))
    except (OSError, ValueError):
        raise OutputError(
            f"{where} holds no readable data-set {MANIFEST}; make one with `vamos-sim collect`"
        ) from None
    if not isinstance(m, dict):
        raise OutputError(f"{str(join(p, MANIFEST))!r} is not a data-set manifest")
    check_manifest(m, FORMAT, FORMAT_VERSION, where=where)
    return m


def run_record(path: str | PathLike[str], manifest: Mapping[str, Any]) -> dict[str, Any]:
    """The run record of the data set in ``path`` whose manifest is ``manifest``: its
    ``run.json``, or for a manifest written before there was one, the same fields read from the
    manifest (``terrain_set.path``, ``collection``); {} if neither says anything."""
    rec = read_run(path)
    if rec is not None:
        return rec
    legacy: dict[str, Any] = {}
    if isinstance(manifest.get("terrain_set"), Mapping) and "path" in manifest["terrain_set"]:
        legacy["terrain_set"] = {"path": manifest["terrain_set"]["path"]}
    if isinstance(manifest.get("collection"), Mapping):
        legacy["collection"] = dict(manifest["collection"])
    return legacy


def _terrain_location(root: Location, m: Mapping[str, Any], run: Mapping[str, Any]) -> Location:
    """Where the terrain set of data set ``root`` is, by what its manifest (an older one names
    the path) or its run record say."""
    legacy = m["terrain_set"].get("path")
    if legacy is not None:  # a manifest written before run.json: the path it recorded
        if is_url(legacy):
            return str(legacy)
        where = Path(legacy)
        return where if where.is_absolute() else join(root, str(where))
    ts = run.get("terrain_set") or {}
    candidates: list[Location] = []
    if ts.get("from_out") and not is_url(root):  # relative to the resolved data set directory
        candidates.append(Path(os.path.normpath(Path(root).resolve() / str(ts["from_out"]))))
    given = ts.get("path")
    if given:
        candidates.append(str(given) if is_url(given) else Path(given))
    for c in candidates:
        if exists(join(c, MANIFEST)):
            return c
    what = f"its terrain set (content hash {m['terrain_set']['hash'][:12]})"
    if not given:
        raise OutputError(
            f"data set {str(root)!r} has no {RUN} saying where {what} is: pass its directory "
            "with terrains=..."
        )
    raise OutputError(
        f"data set {str(root)!r}: {what} is not at {str(given)!r}, where its {RUN} says it "
        "was: pass its directory with terrains=..., or make it again there with the same "
        "`vamos-sim terrains generate`"
    )


def load_dataset(
    path: str | PathLike[str],
    *,
    terrains: str | PathLike[str] | None = None,
    verify: bool = True,
) -> Dataset:
    """Read the data set in ``path`` (a directory or an fsspec URL): every shard (checked
    against the manifest's sha256 when ``verify``) and its terrain set (its content hash
    checked against the manifest's).

    terrains: where the terrain set is (a directory or a URL), if it moved (relative to the
    working directory; default: where ``run.json`` says, its path relative to the data set's
    directory first, then the path ``collect`` was given; for an older data set the path its
    manifest records, a relative one taken from the data set's directory). Raises a one-line
    ``OutputError``
    naming the file for an incomplete set, a missing, truncated or corrupted shard, or a terrain
    set other than the one the rows were collected on.
    """
    root = location(path, option="data set")
    m = read_manifest(root)
    if not m.get("complete"):
        raise OutputError(
            f"the data set in {str(root)!r} is incomplete ({m.get('rows_done', 0)} of "
            f"{m.get('rows_planned', '?')} rows): re-run the same `vamos-sim collect` to finish it"
        )
    parts: list[dict[str, NDArray[Any]]] = []
    for shard in m["shards"]:
        f = join(root, shard["file"])
        if not is_file(f):
            raise OutputError(f"data set {str(root)!r}: shard {str(f)!r} is missing")
        # A URL's shard is read once: its bytes are hashed and decoded (a local one is read
        # twice, as before).
        src: Location | io.BytesIO = io.BytesIO(read_bytes(f)) if is_url(f) else f
        if verify and _sha256(src) != shard["sha256"]:
            raise OutputError(
                f"data set {str(root)!r}: shard {str(f)!r} is corrupted or truncated (its "
                "sha256 differs from the manifest's); re-run the same `vamos-sim collect` to "
                "rebuild it"
            )
        try:
            cols = read_shard(src)
        except Exception as e:  # a file whose hash matched but will not decode: say which
            raise OutputError(
                f"data set {str(root)!r}: shard {str(f)!r} is unreadable ({type(e).__name__})"
            ) from None
        if len(cols["terrain_index"]) != shard["rows"]:
            raise OutputError(
                f"data set {str(root)!r}: shard {str(f)!r} holds "
                f"{len(cols['terrain_index'])} rows, the manifest says {shard['rows']}"
            )
        parts.append(cols)
    columns = {k: np.concatenate([p[k] for p in parts]) for k in COLUMNS}
    run = run_record(root, m)
    where: Location
    if terrains is not None:
        # the caller's path: relative to the working directory
        where = location(terrains, option="terrains=")
    else:
        where = _terrain_location(root, m, run)
    tset = load_set(where)
    got = terrain_set_hash(tset.manifest)
    if got != m["terrain_set"]["hash"]:
        raise OutputError(
            f"the terrain set at {str(where)!r} is not the one data set {str(root)!r} was "
            f"collected on (content hash {got[:12]} != {m['terrain_set']['hash'][:12]}); pass "
            "the right one with terrains=..."
        )
    kinds = np.asarray([t["kind"] for t in tset.manifest["terrains"]])
    columns["kind"] = kinds[columns["terrain_index"]]
    return Dataset(root=root, manifest=m, columns=columns, terrains=tset, run=run)


def _sha256(src: Location | io.BytesIO) -> str:
    if isinstance(src, io.BytesIO):
        return hashlib.sha256(src.getbuffer()).hexdigest()
    return file_sha256(src)
