"""Campaigns of Panda throws (lesson 12): many throws of ``PANDA_THROWS``, their records and
their summary against the all-knowing bound.

Throw i of a campaign with seed s is ``PANDA_THROWS.throw(s, i)`` with observation-noise seed
``s * 100003 + i`` (the planar campaign's rule), so a campaign's records do not depend on how
many worker processes ran it, nor on whether they were local or on a Dask cluster
(``space_executor``).  ``run_journaled_space_campaign`` has the planar driver's signature:
the campaign, then a ``CampaignOptions`` saying how it runs.  The summary's figures are those the issue asks for:

* intercepted / feasible by the truth: of the throws the all-knowing check can meet (its
  verdict on the true flight from the start pose), the share the arm intercepted;
* caught / attempted (with catching): of the throws the arm went for, the share it caught;
* every skip's reason, and how many geometric skips the truth contradicts; for the throws
  the truth could meet and the arm did not, what the check on the truth said from the state
  and time of the controller's decision (``not_in_time``: by then no controller could have);
* the OCP's solve time per solve (median, p90) and the loop's speed, simulated seconds per
  wall-clock second of the loop alone (the bound's scan not counted).
"""

from __future__ import annotations

import functools
import math
from collections import Counter
from collections.abc import Callable, Iterable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from lesson_lib.campaign.executors import DaskExecutor, dask_worker_loop
from lesson_lib.campaign.jobs import Job, require_count
from lesson_lib.campaign.journal import CampaignKey, RecordKind, config_digest
from lesson_lib.campaign.options import CampaignOptions
from lesson_lib.campaign.run import JournaledCampaign, run_through_journal
from lesson_lib.campaign.summary import campaign_json_chunks
from lesson_lib.campaign.workers import WorkerLost, WorkerPool
from lesson_lib.core.outcomes import Outcome, Reason
from lesson_lib.core.panda import PANDA_THROWS, SpaceThrowDistribution
from lesson_lib.loop.space_config import SpaceLoopConfig
from lesson_lib.loop.space_episode import SpaceEpisode, SpaceRecord
from lesson_lib.loop.space_loop import SpaceLoop

SEED_STRIDE = 100003

#: how a journal writes a Panda record and reads it back
SPACE_RECORDS: RecordKind[SpaceRecord] = RecordKind(SpaceRecord.to_json, SpaceRecord)


def throw_seed(seed: int, index: int) -> int:
    return seed * SEED_STRIDE + index


def space_jobs(
    n: int,
    seed: int,
    skip: Callable[[int], bool] | None = None,
    distribution: SpaceThrowDistribution = PANDA_THROWS,
) -> Iterator[Job]:
    """The campaign's n throws of ``distribution``, each with its noise seed; those ``skip``
    names are left out (a resumed campaign's throws already done)."""
    for i in range(n):
        if skip is None or not skip(i):
            yield Job(i, distribution.throw(seed, i), throw_seed(seed, i))


def run_space_job(loop: SpaceLoop, job: Job) -> SpaceRecord:
    return loop.run(job.throw, job.seed, job.index).to_record()


def _run_chunk(loop: SpaceLoop, jobs: list[Job]) -> list[SpaceRecord]:
    return [run_space_job(loop, job) for job in jobs]


def lost_space_record(job: Job, lost: WorkerLost, config: SpaceLoopConfig | None = None) -> SpaceRecord:
    """The record of a throw whose worker process died twice while running it (or, on Dask,
    more often than the scheduler allows); ``config`` is not needed for a Panda record."""
    episode = SpaceEpisode(throw=job.throw, seed=job.seed, index=job.index, outcome=Outcome.ERROR)
    episode.verdict_reason = Reason.WORKER_DIED.value
    episode.verdict_message = f"the worker process running this throw died twice ({lost.status})"
    return episode.to_record()


def _dask_run_space_chunk(jobs: list[Job], config: SpaceLoopConfig) -> list[SpaceRecord]:
    """A chunk of Panda throws in a Dask worker, on its thread's SpaceLoop."""
    return _run_chunk(dask_worker_loop(SpaceLoop, config), jobs)


class SpaceSerialExecutor:
    """In this process, one SpaceLoop for every throw; a batch per throw, in job order."""

    in_process: ClassVar[bool] = True

    def run(
        self, jobs: Iterable[Job], config: SpaceLoopConfig, n_jobs: int | None = None
    ) -> Iterator[list[SpaceRecord]]:
        with SpaceLoop(config) as loop:
            for job in jobs:
                yield [run_space_job(loop, job)]


