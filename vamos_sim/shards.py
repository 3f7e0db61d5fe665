"""One sharded, resumable output: the job ``collect``, ``terrains generate`` and ``vlm-data`` run.

A command describes its output as a :class:`ShardedJob` (its kind, its files, its plan, how a
shard's bytes and manifest record come from a job's result, its manifest) and hands it to
:func:`run_sharded`, which does, in this order and nowhere else:

1. refuse what ``out`` must not be (``outputs.check_output``), then open the executor, so a
   cluster that cannot be used fails with ``out`` untouched;
2. lock, then prepare ``out`` (``outputs.open_output``: the writer lock before ``--force``
   removes anything, and then only the command's own files; stale temporary files go);
3. plan: :meth:`ShardedJob.plan`, the shards, each a file name and a job of plain data;
4. verify what is on disk: a shard is kept when the manifest found there (a resume) records it
   with the sha256 of its file (and :meth:`ShardedJob.reuse` can read it); any other shard is
   built, and one that was there (damaged, or a file the manifest does not record) is named in a
   log line;
5. map the missing shards over the executor (``vamos_sim.executors``): ``build(job)`` is a
   module-level function of plain data, deterministic, writing nothing; it returns a mapping
   holding the shard's ``"file"``;
6. write each shard as its result arrives, atomically, in this process (so a retried task never
   writes twice and the workers need no file system in common with it), record it in the
   manifest (``complete: false``) and in ``run.json``;
7. finish (:meth:`ShardedJob.finish`: what the command makes of all its shards), write the
   manifest last (``complete: true``) and ``run.json``.

The manifest holds no path, time or machine (the same inputs give the same bytes anywhere); what
the run did goes in ``run.json`` (:meth:`ShardedJob.run_record`). This is a utility module like
``vamos_sim.outputs``: it imports no layer of the package.
"""

from __future__ import annotations

import hashlib
import logging
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from vamos_sim.executors import make_executor
from vamos_sim.logs import progress
from vamos_sim.outputs import (
    Location,
    Prepared,
    atomic_write,
    check_output,
    exists,
    file_sha256,
    is_file,
    join,
    location,
    open_output,
    write_manifest,
    write_run,
)

__all__ = ["Done", "Shard", "ShardProblem", "ShardReport", "ShardedJob", "run_sharded"]

log = logging.getLogger(__name__)


def run_sharded(
    job: ShardedJob,
    out: Location,
    *,
    force: bool,
    build: Callable[[Any], Mapping[str, Any]],
    executor: str = "local",
    workers: int | None = None,
    address: str | None = None,
    show_progress: bool = True,
) -> ShardReport:
    """Make, finish or re-check the sharded output ``job`` describes in ``out``; see the module
    docstring for the steps.

    out: the output directory or fsspec URL (normalised with ``outputs.location``).
    force: replace an output of ``job.kind`` made with other settings (``outputs.open_output``).
    build: ``build(job_input) -> {"file": shard name, ...}``, run by the executor for each
        missing shard (module-level, so spawned processes and Ray tasks can run it).
    executor, workers, address: ``vamos_sim.executors.make_executor``'s.
    show_progress: a progress bar (``vamos_sim.logs.progress``; ``--no-progress`` is False).
    """
    out = location(out)
    t0 = time.perf_counter()
    check_output(out, job.kind, ignore=job.ignore)
    with (
        make_executor(executor, workers=workers, address=address) as ex,
        open_output(
            out,
            job.kind,
            command=job.command,
            force=force,
            owned=job.owned,
            changes=job.changes,
            ignore=job.ignore,
        ) as prep,
    ):
        plan = job.plan(prep)
        done, missing = _verify(job, out, plan, prep)
        n_workers = min(ex.slots, max(1, len(missing)))
        parallel = n_workers > 1 or ex.name != "local"

        def report(built: Sequence[str]) -> ShardReport:
            ordered = tuple(done[s.file] for s in plan if s.file in done)
            return ShardReport(
                out=out,
                executor=ex.name,
                workers=n_workers,
                built=len(built),
                reused=len(ordered) - len(built),
                seconds=time.perf_counter() - t0,
                done=ordered,
            )

        def record_run(built: Sequence[str]) -> None:
            fields = job.run_record(report(built))
            if fields is not None:
                write_run(out, job.command, **fields)

        write_manifest(out, job.kind, job.version, **job.manifest(report(()).done, complete=False))
        by_file = {s.file: s for s in missing}
        built: list[str] = []
        bar = progress(
            sum(s.size for s in plan),
            desc=job.progress_desc,
            unit=job.progress_unit,
            initial=sum(s.size for s in plan if s.file in done),
            enabled=show_progress,
        )
        try:
            inputs = (job.inputs(s, parallel=parallel) for s in missing)
            for result in ex.map_unordered(build, inputs):
                shard = by_file[result["file"]]
                data, value = job.accept(shard, result)
                atomic_write(join(out, shard.file), data)
                sha = hashlib.sha256(data).hexdigest()
                done[shard.file] = Done(shard, job.record(shard, value, sha), value, built=True)
                built.append(shard.file)
                write_manifest(
                    out, job.kind, job.version, **job.manifest(report(built).done, complete=False)
                )
                record_run(built)
                bar.update(shard.size)
        except KeyboardInterrupt:
            job.interrupted(len(done), len(plan))
            raise
        finally:
            bar.close()
        write_manifest(out, job.kind, job.version, **job.finish(report(built).done))
        record_run(built)
        return report(built)


