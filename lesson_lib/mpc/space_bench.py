"""How fast the 7-DOF fixed-time OCP solves, by back-end: the space section of ``lesson_lib
bench``.  Lesson 12.

The problems are the ones the loop meets.  For each throw of ``core.panda.PANDA_THROWS`` the
thorough scan (fatrop, ``ScanMethod.THOROUGH``) chooses the meeting from the start pose;
its plan is then followed and re-planned every 50 ms towards the same meeting time
(``space_table``'s receding horizon, the prediction's error shrinking), each re-plan
recorded with its warm start, the shifted last plan.  The cold solve at the chosen T (from
the arm held still) is recorded too.  Every back-end then solves every recorded problem from
the same guess, one problem after the other with each back-end in turn, so that the ratios
come from one run on the same load (the machine's load average is recorded at the run's
start and end: the wall clock of a loaded machine waits for a core, the processor time much
less).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lesson_lib.core.panda import PANDA_THROWS
from lesson_lib.mpc.space_arm import panda_model
from lesson_lib.mpc.space_config import SpaceMPCConfig
from lesson_lib.mpc.space_meeting import BallisticFlight, choose_meeting
from lesson_lib.mpc.space_mpc import SpaceFixedTimeMPC, ocp_parameters
from lesson_lib.mpc.space_solvers import compiler_available

SPACE_BENCH_BACKENDS = ("ipopt", "fatrop", "ipopt-c", "fatrop-c", "sqp-qrqp-c", "fatrop-warm", "fatrop-warm-c", "rti")
LANDING_RADII_M = (1e-4, 1e-3, 1e-2)  # the real-time iteration's landing, counted within each radius
REPLANS, REPLAN_DT, ESTIMATE_ERROR_M = 5, 0.05, 0.02


@dataclass(frozen=True)
class Problem:
    """One recorded fixed-time problem and its guess (``warm``: None for a cold solve)."""

    q0: np.ndarray
    qdot0: np.ndarray
    p_meet: np.ndarray
    v_ball: np.ndarray
    T: float
    warm: np.ndarray | None


@dataclass(frozen=True)
class BackendTimes:
    """One back-end over the recorded problems: solve times (wall clock, ms) of the warm and
    the cold ones, how many of each it solved, and the warm solves' processor time (ms: what
    the solve cost this process, less sensitive than the wall clock to a loaded machine)."""

    backend: str
    warm_ms: list[float]
    cold_ms: list[float]
    warm_solved: int
    cold_solved: int
    warm_cpu_ms: list[float]
    warm_iterations: list[int] = field(default_factory=list)

    def _values(self, which: str) -> list:
        return {"warm": self.warm_ms, "cold": self.cold_ms, "cpu": self.warm_cpu_ms, "its": self.warm_iterations}[which]

    def median(self, which: str = "warm") -> float:
        """Median of ``which``: "warm" or "cold" wall ms, "cpu" the warm solves' processor
        ms, "its" their iterations."""
        values = self._values(which)
        return float(np.median(values)) if values else math.nan

    def p90(self, which: str = "warm") -> float:
        values = self._values(which)
        return float(np.quantile(values, 0.9)) if values else math.nan


@dataclass(frozen=True)
class SolveBench:
    """Every back-end's times in one run, and the 1-minute load average at its start and end."""

    backends: list[BackendTimes]
    load_average: tuple[float, float]


def recorded_problems(n_throws: int, seed: int, config: SpaceMPCConfig) -> list[Problem]:
    """The module's problems from throws 0 .. n_throws-1 of ``PANDA_THROWS`` with this seed."""
    arm = panda_model()
    mpc = SpaceFixedTimeMPC(arm.chain, arm.boxes, config, backend="fatrop")
    problems = []
    for i in range(n_throws):
        ball = PANDA_THROWS.throw(seed, i)
        flight = BallisticFlight(ball.p, ball.v)
        zero = np.zeros_like(arm.q_start)
        choice = choose_meeting(mpc, arm, flight, arm.q_start, zero, 0.0)
        if not choice.feasible:
            continue
        p, v = flight.position(choice.t_meet), flight.velocity(choice.t_meet)
        problems.append(Problem(arm.q_start, zero, p, v, choice.T, None))
        rng = np.random.default_rng([seed, i, 12])
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        plan, t = choice.plan, 0.0
        for k in range(REPLANS):
            q, qdot, _ = plan.reference_at(REPLAN_DT)
            t += REPLAN_DT
            T = choice.t_meet - t
            if T <= 0.05:
                break
            p_k = p + ESTIMATE_ERROR_M * 0.5**k * direction
            warm = plan.shifted(REPLAN_DT, q, qdot, T)
            problems.append(Problem(q, qdot, p_k, v, T, warm))
            plan = mpc.solve(q, qdot, p_k, v, T, warm=warm)
            if not plan.success:
                break
    return problems


