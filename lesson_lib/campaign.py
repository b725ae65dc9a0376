"""Many throws: the write-up's throw distribution, episodes run serially or in parallel,
and the summary table.  Lesson 07.

Each throw i of a campaign with seed S gets its own noise seed from
``numpy.random.SeedSequence([S, i])``, so a throw's result does not depend on which worker
runs it or in which order: serial, process-pool and Dask runs give identical records.
"""
from __future__ import annotations

import math
import sys
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Iterable, Iterator, Sequence

import numpy as np

from .ballistics import BallState
from .controller import InterceptionLoop, LoopConfig, Outcome


@dataclass(frozen=True)
class ThrowDistribution:
    """Uniform ranges for the spawn point p0 and the velocity v0 (world, m and m/s)."""

    p_low: tuple[float, float, float] = (3.5, 2.0, 1.0)
    p_high: tuple[float, float, float] = (5.0, 4.0, 2.0)
    v_low: tuple[float, float, float] = (-5.0, -4.0, 3.0)
    v_high: tuple[float, float, float] = (-3.0, -2.0, 6.0)

    def sample(self, n: int, seed: int) -> list[BallState]:
        """n throws; throw i depends only on (seed, i), so a longer campaign extends a
        shorter one with the same seed."""
        return [self.throw(seed, i) for i in range(n)]

    def throw(self, seed: int, index: int) -> BallState:
        rng = np.random.default_rng(np.random.SeedSequence([seed, index, 0xB411]))
        return BallState(rng.uniform(self.p_low, self.p_high), rng.uniform(self.v_low, self.v_high))


WRITE_UP_THROWS = ThrowDistribution()


def episode_seed(campaign_seed: int, index: int) -> int:
    """The noise seed of throw ``index`` in a campaign: independent of scheduling."""
    return int(np.random.SeedSequence([campaign_seed, index]).generate_state(1)[0])


@dataclass(frozen=True)
class Job:
    index: int
    throw: BallState
    seed: int


def make_jobs(n: int, seed: int, distribution: ThrowDistribution = WRITE_UP_THROWS) -> list[Job]:
    return [Job(i, throw, episode_seed(seed, i)) for i, throw in enumerate(distribution.sample(n, seed))]


# ------------------------------------------------------------------ executors
_WORKER_LOOP: InterceptionLoop | None = None


def _worker_init(config: LoopConfig) -> None:
    global _WORKER_LOOP
    _WORKER_LOOP = InterceptionLoop(config=config)


def _worker_run(jobs: Sequence[Job]) -> list[dict[str, Any]]:
    assert _WORKER_LOOP is not None
    return [_run_job(_WORKER_LOOP, job) for job in jobs]


def _run_job(loop: InterceptionLoop, job: Job) -> dict[str, Any]:
    record = loop.run(job.throw, job.seed).to_record()
    record["index"] = job.index
    return record


def _chunks(jobs: Sequence[Job], size: int) -> list[Sequence[Job]]:
    return [jobs[i:i + size] for i in range(0, len(jobs), size)]


def iter_campaign(jobs: Sequence[Job], config: LoopConfig = LoopConfig(), workers: int = 1,
                  scheduler: str | None = None) -> Iterator[list[dict[str, Any]]]:
    """Yield batches of records in job order, serially, on a local process pool
    (``workers`` > 1), or on a Dask cluster (``scheduler`` address)."""
    if scheduler is not None:
        yield from _iter_dask(jobs, config, scheduler)
    elif workers <= 1:
        with InterceptionLoop(config=config) as loop:
            for job in jobs:
                yield [_run_job(loop, job)]
    else:
        chunk = max(1, min(8, math.ceil(len(jobs) / (4 * workers))))
        with ProcessPoolExecutor(workers, initializer=_worker_init, initargs=(config,)) as pool:
            yield from pool.map(_worker_run, _chunks(jobs, chunk))


def _dask_run(jobs: Sequence[Job], config: LoopConfig) -> list[dict[str, Any]]:
    global _WORKER_LOOP
    if _WORKER_LOOP is None or _WORKER_LOOP.config != config:
        _WORKER_LOOP = InterceptionLoop(config=config)
    return [_run_job(_WORKER_LOOP, job) for job in jobs]


def _iter_dask(jobs: Sequence[Job], config: LoopConfig, scheduler: str) -> Iterator[list[dict[str, Any]]]:
    try:
        from dask.distributed import Client
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise RuntimeError("--scheduler needs dask.distributed: pip install 'lesson_lib[parallel]'") from exc
    with Client(scheduler) as client:
        n_workers = max(1, len(client.scheduler_info().get("workers", {})))
        chunk = max(1, min(8, math.ceil(len(jobs) / (4 * n_workers))))
        futures = [client.submit(_dask_run, part, config, pure=False) for part in _chunks(jobs, chunk)]
        for future in futures:  # in job order
            yield future.result()


