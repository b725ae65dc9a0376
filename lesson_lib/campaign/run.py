"""Running campaigns: one (``run_campaign``), or one per row of a table on the same throws and
noise (``compare_policies``, ``degradation_table``, ``catch_table``).  Lesson 07.

``run_campaign`` draws the jobs (``jobs``), hands them to the executor that ``workers`` and
``scheduler`` pick (``executors``), and sums the records up (``summary``).  A campaign loses
nothing to a fault: a throw that raises is recorded as an error (``InterceptionLoop.run``);
a worker process that dies is replaced and its throws re-run (``workers.WorkerPool``); a
signal (SIGINT, SIGTERM, SIGHUP, with ``handle_signals``) stops it with the records
finished so far, the summary marked partial.
"""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import replace
from typing import Any

from lesson_lib.campaign.executors import executor_for
from lesson_lib.campaign.jobs import Job, iter_jobs, require_count
from lesson_lib.campaign.summary import CampaignResult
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
    progress: bool = False,
    handle_signals: bool = False,
) -> CampaignResult:
    """Run n throws of the campaign ``seed``.  With ``handle_signals`` (the command line),
    SIGINT, SIGTERM and SIGHUP stop it: the workers are stopped and the result holds the
    records finished so far, ``stopped_by`` naming the signal.  Without it, Ctrl-C raises
    KeyboardInterrupt as usual (the workers are stopped all the same)."""
    n = require_count("n", n, 0)
    seed = require_count("seed", seed, 0)
    executor = executor_for(workers, scheduler)
    records: list[EpisodeRecord] = []
    stopped_by: str | None = None
    bar = _progress(n, progress)
    guard = stop_on_signals() if handle_signals else contextlib.nullcontext(StopFlag())
    try:
        with guard as flag:
            for batch in executor.run(iter_jobs(n, seed, distribution), config, n):
                if flag.signal_name is not None:  # the signal came, and was swallowed inside a solver
                    # workers ignore signals, so their records are sound; a throw run in this
                    # process may have had a solve cut short: it is dropped
                    if not executor.in_process:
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
