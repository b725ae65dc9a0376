"""The receding-horizon interception loop and its Episode record.  Lesson 06.

The schedule (the only place that knows it):

* physics at 240 Hz; every step the ball is observed with 5 mm Gaussian noise per axis;
* for the first 0.15 s the arm only watches; then the trajectory is fitted, the crossing
  predicted and the feasibility check decides whether to try;
* at 20 Hz: re-fit on all observations so far, read the joint state, re-check that the
  new predicted crossing is reachable in time, and re-solve the fixed-time MPC with horizon
  T = t_cross - t_now, warm-started from the last plan.  When the better estimate has made
  the exact interception impossible (the arm set off for an earlier, noisier prediction),
  a closest-approach MPC gets as near as the limits allow; if even that stays farther than
  the ball's radius, the attempt is abandoned and the arm stops;
* between solves the plan is followed: each step the motors get the velocity that lands
  the joints on the plan's next point, qdot_cmd = (q_plan(t + dt) - q) / dt;
* under 0.1 s to go the solver freezes and the last plan plays out; afterwards the arm
  holds the plan's final pose.

The MPC's target comes only from the estimate, never from the simulator's ball.  The miss
is measured against the simulator: the distance, in the arm's plane, between the end
effector and the ball at the instant the ball really crosses the plane, interpolated
between the two physics steps that bracket it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, Callable

import numpy as np

from .ballistics import PHYSICS_DT, BallState, NoCrossing
from .estimation import OBSERVATION_SIGMA, EstimationError, PredictedCrossing, fit_trajectory, predict_crossing
from .feasibility import BALL_RADIUS, FAILSAFE_TIME, Feasibility, Reason, check_interception
from .mpc import DEFAULT_BACKEND, FixedTimeMPC, MPCConfig, MPCResult, shifted_guess, straight_line_guess
from .robot import ArmModel, load_arm
from .sim import World

Observer = Callable[[np.ndarray, np.random.Generator], np.ndarray]


def gaussian_observer(sigma: float = OBSERVATION_SIGMA) -> Observer:
    """A sensor that reports the true position plus N(0, sigma^2) noise on each axis."""
    def observe(p_true: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return p_true + rng.normal(0.0, sigma, size=3)
    return observe


@dataclass(frozen=True)
class LoopConfig:
    """The loop's schedule and set-up."""

    observation_window_s: float = 0.15
    solve_rate_hz: float = 20.0
    failsafe_time_s: float = FAILSAFE_TIME
    noise_sigma: float = OBSERVATION_SIGMA
    gravity_prior_std: float | None = 0.05
    q_start: tuple[float, float, float] = (0.0, 1.2, -1.8)
    hit_radius: float = BALL_RADIUS
    hold_after_s: float = 0.1
    t_max_s: float = 4.0
    mpc: MPCConfig = MPCConfig()
    backend: str = DEFAULT_BACKEND
    fallback_backend: str | None = "fatrop"

    @property
    def steps_per_solve(self) -> int:
        return max(1, round(1.0 / (self.solve_rate_hz * PHYSICS_DT)))

    @property
    def window_samples(self) -> int:
        return max(1, round(self.observation_window_s / PHYSICS_DT))


class Outcome(str, Enum):
    INTERCEPTED = "intercepted"
    MISSED = "missed"
    SKIPPED = "skipped"
    ABANDONED = "abandoned"
    ERROR = "error"


@dataclass(frozen=True)
class SolveRecord:
    """One MPC cycle: when, with what horizon and target, and how the solve went."""

    t: float
    T_remain: float
    t_cross: float
    target_xz: np.ndarray
    success: bool
    status: str
    iterations: int
    solve_time_s: float
    warm: bool


@dataclass(frozen=True)
class EstimateRecord:
    t: float
    n_observations: int
    t_cross: float
    point: np.ndarray


@dataclass(frozen=True)
class TrueCrossing:
    """The ball's real crossing of the plane and where the end effector was then."""

    t: float
    ball: np.ndarray
    ee: np.ndarray
    q: np.ndarray

    @property
    def miss(self) -> float:
        """In-plane distance between end effector and ball: |(x, z)_ee - (x, z)_ball|."""
        return float(np.linalg.norm(self.ee[[0, 2]] - self.ball[[0, 2]]))


