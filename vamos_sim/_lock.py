"""One writer per output directory: an exclusive lock file with the writer's pid and command.

A command that writes an output directory (``terrains generate``, ``collect``, ``vlm-data``)
holds ``DIR/.writer.lock`` while it writes ``DIR``, taken before anything in ``DIR`` is removed
or written (``vamos_sim.outputs.open_output``). The file is created with ``O_CREAT | O_EXCL``
(atomic on local file systems), holds JSON ``{pid, host, started, proc_start, command}`` and is
removed when the writer finishes, fails or is interrupted. A lock left behind by a writer that
was killed (``SIGKILL``, power loss) is *stale*: its pid no longer runs on this host (or runs but
is another process, by its start time in ``/proc``), and the next writer removes it with a
warning. A lock held by a live writer, or one written on another host (whose pid cannot be
checked from here), is refused with :class:`OutputBusy`, a one-line user error naming the
command that holds it.

An fsspec URL output (``s3://...``) has no lock: object stores offer no atomic create that fsspec
exposes, and a lock object left by a writer killed on another machine could never be told stale.
``writer_lock`` of a URL takes nothing and logs a warning that a second writer is not detected
(see ``vamos_sim/_urls.py``); the manifest check when each command starts is all there is.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import socket
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from vamos_sim import _urls
from vamos_sim.errors import UserError

log = logging.getLogger(__name__)

LOCK_NAME = ".writer.lock"
"""The lock file's name in the directory it guards."""
LEGACY_LOCK_NAMES = (".generate.lock",)
"""Names of the lock in vamos-sim before every writer took it (ignored like the lock itself, so
one left by a killed older run does not make a directory look like someone's files)."""


class OutputBusy(UserError):
    """Another live process is writing the same output directory."""


TerrainSetBusy = OutputBusy
"""The name of :class:`OutputBusy` when only ``terrains generate`` took the lock."""


def _proc_start(pid: int) -> str | None:
    """The start time (clock ticks since boot) of process ``pid`` from ``/proc``, if readable."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    # Field 22 (starttime); the command name (field 2) is in parentheses and may hold spaces.
    fields = stat[stat.rfind(")") + 2 :].split()
    return fields[19] if len(fields) > 19 else None


def _alive(pid: int) -> bool:
    """Whether a process ``pid`` exists on this host."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def _holder_is_gone(info: dict[str, Any]) -> bool:
    """Whether the writer a lock file names has certainly stopped (so the lock is stale)."""
    if info.get("host") != socket.gethostname():
        return False  # cannot see its processes from here
    pid = info.get("pid")
    if not isinstance(pid, int) or not _alive(pid):
        return True
    recorded, now = info.get("proc_start"), _proc_start(pid)
    return recorded is not None and now is not None and recorded != now  # pid reused


def _read(path: Path) -> dict[str, Any] | None:
    try:
        info = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return info if isinstance(info, dict) else None


@contextlib.contextmanager
def writer_lock(
    out: Path | str, *, command: str = "vamos-sim terrains generate"
) -> Iterator[Path | None]:
    """Hold the writer lock of directory ``out`` (which must exist) for the ``with`` block.

    command: the command taking it (``vamos-sim collect``), recorded in the lock and named in
    a second writer's error. Raises :class:`OutputBusy` naming the holder's command, pid and
    host when a live process holds it; removes a stale lock (its writer is gone) with a warning
    and takes it. A URL ``out``: no lock (the module docstring), a warning naming ``command``;
    yields None.
    """
    if _urls.is_url(out):
        _urls.no_lock_warning(str(out), command)
        yield None
        return
    path = Path(out) / LOCK_NAME
    me = {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "proc_start": _proc_start(os.getpid()),
        "command": command,
    }
    for _ in range(3):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            info = _read(path)
            if info is None:  # being written this instant, or garbage: look again
                time.sleep(0.05)
                info = _read(path)
            if info is not None and not _holder_is_gone(info):
                holder = info.get("command") or command
                raise OutputBusy(
                    f"--out {str(out)!r} is being written by another `{holder}` (pid "
                    f"{info.get('pid')} on {info.get('host')}, since {info.get('started')}); "
                    f"wait for it to finish or choose another --out. If that process is no "
                    f"longer running, delete {str(path)!r}."
                ) from None
            log.warning("removing a stale lock %s left by %s", path, info or "(unreadable)")
            path.unlink(missing_ok=True)
            continue
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(me, f)
        break
    else:
        raise OutputBusy(f"could not take the lock {str(path)!r}; another writer keeps it")
    try:
        yield path
    finally:
        if _read(path) == me:  # never remove a lock another writer took after ours went stale
            path.unlink(missing_ok=True)