class SpacePoolExecutor:
    """``workers`` local processes (``workers.WorkerPool``: a worker that dies is replaced and
    its throw re-run), each with its own SpaceLoop; a throw at a time (a Panda throw takes
    seconds), a batch per throw as they finish."""

    in_process: ClassVar[bool] = False

    def __init__(self, workers: int):
        self.workers = require_count("workers", workers, 1)

    def run(
        self, jobs: Iterable[Job], config: SpaceLoopConfig, n_jobs: int | None = None
    ) -> Iterator[list[SpaceRecord]]:
        with WorkerPool(self.workers, functools.partial(SpaceLoop, config), _run_chunk) as pool:
            for done, lost in pool.imap(jobs, 1):
                yield list(done or []) + [lost_space_record(item.item, item) for item in lost]


def space_executor(
    workers: int = 1, scheduler: str | None = None
) -> SpaceSerialExecutor | SpacePoolExecutor | DaskExecutor:
    """Where Panda throws run, as ``executors.executor_for`` picks for the planar arm: the Dask
    cluster at ``scheduler`` if given (a throw per chunk: a Panda throw takes seconds, and a
    killed worker takes only its chunk with it), else this process (one worker) or a pool
    of ``workers`` local processes."""
    if scheduler is not None:
        return DaskExecutor(scheduler, _dask_run_space_chunk, lost_space_record, largest_chunk=1)
    return SpaceSerialExecutor() if require_count("workers", workers, 1) == 1 else SpacePoolExecutor(workers)


def run_space_campaign(
    n: int,
    seed: int = 0,
    config: SpaceLoopConfig = SpaceLoopConfig(),
    workers: int = 1,
    progress: Callable[[int, int], None] | None = None,
    scheduler: str | None = None,
) -> list[SpaceRecord]:
    """n throws, in ``workers`` processes (1: in this one) or on the Dask cluster at
    ``scheduler``, records in memory, in throw order (a long campaign:
    ``run_journaled_space_campaign``)."""
    records: list[SpaceRecord] = []
    for batch in space_executor(workers, scheduler).run(space_jobs(n, seed), config, n):
        records += batch
        if progress is not None:
            progress(len(records), n)
    return sorted(records, key=lambda r: -1 if r.index is None else r.index)


def space_world(config: SpaceLoopConfig) -> dict[str, Any]:
    """The Panda campaign JSON's ``world``: the effects, the catcher, the estimator, the
    decision rule and the OCP's solver."""
    world = {"effects": config.effects(), "catching": config.catching, "estimator": config.estimator}
    return world | {"decision": config.decision.name, "backend": config.backend}


def space_campaign_key(
    seed: int, config: SpaceLoopConfig, distribution: SpaceThrowDistribution = PANDA_THROWS
) -> CampaignKey:
    """What decides a Panda campaign's records (its journal's first line)."""
    return CampaignKey(
        seed=seed,
        distribution={k: list(v) for k, v in asdict(distribution).items()},
        policy=config.decision.name,
        backend=config.backend,
        world=space_world(config),
        config=config_digest(config),
        arm="panda",
    )


@dataclass
class JournaledSpaceCampaign(JournaledCampaign):
    """A Panda campaign whose records are in its journal (``run.JournaledCampaign``)."""

    catching: bool = False

    def summary_text(self) -> str:
        return format_space_summary(self.summary, self.catching)

    def json_chunks(self) -> Iterator[str]:
        """The JSON: the campaign (arm, seed, world, n, how it stopped), its records, then the
        summary, streamed from the journal."""
        head = {"arm": "panda", "seed": self.key.seed, "backend": self.key.backend, "policy": self.key.policy}
        head |= {"world": self.key.world, "n": self.n_done, "stopped_by": self.stopped_by}
        return campaign_json_chunks(head, self.journal.records(), self.summary, SpaceRecord.to_json)


def run_journaled_space_campaign(
    n: int,
    seed: int,
    journal_file: Path,
    config: SpaceLoopConfig = SpaceLoopConfig(),
    options: CampaignOptions = CampaignOptions(),
    *,
    distribution: SpaceThrowDistribution = PANDA_THROWS,
    executor: Any = None,
) -> JournaledSpaceCampaign:
    """n Panda throws of ``distribution`` through the journal ``journal_file``, with the
    signature and the ways of ``run.run_journaled_campaign``: each record appended as it
    finishes, ``options`` saying how the campaign runs (local workers or a Dask scheduler,
    ``resume`` continuing a stopped or killed campaign, JournalError for another campaign's
    journal; progress; signals), ``executor`` where, if not where ``options`` says; the
    summary is read back from the journal at the end.  The caller closes the result's
    journal."""
    n = require_count("n", n, 0)
    seed = require_count("seed", seed, 0)
    key = space_campaign_key(seed, config, distribution)
    journal, stopped_by, lost = run_through_journal(
        key,
        n,
        journal_file,
        lambda done: space_jobs(n, seed, skip=done, distribution=distribution),
        executor or space_executor(options.workers, options.scheduler),
        config,
        options,
        SPACE_RECORDS,
    )
    try:
        summary = summarise(journal.records(), n)
        return JournaledSpaceCampaign(key, n, journal, summary, stopped_by, lost, config.catching)
    except BaseException:
        journal.close()
        raise


