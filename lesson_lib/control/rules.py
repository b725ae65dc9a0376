"""The decision rules: when the interceptor looks at the estimate, and what it decides.  Lessons 06 and 09.

* ``WindowRule()``, the write-up's: watch for ``LoopConfig.observation_window_s``, then decide
  once, on the check of the predicted crossing (whose "no" stands only when every plausible
  crossing agrees);
* ``EarlyRule(commit, shadow)``: look at 20 Hz from the 5th observation; commit when the
  crossing is feasible and so are at least ``commit`` of its sampled crossings, give up when
  neither it nor any sample is, else keep looking, meanwhile moving towards it when at least
  ``shadow`` are.

A rule is a part of ``LoopConfig`` (``decision``); ``DECISION_RULES`` names them for the
command line.  Each says when it first looks (``first_look``), whether it can look yet
(``ready``), what it decides (``look``) and what it does at each re-planning cycle
(``on_cycle``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from lesson_lib.control.interceptor import Phase
from lesson_lib.core.ballistics import NoCrossing
from lesson_lib.estimation.batch import Estimator
from lesson_lib.estimation.crossing import PredictedCrossing
from lesson_lib.estimation.fit import MIN_OBSERVATIONS, STATE_DRAWS, AlreadyCrossed, EstimationError, IndistinctVelocity
from lesson_lib.mpc.feasibility import Feasibility, Reason

if TYPE_CHECKING:
    from lesson_lib.control.interceptor import Interceptor
    from lesson_lib.loop.config import LoopConfig

# the "no"s the early rule gives up on, once no sampled crossing says yes either
SURE_REASONS = (Reason.BELOW_GROUND, Reason.TOO_SOON, Reason.OUT_OF_REACH, Reason.NOT_IN_TIME, Reason.BEYOND_HORIZON)


@dataclass(frozen=True)
class WindowRule:
    """The write-up's rule: watch ``observation_window_s``, then decide once."""

    name = "window"

    def first_look(self, config: LoopConfig) -> int:
        """The physics step of the decision: the window's last (0.15 s x 240 Hz - 1 = 35)."""
        return config.window_samples - 1

    def ready(self, estimator: Estimator) -> bool:
        """The window has closed: decide, whatever the estimator holds."""
        return True

    def on_cycle(self, ctl: Interceptor, crossing: PredictedCrossing, t_now: float, q: np.ndarray) -> bool:
        """Nothing to add to a re-planning cycle (the ground was judged at the decision)."""
        return False

    def look(self, ctl: Interceptor, t_now: float, q: np.ndarray, qdot: np.ndarray) -> None:
        """The decision, once: the check of the predicted crossing (``CrossingJudge.judge``),
        or why there is none to check (already crossed, no crossing, a failed fit)."""
        log = ctl.log
        log.decided_at, log.decision_state = t_now, np.concatenate([q, qdot])
        try:
            crossing = ctl.predict(t_now)
        except AlreadyCrossed as exc:
            log.feasibility = Feasibility(Reason.TOO_SOON, str(exc))
        except IndistinctVelocity as exc:
            log.feasibility = Feasibility(Reason.VY_UNCERTAIN, str(exc))
        except NoCrossing as exc:
            log.feasibility = Feasibility(Reason.NO_CROSSING, str(exc))
        except EstimationError as exc:
            log.feasibility = Feasibility(Reason.ESTIMATION_FAILED, str(exc))
        else:
            log.feasibility = ctl.judge.judge(crossing, t_now, q, qdot)
        log.decision = log.feasibility
        ctl.phase = Phase.GOING if log.feasibility.feasible else Phase.STOPPED
        ctl.q_goal = log.feasibility.q_goal


