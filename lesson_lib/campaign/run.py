"""Many throws: episodes run serially or in parallel, and the summary table.  Lesson 07.

Each throw i of a campaign with seed S gets its own noise seed from
``numpy.random.SeedSequence([S, i])``, so a throw's result does not depend on which worker
runs it or in which order: serial, process-pool and Dask runs give identical records.
The throws come from ``scenarios.WRITE_UP_THROWS`` unless another distribution is given,
and are drawn as they are needed (a campaign of 10^8 throws starts at once).

A campaign loses nothing to a fault: a throw that raises is recorded as an error
(``InterceptionLoop.run``); a worker process that dies is replaced and its throws re-run
(``workers.WorkerPool``); a signal (SIGINT, SIGTERM, SIGHUP, with ``handle_signals``)
stops it with the records finished so far, the summary marked partial.
"""

from __future__ import annotations

import contextlib
import functools
import math
import sys
import time
from collections import Counter
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from lesson_lib.campaign.workers import StopFlag, Stopped, WorkerLost, WorkerPool, chunk_size, stop_on_signals
from lesson_lib.core.ballistics import BallState
from lesson_lib.core.outcomes import Outcome, Reason
from lesson_lib.core.scenarios import WRITE_UP_THROWS, ThrowDistribution
from lesson_lib.loop.config import EFFECT_NAMES, EFFECTS, LoopConfig, policy_name, with_effects, with_policy, world_json
from lesson_lib.loop.episode import Episode, EpisodeRecord
from lesson_lib.loop.interception import InterceptionLoop
from lesson_lib.world.catch_judge import CatchConfig

__all__ = [
    "Job",
    "make_jobs",
    "iter_jobs",
    "check_scheduler",
    "SchedulerUnreachable",
    "episode_seed",
    "iter_campaign",
    "run_campaign",
    "degradation_configs",
    "degradation_table",
    "format_degradation",
    "run_jobs",
    "chunks",
    "CampaignResult",
    "CampaignSummary",
    "MissStats",
    "CountStats",
    "TimeStats",
    "summarize",
    "format_summary",
    "PolicyRow",
    "compare_policies",
    "format_comparison",
    "WRITE_UP_THROWS",
    "ThrowDistribution",
]


def episode_seed(campaign_seed: int, index: int) -> int:
    """The noise seed of throw ``index`` in a campaign: independent of scheduling."""
    return int(np.random.SeedSequence([campaign_seed, index]).generate_state(1)[0])


@dataclass(frozen=True)
class Job:
    """Throw ``index`` of a campaign: the ball's initial state and its noise seed."""

    index: int
    throw: BallState
    seed: int


def iter_jobs(n: int, seed: int, distribution: ThrowDistribution = WRITE_UP_THROWS) -> Iterator[Job]:
    """The campaign's n throws, each drawn when it is needed."""
    for i in range(n):
        yield Job(i, distribution.throw(seed, i), episode_seed(seed, i))


def make_jobs(n: int, seed: int, distribution: ThrowDistribution = WRITE_UP_THROWS) -> list[Job]:
    return list(iter_jobs(n, seed, distribution))


