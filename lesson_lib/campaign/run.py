"""Running campaigns: one (``run_campaign``), or one per row of a table on the same throws and
noise (``compare_policies``, ``degradation_table``, ``catch_table``).  Lesson 07.

``run_campaign`` draws the jobs (``jobs``), hands them to the executor that ``workers`` and
``scheduler`` pick (``executors``), and sums the records up (``summary``).  A campaign loses
nothing to a fault: a throw that raises is recorded as an error (``InterceptionLoop.run``);
a worker process that dies is replaced and its throws re-run (``workers.WorkerPool``); a
signal (SIGINT, SIGTERM, SIGHUP, with ``handle_signals``) stops it with the records
finished so far, the summary marked partial.

``run_journaled_campaign`` (the command line's ``campaign --json``; how it runs, where and
whether it resumes, is a ``CampaignOptions``, as for the Panda's) keeps nothing but the
summary in memory: each batch of records goes to the campaign's journal as it finishes
(``journal``), so a campaign killed outright loses only the throws in flight, and a resumed
one runs only the rest and writes the JSON an uninterrupted one writes (throw i depends on
the seed and i alone, ``jobs``).  ``run_through_journal`` is its arm-free part, which the
Panda's campaigns use too (``space_campaign``).
"""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from lesson_lib.campaign.executors import Executor, SchedulerLost, executor_for
from lesson_lib.campaign.jobs import Job, iter_jobs, require_count
from lesson_lib.campaign.journal import EPISODE_RECORDS, CampaignKey, Journal, RecordKind
from lesson_lib.campaign.options import CampaignOptions, Progress
from lesson_lib.campaign.summary import CampaignResult, SummaryAccumulator, campaign_json_chunks, format_summary
from lesson_lib.campaign.tables import (
    CATCH_ROWS,
    CatchRow,
    PolicyRow,
    catch_row,
    degradation_configs,
    policy_row,
)
from lesson_lib.campaign.workers import StopFlag, Stopped, stop_on_signals
from lesson_lib.core.scenarios import WRITE_UP_THROWS, ThrowDistribution
from lesson_lib.loop.config import LoopConfig, policy_name, with_policy, world_json
from lesson_lib.loop.episode import EpisodeRecord
from lesson_lib.world.catch_judge import CatchConfig

__all__ = [
    "iter_campaign",
    "run_campaign",
    "run_journaled_campaign",
    "run_through_journal",
    "JournaledCampaign",
    "TenthsReport",
    "world_of",
    "compare_policies",
    "degradation_table",
    "catch_table",
]


def iter_campaign(
    jobs: Iterable[Job],
    config: LoopConfig = LoopConfig(),
    workers: int = 1,
    scheduler: str | None = None,
    n_jobs: int | None = None,
) -> Iterator[list[EpisodeRecord]]:
    """Yield batches of records from the executor ``executor_for(workers, scheduler)``: in job
    order serially or on a Dask cluster (``scheduler`` address), as they finish on local
    worker processes (``workers`` > 1).  ``n_jobs``, the number of jobs when ``jobs`` is a
    generator, sizes the workers' chunks."""
    yield from executor_for(workers, scheduler).run(jobs, config, n_jobs)


def run_campaign(
    n: int,
    seed: int,
    config: LoopConfig = LoopConfig(),
    workers: int = 1,
    scheduler: str | None = None,
    distribution: ThrowDistribution = WRITE_UP_THROWS,
    progress: Progress = False,
    handle_signals: bool = False,
) -> CampaignResult:
    """Run n throws of the campaign ``seed``, its records kept in memory (for a long one, see
    ``run_journaled_campaign``).  With ``handle_signals`` (the command line), SIGINT, SIGTERM
    and SIGHUP stop it: the workers are stopped and the result holds the records finished so
    far, ``stopped_by`` naming the signal.  Without it, Ctrl-C raises KeyboardInterrupt as
    usual (the workers are stopped all the same)."""
    n = require_count("n", n, 0)
    seed = require_count("seed", seed, 0)
    executor = executor_for(workers, scheduler)
    records: list[EpisodeRecord] = []
    jobs = iter_jobs(n, seed, distribution)
    stopped_by = _drive(executor, jobs, n, config, records.extend, _progress(n, progress), handle_signals)
    records.sort(key=lambda r: -1 if r.index is None else r.index)
    return CampaignResult(records, seed, config.backend, n, stopped_by, policy_name(config), world_of(config))


