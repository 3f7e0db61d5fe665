"""The ``local`` executor: spawned worker processes on this machine, or this process alone."""

from __future__ import annotations

import contextlib
import itertools
import multiprocessing
import os
import sys
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any, TypeVar

from vamos_sim._closing import Closing

R = TypeVar("R")

#: Jobs submitted ahead per worker: enough to keep every worker busy, few enough that jobs
#: carrying their inputs do not all sit in memory.
_AHEAD = 2


def _available_cpus() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


class LocalExecutor(Closing):
    """``workers`` spawned processes (``spawn``: no fork of a parent's threads or locks), each
    killed with this process on Linux; ``workers=1`` runs every job in this process."""

    name = "local"

    def __init__(self, *, workers: int | None = None) -> None:
        if workers is not None and (
            isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
        ):
            raise ValueError(f"--workers must be a whole number >= 1, got {workers!r}")
        self.slots = int(workers or _available_cpus())
        self._pool: ProcessPoolExecutor | None = None

    def map_unordered(self, fn: Callable[[Any], R], jobs: Iterable[Any]) -> Iterator[R]:
        """See ``Executor.map_unordered``."""
        it = iter(jobs)
        if self.slots <= 1:
            for job in it:
                yield fn(job)
            return
        first = list(itertools.islice(it, self.slots * _AHEAD))
        if len(first) <= 1:  # one job: no pool to start
            for job in first:
                yield fn(job)
            return
        pool = self._open(min(self.slots, len(first)))
        pending: set[Future[R]] = {pool.submit(fn, j) for j in first}
        try:
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for job in itertools.islice(it, len(finished)):
                    pending.add(pool.submit(fn, job))
                for f in finished:
                    yield f.result()
        except BaseException:
            for f in pending:
                f.cancel()
            raise

    def _open(self, n: int) -> ProcessPoolExecutor:
        if self._pool is None:
            self._pool = ProcessPoolExecutor(
                max_workers=n,
                mp_context=multiprocessing.get_context("spawn"),
                initializer=_die_with_parent,
            )
        return self._pool

    def close(self) -> None:
        """Stop the worker processes (cancelling jobs not started)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


def _die_with_parent() -> None:
    """Worker initializer: on Linux, get SIGKILLed when the parent process dies (a killed
    command must not leave workers computing behind it)."""
    if sys.platform.startswith("linux"):
        import ctypes
        import signal

        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, int(signal.SIGKILL))  # SET_PDEATHSIG