def _require_count(name: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


# ------------------------------------------------------------------ executors
_WORKER_LOOP: InterceptionLoop | None = None


def init_worker(config: LoopConfig) -> None:
    """Build this worker process's InterceptionLoop once (a process pool's initializer)."""
    global _WORKER_LOOP
    _WORKER_LOOP = InterceptionLoop(config=config)


def run_jobs(jobs: Sequence[Job]) -> list[EpisodeRecord]:
    """Run jobs on this worker's loop (after ``init_worker``)."""
    assert _WORKER_LOOP is not None, "init_worker(config) first"
    return [_run_job(_WORKER_LOOP, job) for job in jobs]


def _run_job(loop: InterceptionLoop, job: Job) -> EpisodeRecord:
    return loop.run(job.throw, job.seed).to_record(index=job.index)


def chunks(jobs: Sequence[Job], size: int) -> list[Sequence[Job]]:
    """The jobs cut into consecutive parts of ``size`` (the last may be shorter)."""
    return [jobs[i : i + size] for i in range(0, len(jobs), size)]


def iter_campaign(
    jobs: Iterable[Job],
    config: LoopConfig = LoopConfig(),
    workers: int = 1,
    scheduler: str | None = None,
    n_jobs: int | None = None,
) -> Iterator[list[EpisodeRecord]]:
    """Yield batches of records: in job order serially or on a Dask cluster (``scheduler``
    address), as they finish on local worker processes (``workers`` > 1).  ``n_jobs``, the
    number of jobs when ``jobs`` is a generator, sizes the workers' chunks."""
    workers = _require_count("workers", workers, 1)
    if scheduler is not None:
        yield from _iter_dask(list(jobs), config, scheduler)
    elif workers == 1:
        with InterceptionLoop(config=config) as loop:
            for job in jobs:
                yield [_run_job(loop, job)]
    else:
        yield from _iter_pool(jobs, config, workers, len(jobs) if isinstance(jobs, Sequence) else n_jobs)


def _pool_setup(config: LoopConfig) -> InterceptionLoop:
    return InterceptionLoop(config=config)


def _pool_run(loop: InterceptionLoop, jobs: list[Job]) -> list[EpisodeRecord]:
    return [_run_job(loop, job) for job in jobs]


def lost_record(job: Job, lost: WorkerLost, config: LoopConfig) -> EpisodeRecord:
    """The record of a throw whose worker process died twice while running it."""
    episode = Episode(job.throw, job.seed, config, config.meeting_backends()[0])
    episode.outcome, episode.reason = Outcome.ERROR, Reason.WORKER_DIED
    episode.message = f"the worker process running this throw died twice ({lost.status})"
    return episode.to_record(index=job.index)


def _iter_pool(
    jobs: Iterable[Job], config: LoopConfig, workers: int, n_jobs: int | None
) -> Iterator[list[EpisodeRecord]]:
    """Local worker processes (no more than there are chunks to run); batches of records as
    they finish (not in job order)."""
    chunk = chunk_size(n_jobs, workers) if n_jobs else 8
    with WorkerPool(workers, functools.partial(_pool_setup, config), _pool_run) as pool:
        for done, lost in pool.imap(jobs, chunk):
            yield done + [lost_record(item.item, item, config) for item in lost]


def _dask_run(jobs: Sequence[Job], config: LoopConfig) -> list[EpisodeRecord]:
    global _WORKER_LOOP
    if _WORKER_LOOP is None or _WORKER_LOOP.config != config:
        _WORKER_LOOP = InterceptionLoop(config=config)
    return [_run_job(_WORKER_LOOP, job) for job in jobs]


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


def _iter_dask(jobs: Sequence[Job], config: LoopConfig, scheduler: str) -> Iterator[list[EpisodeRecord]]:
    try:
        from dask.distributed import Client
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise SchedulerUnreachable("--scheduler needs dask.distributed: pip install 'lesson_lib[parallel]'") from exc
    with Client(scheduler, timeout=10) as client:
        n_workers = max(1, len(client.scheduler_info().get("workers", {})))
        futures = [
            client.submit(_dask_run, part, config, pure=False)
            for part in chunks(jobs, chunk_size(len(jobs), n_workers))
        ]
        for future in futures:  # in job order
            yield future.result()


def run_campaign(
    n: int,
    seed: int,
    config: LoopConfig = LoopConfig(),
    workers: int = 1,
    scheduler: str | None = None,
    distribution: ThrowDistribution = WRITE_UP_THROWS,
    progress: bool = False,
    handle_signals: bool = False,
) -> CampaignResult:
    """Run n throws of the campaign ``seed``.  With ``handle_signals`` (the command line),
    SIGINT, SIGTERM and SIGHUP stop it: the workers are stopped and the result holds the
    records finished so far, ``stopped_by`` naming the signal.  Without it, Ctrl-C raises
    KeyboardInterrupt as usual (the workers are stopped all the same)."""
    n = _require_count("n", n, 0)
    seed = _require_count("seed", seed, 0)
    workers = _require_count("workers", workers, 1)
    records: list[EpisodeRecord] = []
    stopped_by: str | None = None
    bar = _progress(n, progress)
    in_process = workers == 1 and scheduler is None
    guard = stop_on_signals() if handle_signals else contextlib.nullcontext(StopFlag())
    try:
        with guard as flag:
            for batch in iter_campaign(iter_jobs(n, seed, distribution), config, workers, scheduler, n):
                if flag.signal_name is not None:  # the signal came, and was swallowed inside a solver
                    # workers ignore signals, so their records are sound; a throw run in this
                    # process may have had a solve cut short: it is dropped
                    if not in_process:
                        records.extend(batch)
                    raise Stopped(flag.signal_name)
                records.extend(batch)
                bar.update(len(batch))
    except Stopped as stop:
        stopped_by = stop.signal_name
    finally:
        bar.close()
    records.sort(key=lambda r: -1 if r.index is None else r.index)
    return CampaignResult(records, seed, config.backend, n, stopped_by, policy_name(config), world_of(config))


def world_of(config: LoopConfig) -> dict[str, Any]:
    """The real-world effects a configuration switches on (the campaign JSON's ``world``)."""
    return world_json(config)


def _progress(n: int, enabled: bool) -> Any:
    if enabled:
        from tqdm import tqdm

        return tqdm(total=n, unit="throw", file=sys.stderr, disable=None)

    class _Silent:
        def update(self, k: int) -> None: ...
        def close(self) -> None: ...

    return _Silent()


# ------------------------------------------------------------------ summary
@dataclass(frozen=True)
class MissStats:
    """Median, 95th percentile and maximum of a set of misses (mm); None when there are none."""

    median: float | None
    p95: float | None
    max: float | None


@dataclass(frozen=True)
class CountStats:
    """Median, minimum and maximum of a count (solves per attempt)."""

    median: float | None
    min: int | None
    max: int | None


@dataclass(frozen=True)
class TimeStats:
    """How many, median, 90th percentile and maximum of a set of solve times (ms)."""

    n: int
    median: float | None
    p90: float | None
    max: float | None


@dataclass(frozen=True)
class CampaignSummary:
    """A campaign in numbers: counts by outcome and by outcome:reason; how many throws were
    attempted (predicted feasible) and how many of those intercepted; how many an
    all-knowing controller could intercept (the check on the true crossing at t = 0) and how
    many of those were; how many skips the true crossing would not justify (the estimate
    said no where the truth said yes); the miss (mm) over the intercepted and over all
    attempted throws; solves per attempt; solve times (ms).  ``partial`` marks a campaign
    stopped before its end (``n`` throws done of ``n_requested``)."""

    n: int
    outcomes: dict[str, int]
    reasons: dict[str, int]
    predicted_feasible: int
    intercepted_of_feasible: int
    catchable_all_knowing: int
    intercepted_of_catchable: int
    skips_true_feasible: int
    miss_mm_intercepted: MissStats
    miss_mm_attempted: MissStats
    solves_per_attempt: CountStats
    failed_solves: int
    solve_ms: TimeStats
    n_requested: int | None = None
    partial: bool = False
    catches: dict[str, int] = field(default_factory=dict)
    contact_speed_mps: MissStats | None = None

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def _percentiles(values: Iterable[float], qs: Sequence[float]) -> list[float | None]:
    arr = np.asarray(list(values), dtype=float)
    if arr.size == 0:
        return [None for _ in qs]
    return [float(np.percentile(arr, q)) for q in qs]


def _mm(value: float | None) -> float | None:
    return None if value is None else 1e3 * value


def summarize(records: Sequence[EpisodeRecord], n_requested: int | None = None) -> CampaignSummary:
    """Counts by outcome and reason; the all-knowing bound; miss statistics over the
    intercepted and over all throws predicted feasible; solves per attempt; solve-time
    statistics.  ``n_requested`` (default: as many as there are records) marks a partial
    campaign."""
    feasible = Reason.FEASIBLE.value
    catchable = [r for r in records if r.all_knowing_reason == feasible]
    outcomes = Counter(r.outcome for r in records)
    reasons = Counter(f"{r.outcome}:{r.reason}" for r in records)
    intercepted = [r.miss_m for r in records if r.outcome == Outcome.INTERCEPTED.value]
    attempted = [r for r in records if r.predicted_feasible]
    attempted_miss = [r.miss_m for r in attempted if r.miss_m is not None]
    solve_ms = [t for r in records for t in r.solve_ms]
    med, p95, mx = _percentiles(intercepted, (50, 95, 100))
    amed, ap95, amx = _percentiles(attempted_miss, (50, 95, 100))
    smed, sp90, smx = _percentiles(solve_ms, (50, 90, 100))
    n_solves = [r.n_solves for r in attempted]
    return CampaignSummary(
        n=len(records),
        outcomes=dict(outcomes),
        reasons=dict(sorted(reasons.items())),
        predicted_feasible=len(attempted),
        intercepted_of_feasible=sum(r.outcome == Outcome.INTERCEPTED.value for r in attempted),
        catchable_all_knowing=len(catchable),
        intercepted_of_catchable=sum(r.outcome == Outcome.INTERCEPTED.value for r in catchable),
        skips_true_feasible=sum(
            r.outcome == Outcome.SKIPPED.value and r.truth_at_decision_reason == feasible for r in records
        ),
        miss_mm_intercepted=MissStats(_mm(med), _mm(p95), _mm(mx)),
        miss_mm_attempted=MissStats(_mm(amed), _mm(ap95), _mm(amx)),
        solves_per_attempt=CountStats(
            _percentiles(n_solves, (50,))[0], min(n_solves, default=None), max(n_solves, default=None)
        ),
        failed_solves=sum(r.n_failed_solves for r in records),
        solve_ms=TimeStats(len(solve_ms), smed, sp90, smx),
        n_requested=len(records) if n_requested is None else n_requested,
        partial=n_requested is not None and len(records) < n_requested,
        catches=dict(Counter(r.catch for r in attempted if r.catch is not None)),
        contact_speed_mps=_contact_speeds(attempted),
    )


def _contact_speeds(attempted: Sequence[EpisodeRecord]) -> MissStats | None:
    """Median, p95 and maximum of the ball's in-plane speed relative to the cup at contact
    (m/s), over the attempts that touched it (catching campaigns; else None)."""
    speeds = [r.catch_contact_speed_mps for r in attempted if r.catch_contact_speed_mps is not None]
    if not speeds:
        return None
    med, p95, mx = _percentiles(speeds, (50, 95, 100))
    return MissStats(med, p95, mx)


@dataclass(frozen=True)
class PolicyRow:
    """One policy's line of a comparison on the same throws and noise: the all-knowing
    bound, what was intercepted (and its share of the bound), what was attempted and how it
    ended, the miss (mm) over the intercepted, solves per attempt, solve times (ms), and the
    campaign's wall time (s)."""

    policy: str
    n: int
    catchable_all_knowing: int
    intercepted: int
    intercepted_of_catchable: int
    attempted: int
    attempted_intercepted: int
    attempted_missed: int
    abandoned: int
    miss_mm: MissStats
    solves_per_attempt: float | None
    solve_ms_median: float | None
    solve_ms_p90: float | None
    wall_s: float
    miss_mm_attempted: MissStats | None = None

    @property
    def share_of_bound(self) -> float:
        return self.intercepted_of_catchable / self.catchable_all_knowing if self.catchable_all_knowing else math.nan

    @property
    def share_of_attempted(self) -> float:
        return self.attempted_intercepted / self.attempted if self.attempted else math.nan

    def to_json(self) -> dict[str, Any]:
        return {**asdict(self), "share_of_bound": self.share_of_bound, "share_of_attempted": self.share_of_attempted}


def policy_row(name: str, result: CampaignResult, wall_s: float) -> PolicyRow:
    s, records = result.summary, result.records
    return PolicyRow(
        policy=name,
        n=s.n,
        catchable_all_knowing=s.catchable_all_knowing,
        intercepted=s.outcomes.get(Outcome.INTERCEPTED.value, 0),
        intercepted_of_catchable=s.intercepted_of_catchable,
        attempted=s.predicted_feasible,
        attempted_intercepted=s.intercepted_of_feasible,
        attempted_missed=sum(r.predicted_feasible and r.outcome == Outcome.MISSED.value for r in records),
        abandoned=s.outcomes.get(Outcome.ABANDONED.value, 0),
        miss_mm=s.miss_mm_intercepted,
        solves_per_attempt=s.solves_per_attempt.median,
        solve_ms_median=s.solve_ms.median,
        solve_ms_p90=s.solve_ms.p90,
        wall_s=wall_s,
        miss_mm_attempted=s.miss_mm_attempted,
    )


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


def format_comparison(rows: Sequence[PolicyRow]) -> str:
    """The ablation as a Markdown table."""

    def num(v: float | None, fmt: str = ".1f") -> str:
        return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)

    head = (
        "| policy | intercepted | catchable (all-knowing) | caught of those | attempted | of those intercepted | "
        "missed | abandoned | miss median / p95 / max (mm) | solves per attempt | solve ms median / p90 | wall s |"
    )
    lines = [head, "|" + "---|" * 12]
    for r in rows:
        m = r.miss_mm
        lines.append(
            f"| {r.policy} | {r.intercepted} | {r.catchable_all_knowing} | {r.intercepted_of_catchable} "
            f"({100 * r.share_of_bound:.1f} %) | "
            f"{r.attempted} | {r.attempted_intercepted} ({100 * r.share_of_attempted:.1f} %) | {r.attempted_missed} | "
            f"{r.abandoned} | {num(m.median, '.2f')} / {num(m.p95, '.2f')} / {num(m.max, '.2f')} | "
            f"{num(r.solves_per_attempt, '.0f')} | {num(r.solve_ms_median, '.2f')} / {num(r.solve_ms_p90, '.2f')} | "
            f"{r.wall_s:.0f} |"
        )
    return "\n".join(lines)


