"""On-disk pieces of a terrain set: its shard files (their bytes, reading, checking).

A shard is an ``.npz`` (a zip of ``.npy`` members) holding a run of consecutive terrains:
``heights_IIIIII`` (rows, cols) float32 metres for each global index ``IIIIII``, and ``meta``, the
UTF-8 JSON ``{"format_version", "terrains": [{index, kind, seed, cell_size, params}, ...]}`` as a
uint8 array (so ``np.load(..., allow_pickle=False)`` reads it). Members carry a fixed timestamp,
so the same terrains always give byte-identical shards (and the same sha256).
"""

from __future__ import annotations

import hashlib
import io
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vamos_sim.outputs import (
    Location,
    exists,
    file_sha256,
    is_url,
    npz_bytes,
    npz_source,
    read_bytes,
)
from vamos_sim.terrain._terrain import Terrain

SHARD_FORMAT_VERSION = 1
#: zlib level: 1 writes smooth-mound shards ~2x faster than the default 6, ~3% larger.
_COMPRESS_LEVEL = 1


def heights_key(index: int) -> str:
    """The shard member name of terrain ``index``."""
    return f"heights_{index:06d}"


def json_safe(value: Any) -> Any:
    """``value`` with numpy scalars/arrays and tuples turned into plain JSON types."""

    def default(o: Any) -> Any:
        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
        if isinstance(o, Path):
            return str(o)
        raise TypeError(f"{type(o).__name__} is not JSON-serialisable: {o!r}")

    return json.loads(json.dumps(value, default=default))


def shard_bytes(terrains: Sequence[tuple[int, Terrain]]) -> tuple[bytes, list[dict[str, Any]]]:
    """The bytes of the shard of ``(index, terrain)`` pairs, and its meta records."""
    members, records = _members(terrains)
    return npz_bytes(members, level=_COMPRESS_LEVEL), records


def _members(
    terrains: Sequence[tuple[int, Terrain]],
) -> tuple[dict[str, NDArray[Any]], list[dict[str, Any]]]:
    meta: dict[str, Any] = {
        "format_version": SHARD_FORMAT_VERSION,
        "terrains": [
            {
                "index": int(i),
                "kind": t.kind,
                "seed": t.seed,
                "cell_size": t.cell_size,
                "params": json_safe(t.params),
            }
            for i, t in terrains
        ],
    }
    members: dict[str, NDArray[Any]] = {
        heights_key(i): np.ascontiguousarray(t.heights, dtype=np.float32) for i, t in terrains
    }
    members["meta"] = np.frombuffer(json.dumps(meta).encode("utf-8"), dtype=np.uint8)
    return members, meta["terrains"]


def read_shard(
    path: Location | io.BytesIO,
) -> tuple[list[dict[str, Any]], dict[int, NDArray[np.float32]]]:
    """All of a shard (a file, a URL or its bytes): ``(meta records, {index: heights})``.
    Corruption raises (zip CRC, format)."""
    src = path if isinstance(path, io.BytesIO) else npz_source(path)
    with np.load(src, allow_pickle=False) as npz:
        meta = json.loads(npz["meta"].tobytes().decode("utf-8"))
        if meta.get("format_version") != SHARD_FORMAT_VERSION:
            raise ValueError(
                f"{path}: shard format {meta.get('format_version')!r}, "
                f"expected {SHARD_FORMAT_VERSION}"
            )
        records: list[dict[str, Any]] = meta["terrains"]
        arrays = {int(r["index"]): np.asarray(npz[heights_key(int(r["index"]))]) for r in records}
    return records, arrays


def check_shard(
    path: Location, expected: Sequence[Mapping[str, Any]], sha256: str | None = None
) -> tuple[str | None, list[dict[str, Any]]]:
    """Whether the shard at ``path`` is good: ``(None, its records)``, or ``(why not, [])``.

    ``expected``: ``{index, kind, seed}`` for each terrain the shard must hold, in order.
    ``sha256``: the file's digest recorded by an earlier run, if any; it must match. The whole
    shard is decompressed (which checks every member's CRC) and every height grid must be 2-D,
    float32 and finite. The records returned carry each grid's ``shape``.
    """
    if not exists(path):
        return "missing", []
    # A URL's shard is fetched once, then hashed and decoded from memory.
    src: Location | io.BytesIO = io.BytesIO(read_bytes(path)) if is_url(path) else path
    digest = hashlib.sha256(src.getbuffer()).hexdigest() if isinstance(src, io.BytesIO) else None
    if sha256 is not None and (digest or file_sha256(path)) != sha256:
        return "its sha256 differs from the one the manifest recorded", []
    try:
        records, arrays = read_shard(src)
    except Exception as e:  # any decode failure means "rebuild it"; the reason is logged
        return f"unreadable ({type(e).__name__}: {e})", []
    got = [(r["index"], r["kind"], r["seed"]) for r in records]
    want = [(e["index"], e["kind"], e["seed"]) for e in expected]
    if got != want:
        return "it holds other terrains than the manifest plans", []
    for r in records:
        h = arrays[r["index"]]
        if h.ndim != 2 or h.dtype != np.float32 or not np.all(np.isfinite(h)):
            return f"terrain {r['index']} has a bad height grid ({h.dtype}, shape {h.shape})", []
        r["shape"] = list(h.shape)
    return None, records
