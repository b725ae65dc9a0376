"""The ``campaign`` command: many throws through a journal (``campaign.journal``), so that
memory does not grow with ``--n`` and a stopped or killed campaign continues with ``--resume``
(the Panda's too: ``space_command`` runs them through ``run_through_journal_command``)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from lesson_lib.cli.world_options import world_config
from lesson_lib.core.files import save_output

if TYPE_CHECKING:
    from lesson_lib.campaign.options import CampaignOptions


def run_campaign_command(args: argparse.Namespace) -> int:
    """Run the campaign through its journal (beside ``--json``'s file, else a temporary one),
    so that memory does not grow with ``--n`` and a killed campaign can be resumed."""
    from lesson_lib.campaign import run_journaled_campaign

    return run_through_journal_command(args, run_journaled_campaign, world_config(args))


def campaign_options(args: argparse.Namespace) -> CampaignOptions:
    """How the command line's campaign runs: ``--workers`` or ``--scheduler`` (checked to
    answer, else a usage error in one line), ``--resume``, the progress bar or, with
    ``--quiet``, a line per 10 %; a signal stops it with what was done."""
    from lesson_lib.campaign.options import CampaignOptions

    if args.scheduler is not None:
        from lesson_lib.campaign import SchedulerUnreachable, check_scheduler

        try:
            check_scheduler(args.scheduler)
        except SchedulerUnreachable as exc:
            args.parser.error(f"argument --scheduler: {exc}")
    return CampaignOptions(
        workers=args.workers,
        scheduler=args.scheduler,
        resume=args.resume is not None,
        progress="lines" if args.quiet else "bar",
        handle_signals=True,
    )


def run_through_journal_command(
    args: argparse.Namespace, driver: Callable[[int, int, Path, Any, CampaignOptions], Any], config: Any
) -> int:
    """``--json`` and ``--resume`` for a campaign of either arm: ``driver(n, seed, journal,
    config, options)`` (``run_journaled_campaign`` or ``run_journaled_space_campaign``) runs
    it through the journal (beside the JSON, else a temporary one), the summary is printed
    and the JSON written from the journal; a journal of another campaign is a usage error in
    one line."""
    import tempfile

    from lesson_lib.campaign import JournalError, journal_path, result_path

    out = args.json
    if args.resume is not None:
        out = result_path(args.resume)
        if args.json is not None and args.json.resolve() != out.resolve():
            args.parser.error(f"argument --resume: the campaign's JSON is {out}; give --json that file or leave it out")
    elif out is not None and journal_path(out).exists():
        args.parser.error(
            f"argument --json: {journal_path(out)} holds an unfinished campaign's journal: "
            f"continue it with --resume {out}, or remove it"
        )
    options = campaign_options(args)
    with tempfile.TemporaryDirectory(prefix="lesson_lib-campaign-") as scratch:
        journal = journal_path(out) if out is not None else Path(scratch) / "campaign.journal.jsonl"
        try:
            result = driver(args.n, args.seed, journal, config, options)
        except JournalError as exc:
            args.parser.error(f"argument --resume: {exc}")
        try:
            return _campaign_report(result, out, args.n)
        finally:
            result.journal.close()


def _campaign_report(result, out: Path | None, n: int) -> int:  # type: ignore[no-untyped-def]
    """Print the summary, write the JSON (from the journal), say how the campaign ended;
    the journal goes once the JSON of a whole campaign is written."""
    print(result.summary_text())
    status = save_output(result.json_chunks, out, "campaign", "records") if out is not None else 0
    done = f"{result.n_done} of {n} throws done"
    saved = f", saved to {out}" if out is not None and status == 0 else ""
    resume = f"; continue with --resume {out}" if out is not None else ""
    why = None if result.stopped_by is None else f"stopped by {result.stopped_by}"
    if (why := why or result.lost) is not None:
        print(f"campaign: {why}: {done}{saved}{resume} (summary marked partial)", file=sys.stderr)
        return result.exit_code
    if status == 0:
        result.journal.remove()
    return status
