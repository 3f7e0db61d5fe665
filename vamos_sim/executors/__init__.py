"""Where sharded work runs: processes on this machine (``local``) or a Ray cluster (``ray``).

A long command (``vamos-sim collect``, ``vamos-sim terrains generate``, ``vamos-sim vlm-data``)
splits its output into shards and hands the work of each shard to an :class:`Executor` as one
plain, picklable job (``vamos_sim.shards.run_sharded`` does this for all of them)::

    with make_executor("ray", address="10.0.0.5:6379") as ex:
        for result in ex.map_unordered(build_shard, jobs):   # in completion order
            write(result)                                     # by the caller, atomically

The executor only runs ``fn(job)`` somewhere and hands the result back; the caller decides the
jobs and writes every shard itself (so a shard is written once, by one process, whichever
executor ran it, and a retried task can never write twice). ``fn`` must be a module-level
function of plain data, deterministic, with no side effects outside its return value: then a
task that is retried (a worker killed, a node lost) gives the same result, and a run on either
executor gives the same shards, byte for byte.

This is a utility module like ``vamos_sim.outputs``: it imports no layer of the package.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from typing import Any, Protocol, TypeVar

from vamos_sim.errors import UserError
from vamos_sim.executors._local import LocalExecutor

__all__ = ["EXECUTORS", "Executor", "LocalExecutor", "make_executor"]

J = TypeVar("J")
R = TypeVar("R")

#: Executor names accepted by ``make_executor`` and the ``--executor`` options.
EXECUTORS: tuple[str, ...] = ("local", "ray")


class Executor(Protocol):
    """Runs ``fn(job)`` for many jobs in parallel, results in completion order. Context-managed."""

    name: str
    """``local`` or ``ray``."""
    slots: int
    """How many jobs run at once (worker processes, or the cluster's CPUs); 1: in this process."""

    def map_unordered(self, fn: Callable[[Any], R], jobs: Iterable[Any]) -> Iterator[R]:
        """``fn(job)`` for every job, each result as soon as it is ready. ``jobs`` is consumed
        lazily, a few per slot ahead, so a job may carry its inputs (a shard's terrains) without
        all of them being in memory at once. An error of a job is raised here, as raised by
        ``fn`` (the pending jobs are cancelled)."""
        ...

    def close(self) -> None:
        """Release the processes or the cluster connection this executor opened."""
        ...

    def __enter__(self) -> Executor: ...

    def __exit__(self, *exc: object) -> None: ...


def make_executor(
    name: str,
    *,
    workers: int | None = None,
    address: str | None = None,
    max_retries: int = 3,
) -> Executor:
    """Open executor ``name``.

    workers: ``local`` worker processes (None: one per available CPU; 1: in this process);
    ignored by ``ray``, which runs one task per CPU of the cluster. address: ``ray`` only, the
    cluster to join (``HOST:PORT`` of a ``ray start --head``, ``ray://HOST:10001``, or ``auto``);
    None: the cluster this process is already connected to, else ``RAY_ADDRESS``, else a new
    local one. max_retries: ``ray`` only, how often a task whose worker died or whose node was
    lost is run again before the command fails.
    """
    if name == "local":
        if address is not None:
            raise UserError(
                f"--address {address!r} is for --executor ray; drop it, or add --executor ray"
            )
        return LocalExecutor(workers=workers)
    if name == "ray":
        from vamos_sim.executors._ray import RayExecutor

        return RayExecutor(address=address, max_retries=max_retries)
    raise UserError(f"unknown executor {name!r}; valid executors: {', '.join(EXECUTORS)}")