def degradation_configs(config: LoopConfig) -> list[tuple[str, LoopConfig]]:
    """The degradation table's rows: the ideal world, each real-world effect alone without
    and with its compensation, then all of them together (``config.EFFECTS``)."""
    rows = [("ideal world", config)]
    for effect in EFFECTS:
        for compensated in (False, True):
            label = f"{effect.description}, {'compensated' if compensated else 'uncompensated'}"
            rows.append((label, with_effects(config, [effect.name], compensated)))
    for compensated in (False, True):
        label = f"all four, {'compensated' if compensated else 'uncompensated'}"
        rows.append((label, with_effects(config, list(EFFECT_NAMES), compensated)))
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


def _spread(m: MissStats | None, digits: int, with_max: bool = False) -> str:
    """ "median / p95" (and "/ max"), or "-" when there is nothing to show."""
    if m is None or m.median is None:
        return "-"
    shown = [m.median, m.p95] + ([m.max] if with_max else [])
    return " / ".join(f"{v:.{digits}f}" for v in shown)


def format_degradation(rows: Sequence[PolicyRow]) -> str:
    """The degradation table in Markdown: attempts and how they ended, the miss over the
    intercepted and over every attempt (a missed throw's miss counts there), solves per
    attempt."""

    def stats(m: MissStats | None) -> str:
        return _spread(m, 1, with_max=True)

    lines = [
        "| world | attempted | intercepted | missed | abandoned | miss (mm) of the intercepted, "
        "median / p95 / max | of every attempt | solves per attempt |",
        "|" + "---|" * 8,
    ]
    for r in rows:
        share = f"{100 * r.share_of_attempted:.1f} %" if r.attempted else "-"
        solves = "-" if r.solves_per_attempt is None else f"{r.solves_per_attempt:.0f}"
        lines.append(
            f"| {r.policy} | {r.attempted} | {r.attempted_intercepted} ({share}) | {r.attempted_missed} | "
            f"{r.abandoned} | {stats(r.miss_mm)} | {stats(r.miss_mm_attempted)} | {solves} |"
        )
    return "\n".join(lines)