@dataclass(frozen=True)
class SpaceSummary:
    """A campaign's figures (see the module's docstring); shares are None without a base."""

    n: int
    outcomes: dict[str, int]
    reasons: dict[str, int]
    feasible_by_truth: int
    intercepted_of_feasible: int
    attempted: int
    caught: int
    catches: dict[str, int]
    truth_disagrees: int
    not_met_truth_at_decision: dict[str, int]
    errors: int
    solve_ms_median: float | None
    solve_ms_p90: float | None
    loop_realtime: float | None
    n_requested: int | None = None  # throws asked for (None: as many as there are records)

    @property
    def partial(self) -> bool:
        """Stopped (a signal) before all the throws asked for were done."""
        return self.n_requested is not None and self.n < self.n_requested

    @property
    def interception_share(self) -> float | None:
        return self.intercepted_of_feasible / self.feasible_by_truth if self.feasible_by_truth else None

    @property
    def catch_share(self) -> float | None:
        return self.caught / self.attempted if self.attempted else None

    def to_json(self) -> dict[str, Any]:
        out = dict(self.__dict__)
        out["interception_share"], out["catch_share"] = self.interception_share, self.catch_share
        out["partial"] = self.partial
        return out


def summarise(records: Iterable[SpaceRecord], n_requested: int | None = None) -> SpaceSummary:
    """The figures of the module's docstring from a campaign's records, in one pass (only the
    solve times are kept, for their median and p90); ``n_requested`` marks a partial one."""
    outcomes: Counter[str] = Counter()
    reasons: Counter[str] = Counter()
    catches: Counter[str] = Counter()
    not_met: Counter[str | None] = Counter()
    n = feasible = intercepted = attempted = caught = disagrees = errors = 0
    solve_ms: list[float] = []
    sim = wall = 0.0
    for r in records:
        n += 1
        outcomes[r.outcome] += 1
        reasons[r.reason] += 1
        if r.all_knowing_reason == "feasible":
            feasible += 1
            intercepted += r.outcome == "intercepted"
            if r.outcome != "intercepted":
                not_met[r.truth_at_decision_reason] += 1
        if r.decision_reason == "feasible":
            attempted += 1
            caught += r.catch == "caught"
            if r.catch is not None:
                catches[r.catch] += 1
        disagrees += r.truth_disagrees
        errors += r.outcome == "error"
        solve_ms += r.solve_ms_per_ocp
        sim += r.sim_s
        wall += r.loop_wall_s
    return SpaceSummary(
        n,
        dict(outcomes),
        dict(reasons),
        feasible,
        intercepted,
        attempted,
        caught,
        dict(catches),
        disagrees,
        dict(not_met),
        errors,
        float(np.median(solve_ms)) if solve_ms else None,
        float(np.percentile(solve_ms, 90)) if solve_ms else None,
        sim / wall if wall > 0 else None,
        n_requested,
    )


def _share(k: int, n: int) -> str:
    return f"{k}/{n} ({100 * k / n:.1f} %)" if n else f"{k}/0"


def format_space_summary(s: SpaceSummary, catching: bool) -> str:
    """The summary in a few lines."""

    def fmt(x: float | None, unit: str) -> str:
        return "n/a" if x is None or not math.isfinite(x) else f"{x:.1f}{unit}"

    lines = [
        f"{s.n}{f' of {s.n_requested} (PARTIAL: stopped early)' if s.partial else ''} Panda throws: "
        + ", ".join(f"{k} {v}" for k, v in sorted(s.outcomes.items())),
        "reasons: " + ", ".join(f"{k} {v}" for k, v in sorted(s.reasons.items())),
        "intercepted of those the all-knowing controller could meet: "
        + _share(s.intercepted_of_feasible, s.feasible_by_truth),
        f"geometric skips the truth contradicts: {s.truth_disagrees}; errors: {s.errors}",
        "of those it could meet but did not, the truth from the decision's state and time said: "
        + (", ".join(f"{k} {v}" for k, v in sorted(s.not_met_truth_at_decision.items(), key=str)) or "-"),
        f"OCP solve time: median {fmt(s.solve_ms_median, ' ms')}, p90 {fmt(s.solve_ms_p90, ' ms')}; "
        f"loop {fmt(s.loop_realtime, 'x')} real time",
    ]
    if catching:
        lines.insert(3, f"caught of the attempts: {_share(s.caught, s.attempted)} ({dict(sorted(s.catches.items()))})")
    return "\n".join(lines)
