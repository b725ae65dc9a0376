"""The interceptor: decide, re-plan, command.  Lesson 06.

It is handed, every physics step, the time, the sensor's observation of the ball and the
measured joint state, and it answers with the joints' velocity command.  It is built from
the arm's model, an estimator and the MPCs; it holds no simulator and no ball, so it cannot
see the truth.  Its schedule:

* for the first 0.15 s it only watches (``LoopConfig.observation_window_s``); then the
  estimator predicts the crossing and the feasibility check decides whether to try.  A
  "no" is only said for a physical reason when the estimate is sure of it: if a plausible
  crossing (up to two standard deviations out, ``PredictedCrossing.plausible_crossings``) would pass the
  check, the reason is ``crossing_uncertain`` instead;
* at 20 Hz: predict again from all observations so far, and re-plan (``replan``) with horizon
  T = t_cross - t_now, warm-started from the last plan;
* between solves it follows the plan: qdot_cmd = (q_plan(t + dt) - q) / dt, the velocity that
  lands the joints on the plan's next point, clipped to 1.1 times the velocity limits;
* under 0.1 s to go the solver freezes and the last plan plays out; afterwards the arm
  holds the plan's final pose.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

import numpy as np

from .ballistics import PHYSICS_DT, NoCrossing
from .config import LoopConfig
from .episode import EstimateRecord, SolveRecord
from .estimation import AlreadyCrossed, EstimationError, Estimator, IndistinctVelocity, PredictedCrossing
from .feasibility import Feasibility, Reason
from .mpc.plans import MPCResult, straight_line_guess
from .robot import ArmModel

Check = Callable[..., Feasibility]
WarmStart = Callable[[MPCResult, float, np.ndarray, float], np.ndarray]
COMMAND_MARGIN = 1.1  # commands may exceed the velocity limits by 10 %, to correct drift


class Branch(str, Enum):
    """How one re-planning cycle ended."""

    NEW_PLAN = "new_plan"  # the MPC solved: follow its plan
    FALLBACK_PLAN = "fallback_plan"  # it failed on a possible problem; the fall-back solver solved it
    KEEP_LAST_PLAN = "keep_last_plan"  # both failed on a possible problem (or there is no fall-back)
    CLOSEST_APPROACH = "closest_approach"  # impossible now; the closest approach is within the hit radius
    ABANDON = "abandon"  # impossible now, and even the closest approach is too far: stop


@dataclass(frozen=True)
class Planners:
    """The MPCs a cycle may call: the primary fixed-time MPC, a fall-back on another solver
    (or None), and the closest-approach MPC.  Each has ``solve(x0, target_xz, T, ...)``."""

    primary: Any
    fallback: Any | None
    closest: Any


@dataclass(frozen=True)
class Replan:
    """A cycle's result: the branch taken, the plan to follow from now (None: keep the last,
    or stop when abandoning), every solve made (with a label), and the feasibility verdict
    when the first solve failed."""

    branch: Branch
    plan: MPCResult | None
    solves: list[tuple[str, MPCResult]]
    verdict: Feasibility | None = None


def replan(
    planners: Planners,
    x0: np.ndarray,
    target_xz: np.ndarray,
    T: float,
    guess: np.ndarray,
    previous: MPCResult | None,
    still_possible: Callable[[], Feasibility],
    hit_radius: float,
) -> Replan:
    """The re-planning policy, one cycle:

    1. solve the fixed-time MPC, warm-started from ``guess`` (and the previous plan's duals):
       success -> NEW_PLAN;
    2. else ask ``still_possible()`` (the feasibility check on time and reach only: the
       ground was judged when deciding to try).  If the problem is possible, the solver was
       at fault: solve again with the fall-back solver from the same guess; success ->
       FALLBACK_PLAN, failure (or no fall-back) -> KEEP_LAST_PLAN;
    3. else the better estimate has made the exact interception impossible (the arm set off
       for an earlier, noisier prediction): solve the closest-approach MPC; if it ends
       within ``hit_radius`` of the target -> CLOSEST_APPROACH, else -> ABANDON."""
    result = planners.primary.solve(x0, target_xz, T, warm_start=guess, previous=previous)
    solves = [("", result)]
    if result.success:
        return Replan(Branch.NEW_PLAN, result, solves)
    verdict = still_possible()
    if verdict.feasible:
        if planners.fallback is None:
            return Replan(Branch.KEEP_LAST_PLAN, None, solves, verdict)
        result = planners.fallback.solve(x0, target_xz, T, warm_start=guess)
        solves.append(("fallback: ", result))
        if result.success:
            return Replan(Branch.FALLBACK_PLAN, result, solves, verdict)
        return Replan(Branch.KEEP_LAST_PLAN, None, solves, verdict)
    result = planners.closest.solve(x0, target_xz, T, warm_start=guess)
    solves.append(("closest approach: ", result))
    if not result.success or result.terminal_error > hit_radius:
        return Replan(Branch.ABANDON, None, solves, verdict)
    return Replan(Branch.CLOSEST_APPROACH, result, solves, verdict)


@dataclass
class ControlLog:
    """What the interceptor decided and did during one throw (copied into the Episode)."""

    estimates: list[EstimateRecord] = field(default_factory=list)
    plans: list[tuple[float, MPCResult]] = field(default_factory=list)
    solves: list[SolveRecord] = field(default_factory=list)
    decision: Feasibility | None = None  # the verdict at the end of the observation window
    decided_at: float | None = None  # when it was made (s)
    decision_state: np.ndarray | None = None  # the joint state (q, qdot) it was made from
    feasibility: Feasibility | None = None  # the latest verdict (it changes when abandoning)
    frozen_at: float | None = None
    abandoned_at: float | None = None
    best_effort_solves: int = 0


class Interceptor:
    """The controller: observations and joint states in, velocity commands out.

    ``estimator`` is fresh for each throw (``reset`` takes one); ``check`` is the
    feasibility check (``check_interception``'s signature); ``warm_start(previous_plan,
    elapsed, x0, T)`` builds the next solve's guess (``shifted_guess``)."""

    def __init__(
        self,
        arm: ArmModel,
        config: LoopConfig,
        planners: Planners,
        check: Check,
        warm_start: WarmStart,
        dt: float = PHYSICS_DT,
    ):
        self.arm, self.config, self.planners = arm, config, planners
        self.check, self.warm_start, self.dt = check, warm_start, dt
        self.v_cmd_max = COMMAND_MARGIN * arm.qdot_max
        self.estimator: Estimator | None = None
        self.log = ControlLog()

    def reset(self, estimator: Estimator) -> None:
        """Start a new throw: a fresh estimator and log, the arm held at the start pose."""
        self.estimator, self.log = estimator, ControlLog()
        self.plan: MPCResult | None = None
        self.plan_t0 = 0.0
        self.q_hold = np.array(self.config.q_start, dtype=float)
        self.active = False  # decided, and worth trying
        self.decided = False
        self._step = 0
        self._next_cycle = self.config.window_samples - 1  # the first cycle comes with the decision

    def step(self, t_now: float, observation: np.ndarray, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """One physics step: take the observation, decide or re-plan when it is time, and
        return the velocity command for the next step."""
        assert self.estimator is not None, "reset(estimator) starts a throw"
        self.estimator.update(t_now, observation)
        if self._step == self._next_cycle:
            self._next_cycle += self.config.steps_per_solve
            if not self.decided:  # the observation window has just closed
                self._decide(t_now, q, qdot)
            if self.active and self.log.frozen_at is None:
                self._cycle(t_now, q, qdot)
        self._step += 1
        return self._command(t_now, q)

    # ---------------------------------------------------------------- decide
    def _predict(self, t_now: float) -> PredictedCrossing:
        assert self.estimator is not None
        crossing = self.estimator.predict(t_now)
        self.log.estimates.append(
            EstimateRecord(t_now, self.estimator.n_observations, crossing.t_cross, crossing.point)
        )
        return crossing

    def _decide(self, t_now: float, q: np.ndarray, qdot: np.ndarray) -> None:
        self.decided = True
        log = self.log
        log.decided_at, log.decision_state = t_now, np.concatenate([q, qdot])
        try:
            crossing = self._predict(t_now)
        except AlreadyCrossed as exc:
            log.feasibility = Feasibility(Reason.TOO_SOON, str(exc))
        except IndistinctVelocity as exc:
            log.feasibility = Feasibility(Reason.VY_UNCERTAIN, str(exc))
        except NoCrossing as exc:
            log.feasibility = Feasibility(Reason.NO_CROSSING, str(exc))
        except EstimationError as exc:
            log.feasibility = Feasibility(Reason.ESTIMATION_FAILED, str(exc))
        else:
            log.feasibility = self._judge(crossing, t_now, q, qdot)
        log.decision = log.feasibility
        self.active = log.feasibility.feasible

    def _judge(self, crossing: PredictedCrossing, t_now: float, q: np.ndarray, qdot: np.ndarray) -> Feasibility:
        """The decision on a predicted crossing: after the episode's end -> beyond_horizon;
        else the feasibility check, whose "no" stands only if every plausible crossing
        (``plausible_crossings``) agrees, and otherwise becomes crossing_uncertain."""
        cfg = self.config
        t_last = cfg.t_max_s - cfg.hold_after_s - cfg.crossing_slack_s
        if not crossing.t_cross <= t_last:
            return Feasibility(
                Reason.BEYOND_HORIZON,
                f"the crossing is predicted at t = {crossing.t_cross:.2f} s, after the latest this episode "
                f"can follow, {t_last:.2f} s (LoopConfig.t_max_s = {cfg.t_max_s} s)",
            )
        verdict = self._check(crossing, t_now, q, qdot)
        if verdict.feasible:
            return verdict
        for plausible in crossing.plausible_crossings(cfg.plausible_sigmas):
            if plausible.t_cross <= t_last and self._check(plausible, t_now, q, qdot).feasible:
                std = crossing.std
                assert std is not None
                return Feasibility(
                    Reason.CROSSING_UNCERTAIN,
                    f"the estimate is too uncertain to decide: crossing at t = {crossing.t_cross:.3f} "
                    f"+- {std[0]:.3f} s, (x, z) = ({crossing.point[0]:.3f} +- {std[1]:.3f}, "
                    f"{crossing.point[2]:.3f} +- {std[2]:.3f}) m; there the check says "
                    f"{verdict.reason.value} ({verdict.message}), but a crossing "
                    f"at most {cfg.plausible_sigmas:g} standard deviations away, at t = {plausible.t_cross:.3f} s, "
                    f"(x, z) = ({plausible.point[0]:.3f}, {plausible.point[2]:.3f}) m, would be feasible",
                )
        return verdict

    def _check(
        self, crossing: PredictedCrossing, t_now: float, q: np.ndarray, qdot: np.ndarray, ground: bool = True
    ) -> Feasibility:
        cfg = self.config
        return self.check(
            self.arm,
            q,
            qdot,
            crossing.xz,
            crossing.t_cross - t_now,
            cfg.mpc,
            cfg.failsafe_time_s,
            ball_radius=cfg.hit_radius,
            check_ground=ground,
        )

    # ---------------------------------------------------------------- re-plan
    def _cycle(self, t_now: float, q: np.ndarray, qdot: np.ndarray) -> None:
        cfg, log = self.config, self.log
        try:
            crossing = self._predict(t_now)
        except (EstimationError, NoCrossing, AlreadyCrossed):
            return  # keep following the last plan
        T_remain = crossing.t_cross - t_now
        if T_remain < cfg.failsafe_time_s:
            log.frozen_at = t_now
            return
        x0 = np.concatenate([q, qdot])
        if self.plan is not None:
            guess, warm = self.warm_start(self.plan, t_now - self.plan_t0, x0, T_remain), True
        else:
            assert log.decision is not None
            guess, warm = straight_line_guess(x0, log.decision.q_goal, T_remain, cfg.mpc.N), False

        def still_possible() -> Feasibility:
            return self._check(crossing, t_now, q, qdot, ground=False)

        outcome = replan(self.planners, x0, crossing.xz, T_remain, guess, self.plan, still_possible, cfg.hit_radius)
        for label, result in outcome.solves:
            log.solves.append(
                SolveRecord(
                    t_now,
                    T_remain,
                    crossing.t_cross,
                    crossing.xz,
                    result.success,
                    label + result.status,
                    result.iterations,
                    result.solve_time_s,
                    warm,
                )
            )
        if outcome.branch in (Branch.CLOSEST_APPROACH, Branch.ABANDON):
            log.best_effort_solves += 1
        if outcome.branch is Branch.ABANDON:
            assert outcome.verdict is not None
            log.feasibility = Feasibility(
                outcome.verdict.reason, f"re-predicted at t = {t_now:.3f} s: {outcome.verdict.message}"
            )
            log.abandoned_at, self.active = t_now, False
            self.plan, self.q_hold = None, q.copy()
        elif outcome.plan is not None:
            self.plan, self.plan_t0 = outcome.plan, t_now
            log.plans.append((t_now, outcome.plan))

    # ---------------------------------------------------------------- command
    def _command(self, t_now: float, q: np.ndarray) -> np.ndarray:
        """qdot_cmd = (q_plan(t + dt) - q) / dt (or towards the held pose), clipped."""
        if self.plan is not None:
            q_next = self.plan.position_at(t_now + self.dt - self.plan_t0)
        else:
            q_next = self.q_hold
        qdot_cmd = (q_next - q) / self.dt
        return np.minimum(np.maximum(qdot_cmd, -self.v_cmd_max), self.v_cmd_max)