def run_campaign(n: int, seed: int, config: LoopConfig = LoopConfig(), workers: int = 1,
                 scheduler: str | None = None, distribution: ThrowDistribution = WRITE_UP_THROWS,
                 progress: bool = False) -> "CampaignResult":
    jobs = make_jobs(n, seed, distribution)
    records: list[dict[str, Any]] = []
    bar = _progress(n, progress)
    for batch in iter_campaign(jobs, config, workers, scheduler):
        records.extend(batch)
        bar.update(len(batch))
    bar.close()
    return CampaignResult(records, seed, config.backend)


def _progress(n: int, enabled: bool) -> Any:
    if enabled:
        from tqdm import tqdm
        return tqdm(total=n, unit="throw", file=sys.stderr, disable=None)

    class _Silent:
        def update(self, k: int) -> None: ...
        def close(self) -> None: ...
    return _Silent()


# ------------------------------------------------------------------ summary
def _percentiles(values: Iterable[float], qs: Sequence[float]) -> list[float | None]:
    arr = np.asarray(list(values), dtype=float)
    if arr.size == 0:
        return [None for _ in qs]
    return [float(np.percentile(arr, q)) for q in qs]


@dataclass
class CampaignResult:
    records: list[dict[str, Any]]
    seed: int
    backend: str
    summary: dict[str, Any] = field(init=False)

    def __post_init__(self) -> None:
        self.summary = summarize(self.records)

    def to_json(self) -> dict[str, Any]:
        return {"seed": self.seed, "backend": self.backend, "n": len(self.records),
                "records": self.records, "summary": self.summary}


def summarize(records: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Counts by outcome and reason; miss statistics over the intercepted and over all
    throws predicted feasible; solves per attempt; solve-time statistics."""
    outcomes = Counter(r["outcome"] for r in records)
    reasons = Counter(f"{r['outcome']}:{r['reason']}" for r in records)
    intercepted = [r["miss_m"] for r in records if r["outcome"] == Outcome.INTERCEPTED.value]
    attempted = [r for r in records if r["predicted_feasible"]]
    attempted_miss = [r["miss_m"] for r in attempted if r["miss_m"] is not None]
    solve_ms = [t for r in records for t in r["solve_ms"]]
    med, p95, mx = _percentiles(intercepted, (50, 95, 100))
    amed, ap95, amx = _percentiles(attempted_miss, (50, 95, 100))
    smed, sp90, smx = _percentiles(solve_ms, (50, 90, 100))
    n_solves = [r["n_solves"] for r in attempted]
    return {
        "n": len(records), "outcomes": dict(outcomes), "reasons": dict(sorted(reasons.items())),
        "predicted_feasible": len(attempted),
        "intercepted_of_feasible": sum(r["outcome"] == Outcome.INTERCEPTED.value for r in attempted),
        "miss_mm_intercepted": {"median": _mm(med), "p95": _mm(p95), "max": _mm(mx)},
        "miss_mm_attempted": {"median": _mm(amed), "p95": _mm(ap95), "max": _mm(amx)},
        "solves_per_attempt": {"median": _percentiles(n_solves, (50,))[0],
                               "min": min(n_solves, default=None), "max": max(n_solves, default=None)},
        "failed_solves": sum(r["n_failed_solves"] for r in records),
        "solve_ms": {"n": len(solve_ms), "median": smed, "p90": sp90, "max": smx},
    }


def _mm(value: float | None) -> float | None:
    return None if value is None else 1e3 * value


def format_summary(summary: dict[str, Any]) -> str:
    """The campaign table, as the command line prints it."""
    def num(v: float | None, fmt: str = ".2f") -> str:
        return "-" if v is None else format(v, fmt)

    lines = [f"throws: {summary['n']}", "", "outcome:reason                 count"]
    for key, count in summary["reasons"].items():
        lines.append(f"  {key:<28} {count:>5}")
    lines.append("")
    lines.append(f"predicted feasible: {summary['predicted_feasible']}, of which intercepted: "
                 f"{summary['intercepted_of_feasible']}")
    for label, key in (("miss over intercepted (mm)", "miss_mm_intercepted"),
                       ("miss over attempted (mm)", "miss_mm_attempted")):
        m = summary[key]
        lines.append(f"{label:<28} median {num(m['median'])}  p95 {num(m['p95'])}  max {num(m['max'])}")
    s = summary["solves_per_attempt"]
    lines.append(f"{'solves per attempt':<28} median {num(s['median'], '.0f')}  min {num(s['min'], '.0f')}"
                 f"  max {num(s['max'], '.0f')}")
    t = summary["solve_ms"]
    lines.append(f"{'solve time (ms)':<28} median {num(t['median'])}  p90 {num(t['p90'])}  max {num(t['max'])}"
                 f"  over {t['n']} solves, {summary['failed_solves']} failed")
    return "\n".join(lines)
