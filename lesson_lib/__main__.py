"""Command line: ``python -m lesson_lib demo | campaign | bench | grade``: argument parsing, and
each command handed to the module that does the work."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np


def _demo(args: argparse.Namespace) -> int:
    from .ballistics import BallState
    from .episode import format_episode
    from .loop import InterceptionLoop, LoopConfig

    throw = BallState(np.array(args.p0), np.array(args.v0))
    with InterceptionLoop(config=LoopConfig(backend=args.backend)) as loop:
        episode = loop.run(throw, seed=args.seed)
    print(format_episode(episode))
    if args.html:
        from .viz.meshcat_scene import write_episode_html

        path = write_episode_html(episode, Path(args.html))
        print(f"animation written to {path}")
    return 0 if episode.outcome.value != "error" else 1


def _campaign(args: argparse.Namespace) -> int:
    from .campaign import format_summary, run_campaign
    from .loop import LoopConfig

    if args.n < 1:
        print("campaign: --n must be at least 1", file=sys.stderr)
        return 2
    result = run_campaign(
        args.n,
        args.seed,
        LoopConfig(backend=args.backend),
        workers=args.workers,
        scheduler=args.scheduler,
        progress=not args.quiet,
    )
    print(format_summary(result.summary))
    if args.json:
        Path(args.json).write_text(json.dumps(result.to_json(), indent=1))
        print(f"records written to {args.json}")
    return 0


def _bench(args: argparse.Namespace) -> int:
    from .bench import main as bench_main

    return bench_main(args)


def _grade(args: argparse.Namespace) -> int:
    from .grading import cli as grading_cli

    return int(grading_cli(args))


def build_parser() -> argparse.ArgumentParser:
    from .mpc.backends import BACKENDS, DEFAULT_BACKEND
    from .scenarios import DEMO_P0, DEMO_V0

    parser = argparse.ArgumentParser(
        prog="python -m lesson_lib", description="Intercept a thrown ball with a planar arm and MPC."
    )
    sub = parser.add_subparsers(dest="command", required=True)

    demo = sub.add_parser("demo", help="run one interception and print a short report")
    demo.add_argument("--seed", type=int, default=0, help="observation-noise seed (default 0)")
    demo.add_argument(
        "--p0",
        type=float,
        nargs=3,
        default=DEMO_P0,
        metavar=("X", "Y", "Z"),
        help="ball spawn point, m (default: the write-up's 4 3 1.5)",
    )
    demo.add_argument(
        "--v0",
        type=float,
        nargs=3,
        default=DEMO_V0,
        metavar=("VX", "VY", "VZ"),
        help="ball velocity, m/s (default: -4 -3 5)",
    )
    demo.add_argument("--html", help="also write the episode's animation as a self-contained HTML page")
    demo.add_argument("--backend", choices=sorted(BACKENDS), default=DEFAULT_BACKEND)
    demo.set_defaults(func=_demo)

    camp = sub.add_parser("campaign", help="run many throws from the write-up's distribution")
    camp.add_argument("--n", type=int, default=200, help="number of throws (default 200)")
    camp.add_argument("--seed", type=int, default=0, help="campaign seed (default 0)")
    camp.add_argument("--json", help="write one record per throw and the summary to this file")
    camp.add_argument("--workers", type=int, default=1, help="local worker processes (default 1)")
    camp.add_argument("--scheduler", help="address of a Dask scheduler to run the throws on")
    camp.add_argument("--backend", choices=sorted(BACKENDS), default=DEFAULT_BACKEND)
    camp.add_argument("--quiet", action="store_true", help="no progress bar")
    camp.set_defaults(func=_campaign)

    bench = sub.add_parser("bench", help="measure the MPC back-ends, the loop and campaign throughput")
    bench.add_argument("--json", help="write the measurements to this file")
    bench.add_argument("--episodes", type=int, default=12, help="episodes whose MPC problems are replayed")
    bench.add_argument("--throws", type=int, default=1000, help="throws for the throughput measurement (default 1000)")
    bench.set_defaults(func=_bench)

    grade = sub.add_parser("grade", help="grade a folder of submitted exercise notebooks into a CSV")
    grade.add_argument("submissions", help="folder of submitted .ipynb files")
    grade.add_argument(
        "--exercise", help="grade only this exercise (default: otter's metadata in each notebook, else its file name)"
    )
    grade.add_argument("--csv", default="grades.csv", help="output CSV (default grades.csv)")
    grade.add_argument("--timeout", type=float, default=300.0, help="seconds allowed per submission")
    grade.add_argument("--workers", type=int, default=1, help="submissions graded at the same time (default 1)")
    grade.set_defaults(func=_grade)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