@dataclass(frozen=True)
class Shard:
    """One shard of a plan."""

    file: str
    """Its file, relative to the output (``shard_00000.npz``, ``trajectories/terrain_0000.npz``);
    its manifest record's ``"file"``."""
    job: Mapping[str, Any]
    """Plain data: what ``build`` needs to make it (with what :meth:`ShardedJob.inputs` adds)."""
    size: int = 1
    """Its weight in the progress bar (1: a shard; a terrain set counts its terrains)."""


@dataclass(frozen=True)
class Done:
    """A shard in the output: built by this run, or found on disk and kept."""

    shard: Shard
    """The shard of the plan."""
    record: dict[str, Any]
    """Its manifest record (``"file"``, ``"sha256"`` and the command's fields)."""
    value: Any
    """What the command read from it (:meth:`ShardedJob.accept` / :meth:`ShardedJob.reuse`)."""
    built: bool
    """Whether this run built it."""


@dataclass(frozen=True)
class ShardReport:
    """What :func:`run_sharded` did (also :meth:`ShardedJob.run_record`'s argument, so far)."""

    out: Location
    """The output directory or URL."""
    executor: str
    """``local`` or ``ray``."""
    workers: int
    """Jobs run at once: the executor's slots, at most one per missing shard (1 for none)."""
    built: int
    """Shards built and written by this run."""
    reused: int
    """Shards found on disk, verified and kept."""
    seconds: float
    """Wall time since :func:`run_sharded` was called."""
    done: tuple[Done, ...]
    """The shards in the output, in plan order."""


class ShardProblem(Exception):
    """Raised by :meth:`ShardedJob.reuse`: the shard on disk cannot be kept (why, in words); it
    is built again."""


