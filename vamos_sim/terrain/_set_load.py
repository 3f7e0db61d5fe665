"""Reading terrain sets back: ``load_set`` (lazy) and ``regenerate`` (one terrain, from scratch)."""

from __future__ import annotations

import hashlib
import io
import json
from collections import OrderedDict
from collections.abc import Iterator, Mapping, Sequence
from os import PathLike
from pathlib import Path
from typing import Any, overload

import numpy as np
from numpy.typing import NDArray

from vamos_sim.outputs import (
    Location,
    OutputError,
    is_dir,
    is_file,
    is_url,
    join,
    location,
    read_bytes,
)
from vamos_sim.terrain import _shards
from vamos_sim.terrain._registry import generate
from vamos_sim.terrain._sets import MANIFEST, MANIFEST_FORMAT, MANIFEST_VERSION
from vamos_sim.terrain._terrain import Terrain


def read_manifest(path: str | PathLike[str]) -> dict[str, Any]:
    """The manifest of a set: ``path`` is the set directory or its ``manifest.json`` (either
    may be an fsspec URL)."""
    loc = location(path, option="terrain set")
    p: Location = join(loc, MANIFEST) if is_dir(loc) else loc
    name = str(p).rpartition("/")[2] if is_url(p) else Path(p).name
    if not is_file(p):
        raise FileNotFoundError(
            f"no terrain set at {str(path)!r}: {str(p)!r} does not exist; make one with "
            "`vamos-sim terrains generate --out DIR`"
        )
    try:
        m = json.loads(read_bytes(p).decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as e:
        if name != MANIFEST:  # a file given where the set's directory belongs
            raise ValueError(
                f"{str(path)!r} is a file, not a terrain set; give the directory "
                "`vamos-sim terrains generate --out DIR` made"
            ) from None
        raise ValueError(
            f"{str(path)!r} is not a terrain set: {str(p)!r} is not a JSON manifest ({e}); give "
            "the directory `vamos-sim terrains generate --out DIR` made"
        ) from None
    if not isinstance(m, dict) or m.get("format") != MANIFEST_FORMAT:
        what = m.get("format") if isinstance(m, dict) else None
        raise ValueError(
            f"{str(path)!r} is not a terrain set: {str(p)!r} "
            + (f"is the manifest of a {what}" if isinstance(what, str) else "names no format")
        )
    if m.get("format_version") != MANIFEST_VERSION:
        raise ValueError(
            f"{str(p)!r} has manifest format {m.get('format_version')!r}; this vamos-sim reads "
            f"format {MANIFEST_VERSION}: regenerate the set"
        )
    return m


class TerrainSet(Sequence[Terrain]):
    """A terrain set on disk as a read-only sequence; shards are read on first use.

    ``len(s)``, ``s[i]`` (negative ``i`` counts from the end), ``s[a:b]`` (a list) and iteration.
    The ``cache`` most recently used shards are kept in memory, so iterating in order reads each
    shard once. ``shard_reads`` counts the shard files read so far. Each shard is checked
    against the sha256 the manifest recorded when it is read (``verify``): a damaged one is a
    one-line :class:`~vamos_sim.outputs.OutputError` naming it and the command that rebuilds it.
    """

    def __init__(
        self, root: Location, manifest: Mapping[str, Any], *, cache: int = 2, verify: bool = True
    ) -> None:
        if not manifest.get("complete"):
            raise ValueError(
                f"the terrain set in {str(root)!r} is incomplete (its generation was interrupted); "
                "re-run `vamos-sim terrains generate` with the same settings to finish it"
            )
        self.root: Location = root if is_url(root) else Path(root)
        self.manifest: Mapping[str, Any] = manifest
        self._records: list[dict[str, Any]] = list(manifest["terrains"])
        self._cache: OrderedDict[str, dict[int, NDArray[np.float32]]] = OrderedDict()
        self._cache_size = max(1, int(cache))
        self._sha256 = {str(s["file"]): s.get("sha256") for s in manifest.get("shards", [])}
        self._verify = verify
        self.shard_reads = 0

    def __len__(self) -> int:
        return len(self._records)

    @property
    def kinds(self) -> tuple[str, ...]:
        """The set's kinds, in order."""
        return tuple(self.manifest["kinds"])

    def record(self, index: int) -> dict[str, Any]:
        """The manifest entry ``{index, kind, seed, shard, shape, cell_size, params}``."""
        return dict(self._records[self._check(index)])

    def _check(self, index: int) -> int:
        n = len(self._records)
        i = int(index)
        if not -n <= i < n:
            raise IndexError(f"terrain index {index} out of range for a set of {n} (0..{n - 1})")
        return i % n

    def _shard(self, name: str) -> dict[int, NDArray[np.float32]]:
        if name in self._cache:
            self._cache.move_to_end(name)
            return self._cache[name]
        arrays = self._read(name)
        self.shard_reads += 1
        self._cache[name] = arrays
        while len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return arrays

    def _read(self, name: str) -> dict[int, NDArray[np.float32]]:
        """The height grids of shard ``name``, read once (its bytes hashed, then decoded)."""
        path = join(self.root, name)
        fix = (
            f"re-run the `vamos-sim terrains generate --out {self.root!s}` that made the set "
            "(same settings): it rebuilds only the damaged shards"
        )
        where = f"terrain set {str(self.root)!r}: shard {str(path)!r}"
        try:
            data = read_bytes(path)
        except (FileNotFoundError, NotADirectoryError):
            raise OutputError(f"{where} is missing; {fix}") from None
        want = self._sha256.get(name)
        if self._verify and want and hashlib.sha256(data).hexdigest() != want:
            raise OutputError(
                f"{where} is corrupted or truncated (its sha256 differs from the manifest's); {fix}"
            )
        try:
            _, arrays = _shards.read_shard(io.BytesIO(data))
        except Exception as e:  # a file whose hash matched (or none was recorded) but is bad
            raise OutputError(f"{where} is unreadable ({type(e).__name__}); {fix}") from None
        return arrays

    @overload
    def __getitem__(self, index: int) -> Terrain: ...
    @overload
    def __getitem__(self, index: slice) -> list[Terrain]: ...
    def __getitem__(self, index: int | slice) -> Terrain | list[Terrain]:
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(len(self)))]
        r = self._records[self._check(index)]
        heights = self._shard(r["shard"])[int(r["index"])]
        return Terrain(
            heights, r["cell_size"], kind=r["kind"], params=r["params"], seed=int(r["seed"])
        )

    def __iter__(self) -> Iterator[Terrain]:
        for i in range(len(self)):
            yield self[i]

    def __repr__(self) -> str:
        return f"TerrainSet({str(self.root)!r}, {len(self)} terrains, kinds={list(self.kinds)})"


