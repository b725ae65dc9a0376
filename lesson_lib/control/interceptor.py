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
  holds the plan's final pose (a catching plan brakes first: its ``after``, lesson 11).

Torque-controlled motors (lesson 10) take ``reference(t)`` instead of the velocity command:
the plan's position, velocity and acceleration now, which ``motors.TorqueController``
turns into torques.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from lesson_lib.control.latency import PlanStart, late_plan_start
from lesson_lib.control.log import ControlLog, EstimateRecord, SolveRecord
from lesson_lib.control.replan import Branch, Planners, replan
from lesson_lib.core.ballistics import PHYSICS_DT, NoCrossing
from lesson_lib.core.dynamics import Reference
from lesson_lib.core.robot import ArmModel
from lesson_lib.estimation.batch import (
    MIN_OBSERVATIONS,
    STATE_DRAWS,
    AlreadyCrossed,
    EstimationError,
    Estimator,
    IndistinctVelocity,
    PredictedCrossing,
)
from lesson_lib.mpc.feasibility import COARSE_SLIDER_GRIDS, Feasibility, Reason, check_interception, feasible_many
from lesson_lib.mpc.plans import MPCResult, straight_line_guess

if TYPE_CHECKING:
    from lesson_lib.loop.config import LoopConfig

Check = Callable[..., Feasibility]
WarmStart = Callable[[MPCResult, float, np.ndarray, float], np.ndarray]
COMMAND_MARGIN = 1.1  # commands may exceed the velocity limits by 10 %, to correct drift
# the "no"s the early rule gives up on, once no sampled crossing says yes either
SURE_REASONS = (Reason.BELOW_GROUND, Reason.TOO_SOON, Reason.OUT_OF_REACH, Reason.NOT_IN_TIME, Reason.BEYOND_HORIZON)


