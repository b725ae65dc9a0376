"""How a campaign runs, for either arm: ``CampaignOptions``, the one options type that both
journaled drivers take (``run.run_journaled_campaign`` for the planar arm,
``space_campaign.run_journaled_space_campaign`` for the Panda), so that the two share one
signature::

    run_journaled_...(n, seed, journal_file, config, options, *, distribution, executor)

What a campaign *is* (its n throws, its seed, its distribution, the loop's configuration)
decides its records and names its journal (``journal.CampaignKey``).  How it *runs* (where,
whether it continues a journal, what it shows, whether a signal stops it) changes no record,
so none of it is in the journal: a campaign started on a Dask cluster can be resumed on two
local workers, and a journal written before this type existed resumes as before.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from lesson_lib.campaign.jobs import require_count

__all__ = ["Progress", "PROGRESS_MODES", "CampaignOptions"]

#: False (or None): silent; True or "bar": a progress bar; "lines": a line per 10 % on stderr
Progress = bool | Literal["bar", "lines"] | None
PROGRESS_MODES: tuple[Progress, ...] = (False, None, True, "bar", "lines")


@dataclass(frozen=True)
class CampaignOptions:
    """How a campaign runs (none of it changes a record).

    ``workers``: local worker processes, 1 (the default) for this process; a worker that
    dies is replaced and its throws run again.
    ``scheduler``: the address of a Dask scheduler (``tcp://host:port``) to run the throws
    on instead (the ``parallel`` extra); None: on this machine.
    ``resume``: continue the campaign's journal, running only the throws it does not hold
    (``JournalError`` if it is another campaign's); False: start a new journal.
    ``progress``: False silent, True or ``"bar"`` a progress bar, ``"lines"`` one line per
    10 % of the throws on stderr (for logs).
    ``handle_signals``: SIGINT, SIGTERM and SIGHUP stop the campaign with the records done
    so far (the command line); without it Ctrl-C raises KeyboardInterrupt."""

    workers: int = 1
    scheduler: str | None = None
    resume: bool = False
    progress: Progress = False
    handle_signals: bool = False

    def __post_init__(self) -> None:
        require_count("workers", self.workers, 1)
        if self.scheduler is not None and not (isinstance(self.scheduler, str) and self.scheduler):
            raise ValueError(f"scheduler must be a Dask scheduler's address or None, got {self.scheduler!r}")
        if self.progress not in PROGRESS_MODES:
            raise ValueError(f"progress must be one of {PROGRESS_MODES}, got {self.progress!r}")
