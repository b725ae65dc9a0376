"""Choosing when to meet the ball: the scan over meeting times.  Lesson 12.

In space there is no plane to cross, so no T_cross: the arm chooses T.  Every candidate has a
cost, the fixed-time OCP's optimum plus a price on time,

    J(T) = min over plans [ effort + w_v |qdot_N|^2 ]  +  w_T T,

and no plan at all where the ball cannot be met in time.  The scan (way (b) of the lesson)
evaluates J on a grid of candidate times inside the window where the ball is within reach,
one fixed-time solve each, each warm-started from its neighbour's plan stretched in time;
it keeps the cheapest feasible candidate and refines it once by the vertex of the parabola
through it and its two neighbours.  How many candidates, and how each is solved, is
``SpaceMPCConfig.scan`` (``ScanMethod``): the thorough scan (lesson 12's table and the
all-knowing bound), the coarse one (the loop's: half the solves), or the continuation (QP
steps of the real-time iteration from the neighbour's plan).  The free-time OCP (way (a),
``space_free_time``) looks for the same minimum with T a decision variable.

Neither finds the minimum for sure: for each T the OCP has several local optima (seven joints
for five conditions: the null space leaves the arm more than one way to hold the cup there),
and a solver finds the one its guess leads to.  The scan's chain of warm starts (from the
latest candidate, the slowest motion, to the earliest) follows one of them across the window;
lesson 12's table (``space_table``) counts how often another way found a cheaper one.

``SpaceMeetingPlanner`` is the receding horizon: the fixed-time OCP on the chosen meeting
time, re-solved from the shifted last plan as the estimate improves, the meeting time itself
re-chosen near the kept one every ``rescan_every`` plans (``rechoose_meeting``), by a whole
scan again only when that or the fixed-time solve fails.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

import numpy as np

from lesson_lib.mpc.space_config import ScanMethod, SpaceMPCConfig
from lesson_lib.mpc.space_mpc import SpaceFixedTimeMPC, SpacePlan
from lesson_lib.mpc.space_ocp import pack
from lesson_lib.mpc.space_prediction import BallisticFlight, BallPrediction, flight_along
from lesson_lib.mpc.space_reach import cup_clears_table, reach_verdicts, verdict_summary

# BallisticFlight and BallPrediction are the meeting planners' view of a flight (``space_prediction``)
__all__ = [
    "BallPrediction",
    "BallisticFlight",
    "Candidate",
    "MeetingChoice",
    "SpaceMeetingPlanner",
    "choose_meeting",
    "flight_along",
    "meeting_cost",
    "reach_window",
    "rechoose_meeting",
    "scan_times",
    "stretched",
]


class Solve(str, Enum):
    """How one candidate is solved (``_solve_at``): ``FULL``, the OCP to its tolerance;
    ``CONTINUATION``, the real-time iteration's QP steps, the full solve where they do not
    land (``SpaceFixedTimeMPC.solve(..., continuation=True)``); ``STEPS``, the steps alone,
    no plan where they do not land; ``REPLAN``, as the receding horizon re-plans."""

    FULL = "full"
    CONTINUATION = "continuation"
    STEPS = "steps"
    REPLAN = "replan"


@dataclass(frozen=True)
class Candidate:
    """One candidate meeting time T (s from now): its cost J (inf when no plan), and why not."""

    T: float
    J: float
    reason: str


@dataclass
class MeetingChoice:
    """The chosen meeting: ``t_meet`` (absolute, s) and ``T`` (from now), the plan to it,
    ``reason`` ("feasible" or why no meeting was found), ``candidates`` looked at, how many
    OCP ``solves`` and their total ``solve_s``."""

    t_meet: float
    T: float
    plan: SpacePlan | None
    reason: str
    candidates: list[Candidate] = field(default_factory=list)
    solves: int = 0
    solve_s: float = 0.0

    @property
    def feasible(self) -> bool:
        return self.plan is not None and self.plan.success

    @property
    def J(self) -> float:
        return min((c.J for c in self.candidates), default=math.inf)


def meeting_cost(plan: SpacePlan, config: SpaceMPCConfig) -> float:
    """J = the OCP's optimum + w_T T; infinite for a failed plan."""
    return plan.cost + config.time_weight * plan.T if plan.success else math.inf


