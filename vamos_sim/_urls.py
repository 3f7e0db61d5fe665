"""fsspec URLs as outputs and inputs (``s3://bucket/sets/paper``, ``gs://...``, ``memory://x``).

A *location* is a local ``Path`` or a URL ``str`` (:func:`location`); ``vamos_sim.outputs``
takes either wherever it takes a path, and this module is its URL half. ``file://`` URLs are
local paths (every local guarantee holds, the writer lock included).

**Atomic writes to a URL** (:func:`put`). A file's bytes are complete in memory before anything
is written, then

- on a file system whose rename is atomic (``_RENAME_ATOMIC``: sftp, HDFS): written under a
  temporary sibling name ``.NAME.XXXXXXXX.tmp`` and moved onto ``NAME``;
- anywhere else (object stores: S3, GCS, Azure; ``memory://``): put under ``NAME`` in one call,
  an object store's PUT (or multipart upload), which makes the object visible whole or not at
  all. A rename there is a copy and a delete, no more atomic than the PUT itself.

Outputs write their manifest last (after the shards it lists), and readers and resumes check
each shard's sha256 against it, so a file that a non-atomic file system (ftp, smb) leaves
truncated by a killed writer is rebuilt, never used.

**Concurrency.** A URL output has no writer lock: object stores have no atomic
create-if-absent that fsspec exposes, and a lock object left by a killed writer on another
machine could never be told stale. Two commands writing the same URL at once are not detected
(beyond each one's manifest check when it starts); each command says so in a warning.

fsspec is imported only when a URL is used.
"""

from __future__ import annotations

import hashlib
import logging
import posixpath
import re
import uuid
from fnmatch import fnmatchcase
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING

from vamos_sim.errors import UserError

if TYPE_CHECKING:
    from fsspec import AbstractFileSystem

log = logging.getLogger(__name__)

_SCHEME = re.compile(r"^([A-Za-z][A-Za-z0-9+.\-]*)://")
#: fsspec protocols whose rename (``mv``) is atomic: write a temporary name, then move it.
_RENAME_ATOMIC = frozenset({"sftp", "ssh", "hdfs", "arrow_hdfs", "webhdfs"})
_TMP_SUFFIX = ".tmp"


def is_url(p: object) -> bool:
    """Whether ``p`` is a URL string (``scheme://...``); a ``Path`` never is."""
    return isinstance(p, str) and _SCHEME.match(p) is not None


def location(p: str | PathLike[str], *, option: str = "--out") -> Path | str:
    """``p`` as a local ``Path``, or as a URL ``str`` (no trailing ``/``) whose file system is
    installed. ``file://`` URLs become local paths. Raises a one-line :class:`UserError` for a
    scheme fsspec has no implementation of (naming the package to install), or a ``Path`` that
    was a URL before ``Path`` merged its ``//`` (``s3:/bucket/x``)."""
    if isinstance(p, Path) or not is_url(p):
        path = Path(p)
        first = path.parts[0] if path.parts else ""
        if first.endswith(":") and _known(first[:-1].lower()):
            raise UserError(
                f"{option} {str(p)!r} looks like a URL that a Path turned into a local path "
                f"(its '//' is gone); pass the URL as a str: '{first}//{'/'.join(path.parts[1:])}'"
            )
        return path
    url = str(p)
    scheme = _scheme(url)
    if scheme in ("file", "local"):
        return Path(url[len(scheme) + 3 :])
    filesystem(url, option=option)
    head, rest = url.split("://", 1)
    return f"{head}://{rest.rstrip('/')}"


def _scheme(url: str) -> str:
    m = _SCHEME.match(url)
    assert m is not None, url
    return m.group(1).lower()


def _known(scheme: str) -> bool:
    from fsspec.registry import known_implementations, registry

    return scheme in known_implementations or scheme in registry