class ShardedJob(ABC):
    """One command's sharded output, as :func:`run_sharded` runs it. Set the class attributes;
    implement :meth:`changes`, :meth:`plan`, :meth:`accept`, :meth:`record` and
    :meth:`manifest`; the other methods have defaults."""

    kind: str
    """The manifest's ``format`` (``"vamos-sim terrain set"``)."""
    version: int
    """The manifest's ``format_version``."""
    command: str
    """The command writing (``"vamos-sim collect"``): in the writer lock and ``run.json``."""
    owned: Sequence[str]
    """Globs of every file the command writes in the output (``--force`` removes these only)."""
    ignore: Sequence[str] = ()
    """Globs of names that do not make a directory non-empty (stale temporary files)."""
    progress_desc: str = "shards"
    """The progress bar's label."""
    progress_unit: str = "shard"
    """The progress bar's unit (what :attr:`Shard.size` counts)."""
    rebuild_note: str = "rebuilding shard {path}: {why}"
    """The log line naming a shard found on disk that is built again (``{path}``, ``{why}``)."""

    @abstractmethod
    def changes(self, found: dict[str, Any]) -> str | None:
        """Given the manifest found in the output, None if it is this job's (resume), else what
        differs, in a few words (``"seed: 1 -> 2"``)."""
        ...

    @abstractmethod
    def plan(self, prep: Prepared) -> list[Shard]:
        """Every shard of the output, in order; called once the output is locked and prepared
        (``prep``: what was there), so it may write what belongs before the shards."""
        ...

    def inputs(self, shard: Shard, *, parallel: bool) -> Any:
        """The argument of ``build`` for ``shard``, made as the executor asks for it (so only the
        shards in flight hold their inputs). parallel: whether jobs run in several processes or
        on a cluster (else one process runs them one by one). Default: ``shard.job``."""
        return shard.job

    @abstractmethod
    def accept(self, shard: Shard, result: Mapping[str, Any]) -> tuple[bytes, Any]:
        """``build``'s ``result`` for ``shard``: ``(the shard file's bytes, the value the
        command keeps of it)``; raise here to refuse a result (it is not written)."""
        ...

    @abstractmethod
    def record(self, shard: Shard, value: Any, sha256: str) -> dict[str, Any]:
        """The manifest record of ``shard``, written now with digest ``sha256`` (``"file"`` and
        ``"sha256"`` among its fields)."""
        ...

    def reuse(self, shard: Shard, path: Location, record: Mapping[str, Any]) -> Any:
        """The value the command keeps of ``shard``, found at ``path`` with the sha256 its
        manifest ``record`` names; raise :class:`ShardProblem` to build it again. Default:
        None (the record says all)."""
        return None

    @abstractmethod
    def manifest(self, done: Sequence[Done], *, complete: bool) -> dict[str, Any]:
        """The manifest's fields after ``format`` and ``format_version``, the shards ``done``
        so far (in plan order) recorded."""
        ...

    def finish(self, done: Sequence[Done]) -> dict[str, Any]:
        """What the command makes of every shard (``done``, in plan order) once all are there;
        returns the last manifest's fields. Default: :meth:`manifest` with ``complete=True``."""
        return self.manifest(done, complete=True)

    def run_record(self, report: ShardReport) -> dict[str, Any] | None:
        """The fields of ``run.json`` after each shard built and at the end (``report``: so
        far); None writes none. Default: None."""
        return None

    def interrupted(self, written: int, total: int) -> None:
        """Called on Ctrl-C with ``written`` of ``total`` shards in the output, before the
        interrupt goes on. Default: a debug line (the command line says what to do)."""
        log.debug("interrupted with %d of %d shards written", written, total)


def _verify(
    job: ShardedJob, out: Location, plan: Sequence[Shard], prep: Prepared
) -> tuple[dict[str, Done], list[Shard]]:
    """The shards of ``plan`` already in ``out`` and good, and those to build."""
    found = prep.manifest if prep.state == "resume" and prep.manifest is not None else {}
    recorded = {r["file"]: r for r in found.get("shards", []) if isinstance(r, dict)}
    done: dict[str, Done] = {}
    missing: list[Shard] = []
    for shard in plan:
        path = join(out, shard.file)
        rec = recorded.get(shard.file)
        why: str | None = None
        if rec is None:
            why = "the manifest does not record it" if exists(path) else None
        elif not is_file(path):
            why = "missing"
        elif file_sha256(path) != rec.get("sha256"):
            why = "its sha256 differs from the one the manifest recorded"
        else:
            try:
                value = job.reuse(shard, path, rec)
            except ShardProblem as e:
                why = str(e)
            else:
                done[shard.file] = Done(shard, dict(rec), value, built=False)
                continue
        if why is not None:
            log.warning(job.rebuild_note.format(path=path, why=why))
        missing.append(shard)
    return done, missing