def stretched(plan: SpacePlan, T: float, q0: np.ndarray, qdot0: np.ndarray) -> np.ndarray:
    """A warm start for horizon T from a plan over another horizon: the same path in joint
    space, node by node, its velocities scaled by T_plan / T and accelerations by its square."""
    s = plan.T / T
    X = np.hstack([plan.q, plan.qdot * s])
    X[0] = np.concatenate([q0, qdot0])
    return pack(X, plan.qddot * s * s)


def scan_times(
    config: SpaceMPCConfig, window: tuple[float, float] | None = None, points: int | None = None, centred: bool = False
) -> np.ndarray:
    """``points`` (default ``scan_points``) candidate times evenly over ``window`` (default
    ``T_bounds``), from its first to its last time; ``centred``: at the centres of ``points``
    equal cells, lo + (k + 1/2) (hi - lo) / points, half a cell inside either edge (where
    the reach test passes but the ball is leaving reach, or not yet in time)."""
    lo, hi = config.T_bounds if window is None else window
    n = config.scan_points if points is None else points
    return lo + (np.arange(n) + 0.5) * (hi - lo) / n if centred else np.linspace(lo, hi, n)


def reach_window(
    arm: Any, prediction: BallPrediction, t_now: float, config: SpaceMPCConfig
) -> tuple[tuple[float, float] | None, str]:
    """((T_first, T_last), "feasible"): the first and the last time from now, on a grid of
    8 ``scan_points`` over ``T_bounds``, at which the predicted ball passes the reach test
    (``space_reach``); (None, why not) when it passes it at none."""
    fine = np.linspace(*config.T_bounds, 8 * config.scan_points)
    points, directions = flight_along(prediction, t_now + fine)
    if not np.all(np.isfinite(points)) or not np.all(np.isfinite(directions)):
        return None, "estimation_failed"
    verdicts = reach_verdicts(arm, points, directions, config)
    inside = np.flatnonzero(verdicts == "feasible")
    if inside.size == 0:
        return None, verdict_summary(verdicts)
    return (float(fine[inside[0]]), float(fine[inside[-1]])), "feasible"