@dataclass(frozen=True)
class EarlyRule:
    """Decide as soon as the uncertainty allows: commit when P(feasible) >= ``commit``,
    shadow the likely crossings when it is >= ``shadow`` (shares of 16 sampled crossings)."""

    commit: float = 0.9
    shadow: float = 0.15
    name = "early"

    def __post_init__(self) -> None:
        for field_name in ("commit", "shadow"):
            value = getattr(self, field_name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or not 0.0 <= value <= 1.0:
                raise ValueError(f"EarlyRule.{field_name} must be a share between 0 and 1, got {value!r}")

    def first_look(self, config: LoopConfig) -> int:
        """The physics step of the first look: that of the 5th observation (index 4)."""
        return MIN_OBSERVATIONS - 1

    def ready(self, estimator: Estimator) -> bool:
        """A fit needs 5 observations: with a slow camera the first look waits for the 5th frame."""
        return estimator.n_observations >= MIN_OBSERVATIONS

    def on_cycle(self, ctl: Interceptor, crossing: PredictedCrossing, t_now: float, q: np.ndarray) -> bool:
        """Committed on fewer observations than the write-up, it judges the ground at every
        cycle: a re-predicted crossing surely under the ground stops the arm (True)."""
        if not ctl.judge.surely_below_ground(crossing):
            return False
        if ctl.phase.decided:
            ctl.log.feasibility = Feasibility(
                Reason.BELOW_GROUND,
                f"re-predicted at t = {t_now:.3f} s: the ball reaches the plane at z = {crossing.point[2]:.3f} m, "
                f"surely under the ground (committed early, on fewer observations)",
            )
            ctl.log.abandoned_at = t_now
        ctl.stop(q)
        return True

    def look(self, ctl: Interceptor, t_now: float, q: np.ndarray, qdot: np.ndarray) -> None:
        """The early policy, at each look (20 Hz from the 5th observation).  With P the share
        of 16 trajectories drawn from the estimate (``PredictedCrossing.samples``) whose
        crossing is feasible:
        commit when the predicted crossing is feasible and P >= ``commit``; give
        up when it is not, for a physical reason, no sample is feasible either (P ~ 0), and
        it has watched at least as long as the write-up (``observation_window_s``: a "no"
        from a handful of observations is too often wrong); else hold off and look again."""
        cfg, log = ctl.config, ctl.log
        log.decided_at, log.decision_state = t_now, np.concatenate([q, qdot])
        try:
            crossing = ctl.predict(t_now)
        except AlreadyCrossed as exc:
            return ctl.settle(Feasibility(Reason.TOO_SOON, str(exc)), q)
        except IndistinctVelocity as exc:
            log.feasibility = Feasibility(Reason.VY_UNCERTAIN, f"holding off: {exc}")
            return
        except (NoCrossing, EstimationError) as exc:  # few observations can point anywhere: look again
            reason = Reason.NO_CROSSING if isinstance(exc, NoCrossing) else Reason.ESTIMATION_FAILED
            log.feasibility = Feasibility(reason, f"holding off at t = {t_now:.3f} s: {exc}")
            return
        t_last = ctl.judge.latest_crossing()
        verdict: Feasibility | None = None

        def mean_verdict() -> Feasibility:  # the predicted crossing's own check, only when the rule needs it
            return ctl.judge.beyond_horizon(crossing) or ctl.judge.verdict(crossing, t_now, q, qdot)

        feasible, share = ctl.judge.feasible_samples(crossing, t_now, q, qdot, t_last)
        if crossing.cov is None:  # an estimator without uncertainty: the crossing's verdict is all there is
            verdict = mean_verdict()
            share = float(verdict.feasible)
        if share >= self.commit:
            verdict = verdict or mean_verdict()
            if verdict.feasible:
                return ctl.settle(
                    Feasibility(
                        verdict.reason,
                        f"committed at t = {t_now:.3f} s (P(feasible) ~ {share:.2f}): {verdict.message}",
                        verdict.q_goal,
                    ),
                    q,
                )
        watched_enough = ctl.step_index >= cfg.window_samples - 1  # as long as the write-up watches
        if not feasible and watched_enough:
            verdict = verdict or mean_verdict()
            if not verdict.feasible and verdict.reason in SURE_REASONS:
                return ctl.settle(verdict, q)
        about_mean = f", whose mean crossing is {verdict.reason.value}" if verdict is not None else ""
        log.feasibility = Feasibility(
            Reason.CROSSING_UNCERTAIN,
            f"held off (last look at t = {t_now:.3f} s): P(feasible) ~ {share:.2f} from "
            f"{len(STATE_DRAWS)} sampled trajectories{about_mean}",
        )
        if feasible and share >= self.shadow:  # likely enough: move towards the likely crossings
            target, goal = ctl.judge.shadow_target(feasible, t_now, q, qdot)
            if ctl.plans.plan is None:
                ctl.q_goal = goal
            ctl.phase = Phase.SHADOWING
            if not ctl.plans.busy:  # unless the solver is still busy with the last plan
                ctl.cycle(t_now, q, qdot, target)
        elif ctl.phase is Phase.SHADOWING:
            ctl.stop(q)


DecisionRule = WindowRule | EarlyRule
DECISION_RULES: dict[str, type[WindowRule] | type[EarlyRule]] = {"window": WindowRule, "early": EarlyRule}
