"""Where a campaign's throws run: one interface, three executors.

An ``Executor`` runs jobs under one ``LoopConfig`` and yields the records in batches:

``SerialExecutor``  in this process, one InterceptionLoop, a batch per throw, in job order;
``PoolExecutor``    on local worker processes (``workers.WorkerPool``), a batch per chunk as
                    chunks finish (not in job order); a worker that dies is replaced and its
                    throws re-run, a throw whose worker dies twice is recorded as
                    ``worker_died``; it notes each worker's peak memory (the benchmark's figure);
``DaskExecutor``    on a Dask cluster, a batch per chunk as chunks finish; a killed worker's
                    chunk runs again on another, a scheduler that goes away raises
                    ``SchedulerLost``; the planar arm's loop by default, another arm's with
                    that arm's chunk runner (the Panda's: ``space_campaign``).

``executor_for(workers, scheduler)`` picks one the way the command line asks for it.
"""

from __future__ import annotations

import contextlib
import functools
import itertools
import logging
import os
import resource
import threading
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol

from lesson_lib.campaign.jobs import Job, require_count
from lesson_lib.campaign.workers import WorkerLost, WorkerPool, chunk_size
from lesson_lib.core.outcomes import Outcome, Reason
from lesson_lib.loop.config import LoopConfig
from lesson_lib.loop.episode import Episode, EpisodeRecord
from lesson_lib.loop.interception import InterceptionLoop

__all__ = [
    "Executor",
    "SerialExecutor",
    "PoolExecutor",
    "DaskExecutor",
    "executor_for",
    "run_job",
    "lost_record",
    "SchedulerUnreachable",
    "SchedulerLost",
    "check_scheduler",
    "dask_worker_loop",
]


class Executor(Protocol):
    """Runs a campaign's jobs.  ``in_process``: the throws run in this process (so a signal
    may cut one of their solves short)."""

    in_process: ClassVar[bool]

    def run(self, jobs: Iterable[Job], config: LoopConfig, n_jobs: int | None = None) -> Iterator[list[EpisodeRecord]]:
        """Yield the records of every job, in batches.  ``n_jobs``, the number of jobs when
        ``jobs`` is a generator, lets an executor size its chunks."""
        ...


def run_job(loop: InterceptionLoop, job: Job) -> EpisodeRecord:
    return loop.run(job.throw, job.seed).to_record(index=job.index)


def executor_for(workers: int = 1, scheduler: str | None = None) -> Executor:
    """The Dask cluster at ``scheduler`` if given, else this process (one worker) or a pool
    of ``workers`` local processes."""
    workers = require_count("workers", workers, 1)
    if scheduler is not None:
        return DaskExecutor(scheduler)
    return SerialExecutor() if workers == 1 else PoolExecutor(workers)


class SerialExecutor:
    """In this process, one InterceptionLoop for every throw; a batch per throw, in job order."""

    in_process: ClassVar[bool] = True

    def run(self, jobs: Iterable[Job], config: LoopConfig, n_jobs: int | None = None) -> Iterator[list[EpisodeRecord]]:
        with InterceptionLoop(config=config) as loop:
            for job in jobs:
                yield [run_job(loop, job)]


# ------------------------------------------------------------------ worker processes
@dataclass(frozen=True)
class _ChunkDone:
    """A chunk's records, from the worker ``pid`` whose peak memory is now ``peak_rss_mb``."""

    records: list[EpisodeRecord]
    pid: int
    peak_rss_mb: float


def _pool_run(loop: InterceptionLoop, jobs: list[Job]) -> _ChunkDone:
    records = [run_job(loop, job) for job in jobs]
    return _ChunkDone(records, os.getpid(), resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)