def filesystem(url: str, *, option: str = "--out") -> tuple[AbstractFileSystem, str]:
    """``(file system, path in it)`` of ``url``; a one-line :class:`UserError` naming the
    scheme and the package to install when fsspec has no implementation of it here."""
    import fsspec
    from fsspec.registry import known_implementations

    scheme = _scheme(url)
    try:
        fs, path = fsspec.core.url_to_fs(url)
    except ImportError as e:  # a scheme fsspec knows, whose package is not installed
        cls = known_implementations.get(scheme, {}).get("class", "")
        pkg = cls.split(".")[0] if cls and not cls.startswith("fsspec.") else None
        fix = f"pip install {pkg}" if pkg else str(e).strip().rstrip(".")
        raise UserError(
            f"{option} {url!r}: the {scheme}:// file system needs a package that is not "
            f"installed ({fix}), or give a local path"
        ) from None
    except ValueError as e:
        if "Protocol not known" not in str(e):
            raise UserError(f"{option} {url!r} is not a usable fsspec URL ({e})") from None
        raise UserError(
            f"{option} {url!r}: fsspec has no file system for the scheme {scheme!r}; install the "
            f"package that implements {scheme}:// (s3fs for s3://, gcsfs for gs://, adlfs for "
            "az://), or give a local path"
        ) from None
    return fs, path


def join(root: str, name: str) -> str:
    """URL ``root`` / ``name``."""
    return root + name if root.endswith("://") else f"{root.rstrip('/')}/{name}"


def exists(url: str) -> bool:
    fs, path = filesystem(url)
    return bool(fs.exists(path))


def is_file(url: str) -> bool:
    fs, path = filesystem(url)
    return bool(fs.isfile(path))


def is_dir(url: str) -> bool:
    fs, path = filesystem(url)
    return bool(fs.isdir(path))


def read(url: str) -> bytes | None:
    """The bytes of the file at ``url``, or None if there is none."""
    fs, path = filesystem(url)
    try:
        return bytes(fs.cat_file(path))
    except (FileNotFoundError, IsADirectoryError):
        return None


def sha256(url: str) -> str:
    """Hex sha256 of the file at ``url`` (read in blocks)."""
    fs, path = filesystem(url)
    h = hashlib.sha256()
    with fs.open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def names(url: str) -> list[str]:
    """The names of the entries directly under directory (prefix) ``url``."""
    fs, path = filesystem(url)
    base = path.rstrip("/")
    out = []
    for entry in fs.ls(path, detail=False):
        name = posixpath.basename(str(entry).rstrip("/"))
        if name and str(entry).rstrip("/") != base:
            out.append(name)
    return sorted(out)


def makedirs(url: str) -> None:
    """Create directory ``url`` (a no-op on object stores, where prefixes need no creating)."""
    fs, path = filesystem(url)
    fs.makedirs(path, exist_ok=True)


def put(url: str, data: bytes) -> None:
    """Write ``data`` to ``url`` atomically as the module docstring says (a temporary name and a
    move where the file system renames atomically, else one put of the whole bytes)."""
    fs, path = filesystem(url)
    protocols = {fs.protocol} if isinstance(fs.protocol, str) else set(fs.protocol)
    if not protocols & _RENAME_ATOMIC:
        fs.pipe_file(path, data)
        return
    parent, name = posixpath.split(path)
    tmp = posixpath.join(parent, f".{name}.{uuid.uuid4().hex[:8]}{_TMP_SUFFIX}")
    fs.pipe_file(tmp, data)
    try:
        fs.mv(tmp, path)
    except BaseException:
        if fs.exists(tmp):
            fs.rm_file(tmp)
        raise


def glob_files(url: str, pattern: str) -> list[str]:
    """URLs of the files under ``url`` whose path relative to it matches ``pattern`` (a glob of
    ``/``-separated parts, e.g. ``shard_*.npz``, ``images/*.png``)."""
    fs, path = filesystem(url)
    base = path.rstrip("/")
    parent, _, leaf = pattern.rpartition("/")
    where = f"{base}/{parent}" if parent else base
    if not fs.isdir(where):
        return []
    found = []
    for entry in fs.ls(where, detail=True):
        full = str(entry["name"]).rstrip("/")
        if entry.get("type") == "file" and fnmatchcase(posixpath.basename(full), leaf):
            found.append(join(url, f"{parent}/{posixpath.basename(full)}".lstrip("/")))
    return sorted(found)


def remove(url: str) -> None:
    fs, path = filesystem(url)
    fs.rm_file(path)


def no_lock_warning(url: str, command: str) -> None:
    """Say, once per run, that a URL output has no writer lock (see the module docstring)."""
    log.warning(
        "%s: --out %r is a URL: no writer lock there (object stores have no atomic "
        "create-if-absent); a second command writing it at the same time is not detected, so "
        "run one at a time",
        command,
        url,
    )