@dataclass(frozen=True)
class CatchRow:
    """One way of catching on a campaign's throws (lesson 11): how many throws were
    attempted, intercepted (the miss within the hit radius, on the ball's twin) and caught,
    the other catch outcomes counted, the ball's in-plane speed relative to the cup at
    contact (m/s), the miss over the attempts (mm), and the share of failed solves."""

    label: str
    attempted: int
    intercepted: int
    caught: int
    catches: dict[str, int]
    contact_speed_mps: MissStats | None
    miss_mm_attempted: MissStats
    failed_solve_share: float

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


CATCH_ROWS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("matching off (the interception MPC)", {"catching": CatchConfig("off")}),
    ("matching as a cost", {"catching": CatchConfig("cost")}),
    ("matching as a constraint", {"catching": CatchConfig("constraint")}),
)


def catch_row(label: str, result: CampaignResult) -> CatchRow:
    """A catching campaign's line of the catch table."""
    s = result.summary
    n_solves = sum(r.n_solves for r in result.records)
    return CatchRow(
        label,
        s.predicted_feasible,
        s.intercepted_of_feasible,
        s.catches.get("caught", 0),
        dict(sorted(s.catches.items())),
        s.contact_speed_mps,
        s.miss_mm_attempted,
        s.failed_solves / n_solves if n_solves else 0.0,
    )