def lost_record(job: Job, lost: WorkerLost, config: LoopConfig) -> EpisodeRecord:
    """The record of a throw whose worker process died twice while running it."""
    episode = Episode(throw=job.throw, seed=job.seed, config=config, backend=config.meeting_backends()[0])
    episode.outcome, episode.reason = Outcome.ERROR, Reason.WORKER_DIED
    episode.message = f"the worker process running this throw died twice ({lost.status})"
    return episode.to_record(index=job.index)


class PoolExecutor:
    """``workers`` local processes (no more than there are chunks to run), each with its own
    InterceptionLoop; a batch per chunk as chunks finish.  ``peak_rss_mb`` maps each worker
    process that finished a chunk (by pid) to its peak resident memory (MB)."""

    in_process: ClassVar[bool] = False

    def __init__(self, workers: int):
        self.workers = require_count("workers", workers, 1)
        self.peak_rss_mb: dict[int, float] = {}

    def run(self, jobs: Iterable[Job], config: LoopConfig, n_jobs: int | None = None) -> Iterator[list[EpisodeRecord]]:
        n = len(jobs) if isinstance(jobs, Sequence) else n_jobs
        chunk = chunk_size(n, self.workers) if n else 8
        with WorkerPool(self.workers, functools.partial(InterceptionLoop, config=config), _pool_run) as pool:
            for done, lost in pool.imap(jobs, chunk):
                records = self._note(done) if done else []  # nothing done: the chunk's worker died
                yield records + [lost_record(item.item, item, config) for item in lost]

    def _note(self, done: _ChunkDone) -> list[EpisodeRecord]:
        self.peak_rss_mb[done.pid] = max(self.peak_rss_mb.get(done.pid, 0.0), done.peak_rss_mb)
        return done.records


# ------------------------------------------------------------------ Dask
class SchedulerUnreachable(RuntimeError):
    """No Dask scheduler answers at the address (or dask is not installed)."""


def check_scheduler(address: str, timeout_s: float = 5.0) -> None:
    """Connect to the Dask scheduler once, within ``timeout_s``; SchedulerUnreachable in
    one line if that fails."""
    try:
        from dask.distributed import Client
    except ImportError:
        raise SchedulerUnreachable("needs dask.distributed: pip install 'lesson_lib[parallel]'") from None
    try:
        with Client(address, timeout=timeout_s):
            return
    except Exception as exc:  # OSError, TimeoutError, ValueError for an address dask cannot parse
        detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise SchedulerUnreachable(
            f"no Dask scheduler answers at {address} within {timeout_s:g} s ({detail})"
        ) from None


_DASK_LOOPS = threading.local()  # a Dask worker thread's loops, one per kind, built on its first chunk


def dask_worker_loop(make: Callable[[Any], Any], config: Any) -> Any:
    """In a Dask worker: the loop ``make(config)`` of this thread (a worker with several
    threads runs a chunk on each, and a loop, its simulator with it, is not shared between
    them), built on the thread's first chunk and again when the configuration changes."""
    loops = _DASK_LOOPS.__dict__
    loop = loops.get(make)
    if loop is None or loop.config != config:
        if loop is not None:
            loop.close()
        loops[make] = loop = make(config)
    return loop


def _planar_loop(config: LoopConfig) -> InterceptionLoop:
    return InterceptionLoop(config=config)


def _dask_run(jobs: Sequence[Job], config: LoopConfig) -> list[EpisodeRecord]:
    loop = dask_worker_loop(_planar_loop, config)
    return [run_job(loop, job) for job in jobs]


class SchedulerLost(RuntimeError):
    """The Dask scheduler went away during the campaign (the records finished before it are
    kept; a journal lets ``--resume`` run the rest)."""


