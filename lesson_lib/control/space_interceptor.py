"""The Panda's interceptor: watch, decide, choose the meeting, re-plan, follow, freeze.
Lesson 12.

The planar interceptor's schedule, in space, where the arm chooses when to meet the ball:

* it is handed every frame the camera delivers (``observe``) and every physics step the
  time and the measured joint state (``step``); it holds no simulator and no ball;
* its decision rule says when it looks: the write-up's rule (``SpaceWindowRule``) after
  0.15 s of watching, once; the early rule (``SpaceEarlyRule``) at 20 Hz from the 5th
  observation.  A look fits the ball's flight with the course's estimator (its p(t), v(t))
  and runs the feasibility check in space (``check_meeting``: the reach test along the
  flight, then the scan over meeting times); a "yes" hands over the scan's plan to follow;
* once it goes, at 20 Hz: re-fit on all observations so far and re-plan with the meeting
  planner (the fixed-time OCP towards the kept meeting time at the ball's re-predicted
  p(t_meet), the meeting time re-chosen by a scan every few plans), from the measured state;
  a failed re-plan keeps the last plan; a flight that the reach test now puts out of reach
  everywhere, or ``ABANDON_AFTER`` failed re-plans in a row, stop the arm (``abandoned``);
* between solves it follows the plan (``space_follow``), and under 0.1 s to the meeting it
  stops re-planning and the last plan plays out, then brakes;
* with compute latency (``control.latency.LatencyConfig``, lesson 10), as the planar
  interceptor: a plan computed at t (the decision's scan too) acts only from t + the latency
  (a fixed one, plus the solves' measured time when ``measured``), the solver starting no other
  meanwhile; compensated, it is planned from t_plan = t + the expected latency and from the
  state the plan being followed puts the arm in then, on its own clock from t_plan.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lesson_lib.control.latency import NO_LATENCY, LatencyConfig
from lesson_lib.control.space_flight import flight_of, sampled_flights
from lesson_lib.control.space_follow import PlanFollower
from lesson_lib.core.dynamics import Reference
from lesson_lib.estimation.fit import EstimationError, TrajectoryFit
from lesson_lib.mpc.space_feasibility import MeetingCheck
from lesson_lib.mpc.space_meeting import (
    Candidate,
    MeetingChoice,
    flight_along,
    meeting_cost,
    reach_window,
    stretched,
)
from lesson_lib.mpc.space_reach import MeetingReason, reach_verdicts

#: "no"s that say the flight is nowhere within reach: the early rule gives up on them, and a
#: re-plan that finds one abandons the attempt
GEOMETRIC_REASONS = (
    MeetingReason.OUT_OF_REACH.value,
    MeetingReason.BELOW_TABLE.value,
    MeetingReason.SELF_COLLISION.value,
)
REACH_GRID = 96  # points of a flight the reach test looks at over the window of meeting times
WARM_LOOK_SOLVES = 1  # a warm look solves once, towards the last look's meeting time
ABANDON_AFTER = 3  # failed re-plans in a row (no meeting in time from where the arm is) that end an attempt


@dataclass(frozen=True)
class SpaceSolveRecord:
    """One re-planning cycle (or a look's scan): when, what it chose, how many OCP solves."""

    t: float
    t_meet: float
    p_meet: np.ndarray | None
    success: bool
    reason: str
    solves: int
    solve_s: float
    kind: str  # "decision", "scan" or "replan"


@dataclass
class SpaceControlLog:
    """What the Panda's interceptor decided and did during one throw."""

    plans: list[tuple[float, Any]] = field(default_factory=list)  # (start time, SpacePlan)
    solves: list[SpaceSolveRecord] = field(default_factory=list)
    decided_at: float | None = None
    decision_state: np.ndarray | None = None  # the joint state (q, qdot) it decided from
    decision_reason: str | None = None  # the rule's verdict: "feasible", or why not
    decision_message: str = ""
    reason: str | None = None  # the latest word: it changes when abandoning
    message: str = ""
    t_meet: float | None = None  # the meeting time of the plan followed last
    frozen_at: float | None = None
    abandoned_at: float | None = None
    looks: int = 0


def share_in_reach(arm: Any, flights: list[Any], t_now: float, config: Any) -> float:
    """The share of flights with at least one point within reach over the meeting window."""
    lo, hi = config.T_bounds
    times = t_now + np.linspace(lo, hi, REACH_GRID)
    feasible = MeetingReason.FEASIBLE.value
    hits = [bool(np.any(reach_verdicts(arm, *flight_along(flight, times), config) == feasible)) for flight in flights]
    return float(np.mean(hits)) if hits else 0.0


def share_near(flights: list[Any], t_meet: float, p_meet: np.ndarray, radius: float) -> float:
    """The share of flights that pass within ``radius`` of the planned meeting point at t_meet."""
    gaps = [float(np.linalg.norm(flight.position(t_meet) - p_meet)) for flight in flights]
    return float(np.mean(np.array(gaps) < radius)) if gaps else 0.0


@dataclass(frozen=True)
class SpaceWindowRule:
    """The write-up's rule: watch ``observation_window_s``, then decide once."""

    name = "window"

    def first_look(self, window_samples: int) -> int:
        return window_samples - 1

    def look(self, ctl: SpaceInterceptor, t_now: float, q: np.ndarray, qdot: np.ndarray) -> None:
        check = ctl.check_now(t_now, q, qdot)
        if check is not None:
            ctl.settle(check.reason, check.message, check.choice, t_now)


@dataclass(frozen=True)
class SpaceEarlyRule:
    """Decide as soon as the uncertainty allows: from the 5th observation, at 20 Hz, commit
    when the predicted flight can be met and at least ``commit`` of the 16 sampled flights
    pass within ``radius_m`` of the planned meeting point at the planned time (a meeting the
    re-plans can still move to); give up, once it has watched as long as the write-up, when
    the predicted flight is nowhere within reach and no sample comes within reach either.  At
    its last look (the loop's: the write-up's window) it decides on the check, as the
    write-up's rule does: in space every 50 ms of waiting costs meetings."""

    commit: float = 0.9
    radius_m: float = 0.05
    name = "early"

    def first_look(self, window_samples: int) -> int:
        return 4  # the 5th observation (a fit needs 5)

    def look(self, ctl: SpaceInterceptor, t_now: float, q: np.ndarray, qdot: np.ndarray) -> None:
        check = ctl.check_now(t_now, q, qdot, final=False)
        if check is None:
            return
        flights = sampled_flights(ctl.prediction)
        if check.feasible:
            t_meet = check.choice.t_meet
            share = share_near(flights, t_meet, ctl.prediction.position(t_meet), self.radius_m)
            if share >= self.commit:
                message = f"committed (P(within {self.radius_m} m) ~ {share:.2f}): {check.message}"
                return ctl.settle(check.reason, message, check.choice, t_now)
        else:
            share = share_in_reach(ctl.arm, flights, t_now, ctl.mpc.config)
            if ctl.step_index >= ctl.window_samples - 1 and check.reason in GEOMETRIC_REASONS and share == 0.0:
                return ctl.settle(check.reason, check.message, check.choice, t_now)
        if ctl.step_index >= ctl.last_look_step:  # it must decide before the ball is gone
            return ctl.settle(check.reason, f"the last look: {check.message}", check.choice, t_now)
        ctl.log.reason = "crossing_uncertain"
        ctl.log.message = f"held off at t = {t_now:.3f} s ({check.reason}, share {share:.2f})"


CheckMeeting = Callable[..., Any]  # check_meeting(mpc, arm, prediction, q0, qdot0, t_now) -> MeetingCheck


class SpaceInterceptor:
    """The controller of the module's docstring.  ``arm`` is a ``SpaceArm`` (chain, boxes,
    shoulder, start pose), ``mpc`` the fixed-time OCP, ``planner`` the receding horizon
    (``SpaceMeetingPlanner``), ``check`` the feasibility check (``check_meeting``)."""

    def __init__(
        self,
        arm: Any,
        mpc: Any,
        planner: Any,
        check: CheckMeeting,
        rule: SpaceWindowRule | SpaceEarlyRule,
        window_samples: int,
        steps_per_solve: int,
        failsafe_time_s: float,
        dt: float,
        last_look_step: int = 10**9,
        latency: LatencyConfig = NO_LATENCY,
    ):
        self.arm, self.mpc, self.planner, self.check, self.rule = arm, mpc, planner, check, rule
        self.window_samples, self.steps_per_solve = window_samples, steps_per_solve
        self.failsafe_time_s, self.dt, self.last_look_step = failsafe_time_s, dt, last_look_step
        self.latency = latency
        boxes = arm.boxes
        self.follower = PlanFollower(arm.q_start, boxes.qdot_max, boxes.qddot_max, dt, mpc.config.brake_s)
        self.estimator: Any = None
        self.log = SpaceControlLog()

    def reset(self, estimator: Any, log: SpaceControlLog | None = None) -> None:
        """A new throw: a fresh estimator and log, the arm held in its start pose."""
        self.estimator, self.log = estimator, SpaceControlLog() if log is None else log
        self.follower.hold(self.arm.q_start)
        self.planner.reset()
        self.going = False
        self.decided = False
        self.prediction: TrajectoryFit | None = None
        self.step_index = 0
        self.failed_in_row = 0
        self._next_look = self.rule.first_look(self.window_samples)
        self._next_cycle = -1
        self.last_look_s = 0.0  # the last look's and the last re-plan's measured solve times (s),
        self.last_solve_s = 0.0  # for a measured latency
        self.pending: tuple[Any, float, float] | None = None  # (plan, its clock's start, when it acts)
        self.decision_t_plan = 0.0
        self.last_look: MeetingChoice | None = None  # the last look's meeting, with latency charged

    def observe(self, t: float, p: np.ndarray) -> None:
        self.estimator.update(t, p)

    def step(self, t_now: float, q: np.ndarray, qdot: np.ndarray) -> None:
        """One physics step: look when the rule says, re-plan at 20 Hz once going."""
        if not self.decided and self.step_index >= self._next_look:
            if self.estimator.n_observations < 5:
                self._next_look += 1  # a slow camera: look again at the next step
            else:
                later = self._next_look + self.steps_per_solve
                if self._next_look < self.last_look_step < later:  # the last look falls on its own step
                    later = self.last_look_step
                self._next_look = later
                self.log.looks += 1
                self.rule.look(self, t_now, q, qdot)
                if self.going:
                    self._next_cycle = self.step_index + self.steps_per_solve  # the decision's scan is the first plan
        if self.going and self.log.frozen_at is None and self.step_index == self._next_cycle:
            if self.pending is not None:  # the solver is still busy with the last plan (latency)
                self._next_cycle += 1
            else:
                self._next_cycle += self.steps_per_solve
                self.cycle(t_now, q, qdot)
        self.step_index += 1

    # ---------------------------------------------------------------- what the rules call
    def check_now(self, t_now: float, q: np.ndarray, qdot: np.ndarray, final: bool = True) -> Any:
        """Fit the flight and run the check from the state now; None (with the reason written
        down) when the observations cannot be fitted."""
        self.log.decision_state = np.concatenate([q, qdot])
        try:
            self.prediction = flight_of(self.estimator)
        except EstimationError as exc:
            if final:
                self.settle(MeetingReason.ESTIMATION_FAILED.value, str(exc), None, t_now)
            return None
        warm = self.last_look is not None
        # a warm look expects the time of WARM_LOOK_SOLVES of the last look's solves, a scan the whole last look's
        expected = self.last_solve_s * WARM_LOOK_SOLVES if warm else self.last_look_s
        t_plan, q0, qdot0 = self.plan_start(t_now, q, qdot, expected)
        self.decision_t_plan = t_plan
        check = self._warm_look(t_plan, q0, qdot0) if warm else None
        if check is None or not check.feasible:
            tried = check
            check = self.check(self.mpc, self.arm, self.prediction, q0, qdot0, t_plan)
            if tried is not None:  # the failed re-choice's solves are the decision's too
                check.choice.solves += tried.choice.solves
                check.choice.solve_s += tried.choice.solve_s
            if check.reason in GEOMETRIC_REASONS and t_plan > t_now:
                check = self._too_late(check, t_now, t_plan)
        self.last_look = check.choice if check.feasible and self.latency.describe() is not None else None
        self.last_look_s = check.choice.solve_s
        # the next look, and the first re-plan, expect the time of the look's solves, one each
        self.last_solve_s = check.choice.solve_s / max(check.choice.solves, 1)
        self._record(t_now, check.choice, "decision")
        return check

    def _too_late(self, check: MeetingCheck, t_now: float, t_plan: float) -> MeetingCheck:
        """A geometric "no" from t_plan that the reach test from t_now does not give: the ball
        is within reach, only not after the expected latency (``not_in_time``, the
        computer's verdict, not the flight's)."""
        window, _ = reach_window(self.arm, self.prediction, t_now, self.mpc.config)
        if window is None:
            return check
        message = f"the ball comes within reach, but not after the {1e3 * (t_plan - t_now):.0f} ms the plan needs"
        return MeetingCheck(MeetingReason.NOT_IN_TIME.value, message, check.choice)

    def _warm_look(self, t_plan: float, q0: np.ndarray, qdot0: np.ndarray) -> MeetingCheck | None:
        """With compute latency charged, a look after a feasible one keeps that look's meeting
        time: one fixed-time solve towards the ball's newly predicted p(t_meet), from its plan
        stretched to the new horizon, instead of scanning again (a dozen cold solves, each
        charged to the clock; the receding horizon re-chooses the time near it every fifth
        plan).  When that finds no plan (a "no", or None with too little time left), the full
        check runs, charged the failed solve too."""
        last = self.last_look
        assert last is not None and last.plan is not None and self.prediction is not None
        T = last.t_meet - t_plan
        if not T > self.mpc.config.T_bounds[0]:
            return None
        t_meet, warm = last.t_meet, stretched(last.plan, T, q0, qdot0)
        p, v = self.prediction.position(t_meet), self.prediction.velocity(t_meet)
        plan = self.mpc.solve(q0, qdot0, p, v, T, warm=warm)
        J = meeting_cost(plan, self.mpc.config)
        reason = MeetingReason.FEASIBLE.value if plan.success else MeetingReason.NOT_IN_TIME.value
        choice = MeetingChoice(t_meet, T, plan, reason, [Candidate(T, J, reason)], 1, plan.solve_s)
        if not choice.feasible:
            return MeetingCheck(MeetingReason.NOT_IN_TIME.value, "no meeting at the last look's time", choice)
        message = f"met at t = {t_meet:.3f} s ({T:.3f} s from now), the last look's meeting time"
        return MeetingCheck(MeetingReason.FEASIBLE.value, message, choice)

    def plan_start(
        self, t_now: float, q: np.ndarray, qdot: np.ndarray, last_s: float
    ) -> tuple[float, np.ndarray, np.ndarray]:
        """Where a plan computed now starts: (t_now, the measured state), or with compensated
        latency (t_plan, the state the plan being followed reaches at t_plan), with t_plan =
        t_now + the expected latency (when measured, plus ``last_s``: the last computation of
        the same kind, a look's check or a re-plan, took that long)."""
        expected = self.latency.expected(last_s)
        if not (self.latency.compensated and expected > 0.0):
            return t_now, np.asarray(q, dtype=float), np.asarray(qdot, dtype=float)
        t_plan = t_now + expected
        planned = self.follower.reference(t_plan)
        return t_plan, planned.q, planned.qdot

    def settle(self, reason: str, message: str, choice: MeetingChoice | None, t_now: float) -> None:
        """The decision: to go with the check's plan ("feasible"), or why not."""
        log = self.log
        log.decided_at, log.decision_reason, log.decision_message = t_now, reason, message
        log.reason, log.message = reason, message
        self.decided = True
        if reason == MeetingReason.FEASIBLE.value and choice is not None and choice.plan is not None:
            self.going = True
            t_plan = self.decision_t_plan  # the time the look's check planned from
            self.planner.adopt(choice, t_plan)
            self._follow(choice, t_now, t_plan)

    # ---------------------------------------------------------------- re-plan
    def cycle(self, t_now: float, q: np.ndarray, qdot: np.ndarray) -> None:
        """One re-planning cycle (20 Hz): freeze near the meeting, else re-fit and re-plan."""
        log = self.log
        t_plan, q0, qdot0 = self.plan_start(t_now, q, qdot, self.last_solve_s)
        if log.t_meet is not None and log.t_meet - t_plan < self.failsafe_time_s:
            log.frozen_at = t_now
            return
        try:
            self.prediction = flight_of(self.estimator)
        except EstimationError:
            return  # keep following the last plan
        choice = self.planner.plan(self.prediction, q0, qdot0, t_plan)
        self._record(t_now, choice, "replan" if len(choice.candidates) <= 1 else "scan")
        self.failed_in_row = 0 if choice.feasible else self.failed_in_row + 1
        self.last_solve_s = choice.solve_s
        if choice.feasible:
            self._follow(choice, t_now, t_plan)
        elif choice.reason in GEOMETRIC_REASONS or self.failed_in_row >= ABANDON_AFTER:
            # the better estimate puts the ball out of reach, or out of the arm's time from where it is
            log.reason = choice.reason
            log.message = f"re-predicted at t = {t_now:.3f} s: {choice.reason} ({self.failed_in_row} failed re-plans)"
            log.abandoned_at = t_now
            self.going = False
            self.pending = None
            self.follower.hold(np.asarray(q, dtype=float))

    def _follow(self, choice: MeetingChoice, t_now: float, t_plan: float) -> None:
        """Follow the choice's plan (planned from t_plan) from when it acts: at once without
        latency, else after it (the solves' measured time too, when measured)."""
        acts_at = self.latency.acts_at(t_now, choice.solve_s)
        clock = self.latency.clock_start(t_plan, acts_at)
        if acts_at > t_now:
            self.pending = (choice.plan, clock, acts_at)
        else:
            self.follower.follow(choice.plan, clock)
        self.log.plans.append((clock, choice.plan))
        self.log.t_meet = float(choice.t_meet)

    def _take(self, t_now: float) -> None:
        """Switch to the plan being computed once its time has come."""
        if self.pending is not None and t_now >= self.pending[2] - 1e-12:
            plan, clock, _ = self.pending
            self.follower.follow(plan, clock)
            self.pending = None

    def _record(self, t_now: float, choice: MeetingChoice, kind: str) -> None:
        p_meet = None
        if choice.feasible and self.prediction is not None:
            p_meet = np.asarray(self.prediction.position(choice.t_meet), dtype=float)
        self.log.solves.append(
            SpaceSolveRecord(
                t_now, float(choice.t_meet), p_meet, choice.feasible, choice.reason, choice.solves, choice.solve_s, kind
            )
        )

    # ---------------------------------------------------------------- command
    def velocity_command(self, t_now: float, q: np.ndarray) -> np.ndarray:
        self._take(t_now)
        return self.follower.velocity_command(t_now, q)

    def reference(self, t_now: float) -> Reference:
        self._take(t_now)
        return self.follower.reference(t_now)