def catch_table(
    n: int,
    seed: int,
    config: LoopConfig = LoopConfig(),
    workers: int = 1,
    rows: Sequence[tuple[str, dict[str, Any]]] = CATCH_ROWS,
    progress: bool = False,
) -> list[CatchRow]:
    """The same n throws and noise, caught each way of ``rows`` (label, LoopConfig fields;
    the catcher is on, matching as a cost, unless the fields say otherwise)."""
    base = replace(config, catching=config.catching or CatchConfig())
    return [
        catch_row(label, run_campaign(n, seed, replace(base, **fields), workers=workers, progress=progress))
        for label, fields in rows
    ]


def format_catch_table(rows: Sequence[CatchRow]) -> str:
    """The catch table in Markdown."""

    stats = _spread

    lines = [
        "| catching | attempted | intercepted | caught | the others | contact speed (m/s), median / p95 "
        "| miss (mm), median / p95 | failed solves |",
        "|" + "---|" * 8,
    ]
    for r in rows:
        share = f" ({100 * r.caught / r.attempted:.1f} %)" if r.attempted else ""
        others = ", ".join(f"{k} {v}" for k, v in r.catches.items() if k != "caught") or "-"
        lines.append(
            f"| {r.label} | {r.attempted} | {r.intercepted} | {r.caught}{share} | {others} | "
            f"{stats(r.contact_speed_mps, 2)} | {stats(r.miss_mm_attempted, 1)} | {100 * r.failed_solve_share:.0f} % |"
        )
    return "\n".join(lines)


