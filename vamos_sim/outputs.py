"""Output directories: one manifest each, and a ``--force`` that never damages another output.

Every directory a vamos-sim command writes (terrain sets, vlm-data, data sets, trained models,
benchmark reports) holds ``manifest.json``, a JSON object with at least

- ``"format"``: a string naming the kind of output, e.g. ``"vamos-sim terrain set"``;
- ``"format_version"``: an int, the version of that kind's layout.

Write it **first** (with whatever says the output is unfinished, e.g. ``"complete": false``)
and again at the end, so an interrupted output is still recognisable as its kind.

A command of kind ``K`` prepares its output directory with :func:`prepare_output`:

- missing or empty: created;
- a file, another kind, or files with no vamos-sim manifest: refused, ``force`` or not, with a
  one-line :class:`OutputError` naming what is there;
- kind ``K`` made by the same job (``changes`` returns None): resumed, nothing removed;
- kind ``K`` made by another job: refused unless ``force``; with ``force`` only the files
  matching ``owned`` (the globs of the files ``K`` writes) are removed, never anything else.

A command that writes a long, resumable output (shards) opens it with :func:`open_output`
instead (through ``vamos_sim.shards.run_sharded``, the one sharded job): the writer lock
(``vamos_sim/_lock.py``) first, then :func:`prepare_output`, so a second writer is refused
before anything of the first one is removed.

The manifest is the output's identity: the same inputs give the same manifest, byte for byte.
What a run did on which machine (wall time, workers, paths as the user gave them) goes beside
it, in ``run.json`` (:func:`write_run`), which no identity covers.

Files are written with :func:`atomic_write` / :func:`atomic_path` (temporary sibling, fsync,
``os.replace``): a reader never sees half a file, and every output file gets the same mode,
:func:`file_mode` (what a plain ``open`` gives under the process umask: 0644 under umask 022).

**URLs.** Every function here that takes a path also takes an fsspec URL string
(``s3://bucket/runs/x``; :func:`location` normalises a command's ``--out``): the same manifest,
``--force`` and resume rules, atomic writes as ``vamos_sim/_urls.py`` describes (a temporary
name and a move where the file system renames atomically, else the whole bytes in one put), and
no writer lock. Local paths take exactly the code they took before URLs were supported.

Example, a command writing ``OUT/model.pt`` and ``OUT/metrics.json``::

    FORMAT, VERSION = "vamos-sim affordance model", 1
    prep = prepare_output(cfg.out, FORMAT, force=cfg.force, owned=["model.pt", "metrics.json"])
    write_manifest(cfg.out, FORMAT, VERSION, complete=False, settings=settings)
    with atomic_path(cfg.out / "model.pt") as tmp:
        torch.save(state, tmp)
    write_manifest(cfg.out, FORMAT, VERSION, complete=True, settings=settings)
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import io
import json
import logging
import os
import tempfile
import zipfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from fnmatch import fnmatchcase
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from vamos_sim import _urls
from vamos_sim._lock import LEGACY_LOCK_NAMES, writer_lock
from vamos_sim._lock import LOCK_NAME as LOCK_NAME  # re-exported: the lock's name in an output
from vamos_sim._lock import OutputBusy as OutputBusy  # re-exported: raised by open_output
from vamos_sim._urls import is_url, location
from vamos_sim.errors import UserError

log = logging.getLogger(__name__)

MANIFEST = "manifest.json"
"""The manifest's file name in every output directory."""
RUN = "run.json"
"""The run record beside a manifest (:func:`write_run`): what the last run did, not what the
output is."""
RUN_FORMAT = "vamos-sim run record"
"""The ``format`` of a run record."""

_TMP_SUFFIX = ".tmp"

State = Literal["missing", "empty", "file", "kind", "foreign"]

Location = Path | str
"""A local directory or file (``Path``), or an fsspec URL (``str``, see :func:`location`)."""


class OutputError(UserError):
    """An output path that a command must not write: what is there, and what to do instead."""


