"""``python -m lesson_lib bench``: how fast the MPC back-ends, the loop and campaigns run.

Everything is measured in one process, in one run, so that the machine's noise hits all
configurations alike:

1. MPC back-ends.  Closed-loop episodes are run once with the default back-end and every
   MPC problem they posed is recorded (measured state, target, horizon; the final cycles
   near T_remain = 0.1 s included).  Each back-end then re-solves the same sequences the
   way the loop would (warm-started from its own previous plan), the back-ends taking
   turns problem by problem.  Reported: median, p90, p99 and max solve time, iterations,
   success rate and each back-end's median time as a ratio to the baseline.
2. The loop: simulated seconds per wall-clock second with the default back-end, on the
   recorded episodes' throws, run several times (median and range of the passes).
3. Campaigns: throws per minute with 1 and with 2 worker processes, peak memory per worker.

The side-by-side solver comparisons that lessons replay live here too:
``free_versus_fixed`` (lesson 04) and ``warm_versus_cold`` (lesson 06).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from lesson_lib.campaign.run import Job, chunks, init_worker, make_jobs, run_jobs
from lesson_lib.core.ballistics import PHYSICS_DT, BallState, propagate_discrete
from lesson_lib.core.robot import load_arm
from lesson_lib.core.scenarios import OBSERVATION_SIGMA, OBSERVATION_WINDOW_S
from lesson_lib.estimation.crossing import predict_crossing
from lesson_lib.estimation.fit import fit_trajectory
from lesson_lib.loop.config import DEFAULT_POLICY, POLICIES, real_world, with_policy
from lesson_lib.loop.episode import Episode, EpisodeRecord
from lesson_lib.loop.interception import InterceptionLoop, LoopConfig
from lesson_lib.mpc import (
    BACKENDS,
    FixedTimeMPC,
    FreeTimeMPC,
    FreeTimeResult,
    MPCConfig,
    MPCResult,
    fit_coefficients_from_now,
    shifted_guess,
    straight_line_guess,
)
from lesson_lib.mpc.feasibility import check_interception

BASELINE = "opti-ipopt"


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


@dataclass(frozen=True)
class FreeFixedPair:
    """One throw planned both ways from the same estimate: the free-time MPC (T searched)
    and the fixed-time MPC (T = T_cross, predicted from the fit)."""

    T_cross: float
    free: FreeTimeResult
    fixed: MPCResult

    @property
    def free_T_error(self) -> float:
        """|T chosen by the free-time solver - T_cross| (s)."""
        return abs(self.free.T - self.T_cross)


def free_versus_fixed(
    arm: Any,
    throws: Sequence[BallState],
    free_mpc: FreeTimeMPC,
    fixed_mpc: FixedTimeMPC,
    x_start: np.ndarray,
    window_steps: int = LoopConfig().window_samples,
    T_guess: float = 0.5,
    gravity_prior_std: float | None = LoopConfig().gravity_prior_std,
) -> list[FreeFixedPair]:
    """Lesson 04's comparison.  Throw i is observed for ``window_steps`` physics steps with
    5 mm noise (seed i) and fitted; a throw the feasibility check finds interceptable from
    x_start goes to both solvers, with the same estimate and the same guess for the final
    pose (the check's IK); the others are left out."""
    steps = np.arange(window_steps)
    t_obs = steps * PHYSICS_DT
    t_now = float(t_obs[-1])
    pairs = []
    for i, throw in enumerate(throws):
        noise = np.random.default_rng(i).normal(0.0, OBSERVATION_SIGMA, (steps.size, 3))
        fit = fit_trajectory(t_obs, propagate_discrete(throw, steps) + noise, gravity_prior_std)
        prediction = predict_crossing(fit)
        T_cross = prediction.t_cross - t_now
        verdict = check_interception(arm, x_start[:3], x_start[3:], prediction.xz, T_cross)
        if not verdict.feasible:
            continue
        free = free_mpc.solve(x_start, fit_coefficients_from_now(fit, t_now), T_guess=T_guess, q_goal=verdict.q_goal)
        fixed = fixed_mpc.solve(x_start, prediction.xz, T_cross, q_goal=verdict.q_goal)
        pairs.append(FreeFixedPair(T_cross, free, fixed))
    return pairs


def record_problems(
    n_episodes: int, seed: int, config: LoopConfig
) -> tuple[list[tuple[np.ndarray, list[RecordedProblem]]], list[Episode], list[Job]]:
    """Run throws until ``n_episodes`` were attempted; return each one's q_goal and MPC
    problems, the episodes, and the throws (jobs) they came from."""
    sequences, episodes, jobs = [], [], []
    with InterceptionLoop(config=config) as loop:
        for job in make_jobs(20 * n_episodes, seed):
            ep = loop.run(job.throw, job.seed)
            if not ep.solves:
                continue
            episodes.append(ep)
            jobs.append(job)
            sequences.append((ep.decision.q_goal, problems_of(ep)))
            if len(sequences) == n_episodes:
                break
    return sequences, episodes, jobs


def _realtime_pass(loop: InterceptionLoop, jobs: Sequence[Job]) -> tuple[float, float]:
    """One pass over the throws: simulated seconds per wall-clock second of ``loop.run``,
    and the simulated seconds."""
    simulated = wall = 0.0
    for job in jobs:
        start = time.perf_counter()
        ep = loop.run(job.throw, job.seed)
        wall += time.perf_counter() - start
        simulated += ep.t[-1]
    return simulated / wall, simulated


def loop_speed(jobs: Sequence[Job], config: LoopConfig, passes: int = 5) -> dict[str, Any]:
    """Simulated seconds per wall-clock second of the closed loop on these throws, each
    pass running all of them once in one InterceptionLoop; the median pass is the figure,
    the spread between passes shows the machine's noise."""
    with InterceptionLoop(config=config) as loop:
        runs = [_realtime_pass(loop, jobs) for _ in range(passes)]
    factors, simulated = [f for f, _ in runs], runs[-1][1]
    return {
        "episodes": len(jobs),
        "passes": passes,
        "simulated_s_per_pass": simulated,
        "realtime_factor": float(np.median(factors)),
        "realtime_factor_min": min(factors),
        "realtime_factor_max": max(factors),
        "backend": config.backend,
    }


def loop_speed_by_policy(jobs: Sequence[Job], config: LoopConfig, passes: int = 5) -> dict[str, Any]:
    """The loop's real-time factor under each named policy, and under the early policy in
    the real world of lesson 10 (``config.real_world``: every effect on, compensated or
    not), passes interleaved (A, B, A, B, ...) so that the machine's drift falls on all
    alike; and each median factor as a ratio to the write-up's."""
    configs = {name: with_policy(config, name) for name in POLICIES}
    early = with_policy(config, "early")
    configs["early, real world"] = real_world(early)  # lesson 10: every effect on, compensated
    configs["early, real world, uncompensated"] = real_world(early, compensated=False)
    factors: dict[str, list[float]] = {name: [] for name in configs}
    loops = {name: InterceptionLoop(config=c) for name, c in configs.items()}
    try:
        for _ in range(passes):
            for name, loop in loops.items():
                factors[name].append(_realtime_pass(loop, jobs)[0])
    finally:
        for loop in loops.values():
            loop.close()
    base = float(np.median(factors[DEFAULT_POLICY]))
    return {
        name: {
            "realtime_factor": float(np.median(f)),
            "realtime_factor_min": min(f),
            "realtime_factor_max": max(f),
            "ratio_to_write_up": float(np.median(f)) / base,
        }
        for name, f in factors.items()
    }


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


def _stats(ms: Sequence[float]) -> dict[str, float]:
    a = np.asarray(ms)
    return {
        "median": float(np.median(a)),
        "p90": float(np.percentile(a, 90)),
        "p99": float(np.percentile(a, 99)),
        "max": float(a.max()),
    }


def _worker_run_rss(jobs: Sequence[Job]) -> tuple[list[EpisodeRecord], int, float]:
    records = run_jobs(jobs)
    return records, os.getpid(), resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def campaign_throughput(n: int, workers: int, seed: int, config: LoopConfig) -> dict[str, Any]:
    """Throws per minute on a pool of ``workers`` processes, and each worker's peak memory."""
    jobs = make_jobs(n, seed)
    peak: dict[int, float] = {}
    max_solve = 0.0
    start = time.perf_counter()
    with ProcessPoolExecutor(workers, initializer=init_worker, initargs=(config,)) as pool:
        for records, pid, rss in pool.map(_worker_run_rss, chunks(jobs, 8)):
            peak[pid] = max(peak.get(pid, 0.0), rss)
            max_solve = max([max_solve] + [t for r in records for t in r.solve_ms])
    wall = time.perf_counter() - start
    return {
        "workers": workers,
        "throws": n,
        "wall_s": wall,
        "throws_per_min": 60.0 * n / wall,
        "peak_rss_mb_per_worker": sorted(peak.values()),
        "max_solve_ms": max_solve,
    }


def run_bench(
    n_episodes: int = 12, n_throws: int = 1000, seed: int = 7, backends: Sequence[str] = tuple(BACKENDS)
) -> dict[str, Any]:
    config = LoopConfig()
    sequences, episodes, jobs = record_problems(n_episodes, seed, config)
    arm = load_arm()
    replayed = replay(sequences, list(backends), arm, config.mpc)
    base_median = float(np.median(replayed[BASELINE]["ms"])) if BASELINE in replayed else float("nan")
    table = {}
    for b, r in replayed.items():
        st = _stats(r["ms"])
        table[b] = {
            **st,
            "iterations_median": float(np.median(r["iterations"])),
            "success_rate": float(np.mean(r["success"])),
            "n": len(r["ms"]),
            "speedup_vs_baseline": base_median / st["median"],
        }
    loop = loop_speed(jobs, config)
    by_policy = loop_speed_by_policy(jobs, config)
    throughput = [campaign_throughput(n_throws, w, seed, config) for w in (1, 2)]
    slowest = max([max(r["ms"]) for r in replayed.values()] + [c["max_solve_ms"] for c in throughput])
    return {
        "cap_s": config.mpc.max_time_s,
        "slowest_solve_ms": slowest,
        "problems": sum(len(p) for _, p in sequences),
        "near_end_problems": sum(p.T < OBSERVATION_WINDOW_S for _, ps in sequences for p in ps),
        "backends": table,
        "loop": loop,
        "loop_by_policy": by_policy,
        "campaign": throughput,
        "default_backend": config.backend,
    }


def format_bench(result: dict[str, Any]) -> str:
    lines = [
        f"MPC back-ends over {result['problems']} recorded closed-loop problems "
        f"({result['near_end_problems']} with T_remain < {OBSERVATION_WINDOW_S} s), solve time in ms:",
        f"{'back-end':<12} {'median':>8} {'p90':>8} {'p99':>8} {'max':>8} {'iters':>6} {'success':>8} {'speed-up':>9}",
    ]
    for b, r in result["backends"].items():
        mark = " (default)" if b == result["default_backend"] else (" (baseline)" if b == BASELINE else "")
        lines.append(
            f"{b:<12} {r['median']:>8.3f} {r['p90']:>8.3f} {r['p99']:>8.3f} {r['max']:>8.3f} "
            f"{r['iterations_median']:>6.0f} {100 * r['success_rate']:>7.1f}% {r['speedup_vs_baseline']:>8.1f}x{mark}"
        )
    lp = result["loop"]
    lines += [
        "",
        f"closed loop ({lp['backend']}): {lp['episodes']} episodes, {lp['simulated_s_per_pass']:.1f} simulated s, "
        f"run {lp['passes']} times: {lp['realtime_factor']:.0f}x real time (median pass; "
        f"{lp['realtime_factor_min']:.0f}-{lp['realtime_factor_max']:.0f}x)",
    ]
    for name, lp in result.get("loop_by_policy", {}).items():
        lines.append(
            f"  policy {name:<33} {lp['realtime_factor']:.0f}x real time ({lp['realtime_factor_min']:.0f}-"
            f"{lp['realtime_factor_max']:.0f}x), {lp['ratio_to_write_up']:.2f} of the write-up's (passes interleaved)"
        )
    for c in result["campaign"]:
        lines.append(
            f"campaign, {c['workers']} worker(s): {c['throws']} throws in {c['wall_s']:.1f} s = "
            f"{c['throws_per_min']:.0f} throws/min; peak memory per worker "
            + ", ".join(f"{m:.0f} MB" for m in c["peak_rss_mb_per_worker"])
            + f"; slowest solve {c['max_solve_ms']:.1f} ms (cap {1e3 * result['cap_s']:.0f} ms)"
        )
    lines.append(
        f"slowest solve anywhere in this run: {result['slowest_solve_ms']:.1f} ms, cap {1e3 * result['cap_s']:.0f} ms"
    )
    return "\n".join(lines)


def main(args: argparse.Namespace) -> int:
    result = run_bench(n_episodes=args.episodes, n_throws=args.throws)
    print(format_bench(result))
    if args.json:
        from lesson_lib.core.files import save_output

        return save_output(json.dumps(result, indent=1), args.json, "bench", "measurements")
    return 0