def choose_meeting(
    mpc: SpaceFixedTimeMPC,
    arm: Any,
    prediction: BallPrediction,
    q0: np.ndarray,
    qdot0: np.ndarray,
    t_now: float,
    config: SpaceMPCConfig | None = None,
    q_goal: np.ndarray | None = None,
    scan: ScanMethod | str | None = None,
) -> MeetingChoice:
    """The scan of the module's docstring from state (q0, qdot0) at time t_now, its
    candidates after the first solved as ``scan`` says (default ``config.scan``,
    ``ScanMethod``).

    Candidates outside reach (``space_reach.reach_verdicts``: out of reach, below the
    table, inside the arm's base) are not solved; the window between the first and the last
    candidate in reach is scanned on ``scan_points`` times (with ``config.scan_stop_after``,
    no further once that many in a row have no plan after one that had; with
    ``config.scan_stop_rising``, once that many with plans in a row cost more than the one
    before)."""
    config = mpc.config if config is None else config
    method = ScanMethod(config.scan if scan is None else scan)
    steps = method is ScanMethod.CONTINUATION
    how = Solve.CONTINUATION if steps else Solve.FULL
    q0, qdot0 = np.asarray(q0, dtype=float), np.asarray(qdot0, dtype=float)
    window, reason = reach_window(arm, prediction, t_now, config)
    if window is None:
        return MeetingChoice(math.nan, math.nan, None, reason)
    coarse = method is ScanMethod.COARSE
    times = scan_times(config, window, config.coarse_points, centred=True) if coarse else scan_times(config, window)
    stop_rising = config.coarse_stop_rising if coarse else config.scan_stop_rising
    times = times[reach_verdicts(arm, *flight_along(prediction, t_now + times), config) == "feasible"]
    if times.size == 0:  # a window narrower than the grid: its middle
        times = np.array([0.5 * (window[0] + window[1])])
    choice = MeetingChoice(math.nan, math.nan, None, "not_in_time")
    plans: dict[float, SpacePlan] = {}
    warm: np.ndarray | None = None
    misses, rises, last_J = 0, 0, math.inf  # in a row: without a plan since one had; with plans, each dearer
    if coarse:  # where the cup cannot face the ball above the table no plan exists: not solved
        clear = cup_clears_table(arm, *flight_along(prediction, t_now + times), config, mpc.link_heights is not None)
        choice.candidates += [Candidate(float(T), math.inf, "below_table") for T in times[~clear]]
        times = times[clear]
    for T in times[::-1]:  # latest first: the slowest, easiest motion starts the chain of warm starts
        plan = _solve_at(mpc, prediction, q0, qdot0, t_now, float(T), warm, q_goal, choice, how)
        plans[float(T)] = plan
        warm = stretched(plan, float(T), q0, qdot0) if plan.success else warm
        misses = 0 if plan.success else misses + (warm is not None)
        if plan.success:
            J = meeting_cost(plan, mpc.config)
            rises, last_J = (rises + 1 if J > last_J else 0), J
        if config.scan_stop_after and misses >= config.scan_stop_after:
            break
        if stop_rising and rises >= stop_rising:
            break
    choice.candidates.sort(key=lambda c: c.T)
    best = _refined(mpc, prediction, q0, qdot0, t_now, plans, choice, config, q_goal, how)
    if best is not None and steps:
        best = _polished(mpc, prediction, q0, qdot0, t_now, best, choice)
        if best is None:  # the continuation's best has no plan to the re-plans' tolerance: scan thoroughly
            thorough = choose_meeting(mpc, arm, prediction, q0, qdot0, t_now, config, q_goal, ScanMethod.THOROUGH)
            thorough.solves, thorough.solve_s = thorough.solves + choice.solves, thorough.solve_s + choice.solve_s
            return thorough
    if best is not None:
        choice.t_meet, choice.T, choice.plan, choice.reason = t_now + best.T, best.T, best, "feasible"
    return choice


def _polished(
    mpc: SpaceFixedTimeMPC,
    prediction: BallPrediction,
    q0: np.ndarray,
    qdot0: np.ndarray,
    t_now: float,
    plan: SpacePlan,
    choice: MeetingChoice,
) -> SpacePlan | None:
    """The continuation's chosen plan (within ``continuation_tolerance``) brought within
    the re-plans' ``rti_tolerance`` by a re-plan from it (the real-time iteration, the full
    solve where that does not get there; one more solve in ``choice``); None when that
    finds no plan."""
    t = t_now + plan.T
    polished = mpc.solve(q0, qdot0, prediction.position(t), prediction.velocity(t), plan.T, warm=plan, real_time=True)
    choice.solves, choice.solve_s = choice.solves + 1, choice.solve_s + polished.solve_s
    return polished if polished.success else None


def _solve_at(
    mpc: SpaceFixedTimeMPC,
    prediction: BallPrediction,
    q0: np.ndarray,
    qdot0: np.ndarray,
    t_now: float,
    T: float,
    warm: np.ndarray | None,
    q_goal: np.ndarray | None,
    choice: MeetingChoice,
    how: Solve = Solve.FULL,
) -> SpacePlan:
    """One fixed-time solve at candidate T, recorded in ``choice``, as ``how`` says (the
    steps only from a ``warm`` guess: without one, the full solve)."""
    t = t_now + T
    p, v, stepped = prediction.position(t), prediction.velocity(t), how in (Solve.CONTINUATION, Solve.STEPS)
    options = {"continuation": stepped and warm is not None, "full_after_steps": how is not Solve.STEPS}
    plan = mpc.solve(q0, qdot0, p, v, T, warm=warm, q_goal=q_goal, real_time=how is Solve.REPLAN, **options)
    choice.solves, choice.solve_s = choice.solves + 1, choice.solve_s + plan.solve_s
    J = meeting_cost(plan, mpc.config)
    choice.candidates.append(Candidate(T, J, "feasible" if plan.success else "not_in_time"))
    return plan