class Interceptor:
    """The controller: observations and joint states in, velocity commands out.

    ``estimator`` is fresh for each throw (``reset`` takes one); ``check`` is the
    feasibility check (``check_interception``'s signature); ``warm_start(previous_plan,
    elapsed, x0, T)`` builds the next solve's guess (``shifted_guess``); ``plan_start``
    says where a late plan starts (``late_plan_start``, with latency compensation)."""

    def __init__(
        self,
        arm: ArmModel,
        config: LoopConfig,
        planners: Planners,
        check: Check,
        warm_start: WarmStart,
        dt: float = PHYSICS_DT,
        plan_start: PlanStart = late_plan_start,
    ):
        self.arm, self.config, self.planners = arm, config, planners
        self.check, self.warm_start, self.dt, self.plan_start = check, warm_start, dt, plan_start
        self.v_cmd_max = COMMAND_MARGIN * arm.qdot_max
        self.estimator: Estimator | None = None
        self.log = ControlLog()

    def reset(self, estimator: Estimator) -> None:
        """Start a new throw: a fresh estimator and log, the arm held at the start pose."""
        self.estimator, self.log = estimator, ControlLog()
        self.plan: MPCResult | None = None
        self.plan_t0 = 0.0
        self.pending: tuple[MPCResult, float, float] | None = None  # (plan, its start, when it acts)
        self._measured_latency = 0.0
        self.q_hold = np.array(self.config.q_start, dtype=float)
        self.last_reference = Reference(self.q_hold.copy(), np.zeros(3), np.zeros(3))
        self.active = False  # following plans (committed, or shadowing a likely crossing)
        self.decided = False  # committed to try, or given up
        self.shadowing = False  # the early policy: moving towards a likely crossing, not yet committed
        self.q_goal: np.ndarray | None = None  # the check's joint goal, the first plan's guess
        self._step = 0
        early = self.config.decision == "early"
        # the first look at the estimate: at the end of the window, or with the 5th observation
        self._next_look = MIN_OBSERVATIONS - 1 if early else self.config.window_samples - 1
        self._next_cycle = -1

    def observe(self, t: float, p: np.ndarray) -> None:
        """A frame for the estimator: position p (m) seen at time t (s)."""
        assert self.estimator is not None, "reset(estimator) starts a throw"
        self.estimator.update(t, p)

    def step(self, t_now: float, observation: np.ndarray | None, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """One physics step: take the observation (seen now; None when the frames come
        through ``observe`` instead), decide or re-plan when it is time, and return the
        velocity command for the next step (with torque motors: the reference's velocity,
        the reference itself left in ``last_reference`` for the motor controller)."""
        assert self.estimator is not None, "reset(estimator) starts a throw"
        if observation is not None:
            self.estimator.update(t_now, observation)
        if (
            not self.decided
            and self._step == self._next_look
            and self.config.decision == "early"
            and self.estimator.n_observations < MIN_OBSERVATIONS
        ):
            self._next_look += 1  # the early rule waits for its 5th frame (a slow camera)
        elif not self.decided and self._step == self._next_look:
            self._next_look += self.config.steps_per_solve
            if self.config.decision == "early":
                self._look(t_now, q, qdot)
            else:  # the observation window has just closed
                self._decide(t_now, q, qdot)
            if self.active and not self.shadowing and self._next_cycle < self._step:
                self._next_cycle = self._step  # the first plan comes with the decision
        if self.active and not self.shadowing and self.log.frozen_at is None and self._step == self._next_cycle:
            if self.pending is not None:  # the solver is still busy with the last plan (latency)
                self._next_cycle += 1
            else:
                self._next_cycle += self.config.steps_per_solve
                self._cycle(t_now, q, qdot)
        self._step += 1
        if self.config.motors == "torque":  # the motors track the reference; no velocity command is sent
            self._take_pending(t_now)
            self.last_reference = self.reference(t_now)
            return self.last_reference.qdot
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
        self.active, self.q_goal = log.feasibility.feasible, log.feasibility.q_goal

    def _look(self, t_now: float, q: np.ndarray, qdot: np.ndarray) -> None:
        """The early policy, at each look (20 Hz from the 5th observation).  With P the share
        of 16 trajectories drawn from the estimate (``PredictedCrossing.samples``) whose
        crossing is feasible:
        commit when the predicted crossing is feasible and P >= ``commit_probability``; give
        up when it is not, for a physical reason, no sample is feasible either (P ~ 0), and
        it has watched at least as long as the write-up (``observation_window_s``: a "no"
        from a handful of observations is too often wrong); else hold off and look again."""
        cfg, log = self.config, self.log
        log.decided_at, log.decision_state = t_now, np.concatenate([q, qdot])
        try:
            crossing = self._predict(t_now)
        except AlreadyCrossed as exc:
            return self._settle(Feasibility(Reason.TOO_SOON, str(exc)), q)
        except IndistinctVelocity as exc:
            log.feasibility = Feasibility(Reason.VY_UNCERTAIN, f"holding off: {exc}")
            return
        except (NoCrossing, EstimationError) as exc:  # few observations can point anywhere: look again
            reason = Reason.NO_CROSSING if isinstance(exc, NoCrossing) else Reason.ESTIMATION_FAILED
            log.feasibility = Feasibility(reason, f"holding off at t = {t_now:.3f} s: {exc}")
            return
        t_last = self._latest_crossing()
        verdict: Feasibility | None = None

        def mean_verdict() -> Feasibility:  # the predicted crossing's own check, only when the rule needs it
            return self._beyond_horizon(crossing) or self._check(crossing, t_now, q, qdot)

        feasible, share = self._feasible_samples(crossing, t_now, q, qdot, t_last)
        if crossing.cov is None:  # an estimator without uncertainty: the crossing's verdict is all there is
            verdict = mean_verdict()
            share = float(verdict.feasible)
        if share >= cfg.commit_probability:
            verdict = verdict or mean_verdict()
            if verdict.feasible:
                return self._settle(
                    Feasibility(
                        verdict.reason,
                        f"committed at t = {t_now:.3f} s (P(feasible) ~ {share:.2f}): {verdict.message}",
                        verdict.q_goal,
                    ),
                    q,
                )
        watched_enough = self._step >= cfg.window_samples - 1  # as long as the write-up watches
        if not feasible and watched_enough:
            verdict = verdict or mean_verdict()
            if not verdict.feasible and verdict.reason in SURE_REASONS:
                return self._settle(verdict, q)
        about_mean = f", whose mean crossing is {verdict.reason.value}" if verdict is not None else ""
        log.feasibility = Feasibility(
            Reason.CROSSING_UNCERTAIN,
            f"held off (last look at t = {t_now:.3f} s): P(feasible) ~ {share:.2f} from "
            f"{len(STATE_DRAWS)} sampled trajectories{about_mean}",
        )
        if feasible and share >= cfg.shadow_probability:  # likely enough: move towards the likely crossings
            target, goal = self._shadow_target(feasible, t_now, q, qdot)
            if self.plan is None:
                self.q_goal = goal
            self.active = self.shadowing = True
            if self.pending is None:  # unless the solver is still busy with the last plan
                self._cycle(t_now, q, qdot, target)
        elif self.shadowing:
            self._stop(q)

    def _feasible_samples(
        self,
        crossing: PredictedCrossing,
        t_now: float,
        q: np.ndarray,
        qdot: np.ndarray,
        t_last: float,
    ) -> tuple[list[PredictedCrossing], float]:
        """The feasible ones among the crossing's 16 samples (all checked at once,
        ``feasibility.feasible_many``, on the coarse slider grid), and their share P (0 when
        there are none, as without a covariance)."""
        samples = [c for c in crossing.samples() if c is not None]
        ok = self._feasible_among(samples, t_now, q, qdot, t_last)
        feasible = [c for c, good in zip(samples, ok, strict=True) if good]
        return feasible, len(feasible) / len(STATE_DRAWS)

    def _feasible_among(
        self, crossings: list[PredictedCrossing], t_now: float, q: np.ndarray, qdot: np.ndarray, t_last: float
    ) -> np.ndarray:
        """Which of these crossings the arm could meet from (q, qdot) at t_now, all checked at
        once (``feasibility.feasible_many`` on the coarse slider grid: the verdicts of
        ``check_interception``); a crossing after ``t_last`` counts as not."""
        ok = np.zeros(len(crossings), dtype=bool)
        idx = [i for i, c in enumerate(crossings) if c.t_cross <= t_last]
        if idx:
            cfg = self.config
            ok[idx] = feasible_many(
                self.arm,
                q,
                qdot,
                np.array([crossings[i].xz for i in idx]),
                np.array([crossings[i].t_cross - t_now for i in idx]),
                cfg.mpc,
                cfg.failsafe_time_s,
                cfg.hit_radius,
                COARSE_SLIDER_GRIDS,
            )
        return ok

    def _shadow_target(
        self, feasible: list[PredictedCrossing], t_now: float, q: np.ndarray, qdot: np.ndarray
    ) -> tuple[PredictedCrossing, np.ndarray | None]:
        """Where a shadowing arm heads: the feasible sample nearest to the feasible samples'
        mean crossing (t, x, z), and the check's joint goal there."""
        pts = np.array([[c.t_cross, c.point[0], c.point[2]] for c in feasible])
        centre = pts.mean(axis=0)
        target = feasible[int(np.argmin(np.sum((pts - centre) ** 2, axis=1)))]
        return target, self._check(target, t_now, q, qdot, coarse=True).q_goal

    def _surely_below_ground(self, crossing: PredictedCrossing) -> bool:
        """The crossing is under one ball radius above the ground, by ``plausible_sigmas``
        standard deviations (the early policy commits before the write-up judges the ground)."""
        if crossing.point[2] >= self.config.hit_radius:  # above it already: no spread can put it under
            return False
        std = crossing.std
        z_std = 0.0 if std is None else float(std[2])
        return crossing.point[2] + self.config.plausible_sigmas * z_std < self.config.hit_radius

    def _settle(self, verdict: Feasibility, q: np.ndarray) -> None:
        """The decision is made: to try (a feasible verdict; a shadowing arm goes on from
        where it is) or to give up (the arm stops where it is)."""
        self.decided, self.log.feasibility, self.log.decision = True, verdict, verdict
        self.shadowing = False
        if verdict.feasible:
            self.active = True
            if self.plan is None:
                self.q_goal = verdict.q_goal
        else:
            self._stop(q)

    def _stop(self, q: np.ndarray) -> None:
        """Stop following plans and hold the pose q."""
        self.active = self.shadowing = False
        self.plan, self.pending, self.q_hold = None, None, q.copy()

    def _judge(self, crossing: PredictedCrossing, t_now: float, q: np.ndarray, qdot: np.ndarray) -> Feasibility:
        """The decision on a predicted crossing: after the episode's end -> beyond_horizon;
        else the feasibility check, whose "no" stands only if every plausible crossing
        (``plausible_crossings``) agrees, and otherwise becomes crossing_uncertain."""
        cfg = self.config
        t_last = self._latest_crossing()
        late = self._beyond_horizon(crossing)
        if late is not None:
            return late
        verdict = self._check(crossing, t_now, q, qdot)
        if verdict.feasible:
            return verdict
        plausible_crossings = crossing.plausible_crossings(cfg.plausible_sigmas)
        ok = self._feasible_among(plausible_crossings, t_now, q, qdot, t_last)
        if ok.any():
            plausible = plausible_crossings[int(np.argmax(ok))]  # the nearest that would pass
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

    def _latest_crossing(self) -> float:
        """The latest crossing time an episode can follow: t_max - hold - slack (s)."""
        cfg = self.config
        return cfg.t_max_s - cfg.hold_after_s - cfg.crossing_slack_s

    def _beyond_horizon(self, crossing: PredictedCrossing) -> Feasibility | None:
        """beyond_horizon if the crossing comes after ``_latest_crossing``, else None."""
        t_last = self._latest_crossing()
        if crossing.t_cross <= t_last:
            return None
        return Feasibility(
            Reason.BEYOND_HORIZON,
            f"the crossing is predicted at t = {crossing.t_cross:.2f} s, after the latest this episode "
            f"can follow, {t_last:.2f} s (LoopConfig.t_max_s = {self.config.t_max_s} s)",
        )

    def _check(
        self,
        crossing: PredictedCrossing,
        t_now: float,
        q: np.ndarray,
        qdot: np.ndarray,
        ground: bool = True,
        coarse: bool = False,
    ) -> Feasibility:
        """The feasibility check on a crossing, from (q, qdot) at t_now.  ``coarse``: for the
        plausible crossings around the estimate, the course's own check on coarse slider
        grids (``COARSE_SLIDER_GRIDS``: a doubt needs no millimetre)."""
        cfg = self.config
        check, extra = (check_interception, {"grids": COARSE_SLIDER_GRIDS}) if coarse else (self.check, {})
        return check(
            self.arm,
            q,
            qdot,
            crossing.xz,
            crossing.t_cross - t_now,
            cfg.mpc,
            cfg.failsafe_time_s,
            ball_radius=cfg.hit_radius,
            check_ground=ground,
            **extra,
        )

    # ---------------------------------------------------------------- re-plan
    def _cycle(self, t_now: float, q: np.ndarray, qdot: np.ndarray, target: PredictedCrossing | None = None) -> None:
        """One re-planning cycle towards the estimate's crossing (or ``target``, where a
        shadowing arm heads)."""
        cfg, log = self.config, self.log
        if target is not None:
            crossing = target
        else:
            try:
                crossing = self._predict(t_now)
            except (EstimationError, NoCrossing, AlreadyCrossed):
                return  # keep following the last plan
        T_remain = crossing.t_cross - t_now
        if T_remain < cfg.failsafe_time_s:
            log.frozen_at = t_now
            return
        if cfg.decision == "early" and self._surely_below_ground(crossing):
            if self.decided:
                log.feasibility = Feasibility(
                    Reason.BELOW_GROUND,
                    f"re-predicted at t = {t_now:.3f} s: the ball reaches the plane at z = {crossing.point[2]:.3f} m, "
                    f"surely under the ground (committed early, on fewer observations)",
                )
                log.abandoned_at = t_now
            self._stop(q)
            return
        latency = self._expected_latency()
        latest, latest_t0 = (
            (self.pending[0], self.pending[1]) if self.pending is not None else (self.plan, self.plan_t0)
        )
        if cfg.latency_compensation and latency > 0.0:  # plan from the state predicted for when it acts
            t_plan, x0 = self.plan_start(latest, latest_t0, t_now, latency, q)
            T_remain = crossing.t_cross - t_plan
            if T_remain < cfg.failsafe_time_s:
                log.frozen_at = t_now
                return
        else:
            t_plan, x0 = t_now, np.concatenate([q, qdot])
        if latest is not None:
            guess, warm = self.warm_start(latest, t_plan - latest_t0, x0, T_remain), True
        else:
            assert self.q_goal is not None
            guess, warm = straight_line_guess(x0, self.q_goal, T_remain, cfg.mpc.N), False

        def still_possible() -> Feasibility:
            return self._check(crossing, t_now, q, qdot, ground=False)

        outcome = replan(
            self.planners,
            x0,
            crossing.xz,
            T_remain,
            guess,
            latest,
            still_possible,
            cfg.hit_radius,
            self._target_velocity(crossing),
        )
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
            if self.decided:  # an attempt given up; a shadowing arm only stops
                log.feasibility = Feasibility(
                    outcome.verdict.reason, f"re-predicted at t = {t_now:.3f} s: {outcome.verdict.message}"
                )
                log.abandoned_at = t_now
            self._stop(q)
        elif outcome.plan is not None:
            log.plans.append((t_now, outcome.plan))
            self._measured_latency = sum(r.solve_time_s for _, r in outcome.solves)
            acts_at = t_now + cfg.latency_s + (self._measured_latency if cfg.latency_from_solve else 0.0)
            if acts_at > t_now:  # computed now, it acts from then (``_command`` switches to it)
                # its clock starts where it was planned from, unless the controller naively
                # plays it from its first node when it arrives
                self.pending = (outcome.plan, acts_at if cfg.late_plan_from_start else t_plan, acts_at)
            else:
                self.plan, self.plan_t0 = outcome.plan, t_now

    def _target_velocity(self, crossing: PredictedCrossing) -> np.ndarray | None:
        """The ball's in-plane velocity at the crossing, when the arm catches with the
        catching MPC (None otherwise: the interception MPC takes no velocity)."""
        if not (self.config.catching and self.config.catch_matching != "off"):
            return None
        v = crossing.velocity_xz
        if v is None:
            raise EstimationError("this estimator predicts no velocity at the crossing; the catching MPC needs one")
        return v

    # ---------------------------------------------------------------- command
    def _expected_latency(self) -> float:
        """The compute latency the next plan should expect (s): the fixed ``latency_s``, plus
        the last cycle's measured solve time when ``latency_from_solve``."""
        cfg = self.config
        return cfg.latency_s + (self._measured_latency if cfg.latency_from_solve else 0.0)

    def _command(self, t_now: float, q: np.ndarray) -> np.ndarray:
        """qdot_cmd = (q_plan(t + dt) - q) / dt (or towards the held pose), clipped.  A plan
        still being computed (latency) takes over once its time has come."""
        self._take_pending(t_now)
        if self.plan is not None:
            plan, tau = self._piece(t_now + self.dt - self.plan_t0)
            q_next = plan.position_at(tau)
        else:
            q_next = self.q_hold
        qdot_cmd = (q_next - q) / self.dt
        return np.minimum(np.maximum(qdot_cmd, -self.v_cmd_max), self.v_cmd_max)

    def _take_pending(self, t_now: float) -> None:
        """Switch to the plan still being computed (latency) once its time has come."""
        if self.pending is not None and t_now >= self.pending[2] - 1e-12:
            self.plan, self.plan_t0, _ = self.pending
            self.pending = None

    def reference(self, t_now: float) -> Reference:
        """The plan's (q, qdot, qddot) at t_now, for torque-controlled motors (call it after
        ``step``, which switches to a plan whose latency has passed).  Without a plan, or past
        its end, the reference is the pose to hold, at rest."""
        if self.plan is None:
            return Reference(self.q_hold.copy(), np.zeros(3), np.zeros(3))
        plan, tau = self._piece(t_now - self.plan_t0)
        if tau >= plan.T:
            return Reference(plan.X[-1, :3].copy(), np.zeros(3), np.zeros(3))
        return Reference(*plan.reference_at(tau))

    def _piece(self, tau: float) -> tuple[MPCResult, float]:
        """The part of the plan being followed that holds time tau (s from its start): the
        plan itself, or once its T has passed its ``after`` (the catching MPC's braking),
        with the time into that part."""
        assert self.plan is not None
        plan = self.plan
        while tau > plan.T and plan.after is not None:
            tau, plan = tau - plan.T, plan.after
        return plan, tau