def space_solve_bench(
    n_throws: int = 20,
    seed: int = 0,
    backends: tuple[str, ...] = SPACE_BENCH_BACKENDS,
    config: SpaceMPCConfig = SpaceMPCConfig(),
) -> SolveBench:
    """Every back-end on every recorded problem (the module's docstring); compiled back-ends
    are left out when there is no C compiler."""
    backends = tuple(b for b in backends if not b.endswith("-c") or compiler_available())
    arm = panda_model()
    solvers = {b: SpaceFixedTimeMPC(arm.chain, arm.boxes, config, backend=b) for b in backends}
    times: dict[str, dict[str, Any]] = {
        b: {"warm": [], "cold": [], "cpu": [], "its": [], "warm_ok": 0, "cold_ok": 0} for b in backends
    }
    problems = recorded_problems(n_throws, seed, config)
    load_start = os.getloadavg()[0]
    for problem in problems:
        which = "cold" if problem.warm is None else "warm"
        for b, mpc in solvers.items():
            cpu = time.process_time()
            args = (problem.q0, problem.qdot0, problem.p_meet, problem.v_ball, problem.T)
            plan = mpc.solve(*args, warm=problem.warm, real_time=problem.warm is not None)
            if which == "warm":
                times[b]["cpu"].append(1e3 * (time.process_time() - cpu))
                times[b]["its"].append(plan.iterations)
            times[b][which].append(1e3 * plan.solve_s)
            times[b][which + "_ok"] += int(plan.success)
    results = [
        BackendTimes(b, t["warm"], t["cold"], t["warm_ok"], t["cold_ok"], t["cpu"], t["its"]) for b, t in times.items()
    ]
    return SolveBench(results, (load_start, os.getloadavg()[0]))


def rti_landing(n_throws: int = 20, seed: int = 0, config: SpaceMPCConfig = SpaceMPCConfig()) -> dict[str, Any]:
    """How close one real-time iteration step (``space_rti``) from the shifted last plan lands
    the cup to the re-predicted meeting point on the recorded warm re-plans: counts within each
    of ``LANDING_RADII_M`` after one step, and how many ``rti_max_steps`` steps bring within
    ``rti_tolerance`` (the rest go to the full solve)."""
    from dataclasses import replace

    arm = panda_model()
    one = SpaceFixedTimeMPC(arm.chain, arm.boxes, replace(config, rti_max_steps=1), backend="rti")
    steps = SpaceFixedTimeMPC(arm.chain, arm.boxes, config, backend="rti")
    errors, accepted, warm = [], 0, [p for p in recorded_problems(n_throws, seed, config) if p.warm is not None]
    for problem in warm:
        p = ocp_parameters(np.concatenate([problem.q0, problem.qdot0]), problem.p_meet, problem.v_ball, problem.T)
        step = one.rti.iterate(problem.warm, p)
        end = np.asarray(one._plan_numbers(step.w, problem.T)[1]).reshape(-1)
        errors.append(float(np.linalg.norm(end - problem.p_meet)))
        accepted += int(steps.rti.iterate(problem.warm, p).accepted)
    within = {r: int(np.sum(np.array(errors) <= r)) for r in LANDING_RADII_M}
    return {"problems": len(warm), "one_step_within": within, "accepted": accepted, "config": config}


def format_rti_landing(landing: dict[str, Any]) -> str:
    config, n = landing["config"], landing["problems"]
    radii = ", ".join(f"{count}/{n} within {1e3 * r:g} mm" for r, count in landing["one_step_within"].items())
    return (
        f"real-time iteration on {n} warm re-plans: one step lands the cup {radii}; "
        f"{landing['accepted']}/{n} within {1e3 * config.rti_tolerance:g} mm in at most {config.rti_max_steps} steps"
    )