@dataclass(frozen=True)
class Contents:
    """What a path holds, as :func:`identify` sees it."""

    path: Location
    """The path (or URL) looked at."""
    state: State
    """``missing``; ``empty`` (a directory with nothing but ignored names); ``file`` (not a
    directory); ``kind`` (a directory whose manifest names a format); ``foreign`` (a non-empty
    directory without a readable vamos-sim manifest)."""
    format: str | None = None
    """The manifest's ``format`` (``state == "kind"``)."""
    format_version: Any = None
    """The manifest's ``format_version`` (``state == "kind"``)."""
    manifest: dict[str, Any] | None = None
    """The whole manifest (``state == "kind"``)."""
    sample: tuple[str, ...] = ()
    """A few of the names found (``state == "foreign"``), for messages."""

    def describe(self) -> str:
        """What is there, in a few words: ``a vamos-sim terrain set (format 1)``."""
        if self.state == "kind":
            return f"a {self.format} (format {self.format_version!r})"
        if self.state == "foreign":
            names = ", ".join(repr(n) for n in self.sample)
            if MANIFEST in self.sample:  # e.g. an older vamos-sim's output, or another tool's
                return f"files with a {MANIFEST} that names no vamos-sim format ({names})"
            return f"files that no vamos-sim command wrote (no vamos-sim {MANIFEST}: {names})"
        return {"missing": "nothing", "empty": "an empty directory", "file": "a file"}[self.state]


@dataclass(frozen=True)
class Prepared:
    """What :func:`prepare_output` found and did."""

    path: Location
    """The output directory or URL (it exists now; a prefix on an object store)."""
    state: Literal["new", "resume", "replaced"]
    """``new``: it was missing or empty; ``resume``: it holds this job's own unfinished or
    finished output; ``replaced``: it held another job of this kind, whose files were removed."""
    manifest: dict[str, Any] | None
    """The manifest found there (``resume`` / ``replaced``), else None."""
    removed: tuple[Location, ...] = ()
    """Files removed (``replaced``)."""


