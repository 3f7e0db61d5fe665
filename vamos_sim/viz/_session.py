"""Opening a rerun recording: spawn the viewer (``--rerun``), write a file (``--rerun-save``).

:func:`open_recording` returns a :class:`Recording` (a rerun ``RecordingStream`` with its
default blueprint sent) or ``None`` when neither was asked for, so commands pay nothing for
rerun unless they use it. Where no viewer can be spawned (Linux without ``DISPLAY`` or
``WAYLAND_DISPLAY``, a CI run, no ``rerun`` viewer executable) ``--rerun`` logs one warning
that says so and suggests ``--rerun-save FILE.rrd`` (open it with ``rerun FILE.rrd`` on a
machine with a display); the command's own work goes on, and a ``--rerun-save`` given as well
is still written.
"""

from __future__ import annotations

import logging
import os
import shutil
import sys
from pathlib import Path
from types import TracebackType
from typing import Any

from vamos_sim.errors import UserError
from vamos_sim.outputs import atomic_path

log = logging.getLogger(__name__)

APP_ID = "vamos-sim"
"""The rerun application id of every recording (the viewer keeps one layout per id)."""


def viewer_unavailable() -> str | None:
    """Why no rerun viewer can be spawned here, or None if one can be tried."""
    if os.environ.get("CI", "").lower() not in ("", "0", "false"):
        return "this is a CI run (CI is set)"
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        return "there is no display (DISPLAY and WAYLAND_DISPLAY are unset)"
    if shutil.which("rerun") is None and not _bundled_viewer():
        return "the rerun viewer executable is not installed"
    return None


def _bundled_viewer() -> bool:
    """Whether the ``rerun`` console script sits beside this Python (a venv not on PATH)."""
    return (Path(sys.executable).parent / "rerun").exists()


class Recording:
    """A rerun recording stream that a command logs to; close it (or use ``with``) at the end.

    ``stream`` is the ``rerun.RecordingStream``; ``spawned`` says whether a viewer shows it live;
    ``path`` is the ``.rrd`` file being written, if any: rerun writes a temporary sibling
    (``vamos_sim.outputs.atomic_path``) that becomes ``path`` when the recording is closed, so an
    interrupted job leaves no half recording under that name."""

    def __init__(
        self, stream: Any, *, spawned: bool, path: Path | None, atomic: Any = None
    ) -> None:
        self.stream, self.spawned, self.path = stream, spawned, path
        self._atomic = atomic

    def close(self, exc: BaseException | None = None) -> None:
        """Flush and end the recording; the ``.rrd`` file is complete after this (with ``exc``,
        the job failed: the temporary file is removed instead)."""
        self.stream.flush(timeout_sec=30.0)
        self.stream.disconnect()
        if self._atomic is not None:
            atomic, self._atomic = self._atomic, None
            atomic.__exit__(type(exc) if exc else None, exc, exc.__traceback__ if exc else None)

    def __enter__(self) -> Recording:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close(exc)


def check_save_path(save: Path | None) -> None:
    """``--rerun-save`` must name an ``.rrd`` file in an existing directory (checked before any
    work, so that a long job does not fail at its end)."""
    if save is None:
        return
    if save.suffix != ".rrd":
        raise UserError(f"--rerun-save {str(save)!r} must end in .rrd (a rerun recording file)")
    if save.is_dir():
        raise UserError(f"--rerun-save {str(save)!r} is a directory; give a FILE.rrd")
    if not save.parent.is_dir():
        raise UserError(
            f"--rerun-save {str(save)!r}: directory {str(save.parent)!r} does not exist; "
            "create it or give another path"
        )


def open_recording(
    name: str, *, spawn: bool, save: Path | None, blueprint: Any = None
) -> Recording | None:
    """A recording named ``name`` (rerun's recording name: the command and its subject):
    streamed to a spawned viewer if ``spawn`` and one can be spawned (else a warning, module
    docstring), written to ``save`` if given; None if neither. ``blueprint``: the layout the
    recording opens on (``rerun.blueprint.Blueprint``)."""
    check_save_path(save)
    if not spawn and save is None:
        return None
    why = viewer_unavailable() if spawn else None
    if why is not None:
        hint = (
            f"the recording still goes to {save}"
            if save is not None
            else "pass --rerun-save FILE.rrd to write a recording"
        )
        log.warning(
            "--rerun: cannot open the rerun viewer: %s; %s, and open it with `rerun FILE.rrd` "
            "on a machine with a display",
            why,
            hint,
        )
        if save is None:
            return None
    import rerun as rr

    stream = rr.RecordingStream(APP_ID, make_default=False)
    stream.send_recording_name(name)
    sinks: list[Any] = []
    spawned = False
    if spawn and why is None:
        try:
            rr.spawn(port=9876, connect=False)
            sinks.append(rr.GrpcSink())
            spawned = True
        except Exception as e:  # the viewer failed to start: the job itself goes on
            log.warning(
                "--rerun: the rerun viewer did not start (%s); pass --rerun-save FILE.rrd to "
                "write a recording instead",
                e,
            )
    atomic = None
    if save is not None:
        atomic = atomic_path(save)
        sinks.append(rr.FileSink(str(atomic.__enter__())))
    if not sinks:
        return None
    stream.set_sinks(*sinks, default_blueprint=blueprint)
    if blueprint is not None:
        stream.send_blueprint(blueprint, make_active=True, make_default=True)
    return Recording(stream, spawned=spawned, path=save, atomic=atomic)