@dataclass
class JournaledCampaign:
    """A campaign whose records are in its journal, not in memory: its summary, how it ended
    (``stopped_by`` a signal's name; ``lost``, in words, a scheduler that went away or a
    journal that could not be written; both None for a campaign run to its end), and its
    JSON, streamed from the journal (``json_chunks``)."""

    key: CampaignKey
    n_requested: int
    journal: Journal
    summary: Any  # CampaignSummary (the Panda's: space_campaign.SpaceSummary)
    stopped_by: str | None = None
    lost: str | None = None

    @property
    def n_done(self) -> int:
        return self.journal.n_done

    @property
    def exit_code(self) -> int:
        """0 for a whole campaign; 128 + the signal's number for one stopped by a signal; 1
        for one whose scheduler went away."""
        if self.lost is not None:
            return 1
        return 0 if self.stopped_by is None else Stopped(self.stopped_by).exit_code

    def summary_text(self) -> str:
        """The summary as the command line prints it."""
        return format_summary(self.summary)

    def json_chunks(self) -> Iterator[str]:
        """The campaign's JSON, as ``CampaignResult`` writes it, a record at a time."""
        head = {
            "seed": self.key.seed,
            "backend": self.key.backend,
            "policy": self.key.policy,
            "world": self.key.world,
            "n": self.n_done,
            "stopped_by": self.stopped_by,
        }
        return campaign_json_chunks(head, self.journal.records(), self.summary)


def run_journaled_campaign(
    n: int,
    seed: int,
    journal_file: Path,
    config: LoopConfig = LoopConfig(),
    options: CampaignOptions = CampaignOptions(),
    *,
    distribution: ThrowDistribution = WRITE_UP_THROWS,
    executor: Executor | None = None,
) -> JournaledCampaign:
    """Run n throws of the campaign ``seed`` from ``distribution`` under ``config``, each
    batch of records appended to the journal ``journal_file`` as it finishes
    (``journal.Journal``), the summary kept as they arrive; memory does not grow with n.
    ``options``: how it runs (workers or a Dask scheduler, ``resume`` the journal there,
    progress, signals); ``executor``: where the throws run, if not where ``options`` says.
    The caller closes the result's journal (``journal.close()``, or ``remove()`` once the
    JSON is written).  The Panda's ``run_journaled_space_campaign`` has this signature."""
    n = require_count("n", n, 0)
    seed = require_count("seed", seed, 0)
    key = CampaignKey.of(seed, config, distribution)
    summary = SummaryAccumulator()
    executor = executor or executor_for(options.workers, options.scheduler)
    journal, stopped_by, lost = run_through_journal(
        key,
        n,
        journal_file,
        lambda done: iter_jobs(n, seed, distribution, skip=done),
        executor,
        config,
        options,
        seen=summary.add,
    )
    try:
        return JournaledCampaign(key, n, journal, summary.summary(journal.records, n), stopped_by, lost)
    except BaseException:
        journal.close()
        raise


def run_through_journal(
    key: CampaignKey,
    n: int,
    journal_file: Path,
    jobs: Callable[[Callable[[int], bool]], Iterable[Any]],
    executor: Any,
    config: Any,
    options: CampaignOptions = CampaignOptions(),
    kind: RecordKind = EPISODE_RECORDS,
    seen: Callable[[Any], None] = lambda record: None,
) -> tuple[Journal, str | None, str | None]:
    """The journaled campaign of any arm: open the journal ``key`` names (``options.resume``:
    continue it, ``seen`` handed each record it holds), run ``jobs(done)`` (the throws ``done``
    does not name) on ``executor`` under ``config``, append each batch to the journal and hand
    its records to ``seen``.  Returns the open journal and how the run ended: the stop
    signal's name, and in words what was lost (a scheduler that went away, a journal that
    could not be written), each None for a campaign run to its end."""
    if options.resume:
        journal = Journal.resume(journal_file, key, n, seen, kind)
    else:
        journal = Journal.create(journal_file, key, n, kind)
    try:

        def take(batch: list[Any]) -> None:
            journal.append(batch)
            for record in batch:
                seen(record)

        bar = _progress(n, options.progress, initial=journal.n_done)
        stopped_by = lost = None
        try:
            todo = n - journal.n_done
            stopped_by = _drive(executor, jobs(journal.done), todo, config, take, bar, options.handle_signals)
        except SchedulerLost as exc:
            lost = str(exc)
        except OSError as exc:  # the journal could not be written (a full disk): stop, keeping what it holds
            lost = f"could not write its journal {journal_file} ({exc.strerror or exc})"
        return journal, stopped_by, lost
    except BaseException:
        journal.close()
        raise


def _drive(
    executor: Any,
    jobs: Iterable[Any],
    n_jobs: int,
    config: Any,
    take: Callable[[list[Any]], None],
    bar: Any,
    handle_signals: bool,
) -> str | None:
    """Hand each batch of records the executor yields to ``take`` (a signal waits for it to
    finish), until the jobs are done or a stop signal came (its name is returned)."""
    guard = stop_on_signals(executor.in_process) if handle_signals else contextlib.nullcontext(StopFlag())
    try:
        with guard as flag:
            for batch in executor.run(jobs, config, n_jobs):
                if flag.signal_name is not None:  # the signal came, and its raise was lost
                    # workers ignore signals, and in this process the raise waits for a
                    # solve to end (``stop_on_signals(in_process)``): the records are sound
                    with flag.held():
                        take(batch)
                    raise Stopped(flag.signal_name)
                with flag.held():
                    take(batch)
                bar.update(len(batch))
                if flag.signal_name is not None:  # it came while the batch was being kept
                    raise Stopped(flag.signal_name)
    except Stopped as stop:
        if not handle_signals:  # an outer guard's (the table commands'): theirs to report
            raise
        return stop.signal_name
    finally:
        bar.close()
    return None


