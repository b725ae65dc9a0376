"""The Panda's ablation table (``compare --arm panda``, lesson 12): the same throws of
``PANDA_THROWS`` and the same noise under each policy, one row each, as ``tables`` has it for
the planar arm; ``degrade --arm panda`` fills the same rows with lesson 10's worlds.  A row is
the policy's campaign summary (``space_campaign.SpaceSummary``): of the throws the all-knowing
controller could meet, the share intercepted; with catching, the share of the attempts caught;
the skips the truth contradicts; the OCP's solve times."""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from lesson_lib.campaign.space_campaign import SpaceSummary, run_space_campaign, summarise
from lesson_lib.campaign.tables import markdown_table
from lesson_lib.loop.space_config import SpaceLoopConfig

__all__ = ["SpacePolicyRow", "compare_space_policies", "format_space_comparison"]


@dataclass(frozen=True)
class SpacePolicyRow:
    """One policy's campaign: its summary and the campaign's wall time (s)."""

    policy: str
    summary: SpaceSummary
    wall_s: float

    def to_json(self) -> dict[str, Any]:
        return {"policy": self.policy, **self.summary.to_json(), "wall_s": self.wall_s}


def compare_space_policies(
    n: int, seed: int, configs: Iterable[tuple[str, SpaceLoopConfig]], workers: int = 1
) -> list[SpacePolicyRow]:
    """The same n throws (campaign ``seed``) under each (policy name, configuration)."""
    rows = []
    for name, config in configs:
        start = time.perf_counter()
        records = run_space_campaign(n, seed, config, workers)
        rows.append(SpacePolicyRow(name, summarise(records, n), time.perf_counter() - start))
    return rows


def _share(k: int, of: int) -> str:
    return f"{k} of {of} ({100 * k / of:.1f} %)" if of else f"{k} of 0"


def _ms(x: float | None) -> str:
    return "-" if x is None else f"{x:.1f}"


def format_space_comparison(rows: Sequence[SpacePolicyRow], first: str = "policy") -> str:
    """The rows as a Markdown table (the catch column only if a row attempted a catch); its
    first column is headed ``first`` (the rows' labels: policies, or ``degrade``'s worlds)."""
    catching = any(row.summary.catches for row in rows)
    header = [first, "intercepted", "of those the all-knowing could meet", "errors", "skips the truth contradicts"]
    header += ["caught of the attempts"] * catching + ["solve ms median / p90", "wall s"]
    lines = []
    for row in rows:
        s = row.summary
        cells = [row.policy, s.outcomes.get("intercepted", 0), _share(s.intercepted_of_feasible, s.feasible_by_truth)]
        cells += [s.errors, s.truth_disagrees] + [_share(s.caught, s.attempted)] * catching
        lines.append(cells + [f"{_ms(s.solve_ms_median)} / {_ms(s.solve_ms_p90)}", f"{row.wall_s:.0f}"])
    return markdown_table(header, lines)