@dataclass
class Episode:
    """Everything one throw produced: time series, estimates, plans, solves and outcome."""

    throw: BallState
    seed: int
    config: LoopConfig
    t: list[float] = field(default_factory=list)
    q: list[np.ndarray] = field(default_factory=list)
    qdot: list[np.ndarray] = field(default_factory=list)
    qdot_cmd: list[np.ndarray] = field(default_factory=list)
    ee: list[np.ndarray] = field(default_factory=list)
    ball: list[np.ndarray] = field(default_factory=list)
    obs_t: list[float] = field(default_factory=list)
    obs_p: list[np.ndarray] = field(default_factory=list)
    n_dropped_observations: int = 0
    estimates: list[EstimateRecord] = field(default_factory=list)
    plans: list[tuple[float, MPCResult]] = field(default_factory=list)
    solves: list[SolveRecord] = field(default_factory=list)
    decision: Feasibility | None = None
    feasibility: Feasibility | None = None
    frozen_at: float | None = None
    abandoned_at: float | None = None
    best_effort_solves: int = 0
    outcome: Outcome = Outcome.ERROR
    reason: str = ""
    message: str = ""
    crossing: TrueCrossing | None = None

    # ------------------------------------------------------------- derived
    @property
    def miss_m(self) -> float:
        return self.crossing.miss if self.crossing is not None else math.nan

    @property
    def predicted(self) -> EstimateRecord | None:
        """The prediction the arm went for: that of the last successful solve (else the
        latest one made)."""
        if self.plans:
            t_plan = self.plans[-1][0]
            return next(e for e in reversed(self.estimates) if e.t == t_plan)
        return self.estimates[-1] if self.estimates else None

    @property
    def predicted_feasible(self) -> bool:
        """Whether the check at the end of the observation window decided to try."""
        return self.decision is not None and self.decision.feasible

    @property
    def solve_times_ms(self) -> list[float]:
        return [1e3 * s.solve_time_s for s in self.solves]

    def arrays(self) -> dict[str, np.ndarray]:
        """The time series as arrays, for plotting."""
        return {name: np.asarray(getattr(self, name)) for name in
                ("t", "q", "qdot", "qdot_cmd", "ee", "ball", "obs_t", "obs_p")}

    def to_record(self) -> dict[str, Any]:
        """A JSON-ready summary of the throw (world coordinates, metres, seconds)."""
        c, pred = self.crossing, self.predicted
        return {
            "seed": self.seed,
            "p0": self.throw.p.tolist(), "v0": self.throw.v.tolist(),
            "predicted_feasible": self.predicted_feasible,
            "outcome": self.outcome.value, "reason": self.reason, "message": self.message,
            "miss_m": None if c is None else c.miss,
            "t_cross_true": None if c is None else c.t,
            "ball_at_crossing": None if c is None else c.ball.tolist(),
            "ee_at_crossing": None if c is None else c.ee.tolist(),
            "q_at_crossing": None if c is None else c.q.tolist(),
            "t_cross_predicted": None if pred is None else pred.t_cross,
            "crossing_predicted": None if pred is None else pred.point.tolist(),
            "abandoned_at": self.abandoned_at,
            "best_effort_solves": self.best_effort_solves,
            "n_solves": len(self.solves),
            "n_failed_solves": sum(not s.success for s in self.solves),
            "solve_ms": self.solve_times_ms,
            "solve_iterations": [s.iterations for s in self.solves],
        }