class DaskExecutor:
    """The Dask cluster at ``scheduler``: the jobs in chunks (four per worker, at most
    ``largest_chunk`` throws), two chunks per worker in flight at a time (so memory does not
    grow with the number of throws), a batch per chunk as chunks finish.  A worker that dies
    is replaced by its nanny and the scheduler runs its chunk again elsewhere; a chunk whose
    workers died more often than Dask allows (``distributed.scheduler.allowed-failures``) is
    recorded as ``worker_died``.  A scheduler that goes away raises ``SchedulerLost``.

    ``run_chunk(jobs, config)`` runs a chunk in a worker (a module-level function: Dask sends
    it by name), ``lost(job, WorkerLost, config)`` makes the record of a throw whose workers
    died; both are the planar arm's unless an arm gives its own."""

    in_process: ClassVar[bool] = False

    def __init__(
        self,
        scheduler: str,
        run_chunk: Callable[[Sequence[Job], Any], list[Any]] = _dask_run,
        lost: Callable[[Job, WorkerLost, Any], Any] = lost_record,
        largest_chunk: int = 8,
    ):
        self.scheduler, self.run_chunk, self.lost = scheduler, run_chunk, lost
        self.largest_chunk = require_count("largest_chunk", largest_chunk, 1)

    def run(self, jobs: Iterable[Job], config: Any, n_jobs: int | None = None) -> Iterator[list[Any]]:
        try:
            from dask.distributed import Client, as_completed
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise SchedulerUnreachable(
                "--scheduler needs dask.distributed: pip install 'lesson_lib[parallel]'"
            ) from exc
        if isinstance(jobs, Sequence):
            n_jobs = len(jobs)
        client = Client(self.scheduler, timeout=10)
        quiet = _quiet_client_logs()  # its reconnection attempts print tracebacks; SchedulerLost says it in a line
        try:
            n_workers = max(1, len(client.scheduler_info().get("workers", {})))
            size = chunk_size(n_jobs, n_workers, self.largest_chunk) if n_jobs else self.largest_chunk
            parts = _parts(jobs, size)
            # as_completed on this client's own event loop: left to itself it takes the process's
            # default client's, and a future awaited on two loops fails ("bound to a different
            # event loop"), which happened where another client was open in the same process
            in_flight, jobs_of = as_completed(loop=client.loop), {}  # jobs_of: a chunk's jobs, by key

            def submit(part: list[Job]) -> None:
                future = client.submit(self.run_chunk, part, config, pure=False)
                jobs_of[future.key] = part
                in_flight.add(future)

            for part in itertools.islice(parts, 2 * n_workers):
                submit(part)
            for future in in_flight:
                yield self._records(future, jobs_of.pop(future.key), config)
                part = next(parts, None)
                if part is not None:
                    submit(part)
        finally:
            with contextlib.suppress(Exception):
                client.close(timeout=5)
            quiet.close()

    def _records(self, future: Any, jobs: list[Job], config: Any) -> list[Any]:
        from distributed import KilledWorker

        try:
            return future.result()
        except KilledWorker as exc:
            return [self.lost(job, WorkerLost(job, f"Dask: {exc}".splitlines()[0]), config) for job in jobs]
        except Exception as exc:  # CancelledError, CommClosedError, OSError: the scheduler is gone
            detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise SchedulerLost(f"the Dask scheduler at {self.scheduler} went away ({detail})") from None


class _QuietLogs:
    """The ``distributed`` loggers of this process held at CRITICAL until ``close()``."""

    def __init__(self, names: tuple[str, ...]):
        self.loggers = [logging.getLogger(name) for name in names]
        self.levels = [logger.level for logger in self.loggers]
        for logger in self.loggers:
            logger.setLevel(logging.CRITICAL)

    def close(self) -> None:
        for logger, level in zip(self.loggers, self.levels, strict=True):
            logger.setLevel(level)


def _quiet_client_logs() -> _QuietLogs:
    return _QuietLogs(("distributed", "distributed.client", "distributed.core", "distributed.comm"))


def _parts(jobs: Iterable[Job], size: int) -> Iterator[list[Job]]:
    """The jobs in consecutive lists of ``size`` (the last may be shorter), drawn as needed."""
    source = iter(jobs)
    while part := list(itertools.islice(source, size)):
        yield part
