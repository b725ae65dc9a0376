"""A campaign in numbers: counts by outcome and reason, the all-knowing bound, misses, solves
and solve times (``CampaignSummary``, from ``summarize``), the campaign's result that holds
it with the records (``CampaignResult``), and the table the command line prints
(``format_summary``).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from lesson_lib.campaign.workers import Stopped
from lesson_lib.core.outcomes import Outcome, Reason
from lesson_lib.loop.episode import EpisodeRecord

__all__ = ["MissStats", "CountStats", "TimeStats", "CampaignSummary", "summarize", "CampaignResult", "format_summary"]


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