@dataclass
class CampaignResult:
    """The records of a campaign (one per throw, in order), its seed and back-end, and the
    summary; ``stopped_by`` names the signal that stopped it early (else None)."""

    records: list[EpisodeRecord]
    seed: int
    backend: str
    n_requested: int | None = None
    stopped_by: str | None = None
    policy: str = "write-up"
    world: dict[str, Any] = field(default_factory=dict)
    summary: CampaignSummary = field(init=False)

    def __post_init__(self) -> None:
        self.summary = summarize(self.records, self.n_requested)

    @property
    def exit_code(self) -> int:
        """0 for a whole campaign; 128 + the signal's number for one stopped by a signal."""
        return 0 if self.stopped_by is None else Stopped(self.stopped_by).exit_code

    def to_json(self) -> dict[str, Any]:
        return {
            "seed": self.seed,
            "backend": self.backend,
            "policy": self.policy,
            "world": self.world,
            "n": len(self.records),
            "stopped_by": self.stopped_by,
            "records": [r.to_json() for r in self.records],
            "summary": self.summary.to_json(),
        }


def format_summary(summary: CampaignSummary) -> str:
    """The campaign table, as the command line prints it."""

    def num(v: float | None, fmt: str = ".2f") -> str:
        return "-" if v is None else format(v, fmt)

    done = f"throws: {summary.n}"
    if summary.partial:
        done += f" of {summary.n_requested} requested (PARTIAL: the campaign was stopped early)"
    lines = [done, "", "outcome:reason                 count"]
    for key, count in summary.reasons.items():
        lines.append(f"  {key:<28} {count:>5}")
    lines.append("")
    lines.append(
        f"predicted feasible: {summary.predicted_feasible}, of which intercepted: {summary.intercepted_of_feasible}"
    )
    ratio = (
        f" ({100 * summary.intercepted_of_catchable / summary.catchable_all_knowing:.0f} %)"
        if summary.catchable_all_knowing
        else ""
    )
    lines.append(
        f"catchable by an all-knowing controller: {summary.catchable_all_knowing}, of which intercepted: "
        f"{summary.intercepted_of_catchable}{ratio}"
    )
    lines.append(
        f"skipped although the true crossing was feasible (the estimate said no): {summary.skips_true_feasible}"
    )
    for label, m in (
        ("miss over intercepted (mm)", summary.miss_mm_intercepted),
        ("miss over attempted (mm)", summary.miss_mm_attempted),
    ):
        lines.append(f"{label:<28} median {num(m.median)}  p95 {num(m.p95)}  max {num(m.max)}")
    if summary.catches:
        counts = ", ".join(f"{k} {v}" for k, v in sorted(summary.catches.items()))
        lines.append(
            f"caught: {summary.catches.get('caught', 0)} of {summary.predicted_feasible} attempts "
            f"({summary.intercepted_of_feasible} intercepted); {counts}"
        )
        c = summary.contact_speed_mps
        if c is not None:
            lines.append(
                f"{'contact speed (m/s)':<28} median {num(c.median)}  p95 {num(c.p95)}  max {num(c.max)}"
                "  (in-plane, ball relative to the cup)"
            )
    s = summary.solves_per_attempt
    lines.append(
        f"{'solves per attempt':<28} median {num(s.median, '.0f')}  min {num(s.min, '.0f')}  max {num(s.max, '.0f')}"
    )
    t = summary.solve_ms
    lines.append(
        f"{'solve time (ms)':<28} median {num(t.median)}  p90 {num(t.p90)}  max {num(t.max)}"
        f"  over {t.n} solves, {summary.failed_solves} failed"
    )
    return "\n".join(lines)