def _refined(
    mpc: SpaceFixedTimeMPC,
    prediction: BallPrediction,
    q0: np.ndarray,
    qdot0: np.ndarray,
    t_now: float,
    plans: dict[float, SpacePlan],
    choice: MeetingChoice,
    config: SpaceMPCConfig,
    q_goal: np.ndarray | None,
    how: Solve = Solve.FULL,
) -> SpacePlan | None:
    """The cheapest feasible plan of the scan, after one more solve at the vertex of the
    parabola through the best candidate and its two neighbours (when both have plans)."""
    ok = [T for T, plan in sorted(plans.items()) if plan.success]
    if not ok:
        return None
    cost = {T: meeting_cost(plans[T], config) for T in ok}
    best = min(ok, key=cost.__getitem__)
    grid = sorted(c.T for c in choice.candidates)  # those not solved too (no plan)
    i = grid.index(best)
    if 0 < i < len(grid) - 1 and all(T in plans and plans[T].success for T in (grid[i - 1], grid[i + 1])):
        (a, b, c), (fa, fb, fc) = (grid[i - 1], best, grid[i + 1]), (cost[grid[i - 1]], cost[best], cost[grid[i + 1]])
        denominator = (b - a) * (fb - fc) - (b - c) * (fb - fa)
        if denominator != 0.0:
            vertex = b - 0.5 * ((b - a) ** 2 * (fb - fc) - (b - c) ** 2 * (fb - fa)) / denominator
            if a < vertex < c and abs(vertex - b) > 1e-4:
                warm = stretched(plans[best], vertex, q0, qdot0)
                plan = _solve_at(mpc, prediction, q0, qdot0, t_now, float(vertex), warm, q_goal, choice, how)
                if plan.success and meeting_cost(plan, config) < cost[best]:
                    choice.candidates.sort(key=lambda cand: cand.T)
                    return plan
        choice.candidates.sort(key=lambda cand: cand.T)
    return plans[best]


def rechoose_meeting(
    mpc: SpaceFixedTimeMPC,
    prediction: BallPrediction,
    q0: np.ndarray,
    qdot0: np.ndarray,
    t_now: float,
    t_meet: float,
    warm: np.ndarray,
    config: SpaceMPCConfig | None = None,
) -> MeetingChoice:
    """The meeting time re-chosen near the kept one, as the estimate improves: the fixed-time
    OCP at the kept T = t_meet - t_now from ``warm`` (the kept plan shifted to now), then at
    T -/+ ``rechoose_step_s`` from that plan stretched, and the parabola's vertex through the
    three (as the scan refines its best): three or four solves instead of the scan's dozen.
    How each is solved follows ``config.scan``: with ``ScanMethod.CONTINUATION`` by the
    continuation's QP steps (the full solve where they do not land); with
    ``ScanMethod.COARSE`` (the loop's) the kept T as a re-plan, the others by the steps
    alone (a side they do not land on has no plan: the kept meeting stays), the chosen one
    then brought within the re-plans' tolerance."""
    config = mpc.config if config is None else config
    method = ScanMethod(config.scan)
    sides = {ScanMethod.THOROUGH: Solve.FULL, ScanMethod.CONTINUATION: Solve.CONTINUATION}.get(method, Solve.STEPS)
    q0, qdot0 = np.asarray(q0, dtype=float), np.asarray(qdot0, dtype=float)
    T_kept, h = t_meet - t_now, config.rechoose_step_s
    choice = MeetingChoice(math.nan, math.nan, None, "not_in_time")
    at_kept = Solve.REPLAN if sides is Solve.STEPS else sides
    kept = _solve_at(mpc, prediction, q0, qdot0, t_now, T_kept, warm, None, choice, at_kept)
    plans = {T_kept: kept}
    if kept.success:
        for T in (T_kept - h, T_kept + h):
            if T >= 0.5 * config.T_bounds[0]:
                guess = stretched(kept, T, q0, qdot0)
                plans[T] = _solve_at(mpc, prediction, q0, qdot0, t_now, T, guess, None, choice, sides)
    choice.candidates.sort(key=lambda c: c.T)
    best = _refined(mpc, prediction, q0, qdot0, t_now, plans, choice, config, None, sides)
    if best is not None and best is not kept and sides is Solve.STEPS:
        best = _polished(mpc, prediction, q0, qdot0, t_now, best, choice) or kept
    if best is not None:
        choice.t_meet, choice.T, choice.plan, choice.reason = t_now + best.T, best.T, best, "feasible"
    return choice


