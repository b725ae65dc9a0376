"""``--arm panda`` for ``demo``, ``campaign``, ``compare``, ``degrade`` and ``bench``: lesson 12 on the command line.

The planar options are read as they are (``world_options.world_config`` builds the planar
``LoopConfig``) and carried over to the Panda's ``SpaceLoopConfig`` part by part: the camera,
air drag, the motors, the catcher (``--catch``: the ball collides with the cup), the policy's
estimator (the drag model too), decision rule and compute latency.  What does not carry over is
said, once, on stderr: the planar catching MPC (the Panda's meeting OCP does its own matching).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable

import numpy as np

from lesson_lib.cli.world_options import world_config
from lesson_lib.core.files import save_output

ARMS = ("prr", "panda")


def add_arm_options(parser: argparse.ArgumentParser) -> None:
    """``--arm`` (the planar PRR arm by default) and the Panda's solver, ``--space-backend``."""
    from lesson_lib.mpc.space_mpc import DEFAULT_SPACE_BACKEND
    from lesson_lib.mpc.space_solvers import COMPILED_SUFFIX, SPACE_BACKENDS

    parser.add_argument(
        "--arm",
        choices=ARMS,
        default="prr",
        help="prr: the planar arm (default); panda: lesson 12's 7-DOF Panda in space",
    )
    backends = [*SPACE_BACKENDS, *(name + COMPILED_SUFFIX for name in SPACE_BACKENDS)]
    parser.add_argument(
        "--space-backend",
        choices=backends,
        default=None,  # given with the planar arm: refused (``check_arm_options``)
        help=f"with --arm panda: the meeting OCP's solver (default {DEFAULT_SPACE_BACKEND}; -c: compiled)",
    )


def check_arm_options(args: argparse.Namespace) -> None:
    """The Panda's solver given with the planar arm is a usage error in one line (it would be
    ignored: the planar arm's MPC is ``--backend``)."""
    if getattr(args, "arm", None) == "prr" and getattr(args, "space_backend", None) is not None:
        args.parser.error(
            f"argument --space-backend: {args.space_backend} is the Panda's solver; add --arm panda "
            "(the planar arm's MPC is --backend)"
        )


def space_backend(args: argparse.Namespace) -> str:
    """The Panda's meeting-OCP solver from ``--space-backend``, else the default."""
    from lesson_lib.mpc.space_mpc import DEFAULT_SPACE_BACKEND

    return args.space_backend or DEFAULT_SPACE_BACKEND


def space_config(args: argparse.Namespace) -> tuple[object, list[str]]:
    """The Panda's SpaceLoopConfig from the command line, and what was not carried over."""
    from lesson_lib.mpc.backends import DEFAULT_BACKEND
    from lesson_lib.sensing.vision import StereoCameraConfig

    if getattr(args, "backend", DEFAULT_BACKEND) != DEFAULT_BACKEND:
        args.parser.error(
            f"argument --backend: {args.backend} is a back-end of the planar arm's MPC; "
            "with --arm panda the meeting OCP's solver is --space-backend"
        )
    planar = world_config(args)
    if isinstance(planar.camera, StereoCameraConfig):
        args.parser.error(
            "argument --camera: the stereo cameras are placed for the planar arm's throws (lesson 13); "
            "with --arm panda use the noisy-truth camera (leave --camera out, or give --camera-rate)"
        )
    return space_config_from(planar, space_backend(args))


def space_config_from(planar: object, backend: str) -> tuple[object, list[str]]:
    """The Panda's SpaceLoopConfig carrying over a planar ``LoopConfig``'s parts (camera,
    latency, drag, motors, the catcher, the estimator, the decision rule), solved by
    ``backend``; and what was not carried over."""
    from lesson_lib.control.rules import EarlyRule
    from lesson_lib.control.space_interceptor import SpaceEarlyRule, SpaceWindowRule
    from lesson_lib.loop.space_config import SPACE_ESTIMATORS, SpaceLoopConfig

    dropped = []
    estimator = planar.estimator
    assert estimator in SPACE_ESTIMATORS, estimator
    if planar.catching is not None and planar.catching.matching != "off":
        dropped.append(
            "the planar catching MPC (the Panda's meeting OCP matches a fraction of the ball's velocity, then brakes)"
        )
    rule = planar.decision
    decision = SpaceEarlyRule(rule.commit) if isinstance(rule, EarlyRule) else SpaceWindowRule()
    config = SpaceLoopConfig(
        camera=planar.camera,
        latency=planar.latency,
        drag=planar.drag,
        motors=planar.motors,
        catching=planar.catching is not None,
        estimator=estimator,
        decision=decision,
        backend=backend,
    )
    return config, dropped


def _say_dropped(command: str, dropped: list[str]) -> None:
    for what in dropped:
        print(f"{command} --arm panda: {what} is left out", file=sys.stderr)


