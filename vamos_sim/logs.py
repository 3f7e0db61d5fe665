"""Logging for the command line, and MuJoCo's own messages routed into it.

MuJoCo writes its warnings (``Nan, Inf or huge value in QPOS ...``) to stdout and appends them to
``MUJOCO_LOG.TXT`` in the working directory unless a user warning handler is set;
:func:`route_mujoco_warnings` sets one that sends them to the ``mujoco`` logger (so they appear in
the command's own output, on stderr, and no file is written). ``mujoco.mjx`` prints ``Failed to
import warp`` lines on import when NVIDIA Warp is not installed (the JAX implementation, the one
vamos-sim uses, does not need it); :func:`quiet_mjx_import` turns them into one debug message.

**Progress** of long jobs (terrain sets, collection, training, benchmarks, vlm-data) goes
through :func:`progress`, the one progress reporter: a tqdm bar with rate and time left when
stderr is a terminal, plain ``INFO`` log lines every ``interval_s`` seconds (and at the end)
otherwise, so CI logs stay readable; nothing at all under ``--quiet`` (:func:`set_quiet`, which
the CLI's ``--quiet`` sets along with the WARNING log level). Log lines written while a bar is
shown go through ``tqdm.write``, so they do not tear the bar.

Nothing happens on import: the CLI calls :func:`setup_cli_logging`; library users who want the
same call :func:`route_mujoco_warnings` themselves.
"""

from __future__ import annotations

import contextlib
import io
import logging
import math
import sys
import threading
import time
from collections import Counter
from collections.abc import Iterator
from typing import Any, TextIO

from vamos_sim._closing import Closing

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


class _BarAwareHandler(logging.StreamHandler[TextIO]):
    """stderr, through ``tqdm.write`` while a progress bar is on screen (the bar is redrawn
    below the line instead of being torn by it)."""

    def emit(self, record: logging.LogRecord) -> None:
        if not _bars:
            super().emit(record)
            return
        try:
            from tqdm import tqdm

            tqdm.write(self.format(record), file=self.stream)
        except Exception:  # logging must never raise
            self.handleError(record)


def setup_cli_logging(level: int = logging.INFO, *, quiet: bool = False) -> None:
    """The command line's logging: ``LEVEL name: message`` on stderr, MuJoCo's warnings
    included (:func:`route_mujoco_warnings`). ``quiet``: warnings and errors only on stderr,
    and no progress (:func:`set_quiet`); log files a command adds (``train-policy``'s
    ``train.log``) still get every line."""
    set_quiet(quiet)
    handler = _BarAwareHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    handler.setLevel(logging.WARNING if quiet else logging.NOTSET)
    logging.basicConfig(level=level, handlers=[handler])
    route_mujoco_warnings()


_quiet = False
_bars: set[Progress] = set()


def set_quiet(quiet: bool) -> None:
    """Process-wide: ``True`` silences every :func:`progress` (bars and log lines)."""
    global _quiet
    _quiet = bool(quiet)


def is_quiet() -> bool:
    """Whether :func:`set_quiet` silenced progress."""
    return _quiet


def _duration(seconds: float) -> str:
    """``75`` -> ``1:15``, ``3725`` -> ``1:02:05``."""
    if not math.isfinite(seconds):
        return "?"
    s = round(seconds)
    h, rem = divmod(s, 3600)
    m, sec = divmod(rem, 60)
    return f"{h}:{m:02d}:{sec:02d}" if h else f"{m}:{sec:02d}"


class Progress(Closing):
    """One long job's progress: see the module docstring. Use :func:`progress` to make one.

    ``update(k)`` adds ``k`` done units; ``close()`` (or leaving the ``with`` block) ends it,
    with a last log line off a terminal. Rate and time left count only this run's units
    (``initial`` ones, e.g. shards a resumed job found done, are shown but not timed)."""

    def __init__(
        self,
        total: int | None,
        *,
        desc: str,
        unit: str,
        initial: int = 0,
        enabled: bool = True,
        interval_s: float = 20.0,
        logger: logging.Logger | None = None,
        stream: TextIO | None = None,
        tty: bool | None = None,
    ) -> None:
        self.total, self.n, self.initial = total, initial, initial
        self.desc, self.unit, self.interval_s = desc, unit, interval_s
        self.enabled = enabled and not _quiet
        self.log = logger or logging.getLogger("vamos_sim.progress")
        self.t0 = self.last = time.monotonic()
        self.closed = False
        self._logged = initial - 1  # units done at the last log line
        self._bar: Any = None
        out = sys.stderr if stream is None else stream
        on_tty = (hasattr(out, "isatty") and out.isatty()) if tty is None else tty
        if self.enabled and on_tty:
            from tqdm import tqdm

            self._bar = tqdm(
                total=total, initial=initial, desc=desc, unit=unit, file=out, dynamic_ncols=True
            )
            _bars.add(self)

    def update(self, k: int = 1) -> None:
        """``k`` more units done."""
        self.n += k
        if self._bar is not None:
            self._bar.update(k)
        elif self.enabled and time.monotonic() - self.last >= self.interval_s:
            self._line()

    def line(self) -> str:
        """The plain progress line: ``collect: 3/10 shards (30%), 0.52 shards/s, 0:12 elapsed,
        about 0:13 left``."""
        el = time.monotonic() - self.t0
        done = self.n - self.initial
        rate = done / el if el > 0 else math.nan
        parts = [f"{self.desc}: {self.n}/{self.total if self.total is not None else '?'} "]
        parts[0] += self.unit + ("s" if self.unit and not self.unit.endswith("s") else "")
        if self.total:
            parts[0] += f" ({100 * self.n / self.total:.0f}%)"
        if done > 0:
            per = f"{rate:.3g} {self.unit}/s" if rate >= 1 else f"{1 / rate:.3g} s/{self.unit}"
            parts.append(per)
        parts.append(f"{_duration(el)} elapsed")
        if self.total and done > 0 and self.n < self.total:
            parts.append(f"about {_duration((self.total - self.n) / rate)} left")
        return ", ".join(parts)

    def _line(self) -> None:
        self.last, self._logged = time.monotonic(), self.n
        self.log.info("%s", self.line())

    def close(self) -> None:
        """End the bar (a last log line off a terminal); idempotent."""
        if self.closed:
            return
        self.closed = True
        if self._bar is not None:
            self._bar.close()
            _bars.discard(self)
        elif self.enabled and self._logged != self.n:
            self._line()


def progress(
    total: int | None,
    *,
    desc: str,
    unit: str = "step",
    initial: int = 0,
    enabled: bool = True,
    interval_s: float = 20.0,
) -> Progress:
    """The progress of a long job of ``total`` units (module docstring). ``enabled=False`` (a
    command's ``--no-progress``) or :func:`set_quiet` shows nothing."""
    return Progress(
        total, desc=desc, unit=unit, initial=initial, enabled=enabled, interval_s=interval_s
    )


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