class SpaceMeetingPlanner:
    """The receding horizon on the chosen meeting time (the module's docstring).

    ``plan(prediction, q, qdot, t_now)`` returns the MeetingChoice to follow now:

    * a scan on the first call, and every ``rescan_every`` calls while the kept meeting is at
      least ``T_bounds[0]`` away (the scan looks no nearer than that);
    * otherwise one fixed-time solve towards the kept t_meet, at the ball's newly predicted
      p(t_meet), from the shifted last plan; if it fails, a scan (when there is time for one);
    * within ``freeze_s`` of the kept meeting, the kept plan itself (too late to re-plan).

    A failed scan or solve keeps the last feasible meeting for the next call."""

    def __init__(self, mpc: SpaceFixedTimeMPC, arm: Any, config: SpaceMPCConfig | None = None, freeze_s: float = 0.1):
        self.mpc, self.arm, self.freeze_s = mpc, arm, freeze_s
        self.config = mpc.config if config is None else config
        self.reset()

    def reset(self) -> None:
        self.choice: MeetingChoice | None = None
        self.t_plan = math.nan  # when the kept plan started
        self.calls = 0

    def plan(self, prediction: BallPrediction, q: np.ndarray, qdot: np.ndarray, t_now: float) -> MeetingChoice:
        q, qdot = np.asarray(q, dtype=float), np.asarray(qdot, dtype=float)
        kept = self.choice
        T = kept.t_meet - t_now if kept is not None else math.nan
        every = self.config.rescan_every
        scheduled = every > 0 and self.calls % every == 0
        self.calls += 1
        if kept is not None and T < self.freeze_s:
            return kept
        can_scan = not (T < self.config.T_bounds[0])  # also true without a kept meeting (T nan)
        warm = None if kept is None else kept.plan.shifted(t_now - self.t_plan, q, qdot, T)
        if kept is not None and scheduled and can_scan:
            choice = rechoose_meeting(self.mpc, prediction, q, qdot, t_now, kept.t_meet, warm, self.config)
            if choice.feasible:
                return self._keep(choice, t_now)
        elif kept is not None:
            t_meet = kept.t_meet
            p_meet, v_meet = prediction.position(t_meet), prediction.velocity(t_meet)
            plan = self.mpc.solve(q, qdot, p_meet, v_meet, T, warm=warm, real_time=True)
            if plan.success:
                cost = meeting_cost(plan, self.config)
                choice = MeetingChoice(t_meet, T, plan, "feasible", [Candidate(T, cost, "feasible")], 1, plan.solve_s)
                return self._keep(choice, t_now)
            if not can_scan:
                return MeetingChoice(t_meet, T, plan, "not_in_time", [Candidate(T, math.inf, "not_in_time")], 1)
        return self._keep(choose_meeting(self.mpc, self.arm, prediction, q, qdot, t_now, self.config), t_now)

    def adopt(self, choice: MeetingChoice, t_now: float) -> None:
        """Go on from a meeting chosen elsewhere at t_now (the decision's ``check_meeting``),
        as if this planner's first call had chosen it."""
        if not choice.feasible:
            raise ValueError(f"cannot adopt a meeting without a plan ({choice.reason})")
        self.reset()
        self.calls = 1
        self._keep(choice, t_now)

    def _keep(self, choice: MeetingChoice, t_now: float) -> MeetingChoice:
        if choice.feasible:
            self.choice, self.t_plan = choice, t_now
        return choice
