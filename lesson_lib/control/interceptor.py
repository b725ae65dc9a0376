"""The interceptor: decide, re-plan, command.  Lesson 06.

It is handed, every physics step, the time and the measured joint state (and, through
``observe``, each frame the camera delivers), and the motors then ask it for what they
follow: the velocity command (``velocity_command``) or the plan's reference
(``reference``, for torque motors).  It is built from the arm's model, an estimator and the
MPCs; it holds no simulator and no ball, so it cannot see the truth.  Its schedule:

* its decision rule (``LoopConfig.decision``, ``rules``) says when it looks at the estimate
  and what it decides: the write-up's rule watches for 0.15 s and decides once; the early
  rule looks at 20 Hz from the 5th observation;
* at 20 Hz once it goes: predict again from all observations so far, and re-plan
  (``replan``) with horizon T = t_cross - t_now, warm-started from the last plan; with a
  compute latency (``LoopConfig.latency``, ``latency``) the plan acts only later;
* between solves it follows the plan: qdot_cmd = (q_plan(t + dt) - q) / dt, the velocity that
  lands the joints on the plan's next point, clipped to 1.1 times the velocity limits;
* under 0.1 s to go the solver freezes and the last plan plays out; afterwards the arm
  holds the plan's final pose (a catching plan brakes first: its ``after``, lesson 11).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from enum import Enum
from typing import TYPE_CHECKING

import numpy as np

from lesson_lib.control.judging import Check, CrossingJudge
from lesson_lib.control.latency import NO_LATENCY, PlanQueue, PlanStart, late_plan_start
from lesson_lib.control.log import ControlLog, EstimateRecord, SolveRecord
from lesson_lib.control.replan import Branch, Planners, replan
from lesson_lib.core.ballistics import PHYSICS_DT, NoCrossing
from lesson_lib.core.dynamics import Reference
from lesson_lib.core.robot import ArmModel
from lesson_lib.estimation.batch import Estimator
from lesson_lib.estimation.crossing import PredictedCrossing
from lesson_lib.estimation.fit import AlreadyCrossed, EstimationError
from lesson_lib.mpc.feasibility import Feasibility
from lesson_lib.mpc.plans import MPCResult, straight_line_guess

if TYPE_CHECKING:
    from lesson_lib.loop.config import LoopConfig

WarmStart = Callable[[MPCResult, float, np.ndarray, float], np.ndarray]
Joints = np.ndarray | Sequence[float]  # a joint vector: an array, or the simulator's tuple of floats
COMMAND_MARGIN = 1.1  # commands may exceed the velocity limits by 10 %, to correct drift


def clipped_deadbeat(q_next: Sequence[float], q: Sequence[float], dt: float, v_max: Sequence[float]) -> list[float]:
    """The dead-beat velocity that lands each of the three joints on q_next after dt,
    clipped to +-v_max: qdot_j = min(max((q_next_j - q_j) / dt, -v_j), v_j), in plain floats
    joint by joint (NumPy on a 3-vector costs more than the arithmetic), each min and max
    written as the comparison the builtin makes (max(u, -v) is -v if -v > u else u)."""
    (n0, n1, n2), (q0, q1, q2), (v0, v1, v2) = q_next, q, v_max
    u0, u1, u2 = (n0 - q0) / dt, (n1 - q1) / dt, (n2 - q2) / dt
    u0 = -v0 if -v0 > u0 else u0
    u1 = -v1 if -v1 > u1 else u1
    u2 = -v2 if -v2 > u2 else u2
    return [v0 if v0 < u0 else u0, v1 if v1 < u1 else u1, v2 if v2 < u2 else u2]


class Phase(str, Enum):
    """Where the interceptor stands in a throw."""

    WATCHING = "watching"  # not decided; holding the pose, looking at the estimate when the rule says
    SHADOWING = "shadowing"  # not decided; the early rule moves the arm towards the likely crossings
    GOING = "going"  # committed: re-planning towards the crossing at every cycle
    STOPPED = "stopped"  # decided not to try, or gave up an attempt: holding the pose

    @property
    def decided(self) -> bool:
        return self in (Phase.GOING, Phase.STOPPED)


class Interceptor:
    """The controller: observations and joint states in, commands out.

    ``estimator`` is fresh for each throw (``reset`` takes one); ``check`` is the
    feasibility check (``check_interception``'s signature); ``warm_start(previous_plan,
    elapsed, x0, T)`` builds the next solve's guess (``shifted_guess``); ``plan_start``
    says where a late plan starts (``late_plan_start``, with latency compensation).  From
    ``config`` it takes its decision rule (``decision``) and its latency (``latency``)."""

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
        self.warm_start, self.dt, self.plan_start = warm_start, dt, plan_start
        self.rule, self.latency = config.decision, config.latency or NO_LATENCY
        self.judge = CrossingJudge(arm, config, check)
        self.v_cmd_max = COMMAND_MARGIN * arm.qdot_max
        self._v_cmd_max = self.v_cmd_max.tolist()
        self.estimator: Estimator | None = None
        self.log = ControlLog()

    def reset(self, estimator: Estimator, log: ControlLog | None = None) -> None:
        """Start a new throw: a fresh estimator and log (``log``: the one to write, such as
        the throw's ``Episode``), the arm held at the start pose."""
        self.estimator, self.log = estimator, ControlLog() if log is None else log
        self.plans = PlanQueue()
        self.last_solve_s = 0.0  # the last cycle's measured solve time (s), for a measured latency
        self.q_hold = np.array(self.config.q_start, dtype=float)
        self.phase = Phase.WATCHING
        self.q_goal: np.ndarray | None = None  # the check's joint goal, the first plan's guess
        self.step_index = 0
        self._next_look = self.rule.first_look(self.config)
        self._next_cycle = -1

    def observe(self, t: float, p: np.ndarray, cov: np.ndarray | None = None) -> None:
        """A frame for the estimator: position p (m) seen at time t (s), with its own
        covariance ``cov`` (m^2) when the sensor gives one (a stereo tracker)."""
        assert self.estimator is not None, "reset(estimator) starts a throw"
        if cov is None:  # the plain call: an estimator of the exercises takes (t, p)
            self.estimator.update(t, p)
        else:
            self.estimator.update(t, p, cov)

    def step(self, t_now: float, q: Joints, qdot: Joints) -> None:
        """One physics step: look at the estimate when the rule says, and re-plan when it is
        time.  The motors then ask for ``velocity_command`` or ``reference``.  (q, qdot) may
        be arrays or the simulator's plain tuples: they become arrays only at a look or a
        cycle, which most steps are not."""
        assert self.estimator is not None, "reset(estimator) starts a throw"
        if self.step_index == self._next_look and not self.phase.decided:  # the cheap test first: most steps
            if not self.rule.ready(self.estimator):
                self._next_look += 1  # look again at the next step (a slow camera)
            else:
                self._next_look += self.config.steps_per_solve
                self.rule.look(self, t_now, np.asarray(q, dtype=float), np.asarray(qdot, dtype=float))
                if self.phase is Phase.GOING and self._next_cycle < self.step_index:
                    self._next_cycle = self.step_index  # the first plan comes with the decision
        if self.step_index == self._next_cycle and self.phase is Phase.GOING and self.log.frozen_at is None:
            if self.plans.busy:  # the solver is still busy with the last plan (latency)
                self._next_cycle += 1
            else:
                self._next_cycle += self.config.steps_per_solve
                self.cycle(t_now, np.asarray(q, dtype=float), np.asarray(qdot, dtype=float))
        self.step_index += 1

    # ---------------------------------------------------------------- what the rules call
    def predict(self, t_now: float) -> PredictedCrossing:
        """The estimator's crossing now, written down in the log."""
        assert self.estimator is not None
        crossing = self.estimator.predict(t_now)
        self.log.estimates.append(
            EstimateRecord(t_now, self.estimator.n_observations, crossing.t_cross, crossing.point)
        )
        return crossing

    def settle(self, verdict: Feasibility, q: np.ndarray) -> None:
        """The decision is made: to try (a feasible verdict; a shadowing arm goes on from
        where it is) or to give up (the arm stops where it is)."""
        self.log.feasibility, self.log.decision = verdict, verdict
        if verdict.feasible:
            self.phase = Phase.GOING
            if self.plans.plan is None:
                self.q_goal = verdict.q_goal
        else:
            self.phase = Phase.STOPPED
            self.stop(q)

    def stop(self, q: np.ndarray) -> None:
        """Stop following plans and hold the pose q: an attempt is given up, a shadowing arm
        goes back to watching."""
        self.phase = Phase.STOPPED if self.phase.decided else Phase.WATCHING
        self.plans.clear()
        self.q_hold = q.copy()

    # ---------------------------------------------------------------- re-plan
    def cycle(self, t_now: float, q: np.ndarray, qdot: np.ndarray, target: PredictedCrossing | None = None) -> None:
        """One re-planning cycle towards the estimate's crossing (or ``target``, where a
        shadowing arm heads)."""
        cfg, log, latency = self.config, self.log, self.latency
        if target is not None:
            crossing = target
        else:
            try:
                crossing = self.predict(t_now)
            except (EstimationError, NoCrossing, AlreadyCrossed):
                return  # keep following the last plan
        T_remain = crossing.t_cross - t_now
        if T_remain < cfg.failsafe_time_s:
            log.frozen_at = t_now
            return
        if self.rule.on_cycle(self, crossing, t_now, q):
            return
        expected = latency.expected(self.last_solve_s)
        latest, latest_t0 = self.plans.latest()
        if latency.compensated and expected > 0.0:  # plan from the state predicted for when it acts
            t_plan, x0 = self.plan_start(latest, latest_t0, t_now, expected, q)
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
            return self.judge.verdict(crossing, t_now, q, qdot, ground=False)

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
            if self.phase.decided:  # an attempt given up; a shadowing arm only stops
                log.feasibility = Feasibility(
                    outcome.verdict.reason, f"re-predicted at t = {t_now:.3f} s: {outcome.verdict.message}"
                )
                log.abandoned_at = t_now
            self.stop(q)
        elif outcome.plan is not None:
            log.plans.append((t_now, outcome.plan))
            self.last_solve_s = sum(r.solve_time_s for _, r in outcome.solves)
            acts_at = latency.acts_at(t_now, self.last_solve_s)  # computed now, it acts from then
            self.plans.push(outcome.plan, latency.clock_start(t_plan, acts_at), acts_at, t_now)

    def _target_velocity(self, crossing: PredictedCrossing) -> np.ndarray | None:
        """The ball's in-plane velocity at the crossing, for a planner that meets the ball
        moving with it (``matches_velocity``: the catching MPC); None for the others."""
        if not getattr(self.planners.primary, "matches_velocity", False):
            return None
        v = crossing.velocity_xz
        if v is None:
            raise EstimationError("this estimator predicts no velocity at the crossing; the catching MPC needs one")
        return v

    # ---------------------------------------------------------------- command
    def velocity_command(self, t_now: float, q: np.ndarray) -> np.ndarray:
        """qdot_cmd = (q_plan(t + dt) - q) / dt (or towards the held pose), clipped.  A plan
        still being computed (latency) takes over once its time has come."""
        return np.array(self.velocity_floats(t_now, np.asarray(q, dtype=float).tolist()))

    def velocity_floats(self, t_now: float, q: Sequence[float]) -> list[float]:
        """``velocity_command`` from and to plain floats (the motors' per-step call, with the
        simulator's joint positions q as floats): joint by joint,
        min(max((q_next_j - q_j) / dt, -v_j), v_j), as NumPy would clip it."""
        plans, dt = self.plans, self.dt
        plans.take(t_now)
        if plans.plan is not None:
            plan, tau = self._piece(t_now + dt - plans.t0)
            q_next = plan.position_list(tau)
        else:
            q_next = self.q_hold.tolist()
        return clipped_deadbeat(q_next, q, dt, self._v_cmd_max)

    def reference(self, t_now: float) -> Reference:
        """The plan's (q, qdot, qddot) at t_now, for torque-controlled motors (a plan whose
        latency has passed takes over first).  Without a plan, or past its end, the
        reference is the pose to hold, at rest."""
        return Reference(*(np.array(v) for v in self.reference_floats(t_now)))

    def reference_floats(self, t_now: float) -> tuple[list[float], list[float], list[float]]:
        """``reference`` as three lists of plain floats (the torque motors' per-step call)."""
        self.plans.take(t_now)
        if self.plans.plan is None:
            return self.q_hold.tolist(), [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
        plan, tau = self._piece(t_now - self.plans.t0)
        if tau >= plan.T:
            return plan.X[-1, :3].tolist(), [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
        return plan.reference_floats(tau)

    def _piece(self, tau: float) -> tuple[MPCResult, float]:
        """The part of the plan being followed that holds time tau (s from its start): the
        plan itself, or once its T has passed its ``after`` (the catching MPC's braking),
        with the time into that part."""
        plan = self.plans.plan
        assert plan is not None
        while tau > plan.T and plan.after is not None:
            tau, plan = tau - plan.T, plan.after
        return plan, tau