class InterceptionLoop:
    """Owns a PyBullet world and an MPC, built once and reused for many throws."""

    def __init__(self, arm: ArmModel | None = None, config: LoopConfig = LoopConfig(),
                 observer: Observer | None = None, fit: Callable[..., Any] = fit_trajectory,
                 check: Callable[..., Feasibility] = check_interception,
                 warm_start: Callable[..., np.ndarray] = shifted_guess):
        """``observer``, ``fit``, ``check`` and ``warm_start`` are the loop's replaceable
        pieces (the exercises plug the student's versions in), called as
        ``observer(p_true, rng)``, ``fit(t, p, gravity_prior_std, sigma)``,
        ``check(arm, q, qdot, target_xz, T, mpc_config, failsafe_time, ball_radius=...)`` and
        ``warm_start(previous_plan, elapsed, x0, T)``."""
        self.arm = arm if arm is not None else load_arm()
        self.config = config
        self.observer = observer if observer is not None else gaussian_observer(config.noise_sigma)
        self.fit, self.check, self.warm_start = fit, check, warm_start
        self.world = World(self.arm)
        self.mpc = FixedTimeMPC(self.arm, config.mpc, config.backend)
        self.fallback_mpc = (FixedTimeMPC(self.arm, config.mpc, config.fallback_backend)
                             if config.fallback_backend not in (None, config.backend) else None)
        self.closest_mpc = FixedTimeMPC(self.arm, config.mpc, "ipopt", closest_approach=True)

    def close(self) -> None:
        self.world.close()

    def __enter__(self) -> "InterceptionLoop":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def run(self, throw: BallState, seed: int = 0) -> Episode:
        """Run one throw to its end; never raises for a bad throw, it records why."""
        episode = Episode(throw, seed, self.config)
        try:
            _Run(self, episode, np.random.default_rng(seed)).execute()
        except Exception as exc:  # a campaign must survive any one throw
            episode.outcome, episode.reason = Outcome.ERROR, type(exc).__name__
            episode.message = f"{type(exc).__name__}: {exc}"
        return episode


