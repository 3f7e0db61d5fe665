"""The ``ray`` executor: one Ray task per job on a Ray cluster (``pip install 'vamos-sim[ray]'``).

Each job is one task of one CPU (``num_cpus=1``: the engine steps one thread per task). A task
whose worker process dies or whose node is lost is run again by Ray, up to ``max_retries`` times
(``max_retries``), and so is one that raised an ``OSError`` (a full or flaky local disk);
any other error of a job is deterministic and is raised at once. Results come back to the
calling process through Ray's object store, so the workers need no file system in common with
it: the caller writes every shard. Jobs are submitted a few per CPU ahead of the results.

Before any work: the address is checked to answer (a TCP connect with a short timeout, so an
unreachable cluster fails in seconds with the address and how to start one, not after Ray's own
minute-long retries), and every alive node is asked which vamos-sim it has: a node without the
package, or with another version than this process, is named with the fix.
"""

from __future__ import annotations

import contextlib
import importlib.metadata
import itertools
import logging
import socket
from collections.abc import Callable, Iterable, Iterator
from typing import Any, TypeVar

from vamos_sim._closing import Closing
from vamos_sim.errors import UserError

log = logging.getLogger(__name__)

R = TypeVar("R")

INSTALL_HINT = "the ray executor needs Ray: pip install -e '.[ray]' (or vamos-sim[ray])"
START_HINT = (
    "start one with `ray start --head` (it prints the address to pass, HOST:6379), "
    "or leave --address out to start a local cluster"
)
#: The distribution every worker must have (its version must equal this process's).
PACKAGE = "vamos-sim"
#: Seconds to wait for the cluster's address to accept a TCP connection.
CONNECT_TIMEOUT_S = 5.0
_AHEAD = 2


def _import_ray() -> Any:
    try:
        import ray
    except ImportError as e:
        raise ModuleNotFoundError(f"{INSTALL_HINT} ({e})") from e
    return ray


def check_reachable(address: str, *, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """Raise a one-line ``UserError`` unless ``address`` (``HOST:PORT`` or ``ray://HOST:PORT``)
    accepts a TCP connection within ``timeout_s``. ``auto`` and ``local`` are left to Ray."""
    if address in ("auto", "local"):
        return
    hostport = address.removeprefix("ray://")
    host, sep, port = hostport.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise UserError(
            f"--address {address!r} is not HOST:PORT (or ray://HOST:PORT, or auto); {START_HINT}"
        )
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s):
            pass
    except OSError as e:
        why = "timed out" if isinstance(e, TimeoutError) else (e.strerror or type(e).__name__)
        raise UserError(
            f"no Ray cluster answers at --address {address!r} ({why}); {START_HINT}"
        ) from None


class RayExecutor(Closing):
    """Jobs as Ray tasks; see the module docstring."""

    name = "ray"

    def __init__(
        self, *, address: str | None = None, max_retries: int = 3, package: str = PACKAGE
    ) -> None:
        if isinstance(max_retries, bool) or not isinstance(max_retries, int) or max_retries < 0:
            raise ValueError(f"max_retries must be a whole number >= 0, got {max_retries!r}")
        ray = _import_ray()
        self._ray = ray
        self.max_retries = max_retries
        self._owned = False
        if ray.is_initialized():
            if address is not None:
                log.warning("already connected to a Ray cluster: --address %s is not used", address)
        else:
            if address is not None:
                check_reachable(address)
            try:
                ray.init(
                    address=address,
                    logging_level=logging.WARNING,
                    include_dashboard=False,
                    configure_logging=False,
                )
            except ConnectionError as e:
                where = address or "auto"
                raise UserError(
                    f"cannot join the Ray cluster at --address {where!r} "
                    f"({' '.join(str(e).split())[:200]}); {START_HINT}"
                ) from None
            self._owned = True
        try:
            check_workers(ray, package)
        except BaseException:
            self.close()
            raise
        self.slots = max(1, int(ray.cluster_resources().get("CPU", 1)))

    def map_unordered(self, fn: Callable[[Any], R], jobs: Iterable[Any]) -> Iterator[R]:
        """See ``Executor.map_unordered``."""
        ray = self._ray
        task = ray.remote(num_cpus=1, max_retries=self.max_retries, retry_exceptions=[OSError])(fn)
        it = iter(jobs)
        pending = [task.remote(j) for j in itertools.islice(it, self.slots * _AHEAD)]
        try:
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                for job in itertools.islice(it, len(ready)):
                    pending.append(task.remote(job))
                for ref in ready:
                    yield self._get(ref)
        except BaseException:
            for ref in pending:
                with contextlib.suppress(Exception):
                    ray.cancel(ref, force=True)
            raise

    def _get(self, ref: Any) -> Any:
        ray = self._ray
        try:
            return ray.get(ref)
        except ray.exceptions.RayTaskError as e:
            cause = e.cause if isinstance(getattr(e, "cause", None), BaseException) else None
            missing = _missing_module(cause if cause is not None else e)
            if missing is not None:
                raise UserError(
                    f"a Ray worker cannot import {missing!r}: install {PACKAGE}[ray] of this "
                    f"version ({_version(PACKAGE)}) in the Python every node of the cluster runs"
                ) from None
            if cause is not None:
                raise cause from None  # the job's own error, as the local executor raises it
            raise
        except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError) as e:
            raise RuntimeError(
                f"a Ray task failed {self.max_retries + 1} times (its worker died or its node "
                f"was lost: {type(e).__name__}); re-run the same command to finish what is left"
            ) from None

    def close(self) -> None:
        """Disconnect from (and, if this executor started it, stop) the local Ray instance."""
        if self._owned and self._ray.is_initialized():
            self._ray.shutdown()
        self._owned = False


def _version(package: str) -> str:
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return "?"


def _missing_module(err: BaseException) -> str | None:
    """The module name of a ``No module named 'X'`` among ``err`` and its causes, if any."""
    seen = 0
    e: BaseException | None = err
    while e is not None and seen < 8:
        if isinstance(e, ModuleNotFoundError) and e.name:
            return str(e.name)
        text = str(e)
        if "No module named '" in text:
            return text.split("No module named '", 1)[1].split("'", 1)[0]
        e, seen = e.__cause__ or e.__context__, seen + 1
    return None


def check_workers(ray: Any, package: str = PACKAGE) -> None:
    """Ask every alive node of the cluster for its version of ``package`` (a zero-CPU task
    pinned to each node, of a standard-library function, so it runs without vamos-sim); raise
    a one-line ``UserError`` naming the node and the package where it is missing or differs."""
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    want = _version(package)
    probe = ray.remote(num_cpus=0, max_retries=1)(importlib.metadata.version)
    nodes = [n for n in ray.nodes() if n.get("Alive")]
    refs = [
        (
            n.get("NodeManagerAddress", "?"),
            probe.options(
                scheduling_strategy=NodeAffinitySchedulingStrategy(n["NodeID"], soft=False)
            ).remote(package),
        )
        for n in nodes
    ]
    for ip, ref in refs:
        try:
            got = ray.get(ref, timeout=120)
        except ray.exceptions.RayTaskError:
            raise UserError(
                f"the Ray workers on node {ip} lack the package {package!r} (not installed in "
                f"the Python they run): install {package}[ray]=={want} on every node"
            ) from None
        if got != want:
            raise UserError(
                f"the Ray workers on node {ip} run {package} {got}, this process {want}: "
                f"install {package}=={want} on every node (the data must come from one code)"
            )
