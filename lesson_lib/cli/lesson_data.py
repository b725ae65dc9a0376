"""The commands that write the lessons' data files (``data/``, each file's command in
``data/README.md``): ``sweep NAME`` (a lesson's campaigns on the same throws) and
``free-time NAME`` (lesson 06's free-time OCP against the fixed-time one, one row a throw) and
``space-meeting`` (lesson 12's free-time OCP against the scan over meeting times, one row a throw)."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable

from lesson_lib.cli.arguments import MAX_THROWS, SEED, integer, output_file
from lesson_lib.core.files import save_output


def _sweep(args: argparse.Namespace) -> int:
    from lesson_lib.campaign.sweeps import campaigns_from_json, sweep_json
    from lesson_lib.campaign.workers import Stopped, stop_on_signals

    try:
        with stop_on_signals(in_process=True):  # with --workers 1 the campaigns' solves run here
            data = sweep_json(args.name, args.n, args.workers, progress=not args.quiet)
    except Stopped as stop:
        print(f"sweep: stopped by {stop.signal_name}; nothing written", file=sys.stderr)
        return stop.exit_code
    print(f"sweep {args.name}: {data['n']} throws, campaign seed {data['seed']}, the same noise in every campaign")
    for label, c in campaigns_from_json(data).items():
        s = c.summary
        print(
            f"  {label}: {s.intercepted_of_feasible} of {s.predicted_feasible} attempts intercepted ({c.wall_s:.0f} s)"
        )
    if args.json:
        return save_output(json.dumps(data), args.json, "sweep", "campaigns")
    return 0


def _free_time(args: argparse.Namespace) -> int:
    from lesson_lib.campaign.free_time_sweeps import run_sweep
    from lesson_lib.core.stored_rows import rows_json

    sweep = run_sweep(args.name, args.n, args.seed)
    print(f"free-time {args.name}: {sweep.n} throws of seed {sweep.seed}")
    return save_output(rows_json(sweep), args.json, "free-time", "rows") if args.json else 0


def _space_meeting(args: argparse.Namespace) -> int:
    from lesson_lib.core.stored_rows import rows_json
    from lesson_lib.mpc.space_table import format_table, meeting_rows, summary_rows

    sweep = meeting_rows(args.n, args.seed)
    print(f"space-meeting: {sweep.n} throws of PANDA_THROWS, seed {sweep.seed}, the true flight from the release")
    print(format_table(summary_rows(sweep.rows)))
    return save_output(rows_json(sweep), args.json, "space-meeting", "rows") if args.json else 0


def add_lesson_data_commands(sub: argparse._SubParsersAction, workers: Callable[[str], int], cores: int) -> None:
    """Add ``sweep`` and ``free-time`` to the command line's sub-commands (``workers`` checks a
    number of worker processes, 1 to ``cores``)."""
    from lesson_lib.campaign.sweeps import SWEEPS

    sweep = sub.add_parser("sweep", help="a lesson's sweep: its campaigns on the same throws, stored in data/")
    sweep.add_argument("name", choices=list(SWEEPS), help="the sweep (data/README.md: which lesson quotes it)")
    sweep.add_argument("--n", type=integer(1, MAX_THROWS), default=None, help="throws (default: the sweep's own)")
    sweep.add_argument("--workers", type=workers, default=None, help=f"local worker processes, 1 to {cores}")
    sweep.add_argument("--json", type=output_file, help="write the campaigns to this file")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar")
    sweep.set_defaults(func=_sweep, parser=sweep)

    from lesson_lib.campaign.free_time_sweeps import FREE_TIME_SWEEPS

    free = sub.add_parser("free-time", help="lesson 06's sweep of the free-time OCP against the fixed-time one")
    free.add_argument("name", choices=list(FREE_TIME_SWEEPS), help="throws that cross the plane, or in it")
    free.add_argument("--n", type=integer(1, 10**6), default=None, help="throws (default: the lesson's)")
    free.add_argument("--seed", type=SEED, default=None, help="the throws' seed (default: the lesson's)")
    free.add_argument("--json", type=output_file, help="write the rows to this file (data/06_free_time_*.json)")
    free.set_defaults(func=_free_time, parser=free)

    space = sub.add_parser(
        "space-meeting", help="lesson 12's table: the free-time OCP against the scan over meeting times"
    )
    space.add_argument("--n", type=integer(1, 10**5), default=100, help="throws of PANDA_THROWS (default 100)")
    space.add_argument("--seed", type=SEED, default=0, help="the throws' seed (default 0)")
    space.add_argument("--json", type=output_file, help="write the rows to this file (data/12_meeting_choice.json)")
    space.set_defaults(func=_space_meeting, parser=space)
