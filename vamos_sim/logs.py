"""Logging for the command line, and MuJoCo's own messages routed into it.

MuJoCo writes its warnings (``Nan, Inf or huge value in QPOS ...``) to stdout and appends them to
``MUJOCO_LOG.TXT`` in the working directory unless a user warning handler is set;
:func:`route_mujoco_warnings` sets one that sends them to the ``mujoco`` logger (so they appear in
the command's own output, on stderr, and no file is written). ``mujoco.mjx`` prints ``Failed to
import warp`` lines on import when NVIDIA Warp is not installed (the JAX implementation, the one
vamos-sim uses, does not need it); :func:`quiet_mjx_import` turns them into one debug message.

Nothing happens on import: the CLI calls :func:`setup_cli_logging`; library users who want the
same call :func:`route_mujoco_warnings` themselves.
"""

from __future__ import annotations

import contextlib
import io
import logging
import threading
from collections import Counter
from collections.abc import Iterator

log = logging.getLogger("mujoco")

#: The same MuJoCo warning (its text without numbers) is logged this many times, then once more
#: to say that further ones are shown at DEBUG level only (diverging rollouts repeat them).
MAX_REPEATS = 5

_lock = threading.Lock()
_seen: Counter[str] = Counter()


def _key(msg: str) -> str:
    return "".join("#" if c.isdigit() else c for c in msg)


def _on_mujoco_warning(msg: str) -> None:
    """MuJoCo's user warning handler (may be called from MuJoCo's worker threads)."""
    text = str(msg).strip()
    with _lock:
        _seen[_key(text)] += 1
        n = _seen[_key(text)]
    if n <= MAX_REPEATS:
        log.warning("%s", text)
        if n == MAX_REPEATS:
            log.warning("further MuJoCo warnings like this one are logged at DEBUG level only")
    else:
        log.debug("%s", text)


def route_mujoco_warnings() -> None:
    """Send MuJoCo's warnings to the ``mujoco`` logger instead of stdout and
    ``./MUJOCO_LOG.TXT`` (process-wide; idempotent)."""
    import mujoco

    mujoco.set_mju_user_warning(_on_mujoco_warning)


def setup_cli_logging(level: int = logging.INFO) -> None:
    """The command line's logging: ``LEVEL name: message`` on stderr, MuJoCo's warnings
    included (:func:`route_mujoco_warnings`)."""
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    route_mujoco_warnings()


@contextlib.contextmanager
def quiet_mjx_import() -> Iterator[None]:
    """Import ``mujoco.mjx`` inside this block: what it prints on import (``Failed to import
    warp: ...`` without NVIDIA Warp) becomes one debug message of the ``mujoco.mjx`` logger."""
    out = io.StringIO()
    try:
        with contextlib.redirect_stdout(out):
            yield
    finally:
        text = " ".join(out.getvalue().split())
        if text:
            logging.getLogger("mujoco.mjx").debug(
                "on import: %s (the optional Warp backend is missing; the JAX backend is used)",
                text,
            )