def run_space_demo(args: argparse.Namespace) -> int:
    """One Panda throw (the default: ``PANDA_DEMO_THROW``; ``--p0``/``--v0`` give another)."""
    from lesson_lib.core.ballistics import BallState
    from lesson_lib.core.panda import PANDA_DEMO_THROW
    from lesson_lib.core.scenarios import DEMO_P0, DEMO_V0
    from lesson_lib.loop.space_episode import format_space_episode
    from lesson_lib.loop.space_loop import SpaceLoop

    config, dropped = space_config(args)
    _say_dropped("demo", dropped)
    planar_default = tuple(args.p0) == tuple(DEMO_P0) and tuple(args.v0) == tuple(DEMO_V0)
    throw = PANDA_DEMO_THROW if planar_default else BallState(np.array(args.p0), np.array(args.v0))
    with SpaceLoop(config) as loop:
        episode = loop.run(throw, seed=args.seed)
    print(format_space_episode(episode))
    status = 0 if episode.outcome.value != "error" else 1
    if getattr(args, "html", None):
        from lesson_lib.viz.space_scene import space_episode_html

        status = max(status, save_output(space_episode_html(episode), args.html, "demo", "animation"))
    return status


def run_space_campaign_command(args: argparse.Namespace) -> int:
    """n throws of ``PANDA_THROWS`` through a journal, as the planar campaigns run
    (``campaign_command.run_through_journal_command``): on ``--workers`` or a Dask
    ``--scheduler``, the summary printed, records and summary to ``--json``, a stopped or
    killed campaign continued with ``--resume``."""
    from lesson_lib.campaign.space_campaign import run_journaled_space_campaign
    from lesson_lib.cli.campaign_command import run_through_journal_command

    config, dropped = space_config(args)
    _say_dropped("campaign", dropped)
    return run_through_journal_command(args, run_journaled_space_campaign, config)


def space_policy_configs(args: argparse.Namespace) -> list[tuple[str, object]]:
    """Each of ``--policies`` with its SpaceLoopConfig, as ``campaign --arm panda --policy``
    builds it; what does not carry over is said once on stderr."""
    configs, dropped = [], []
    for name in args.policies:
        config, dropped = space_config(argparse.Namespace(**{**vars(args), "policy": name}))
        configs.append((name, config))
    _say_dropped("compare", dropped)
    return configs


def space_comparison(args: argparse.Namespace) -> tuple[Callable[[], list], str, Callable[[list], str]]:
    """``compare --arm panda``: the rows' campaign (the same throws of ``PANDA_THROWS`` and
    noise under each of ``--policies``, their estimator and decision rule carried over as
    ``space_config`` does), the table's header and its format, for ``main._table``."""
    from lesson_lib.campaign.space_tables import compare_space_policies, format_space_comparison

    configs = space_policy_configs(args)
    header = f"{args.n} Panda throws, campaign seed {args.seed}, the same noise for every policy"
    return lambda: compare_space_policies(args.n, args.seed, configs, args.workers), header, format_space_comparison


def space_degradation(args: argparse.Namespace) -> tuple[Callable[[], list], str, Callable[[list], str]]:
    """``degrade --arm panda``: the same throws of ``PANDA_THROWS`` and noise in the ideal
    world, with each of lesson 10's effects alone (uncompensated, compensated) and with all
    four (``campaign.tables.degradation_configs`` on the Panda's configuration of ``--policy``),
    the table's header and its format, for ``main._table``."""
    from lesson_lib.campaign.space_tables import compare_space_policies, format_space_comparison
    from lesson_lib.campaign.tables import degradation_configs
    from lesson_lib.loop.config import LoopConfig, with_policy

    if args.backend != LoopConfig.backend:
        args.parser.error(f"argument --backend: {args.backend} is the planar arm's MPC; add --space-backend")
    config, _ = space_config_from(with_policy(LoopConfig(), args.policy), space_backend(args))
    rows = degradation_configs(config)
    header = f"{args.n} Panda throws, campaign seed {args.seed}, policy {args.policy}, the same noise in every row"

    def run() -> list:
        return compare_space_policies(args.n, args.seed, rows, args.workers)

    return run, header, lambda table: format_space_comparison(table, first="world")


def run_space_bench(args: argparse.Namespace) -> int:
    """The Panda's loop against the planar arm's in one run (``campaign.space_bench``):
    ``--episodes`` throws per arm and pass, two passes."""
    from lesson_lib.campaign.space_bench import format_space_bench, space_bench
    from lesson_lib.loop.space_config import SpaceLoopConfig

    result = space_bench(args.episodes, config=SpaceLoopConfig(backend=space_backend(args)))
    print(format_space_bench(result))
    return save_output(json.dumps(result, indent=1), args.json, "bench", "measurements") if args.json else 0
