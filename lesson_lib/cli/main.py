"""Command line: ``python -m lesson_lib demo | campaign | compare | degrade | sweep | bench | grade``:
argument parsing, and each command handed to the module that does the work.

Every argument is checked as it is parsed (``arguments``), output paths included, so a bad
one costs no work: one line naming it, exit code 2.  Outputs are written atomically
(``files``); if writing fails anyway, the result goes to a rescue file and the line says where.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from lesson_lib.cli.arguments import (
    MAX_THROWS,
    SEED,
    Parser,
    finite_float,
    integer,
    output_file,
    real,
    scheduler_address,
    usable_cores,
)
from lesson_lib.cli.campaign_command import run_campaign_command
from lesson_lib.cli.lesson_data import add_lesson_data_commands
from lesson_lib.cli.space_command import (
    add_arm_options,
    check_arm_options,
    run_space_bench,
    run_space_campaign_command,
    run_space_demo,
    space_comparison,
    space_degradation,
)
from lesson_lib.cli.world_options import add_world_options, world_config
from lesson_lib.core.files import save_output


def _demo(args: argparse.Namespace) -> int:
    if args.arm == "panda":
        return run_space_demo(args)
    from lesson_lib.core.ballistics import BallState
    from lesson_lib.loop.episode import format_episode
    from lesson_lib.loop.interception import InterceptionLoop

    throw = BallState(np.array(args.p0), np.array(args.v0))
    with InterceptionLoop(config=world_config(args)) as loop:
        episode = loop.run(throw, seed=args.seed)
    print(format_episode(episode))
    status = 0 if episode.outcome.value != "error" else 1
    if args.html:
        from lesson_lib.viz.meshcat_scene import episode_html

        status = max(status, save_output(episode_html(episode), args.html, "demo", "animation"))
    return status


def _campaign(args: argparse.Namespace) -> int:
    return run_space_campaign_command(args) if args.arm == "panda" else run_campaign_command(args)


def _compare(args: argparse.Namespace) -> int:
    from lesson_lib.campaign import compare_policies, format_comparison

    if args.arm == "panda":
        return _table("compare", *space_comparison(args), args.json)
    return _table(
        "compare",
        lambda: compare_policies(args.n, args.seed, args.policies, world_config(args), args.workers, not args.quiet),
        f"{args.n} throws, campaign seed {args.seed}, the same noise for every policy",
        format_comparison,
        args.json,
    )


def _degrade(args: argparse.Namespace) -> int:
    from lesson_lib.campaign import degradation_table, format_degradation
    from lesson_lib.loop.config import LoopConfig, with_policy

    if args.arm == "panda":
        return _table("degrade", *space_degradation(args), args.json)
    config = with_policy(LoopConfig(backend=args.backend), args.policy)
    return _table(
        "degrade",
        lambda: degradation_table(args.n, args.seed, config, args.workers, not args.quiet),
        f"{args.n} throws, campaign seed {args.seed}, policy {args.policy}, the same noise in every row",
        format_degradation,
        args.json,
    )


def _catches(args: argparse.Namespace) -> int:
    from lesson_lib.campaign import catch_table, format_catch_table
    from lesson_lib.loop.config import LoopConfig, with_policy

    config = with_policy(LoopConfig(), args.policy)
    return _table(
        "catches",
        lambda: catch_table(args.n, args.seed, config, args.workers, progress=not args.quiet),
        f"{args.n} throws, campaign seed {args.seed}, policy {args.policy}, the catcher on the arm, "
        "the same noise in every row",
        format_catch_table,
        args.json,
    )


def _table(command: str, run_rows: Callable[[], list], header: str, fmt: Callable[[list], str], json_path) -> int:
    """Run the rows of a table command (a signal stops it: nothing written), print the
    header and the table, and write the rows to ``json_path`` if given."""
    from lesson_lib.campaign.workers import Stopped, stop_on_signals

    try:
        with stop_on_signals(in_process=True):  # with --workers 1 the rows' solves run here
            rows = run_rows()
    except Stopped as stop:
        print(f"{command}: stopped by {stop.signal_name}; nothing written", file=sys.stderr)
        return stop.exit_code
    print(header)
    print(fmt(rows))
    if json_path:
        return save_output(json.dumps([r.to_json() for r in rows], indent=1), json_path, command, "rows")
    return 0


def _site(args: argparse.Namespace) -> int:
    from lesson_lib.campaign.workers import Stopped, stop_on_signals
    from lesson_lib.course.site import SiteError, build_site

    try:
        with stop_on_signals():
            build = build_site(args.out, args.full, args.lessons, workers=args.workers)
    except SiteError as exc:
        print(f"site: {exc}", file=sys.stderr)
        return 1
    except Stopped as stop:  # the lessons' processes are stopped and the staging folder removed
        print(f"site: stopped by {stop.signal_name}; {args.out} left as it was", file=sys.stderr)
        return stop.exit_code
    print(
        f"site: {len(build.lessons)} lessons and {len(build.exercises)} exercises in {build.index} "
        f"(executing {build.seconds['execute']:.0f} s, sphinx {build.seconds['sphinx']:.0f} s, "
        f"{len(build.warnings)} warnings)"
    )
    if not build.offline_math:
        print("site: the formulas load MathJax from its CDN (offline: pip install sphinx-mathjax-offline)")
    return 0


def _bench(args: argparse.Namespace) -> int:
    if args.arm == "panda":
        return run_space_bench(args)
    from lesson_lib.campaign.bench import main as bench_main

    return bench_main(args)


def _grade(args: argparse.Namespace) -> int:
    from lesson_lib.cli.arguments import workers_from_environment
    from lesson_lib.grading import cli as grading_cli

    if args.workers is None:
        try:
            args.workers = workers_from_environment("LESSON_LIB_GRADE_WORKERS")
        except ValueError as exc:
            args.parser.error(str(exc))

    return int(grading_cli(args))


CLI_POLICY = "early"  # the command line's default: the policy that intercepts most (docs/results.md, "Deciding early")
POLICY_HELP = (
    "write-up: batch fit, decide once after 0.15 s; kalman-window: the Kalman filter, same rule; "
    "early: the Kalman filter, decide as soon as the uncertainty allows (default)"
)


def build_parser() -> argparse.ArgumentParser:
    from lesson_lib.core.scenarios import DEMO_P0, DEMO_V0
    from lesson_lib.loop.config import POLICIES
    from lesson_lib.mpc.backends import BACKENDS, DEFAULT_BACKEND

    cores = usable_cores()
    workers = integer(1, cores, "this machine's usable cores")
    parser = Parser(prog="python -m lesson_lib", description="Intercept a thrown ball with a planar arm and MPC.")
    sub = parser.add_subparsers(dest="command", required=True)

    demo = sub.add_parser("demo", help="run one interception and print a short report")
    demo.add_argument("--seed", type=SEED, default=0, help="observation-noise seed (default 0)")
    demo.add_argument(
        "--p0",
        type=finite_float,
        nargs=3,
        default=DEMO_P0,
        metavar=("X", "Y", "Z"),
        help="ball spawn point, m (default: the write-up's 4 3 1.5)",
    )
    demo.add_argument(
        "--v0",
        type=finite_float,
        nargs=3,
        default=DEMO_V0,
        metavar=("VX", "VY", "VZ"),
        help="ball velocity, m/s (default: -4 -3 5)",
    )
    demo.add_argument(
        "--html", type=output_file, help="also write the episode's animation as a self-contained HTML page"
    )
    demo.add_argument("--backend", choices=sorted(BACKENDS), default=DEFAULT_BACKEND)
    demo.add_argument("--policy", choices=list(POLICIES), default=CLI_POLICY, help=POLICY_HELP)
    add_world_options(demo)
    add_arm_options(demo)
    demo.set_defaults(func=_demo, parser=demo)

    camp = sub.add_parser("campaign", help="run many throws from the write-up's distribution")
    camp.add_argument("--n", type=integer(1, MAX_THROWS), default=200, help="number of throws (default 200)")
    camp.add_argument("--seed", type=SEED, default=0, help="campaign seed (default 0)")
    camp.add_argument(
        "--json",
        type=output_file,
        help="write one record per throw and the summary to this file (the records go to its journal, "
        "FILE.journal.jsonl, as they finish)",
    )
    camp.add_argument(
        "--resume",
        type=output_file,
        metavar="PATH",
        help="continue the stopped or killed campaign whose JSON is PATH, from its journal (same options)",
    )
    camp.add_argument("--workers", type=workers, default=1, help=f"local worker processes, 1 to {cores} (default 1)")
    camp.add_argument("--scheduler", type=scheduler_address, help="address of a Dask scheduler to run the throws on")
    camp.add_argument("--backend", choices=sorted(BACKENDS), default=DEFAULT_BACKEND)
    camp.add_argument("--policy", choices=list(POLICIES), default=CLI_POLICY, help=POLICY_HELP)
    add_world_options(camp)
    camp.add_argument("--quiet", action="store_true", help="no progress bar: one line per 10 %% of the throws instead")
    add_arm_options(camp)
    camp.set_defaults(func=_campaign, parser=camp)

    comp = sub.add_parser("compare", help="the same throws under several policies: the ablation table")
    comp.add_argument("--n", type=integer(1, MAX_THROWS), default=1000, help="number of throws (default 1000)")
    comp.add_argument("--seed", type=SEED, default=0, help="campaign seed (default 0)")
    comp.add_argument(
        "--policies",
        nargs="+",
        choices=list(POLICIES),
        default=list(POLICIES),
        help="policies to compare (default all)",
    )
    comp.add_argument("--workers", type=workers, default=1, help=f"local worker processes, 1 to {cores}")
    comp.add_argument("--backend", choices=sorted(BACKENDS), default=DEFAULT_BACKEND)
    comp.add_argument("--json", type=output_file, help="write the table's rows to this file")
    comp.add_argument("--quiet", action="store_true", help="no progress bar")
    add_world_options(comp)
    add_arm_options(comp)
    comp.set_defaults(func=_compare, parser=comp)

    deg = sub.add_parser(
        "degrade", help="the same throws in the ideal world, with each real-world effect, and with all of them"
    )
    deg.add_argument("--n", type=integer(1, MAX_THROWS), default=500, help="number of throws (default 500)")
    deg.add_argument("--seed", type=SEED, default=0, help="campaign seed (default 0)")
    deg.add_argument("--policy", choices=list(POLICIES), default=CLI_POLICY, help=POLICY_HELP)
    deg.add_argument("--workers", type=workers, default=1, help=f"local worker processes, 1 to {cores}")
    deg.add_argument("--backend", choices=sorted(BACKENDS), default=DEFAULT_BACKEND)
    deg.add_argument("--json", type=output_file, help="write the table's rows to this file")
    deg.add_argument("--quiet", action="store_true", help="no progress bar")
    add_arm_options(deg)
    deg.set_defaults(func=_degrade, parser=deg)

    catches = sub.add_parser(
        "catches", help="the same throws caught with velocity matching off, as a cost, and as a constraint"
    )
    catches.add_argument("--n", type=integer(1, MAX_THROWS), default=200, help="number of throws (default 200)")
    catches.add_argument("--seed", type=SEED, default=0, help="campaign seed (default 0)")
    catches.add_argument("--policy", choices=list(POLICIES), default=CLI_POLICY, help=POLICY_HELP)
    catches.add_argument("--workers", type=workers, default=1, help=f"local worker processes, 1 to {cores}")
    catches.add_argument("--json", type=output_file, help="write the table's rows to this file")
    catches.add_argument("--quiet", action="store_true", help="no progress bar")
    catches.set_defaults(func=_catches, parser=catches)

    add_lesson_data_commands(sub, workers, cores)

    site = sub.add_parser(
        "site", help="build the course as a static website from the executed lessons (Sphinx, myst-nb)"
    )
    site.add_argument("--out", type=Path, default=Path("site"), help="output folder (default site/)")
    site.add_argument(
        "--full", action="store_true", help="run the lessons in their default mode, as a student does, not in test mode"
    )
    site.add_argument("--lessons", nargs="+", metavar="NN", help="only these lessons (numbers or names)")
    site.add_argument(
        "--workers", type=workers, default=1, metavar="K", help="execute K lessons at once, each in its own kernel"
    )
    site.set_defaults(func=_site, parser=site)

    bench = sub.add_parser("bench", help="measure the MPC back-ends, the loop and campaign throughput")
    bench.add_argument("--json", type=output_file, help="write the measurements to this file")
    bench.add_argument(
        "--episodes", type=integer(1, 10_000), default=12, help="episodes whose MPC problems are replayed"
    )
    bench.add_argument(
        "--throws",
        type=integer(1, 10**7),
        default=1000,
        help="throws for the throughput measurement (default 1000)",
    )
    add_arm_options(bench)
    bench.set_defaults(func=_bench, parser=bench)

    grade = sub.add_parser("grade", help="grade a folder of submitted exercise notebooks into a CSV")
    grade.add_argument("submissions", help="folder of submitted .ipynb files")
    grade.add_argument(
        "--exercise", help="grade only this exercise (default: otter's metadata in each notebook, else its file name)"
    )
    grade.add_argument("--csv", type=output_file, default=Path("grades.csv"), help="output CSV (default grades.csv)")
    grade.add_argument(
        "--timeout", type=real(0.0, 86400.0), default=300.0, help="seconds allowed per submission (0 to 86400]"
    )
    grade.add_argument(
        "--workers",
        type=workers,
        default=None,
        help=f"submissions graded at the same time, 1 to {cores} (default: $LESSON_LIB_GRADE_WORKERS, else 1)",
    )
    grade.add_argument(
        "--written",
        type=Path,
        help="folder for the written answers, one file per question, and marks.csv to fill in "
        "(default: written/ beside the CSV)",
    )
    grade.add_argument(
        "--marks", help="the filled-in marks.csv: its points are merged into the CSV as the written questions' marks"
    )
    grade.add_argument(
        "--unconfined",
        action="store_true",
        help="run the submissions without the sandbox, with your own powers (trusted notebooks only)",
    )
    grade.add_argument(
        "--seed",
        type=integer(0, 2**31 - 1),
        default=None,
        help="seed of the checks' random cases (default: a fresh secret each run, printed in the summary)",
    )
    grade.add_argument(
        "--pipelines",
        action="store_true",
        help="also run the pipeline cells (the student's code driving the arm); they score nothing and cost time",
    )
    grade.set_defaults(func=_grade, parser=grade)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    check_arm_options(args)
    try:
        return int(args.func(args))
    except BrokenPipeError:  # the reader went away (``| head``): stop quietly, as Unix tools do
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141


if __name__ == "__main__":
    sys.exit(main())