def world_of(config: LoopConfig) -> dict[str, Any]:
    """The real-world effects a configuration switches on (the campaign JSON's ``world``)."""
    return world_json(config)


def _progress(n: int, mode: Progress, initial: int = 0) -> Any:
    """A progress bar (tqdm: throws done, the rate, the time left) on stderr, one line per
    10 % there (``"lines"``: for logs), or nothing."""
    if mode == "lines":
        return TenthsReport(n, initial)
    if mode:
        from tqdm import tqdm

        return tqdm(total=n, initial=initial, unit="throw", file=sys.stderr, disable=None)

    class _Silent:
        def update(self, k: int) -> None: ...
        def close(self) -> None: ...

    return _Silent()


class TenthsReport:
    """One line on stderr each time the campaign passes a tenth of its throws: how many are
    done, the rate of this run and the time left at that rate (for cluster logs, where a
    progress bar is noise)."""

    def __init__(self, n: int, initial: int = 0, file: Any = None, clock: Callable[[], float] = time.monotonic):
        self.n, self.done, self.initial, self.file, self.clock = n, initial, initial, file, clock
        self.start = clock()
        self.tenths = self._tenths(initial)

    def _tenths(self, done: int) -> int:
        return 10 * done // self.n if self.n else 10

    def update(self, k: int) -> None:
        self.done += k
        tenths = self._tenths(self.done)
        if tenths > self.tenths:
            self.tenths = tenths
            print(self.line(), file=self.file or sys.stderr, flush=True)

    def line(self) -> str:
        elapsed = max(self.clock() - self.start, 1e-9)
        rate = (self.done - self.initial) / elapsed
        left = (self.n - self.done) / rate if rate > 0 else float("inf")
        return (
            f"campaign: {100 * self.done // self.n} % ({self.done} of {self.n} throws) after {_duration(elapsed)}, "
            f"{rate:.2f} throws/s, about {_duration(left)} left"
        )

    def close(self) -> None: ...


def _duration(seconds: float) -> str:
    """Seconds in words for a log: 42 s, 7 min 5 s, 3 h 12 min."""
    if seconds == float("inf"):
        return "an unknown time"
    s = int(round(seconds))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60} s"
    return f"{s // 3600} h {s % 3600 // 60} min"


def compare_policies(
    n: int,
    seed: int,
    names: Sequence[str],
    config: LoopConfig = LoopConfig(),
    workers: int = 1,
    progress: bool = False,
) -> list[PolicyRow]:
    """The same n throws and noise under each named policy (``config.POLICIES``), one row
    each: the ablation table."""
    rows = []
    for name in names:
        start = time.perf_counter()
        result = run_campaign(n, seed, with_policy(config, name), workers=workers, progress=progress)
        rows.append(policy_row(name, result, time.perf_counter() - start))
    return rows


def degradation_table(
    n: int, seed: int, config: LoopConfig = LoopConfig(), workers: int = 1, progress: bool = False
) -> list[PolicyRow]:
    """The same n throws and noise in each row of ``degradation_configs``."""
    rows = []
    for label, row_config in degradation_configs(config):
        start = time.perf_counter()
        result = run_campaign(n, seed, row_config, workers=workers, progress=progress)
        rows.append(policy_row(label, result, time.perf_counter() - start))
    return rows


def catch_table(
    n: int,
    seed: int,
    config: LoopConfig = LoopConfig(),
    workers: int = 1,
    rows: Sequence[tuple[str, dict[str, Any]]] = CATCH_ROWS,
    progress: bool = False,
) -> list[CatchRow]:
    """The same n throws and noise, caught each way of ``rows``: (label, LoopConfig fields),
    where ``"catching"`` names fields of the catcher to change (``{"matching": "off"}``); the
    catcher is the configuration's own (else ``CatchConfig()``, matching as a cost)."""
    base = replace(config, catching=config.catching or CatchConfig())
    return [
        catch_row(label, run_campaign(n, seed, _catch_way(base, fields), workers=workers, progress=progress))
        for label, fields in rows
    ]


def _catch_way(base: LoopConfig, fields: dict[str, Any]) -> LoopConfig:
    """``base`` with a row's fields, the catcher's changed field by field."""
    fields = dict(fields)
    catcher = fields.pop("catching", {})
    assert base.catching is not None
    return replace(base, catching=replace(base.catching, **catcher), **fields)