def load_set(path: str | PathLike[str], *, cache: int = 2, verify: bool = True) -> TerrainSet:
    """The terrain set in directory (or fsspec URL) ``path`` as a lazy sequence of ``Terrain``.

    Only the manifest is read now; each shard is read when one of its terrains is first asked
    for (and checked against the manifest's sha256 when ``verify``). cache: how many shards to
    keep in memory. ``path`` is the directory: its ``manifest.json`` given instead is a
    ``ValueError`` naming the directory to give.
    """
    loc = location(path, option="terrain set")
    manifest = read_manifest(path)  # a missing set, another file, another kind: named there
    if not is_dir(loc):  # the set's manifest.json itself
        parent = str(loc).rpartition("/")[0] if is_url(loc) else str(Path(loc).parent)
        raise ValueError(
            f"{str(path)!r} is a terrain set's manifest, not the set; give its directory {parent!r}"
        )
    return TerrainSet(loc, manifest, cache=cache, verify=verify)


def regenerate(manifest: Mapping[str, Any] | str | PathLike[str], index: int) -> Terrain:
    """Terrain ``index`` of a set, generated afresh from its kind and seed (nothing is read but
    the manifest). Equals ``load_set(dir)[index]`` bit for bit when the package version matches.

    manifest: a manifest mapping, or the set directory / its ``manifest.json``.
    """
    m = manifest if isinstance(manifest, Mapping) else read_manifest(manifest)
    records = m["terrains"]
    n = len(records)
    if not -n <= int(index) < n:
        raise IndexError(f"terrain index {index} out of range for a set of {n} (0..{n - 1})")
    r = records[int(index)]
    t = generate(
        r["kind"],
        seed=int(r["seed"]),
        difficulty=m.get("difficulty"),
        **{**m.get("overrides", {}), **m.get("kind_overrides", {}).get(r["kind"], {})},
    )
    if t.kind != r["kind"]:
        import dataclasses

        t = dataclasses.replace(t, kind=r["kind"])
    return t
