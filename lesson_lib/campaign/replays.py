"""Recorded MPC problems, re-solved: the problems real closed-loop episodes posed (measured
state, target, horizon), and two ways of solving them again.

``warm_versus_cold``  lesson 06: each problem warm-started from the loop's previous plan, and
                      cold from a straight line
``replay``            the benchmark: every back-end on the same sequences, each warm-started
                      from its own previous plan, the back-ends taking turns
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from lesson_lib.campaign.jobs import Job, make_jobs
from lesson_lib.core.ballistics import PHYSICS_DT
from lesson_lib.loop.config import LoopConfig
from lesson_lib.loop.episode import Episode
from lesson_lib.loop.interception import InterceptionLoop
from lesson_lib.mpc import FixedTimeMPC, MPCConfig, MPCResult, shifted_guess, straight_line_guess
from lesson_lib.mpc.feasibility import check_interception

__all__ = ["RecordedProblem", "problems_of", "record_problems", "WarmColdPair", "warm_versus_cold", "replay"]


@dataclass(frozen=True)
class RecordedProblem:
    """One MPC cycle of a real episode: when, from which state, to which target, how long."""

    t: float
    x0: np.ndarray
    target_xz: np.ndarray
    T: float


def problems_of(episode: Episode) -> list[RecordedProblem]:
    """The MPC problems an episode's loop solved: time, measured state, target, horizon."""
    problems = []
    for s in episode.solves:
        k = round(s.t / PHYSICS_DT)  # episode.q[k] is the joint state the solve was given
        problems.append(RecordedProblem(s.t, np.concatenate([episode.q[k], episode.qdot[k]]), s.target_xz, s.T_remain))
    return problems


@dataclass(frozen=True)
class WarmColdPair:
    """One recorded problem solved twice: from the shifted previous plan, and from scratch."""

    warm: MPCResult
    cold: MPCResult


def warm_versus_cold(episode: Episode, mpc: FixedTimeMPC) -> list[WarmColdPair]:
    """Re-solve each problem of an episode (those with an earlier plan) warm-started from
    the loop's previous plan, shifted (``shifted_guess``), and cold from a straight line to
    the IK of the target (``straight_line_guess``)."""
    arm, pairs = mpc.arm, []
    for prob in problems_of(episode):
        earlier = [(t0, plan) for t0, plan in episode.plans if t0 < prob.t - 1e-9]
        if not earlier:
            continue
        t0, previous = earlier[-1]
        warm = mpc.solve(
            prob.x0,
            prob.target_xz,
            prob.T,
            warm_start=shifted_guess(previous, prob.t - t0, prob.x0, prob.T),
            previous=previous,
        )
        q_goal = check_interception(arm, prob.x0[:3], prob.x0[3:], prob.target_xz, prob.T, check_ground=False).q_goal
        if q_goal is None:
            q_goal = arm.ik_nearest(prob.target_xz, prob.x0[0]).q
        cold = mpc.solve(
            prob.x0, prob.target_xz, prob.T, warm_start=straight_line_guess(prob.x0, q_goal, prob.T, mpc.config.N)
        )
        pairs.append(WarmColdPair(warm, cold))
    return pairs


def record_problems(
    n_episodes: int, seed: int, config: LoopConfig
) -> tuple[list[tuple[np.ndarray, list[RecordedProblem]]], list[Job]]:
    """Run throws until ``n_episodes`` were attempted; return each one's q_goal and MPC
    problems, and the throws (jobs) they came from."""
    sequences, jobs = [], []
    with InterceptionLoop(config=config) as loop:
        for job in make_jobs(20 * n_episodes, seed):
            ep = loop.run(job.throw, job.seed)
            if not ep.solves:
                continue
            jobs.append(job)
            sequences.append((ep.decision.q_goal, problems_of(ep)))
            if len(sequences) == n_episodes:
                break
    return sequences, jobs


def replay(
    sequences: Sequence[tuple[np.ndarray, Sequence[RecordedProblem]]],
    backends: Sequence[str],
    arm: Any,
    config: MPCConfig,
) -> dict[str, dict[str, list]]:
    """Each back-end solves every recorded problem, warm-started from its own previous
    plan in the sequence; back-ends take turns on each problem (order rotating)."""
    solvers = {b: FixedTimeMPC(arm, config, b) for b in backends}
    out: dict[str, dict[str, list]] = {b: {"ms": [], "iterations": [], "success": []} for b in backends}
    turn = 0
    for q_goal, problems in sequences:
        previous: dict[str, tuple[float, MPCResult] | None] = {b: None for b in backends}
        for prob in problems:
            order = list(backends[turn % len(backends) :]) + list(backends[: turn % len(backends)])
            turn += 1
            for b in order:
                prev = previous[b]
                if prev is not None:
                    guess = shifted_guess(prev[1], prob.t - prev[0], prob.x0, prob.T)
                else:
                    guess = straight_line_guess(prob.x0, q_goal, prob.T, config.N)
                result = solvers[b].solve(
                    prob.x0, prob.target_xz, prob.T, warm_start=guess, previous=prev[1] if prev else None
                )
                out[b]["ms"].append(1e3 * result.solve_time_s)
                out[b]["iterations"].append(result.iterations)
                out[b]["success"].append(result.success)
                if result.success:
                    previous[b] = (prob.t, result)
    return out