def format_solve_bench(bench: SolveBench) -> str:
    """Per back-end: the warm solves (how many solved, wall median and p90, processor median
    and p90, each median's ratio to the first back-end's, IPOPT's, in the same run, median
    iterations) and the cold ones (solved, wall median and p90, ratio); the load average."""
    results = bench.backends
    base = results[0]
    lines = [
        f"{'7-DOF fixed-time OCP':16s} {'warm ok':>9s} {'wall ms':>7s} {'p90':>6s} {'ratio':>5s}"
        f" {'cpu ms':>6s} {'p90':>6s} {'ratio':>5s} {'its':>4s}"
        f" {'cold ok':>7s} {'wall ms':>7s} {'p90':>6s} {'ratio':>5s}"
    ]
    for r in results:
        lines.append(
            f"{r.backend:16s} {r.warm_solved:4d}/{len(r.warm_ms):<4d} {r.median('warm'):7.2f} {r.p90('warm'):6.2f}"
            f" {r.median('warm') / base.median('warm'):5.2f} {r.median('cpu'):6.2f} {r.p90('cpu'):6.2f}"
            f" {r.median('cpu') / base.median('cpu'):5.2f} {r.median('its'):4.0f}"
            f" {r.cold_solved:3d}/{len(r.cold_ms):<3d}"
            f" {r.median('cold'):7.2f} {r.p90('cold'):6.2f} {r.median('cold') / base.median('cold'):5.2f}"
        )
    start, end = bench.load_average
    lines.append(f"load average (1 min) {start:.2f} at the start, {end:.2f} at the end, on {os.cpu_count()} cores")
    return "\n".join(lines)


def rti_step_times(
    n_throws: int = 12, seed: int = 0, residuals: tuple[float, ...] = (1e-8, 1e-6, 1e-5), passes: int = 7
) -> dict[str, Any]:
    """One real-time iteration (``MeetingRTI.iterate``, compiled where gcc is) on each recorded
    warm re-plan, HPIPM stopped at each of ``residuals`` (``SpaceMPCConfig.rti_qp_residual``):
    the best processor time of ``passes`` interleaved passes, how many are accepted, the steps,
    each plan's cost relative to the first residual's, the worst accepted violation."""
    from dataclasses import replace

    arm, config = panda_model(), SpaceMPCConfig()
    backend = "rti-c" if compiler_available() else "rti"
    configs = [replace(config, rti_qp_residual=r) for r in residuals]
    rtis = [SpaceFixedTimeMPC(arm.chain, arm.boxes, c, backend=backend).rti for c in configs]
    warm = [p for p in recorded_problems(n_throws, seed, config) if p.warm is not None]
    problems = [(p.warm, ocp_parameters(np.concatenate([p.q0, p.qdot0]), p.p_meet, p.v_ball, p.T)) for p in warm]
    load_start = os.getloadavg()[0]
    best = np.full((len(rtis), len(problems)), math.inf)
    for _ in range(passes):
        for i, rti in enumerate(rtis):
            for j, (w, p) in enumerate(problems):
                start = time.process_time()
                rti.iterate(w, p)
                best[i, j] = min(best[i, j], time.process_time() - start)
    steps = [[rti.iterate(w, p) for w, p in problems] for rti in rtis]
    rows = []
    for residual, times, outs in zip(residuals, best, steps, strict=True):
        cost = [(o.cost - ref.cost) / ref.cost for o, ref in zip(outs, steps[0], strict=True)]
        rows.append({
            "residual": residual, "cpu_ms": 1e3 * times, "accepted": sum(o.accepted for o in outs),
            "steps": sum(o.steps for o in outs), "cost_rel": np.array(cost),
            "violation": max((o.violation for o in outs if o.accepted), default=math.nan),
        })  # fmt: skip
    return {"problems": len(problems), "rows": rows, "load_average": (load_start, os.getloadavg()[0])}


def format_rti_step_times(times: dict[str, Any]) -> str:
    n, (start, end) = times["problems"], times["load_average"]
    lines = [
        f"residual {r['residual']:g}: iterate cpu median {np.median(r['cpu_ms']):.3f} ms "
        f"(p90 {np.percentile(r['cpu_ms'], 90):.3f}), accepted {r['accepted']}/{n}, steps {r['steps']}, "
        f"cost vs {times['rows'][0]['residual']:g} median {np.median(r['cost_rel']):.1e} "
        f"max {r['cost_rel'].max():.1e}, worst violation {r['violation']:.2e}"
        for r in times["rows"]
    ]
    return "\n".join([*lines, f"load average (1 min) {start:.2f} at the start, {end:.2f} at the end"])