class _Run:
    """The state of one episode while it runs."""

    def __init__(self, loop: InterceptionLoop, episode: Episode, rng: np.random.Generator):
        self.loop, self.ep, self.rng = loop, episode, rng
        self.cfg, self.world, self.arm = loop.config, loop.world, loop.arm
        self.plan: MPCResult | None = None
        self.plan_t0 = 0.0
        self.q_hold = np.array(self.cfg.q_start, dtype=float)
        self.v_cmd_max = 1.1 * self.arm.qdot_max  # commands a little past the limit may correct drift
        self.n_steps = int(round(self.cfg.t_max_s / self.world.dt))
        # the observations so far, the fit's input (copied into the Episode at the end)
        self.obs_t, self.obs_p, self.n_obs = np.empty(self.n_steps + 1), np.empty((self.n_steps + 1, 3)), 0
        self.gap_before = math.nan  # the ball's distance to the plane at the previous step
        self.active = False  # deciding done and worth trying
        self.decided = False

    # ---------------------------------------------------------------- main loop
    def execute(self) -> None:
        cfg, world, ep = self.cfg, self.world, self.ep
        world.reset(self.q_hold, ep.throw)
        self._record(np.zeros(3))
        next_cycle = cfg.window_samples - 1  # the first cycle comes with the decision
        try:
            for step in range(self.n_steps):
                t_now = world.time
                q, qdot = ep.q[-1], ep.qdot[-1]  # the state just recorded is the state now
                self._observe(t_now, ep.ball[-1])
                if step == next_cycle:
                    next_cycle += cfg.steps_per_solve
                    if not self.decided:  # the observation window has just closed
                        self._decide(t_now, q, qdot)
                    if self.active and ep.frozen_at is None:
                        self._cycle(t_now, q, qdot)
                qdot_cmd = self._command(t_now, q)
                world.command(qdot_cmd)
                world.step()
                self._record(qdot_cmd)
                if self._finished():
                    break
        finally:
            ep.obs_t, ep.obs_p = self.obs_t[:self.n_obs].tolist(), list(self.obs_p[:self.n_obs].copy())
        self._conclude()

    def _observe(self, t_now: float, ball_true: np.ndarray) -> None:
        p = np.asarray(self.loop.observer(ball_true.copy(), self.rng), dtype=float)
        if p.shape == (3,) and math.isfinite(p.sum()):  # any nan or inf makes the sum non-finite
            self.obs_t[self.n_obs], self.obs_p[self.n_obs] = t_now, p
            self.n_obs += 1
        else:
            self.ep.n_dropped_observations += 1

    def _estimate(self, t_now: float) -> PredictedCrossing:
        fit = self.loop.fit(self.obs_t[:self.n_obs], self.obs_p[:self.n_obs],
                            self.cfg.gravity_prior_std, self.cfg.noise_sigma)
        crossing = predict_crossing(fit, self.arm.y_plane) if _approaching(fit, t_now, self.arm.y_plane) else None
        if crossing is None:
            first_y = float(fit.position(self.obs_t[0])[1])
            if np.sign(first_y - self.arm.y_plane) != np.sign(float(fit.position(t_now)[1]) - self.arm.y_plane):
                raise _TooSoon("the ball crossed the plane during the observation window")
            raise NoCrossing(f"the ball does not approach the arm's plane (fitted vy = {fit.cy[1]:.3f} m/s "
                             f"at y = {fit.position(t_now)[1]:.3f} m)")
        self.ep.estimates.append(EstimateRecord(t_now, fit.n, crossing.t_cross, crossing.point))
        return crossing

    def _decide(self, t_now: float, q: np.ndarray, qdot: np.ndarray) -> None:
        self.decided = True
        ep = self.ep
        try:
            crossing = self._estimate(t_now)
        except _TooSoon as exc:
            ep.feasibility = Feasibility(Reason.TOO_SOON, str(exc))
        except NoCrossing as exc:
            ep.feasibility = Feasibility(Reason.NO_CROSSING, str(exc))
        except EstimationError as exc:
            ep.feasibility = Feasibility(Reason.ESTIMATION_FAILED, str(exc))
        else:
            ep.feasibility = self.loop.check(self.arm, q, qdot, crossing.xz, crossing.t_cross - t_now,
                                             self.cfg.mpc, self.cfg.failsafe_time_s, ball_radius=self.cfg.hit_radius)
        ep.decision = ep.feasibility
        self.active = ep.feasibility.feasible

    def _cycle(self, t_now: float, q: np.ndarray, qdot: np.ndarray) -> None:
        ep = self.ep
        try:
            crossing = self._estimate(t_now)
        except (EstimationError, NoCrossing, _TooSoon):
            return  # keep following the last plan
        T_remain = crossing.t_cross - t_now
        if T_remain < self.cfg.failsafe_time_s:
            ep.frozen_at = t_now
            return
        x0 = np.concatenate([q, qdot])
        if self.plan is not None:
            guess, warm = self.loop.warm_start(self.plan, t_now - self.plan_t0, x0, T_remain), True
        else:
            guess, warm = straight_line_guess(x0, ep.decision.q_goal, T_remain, self.cfg.mpc.N), False
        result = self.loop.mpc.solve(x0, crossing.xz, T_remain, warm_start=guess, previous=self.plan)
        self._log_solve(t_now, T_remain, crossing, result, warm)
        if not result.success:
            # Why?  The ground was judged when deciding to try; from here on only reach and time.
            verdict = self.loop.check(self.arm, q, qdot, crossing.xz, T_remain, self.cfg.mpc,
                                      self.cfg.failsafe_time_s, ball_radius=-math.inf)
            if verdict.feasible:  # solver trouble on a possible problem: the other back-end, same guess
                if self.loop.fallback_mpc is None:
                    return
                result = self.loop.fallback_mpc.solve(x0, crossing.xz, T_remain, warm_start=guess)
                self._log_solve(t_now, T_remain, crossing, result, warm, "fallback: ")
                if result.success:
                    self._follow(result, t_now)
                return  # else keep following the last plan
            # The exact interception has become impossible (the estimate moved): get as
            # close as the limits allow, and give up only if that is not close enough.
            result = self.loop.closest_mpc.solve(x0, crossing.xz, T_remain, warm_start=guess)
            self._log_solve(t_now, T_remain, crossing, result, warm, "closest approach: ")
            ep.best_effort_solves += 1
            if not result.success or result.terminal_error > self.cfg.hit_radius:
                ep.feasibility = Feasibility(verdict.reason, f"re-predicted at t = {t_now:.3f} s: {verdict.message}")
                ep.abandoned_at, self.active = t_now, False
                self.plan, self.q_hold = None, q.copy()
                return
        self._follow(result, t_now)

    def _follow(self, plan: MPCResult, t_now: float) -> None:
        """From now on the motors follow this plan (its clock starts at t_now)."""
        self.plan, self.plan_t0 = plan, t_now
        self.ep.plans.append((t_now, plan))

    def _log_solve(self, t_now: float, T_remain: float, crossing: PredictedCrossing, result: MPCResult,
                   warm: bool, label: str = "") -> None:
        self.ep.solves.append(SolveRecord(t_now, T_remain, crossing.t_cross, crossing.xz, result.success,
                                          label + result.status, result.iterations, result.solve_time_s, warm))

    def _command(self, t_now: float, q: np.ndarray) -> np.ndarray:
        if self.plan is not None:
            q_next = self.plan.position_at(t_now + self.world.dt - self.plan_t0)
        else:
            q_next = self.q_hold
        qdot_cmd = (q_next - q) / self.world.dt
        return np.minimum(np.maximum(qdot_cmd, -self.v_cmd_max), self.v_cmd_max)

    def _record(self, qdot_cmd: np.ndarray) -> None:
        ep, world = self.ep, self.world
        q, qdot = world.joint_state()
        ball = world.ball_position()
        ep.t.append(world.time)
        ep.q.append(q)
        ep.qdot.append(qdot)
        ep.qdot_cmd.append(qdot_cmd)
        ep.ee.append(world.ee_position())
        ep.ball.append(ball)
        gap = float(ball[1]) - self.arm.y_plane  # the ball's signed distance to the plane
        if ep.crossing is None and len(ep.ball) >= 2 and (gap == 0.0 or gap * self.gap_before < 0.0):
            ep.crossing = _bracketed_crossing(ep, self.arm.y_plane)
        self.gap_before = gap

    def _finished(self) -> bool:
        ep = self.ep
        if ep.crossing is not None:
            return ep.t[-1] >= ep.crossing.t + self.cfg.hold_after_s
        gap = self.arm.y_plane - ep.ball[-1][1]
        receding = gap * (ep.ball[-1][1] - ep.ball[-2][1]) <= 0.0
        return receding and ep.ball[-1][2] < -5.0  # never reaching the plane, long past the ground

    def _conclude(self) -> None:
        ep = self.ep
        feas = ep.feasibility
        if feas is None:
            ep.outcome, ep.reason, ep.message = Outcome.SKIPPED, Reason.TOO_SOON.value, \
                "the ball crossed the plane before the observation window closed"
            return
        if not feas.feasible:
            outcome = Outcome.ABANDONED if ep.abandoned_at is not None else Outcome.SKIPPED
            ep.outcome, ep.reason, ep.message = outcome, feas.reason.value, feas.message
            return
        if not ep.plans:
            ep.outcome, ep.reason = Outcome.MISSED, "solver_failed"
            ep.message = "no MPC solve succeeded: " + (ep.solves[-1].status if ep.solves else "none attempted")
            return
        if ep.crossing is None:
            ep.outcome, ep.reason, ep.message = Outcome.MISSED, "no_true_crossing", \
                f"the ball never crossed the plane within {self.cfg.t_max_s} s"
            return
        hit = ep.crossing.miss <= self.cfg.hit_radius
        ep.outcome = Outcome.INTERCEPTED if hit else Outcome.MISSED
        ep.reason = "hit" if hit else "miss"
        ep.message = f"miss {1e3 * ep.crossing.miss:.1f} mm at t = {ep.crossing.t:.3f} s"


class _TooSoon(Exception):
    pass


def _approaching(fit: Any, t_now: float, y_plane: float) -> bool:
    gap = y_plane - float(fit.position(t_now)[1])
    return gap == 0.0 or gap * float(fit.cy[1]) > 0.0


def _bracketed_crossing(ep: Episode, y_plane: float) -> TrueCrossing | None:
    """If the ball crossed y_plane during the last step, interpolate the crossing."""
    y_a, y_b = float(ep.ball[-2][1]) - y_plane, float(ep.ball[-1][1]) - y_plane
    if y_a == 0.0 or y_a * y_b > 0.0:
        return None
    s = y_a / (y_a - y_b)

    def lerp(series: list) -> np.ndarray:
        return (1 - s) * np.asarray(series[-2]) + s * np.asarray(series[-1])

    return TrueCrossing(float(lerp(ep.t)), lerp(ep.ball), lerp(ep.ee), lerp(ep.q))


def run_episode(throw: BallState, seed: int = 0, config: LoopConfig = LoopConfig(),
                arm: ArmModel | None = None) -> Episode:
    """One throw in a fresh world (convenient; a campaign reuses one InterceptionLoop)."""
    with InterceptionLoop(arm, config) as loop:
        return loop.run(throw, seed)