def read_manifest(path: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The manifest of output directory ``path`` if it has a readable one naming a format."""
    try:
        if is_url(path):
            data = _urls.read(_urls.join(str(path), MANIFEST))
            if data is None:
                return None
            m = json.loads(data.decode("utf-8"))
        else:
            m = json.loads((Path(path) / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(m, dict) or not isinstance(m.get("format"), str):
        return None
    return m


def identify(path: str | os.PathLike[str], *, ignore: Sequence[str] = ()) -> Contents:
    """What ``path`` holds. ``ignore``: globs of names that do not make a directory non-empty
    (a lock file, stale temporary files)."""
    if is_url(path):
        return _identify_url(str(path), ignore)
    p = Path(path)
    if not p.exists():
        return Contents(p, "missing")
    if not p.is_dir():
        return Contents(p, "file")
    m = read_manifest(p)
    if m is not None:
        return Contents(p, "kind", m["format"], m.get("format_version"), m)
    names = sorted(c.name for c in p.iterdir() if not any(c.match(g) for g in ignore))
    if not names:
        return Contents(p, "empty")
    if MANIFEST in names:  # named first: it says most about what the directory is
        names = [MANIFEST, *(n for n in names if n != MANIFEST)]
    return Contents(p, "foreign", sample=tuple(names[:3]) + (("...",) if len(names) > 3 else ()))


def _identify_url(url: str, ignore: Sequence[str]) -> Contents:
    """:func:`identify` of a URL (a directory is a prefix with objects under it)."""
    if not _urls.exists(url):
        return Contents(url, "missing")
    if _urls.is_file(url):
        return Contents(url, "file")
    m = read_manifest(url)
    if m is not None:
        return Contents(url, "kind", m["format"], m.get("format_version"), m)
    names = [n for n in _urls.names(url) if not any(fnmatchcase(n, g) for g in ignore)]
    if not names:
        return Contents(url, "empty")
    if MANIFEST in names:
        names = [MANIFEST, *(n for n in names if n != MANIFEST)]
    return Contents(url, "foreign", sample=tuple(names[:3]) + (("...",) if len(names) > 3 else ()))


def prepare_output(
    path: str | os.PathLike[str],
    kind: str,
    *,
    force: bool,
    owned: Sequence[str],
    changes: Callable[[dict[str, Any]], str | None] | None = None,
    ignore: Sequence[str] = (),
    option: str = "--out",
) -> Prepared:
    """Make ``path`` ready for an output of format ``kind``; refuse anything it must not touch.

    kind: the ``format`` string of the output (its manifest's ``"format"``).
    force: replace an output of the same kind made by another job.
    owned: globs, relative to ``path`` (``"shard_*.npz"``, ``"images/*.png"``), of every file
        this kind writes, ``manifest.json`` included or not (it always is); with ``force`` these
        and only these are removed (files, never directories).
    changes: given the manifest found, None if it is the same job (resume), else a short
        description of what differs (``"seed: 1 -> 2"``). None: an output is never resumed.
    ignore: globs of names that do not count as content (stale temporary files; the writer
        lock never does).
    option: the option that named ``path``, for messages.

    Raises :class:`OutputError` (one line) for a file, a directory of another kind or unknown
    content (whatever ``force`` says), or the same kind made by another job without ``force``.
    """
    p = location(path, option=option)
    found = check_output(p, kind, ignore=ignore, option=option)
    where = f"{option} {str(p)!r}"
    if found.state in ("missing", "empty"):
        if isinstance(p, str):
            _urls.makedirs(p)
        else:
            p.mkdir(parents=True, exist_ok=True)
        return Prepared(p, "new", None)
    assert found.manifest is not None
    diff = "it cannot be resumed" if changes is None else changes(found.manifest)
    if diff is None:
        return Prepared(p, "resume", found.manifest)
    if not force:
        raise OutputError(
            f"{where} holds a {kind} made with other settings ({diff}); choose another {option}, "
            "re-run with its settings to resume it, or pass --force to replace it"
        )
    removed = remove_owned(p, [*owned, MANIFEST])
    log.warning(
        "--force: replacing the %s in %s (%s; removed %d files)", kind, p, diff, len(removed)
    )
    return Prepared(p, "replaced", found.manifest, removed)


def check_output(
    path: str | os.PathLike[str], kind: str, *, ignore: Sequence[str] = (), option: str = "--out"
) -> Contents:
    """What ``path`` holds, if a command of kind ``kind`` may write there; touches nothing.

    Raises the one-line :class:`OutputError` :func:`prepare_output` raises whatever ``force``
    says: for a file, a directory of another kind, or files with no vamos-sim manifest. A
    writer lock (``vamos_sim/_lock.py``) never counts as content.
    """
    p = location(path, option=option)
    found = identify(p, ignore=[*ignore, LOCK_NAME, *LEGACY_LOCK_NAMES])
    where = f"{option} {str(p)!r}"
    if found.state == "file":
        raise OutputError(f"{where} is a file, not a directory; give a directory")
    if found.state == "foreign" or (found.state == "kind" and found.format != kind):
        raise OutputError(
            f"{where} holds {found.describe()}, not a {kind}; --force replaces only a {kind}, "
            f"so choose another {option} (or move that directory away yourself)"
        )
    return found


@contextlib.contextmanager
def open_output(
    path: str | os.PathLike[str],
    kind: str,
    *,
    command: str,
    force: bool,
    owned: Sequence[str],
    changes: Callable[[dict[str, Any]], str | None] | None = None,
    ignore: Sequence[str] = (),
    option: str = "--out",
) -> Iterator[Prepared]:
    """:func:`prepare_output` of ``path`` under its writer lock, held for the ``with`` block.

    In this order, so that no writer ever removes what another is writing: refuse what
    ``path`` must not be (:func:`check_output`: nothing is created in a directory of another
    kind), create it, take the lock (``vamos_sim/_lock.py``; :class:`OutputBusy`, one line
    naming the command that holds it, if a live writer does), then prepare it (``--force``
    removes the ``owned`` files only now) and remove the stale temporary files of ``owned``.
    command: the command writing (``"vamos-sim collect"``), recorded in the lock. A URL: no
    lock (a warning says so).
    """
    p = location(path, option=option)
    check_output(p, kind, ignore=ignore, option=option)
    if isinstance(p, Path):
        p.mkdir(parents=True, exist_ok=True)
    with writer_lock(p, command=command):
        prep = prepare_output(
            p, kind, force=force, owned=owned, changes=changes, ignore=ignore, option=option
        )
        remove_stale_temps(p, [*owned, MANIFEST])
        yield prep


def write_run(path: str | os.PathLike[str], command: str, /, **fields: Any) -> dict[str, Any]:
    """Write ``path/run.json`` atomically: ``{"format": RUN_FORMAT, "format_version": 1,
    "command": command, **fields}`` (JSON-ready), the record of the run that wrote ``path``:
    its wall time, workers, machine and the paths it was given, as given. Outside every
    identity (an output is its manifest): two runs of the same inputs give the same manifest
    and differ here. Returns what was written."""
    doc = {"format": RUN_FORMAT, "format_version": 1, "command": command, **fields}
    write_json(join(path, RUN), doc)
    return doc


def read_run(path: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The run record (:func:`write_run`) of output directory ``path``, if it has a readable
    one."""
    try:
        data = read_bytes(join(path, RUN))
        doc = json.loads(data.decode("utf-8"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) and doc.get("format") == RUN_FORMAT else None


def relative_to(target: str | os.PathLike[str], start: str | os.PathLike[str]) -> str | None:
    """Local ``target`` as a path relative to directory ``start`` (``../terrains``), or None if
    either is a URL: how to find one output from another after both moved together."""
    if is_url(target) or is_url(start):
        return None
    return os.path.relpath(Path(target).resolve(), Path(start).resolve())


def remove_owned(path: Location, owned: Sequence[str]) -> tuple[Location, ...]:
    """Remove the files under ``path`` matching the globs ``owned`` (and the stale temporary
    files of each, see :func:`remove_stale_temps`); directories are never removed."""
    if is_url(path):
        urls = list(dict.fromkeys(u for g in owned for u in _urls.glob_files(str(path), g)))
        for u in urls:
            _urls.remove(u)
        return tuple(urls) + remove_stale_temps(path, owned)
    path = Path(path)
    removed: list[Location] = []
    for pattern in owned:
        for f in sorted(path.glob(pattern)):
            if f.is_file() or f.is_symlink():
                f.unlink()
                removed.append(f)
    return tuple(removed) + remove_stale_temps(path, owned)


def remove_stale_temps(path: Location, owned: Sequence[str]) -> tuple[Location, ...]:
    """Remove the temporary files :func:`atomic_path` left for files matching ``owned`` (a run
    killed mid-write leaves ``.NAME.XXXX.tmp``; never renamed, so never part of an output)."""
    if is_url(path):
        stale = []
        for pattern in owned:
            parent, _, name = pattern.rpartition("/")
            glob = f"{parent}/.{name}.*{_TMP_SUFFIX}" if parent else f".{name}.*{_TMP_SUFFIX}"
            stale += _urls.glob_files(str(path), glob)
        for u in stale:
            _urls.remove(u)
        return tuple(stale)
    path = Path(path)
    removed: list[Location] = []
    for pattern in owned:
        parent, _, name = pattern.rpartition("/")
        for f in sorted((path / parent).glob(f".{name}.*{_TMP_SUFFIX}")):
            if f.is_file():
                f.unlink()
                removed.append(f)
    return tuple(removed)


def write_manifest(
    path: str | os.PathLike[str], kind: str, version: int, /, **fields: Any
) -> dict[str, Any]:
    """Write ``path/manifest.json`` atomically: ``{"format": kind, "format_version": version,
    **fields}`` (fields JSON-ready). Returns what was written."""
    doc = {"format": kind, "format_version": version, **fields}
    write_json(join(path, MANIFEST), doc)
    return doc


def write_json(path: str | os.PathLike[str], obj: Any, *, indent: int | None = 1) -> None:
    """Write ``obj`` as strict JSON (no NaN) to ``path`` atomically, newline-terminated."""
    atomic_write(path, json.dumps(obj, indent=indent, allow_nan=False) + "\n")


def atomic_write(path: str | os.PathLike[str], data: bytes | str) -> None:
    """Write ``data`` (``str`` as UTF-8) to ``path`` atomically, mode :func:`file_mode` (a URL:
    ``vamos_sim._urls.put``)."""
    if is_url(path):
        _urls.put(str(path), data.encode("utf-8") if isinstance(data, str) else data)
        return
    with atomic_path(path) as tmp:
        tmp.write_bytes(data.encode("utf-8") if isinstance(data, str) else data)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """A temporary sibling of ``path`` to write; renamed onto ``path`` when the block ends.

    On success the file is fsynced, given mode :func:`file_mode` and renamed onto ``path``
    (``os.replace``: readers see the old file or the new one, never half of one). On an
    exception it is deleted. For writers that need a path (``np.savez``, ``zipfile``,
    ``savefig``, ``torch.save``); give them a file format explicitly, the name ends ``.tmp``.
    A URL ``path``: the temporary file is local, and its bytes are put at the URL atomically.
    """
    if is_url(path):
        fd, name = tempfile.mkstemp(suffix=_TMP_SUFFIX)
        os.close(fd)
        local = Path(name)
        try:
            yield local
            _urls.put(str(path), local.read_bytes())
        finally:
            local.unlink(missing_ok=True)
        return
    dest = Path(path)
    fd, name = tempfile.mkstemp(dir=dest.parent, prefix=f".{dest.name}.", suffix=_TMP_SUFFIX)
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.chmod(tmp, file_mode())
        os.replace(tmp, dest)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


@functools.cache
def file_mode() -> int:
    """The mode of every output file: ``0o666`` less the process umask (0644 under umask 022),
    what ``open(path, "w")`` gives, so temporary-file writers match plain ones."""
    with contextlib.suppress(OSError):  # Linux: read it without changing it
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return 0o666 & ~int(line.split()[1], 8)
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def check_manifest(
    manifest: Mapping[str, Any], kind: str, version: int, *, where: str
) -> Mapping[str, Any]:
    """``manifest`` if it is format ``kind`` version ``version``; else an :class:`OutputError`
    naming what ``where`` holds instead (for readers of an output)."""
    if manifest.get("format") != kind:
        raise OutputError(
            f"{where} is not a {kind}: its {MANIFEST} names format {manifest.get('format')!r}"
        )
    if manifest.get("format_version") != version:
        raise OutputError(
            f"{where} is a {kind} of format version {manifest.get('format_version')!r}; this "
            f"vamos-sim reads version {version}: make it again with this version"
        )
    return manifest


#: Timestamp of every ``.npz`` member (zip's earliest), so equal arrays give equal bytes.
_NPZ_EPOCH = (1980, 1, 1, 0, 0, 0)
# A ZipInfo passed to ZipFile.open carries its own level: ``_compresslevel`` up to Python 3.12,
# ``compress_level`` from 3.13.
_LEVEL_ATTR = (
    "compress_level" if "compress_level" in zipfile.ZipInfo.__slots__ else "_compresslevel"
)


def write_npz(
    path: str | os.PathLike[str], members: Mapping[str, NDArray[Any]], *, level: int = 1
) -> str:
    """Write ``members`` (name -> array, no object arrays) as an ``.npz`` at ``path``
    atomically and reproducibly (fixed member timestamps: the same arrays give the same bytes);
    ``np.load(path, allow_pickle=False)`` reads it. level: zlib level. Returns the file's
    sha256."""
    if is_url(path):
        data = npz_bytes(members, level=level)
        atomic_write(path, data)
        return hashlib.sha256(data).hexdigest()
    with atomic_path(path) as tmp:
        _write_zip(tmp, members, level)
        digest = file_sha256(tmp)
    return digest


def npz_bytes(members: Mapping[str, NDArray[Any]], *, level: int = 1) -> bytes:
    """The bytes :func:`write_npz` would write for ``members`` (the same bytes, built in
    memory): for a worker that hands a shard to the process that writes it."""
    buf = io.BytesIO()
    _write_zip(buf, members, level)
    return buf.getvalue()


def _write_zip(
    target: str | os.PathLike[str] | io.BytesIO, members: Mapping[str, NDArray[Any]], level: int
) -> None:
    with zipfile.ZipFile(target, "w", allowZip64=True) as zf:
        for name, arr in members.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_NPZ_EPOCH)
            info.compress_type = zipfile.ZIP_DEFLATED
            setattr(info, _LEVEL_ATTR, level)
            with zf.open(info, "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asarray(arr), allow_pickle=False)


def file_sha256(path: str | os.PathLike[str]) -> str:
    """Hex sha256 of a file's bytes (a local file or a URL)."""
    if is_url(path):
        return _urls.sha256(str(path))
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def join(root: str | os.PathLike[str], name: str) -> Location:
    """``root / name``: a URL for a URL ``root``, else a ``Path``."""
    return _urls.join(str(root), name) if is_url(root) else Path(root) / name


def exists(path: str | os.PathLike[str]) -> bool:
    """Whether a file or directory (a prefix, on an object store) is at ``path`` or URL."""
    return _urls.exists(str(path)) if is_url(path) else Path(path).exists()


def is_file(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` (or URL) is a file."""
    return _urls.is_file(str(path)) if is_url(path) else Path(path).is_file()


def is_dir(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` (or URL) is a directory (a prefix with objects, on an object store)."""
    return _urls.is_dir(str(path)) if is_url(path) else Path(path).is_dir()


def read_bytes(path: str | os.PathLike[str]) -> bytes:
    """The bytes of the file at ``path`` or URL (``FileNotFoundError`` if there is none)."""
    if not is_url(path):
        return Path(path).read_bytes()
    data = _urls.read(str(path))
    if data is None:
        raise FileNotFoundError(f"no file at {str(path)!r}")
    return data


def npz_source(path: str | os.PathLike[str]) -> Path | io.BytesIO:
    """What ``np.load`` reads the ``.npz`` at ``path`` from: the local path itself, or the
    bytes of a URL (read whole: shards are small)."""
    return io.BytesIO(read_bytes(path)) if is_url(path) else Path(path)
