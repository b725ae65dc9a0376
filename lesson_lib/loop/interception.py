"""The receding-horizon interception loop: it wires the pieces together.  Lesson 06.

Data flows one way, every 240 Hz physics step:

    throw -> World (PyBullet) -> observer (noise) -> Interceptor (estimator, decide,
    re-plan, command) -> World's motors

and beside the loop, the ``Referee`` reads the World's truth (the true crossing, the miss)
and the ``Episode`` records everything.  The loop is the only place that holds both the
world and the controller; the controller never sees the world.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from lesson_lib.control.interceptor import Check, Interceptor, WarmStart
from lesson_lib.control.latency import PlanStart, late_plan_start
from lesson_lib.control.replan import Planners
from lesson_lib.core.ballistics import PHYSICS_DT, AirDrag, BallState
from lesson_lib.core.outcomes import Outcome, Reason
from lesson_lib.core.robot import CATCHER_URDF, ArmModel, load_arm, urdf_path
from lesson_lib.estimation.batch import Estimator
from lesson_lib.estimation.fit import Fit, fit_trajectory
from lesson_lib.estimation.registry import ESTIMATORS, EstimatorSetting
from lesson_lib.loop.config import LoopConfig
from lesson_lib.loop.episode import Episode
from lesson_lib.mpc.catching import CatchingMPC
from lesson_lib.mpc.feasibility import check_interception
from lesson_lib.mpc.fixed_time import FixedTimeMPC
from lesson_lib.mpc.plans import shifted_guess
from lesson_lib.sensing.camera import IDEAL_CAMERA
from lesson_lib.sensing.observer import Observer, gaussian_observer
from lesson_lib.world.catch_judge import CATCH_HOLD_S, CatchJudge
from lesson_lib.world.referee import Referee, verdict_on_truth
from lesson_lib.world.sim import Vector3, World

__all__ = ["InterceptionLoop", "LoopConfig", "run_episode", "gaussian_observer", "Outcome", "Reason", "Episode"]


class InterceptionLoop:
    """Owns a PyBullet world, the controller and the referee, built once and reused for
    many throws.  It is the builder: it turns ``LoopConfig``'s parts into the world (forces,
    motors, catcher), the camera, the estimator, the MPCs and the referee; the interceptor
    is handed its decision rule and its latency, and nothing downstream tests a flag."""

    def __init__(
        self,
        arm: ArmModel | None = None,
        config: LoopConfig = LoopConfig(),
        observer: Observer | None = None,
        fit: Fit = fit_trajectory,
        check: Check = check_interception,
        warm_start: WarmStart = shifted_guess,
        estimator: Callable[[], Estimator] | None = None,
        plan_start: PlanStart = late_plan_start,
    ):
        """``observer``, ``fit``, ``check``, ``warm_start``, ``estimator`` and ``plan_start``
        are the loop's replaceable pieces (the exercises plug the student's versions in),
        called as
        ``observer(p_true, rng)``, ``fit(t, p, gravity_prior_std, sigma)``,
        ``check(arm, q, qdot, target_xz, T, mpc_config, failsafe_time, ball_radius=...,
        check_ground=...)``, ``warm_start(previous_plan, elapsed, x0, T)``,
        ``plan_start(plan, plan_t0, t_now, latency, q)`` (where a late plan starts, with
        latency compensation) and
        ``estimator()`` (a fresh ``Estimator`` for each throw; by default the one
        ``LoopConfig.estimator`` names in ``ESTIMATORS``, built around ``fit``).  The
        observer's frames pass through the configuration's camera (by default: every step,
        at once)."""
        catching = config.catching
        self.arm = arm if arm is not None else load_arm(urdf_path(CATCHER_URDF) if catching else None)
        self.config = config
        self.observer = observer if observer is not None else gaussian_observer(config.noise_sigma)
        self.camera_config = config.camera or IDEAL_CAMERA
        self.fit = fit
        self.new_estimator = estimator if estimator is not None else self._default_estimator
        self.world = World(
            self.arm,
            forces=config.ball_forces(),
            motors=config.motors.mode,
            catching=catching is not None,
        )
        self.camera = self.camera_config.build(self.observer, PHYSICS_DT, self.world)  # the stereo pair renders it
        self.catch_judge = CatchJudge() if catching else None
        q_start = np.array(config.q_start, dtype=float)
        self.drive = config.motors.build(self.arm, self.world.inverse_dynamics_floats, q_start)  # floats in and out
        self.backend, fallback_backend = config.meeting_backends()
        planners = Planners(
            self._meeting_mpc(self.backend),
            self._meeting_mpc(fallback_backend) if fallback_backend not in (None, self.backend) else None,
            FixedTimeMPC(self.arm, config.mpc, config.closest_approach_backend, closest_approach=True),
        )
        self.controller = Interceptor(self.arm, config, planners, check, warm_start, self.world.dt, plan_start)
        hold = max(config.hold_after_s, CATCH_HOLD_S + PHYSICS_DT) if catching else config.hold_after_s
        self.referee = Referee(self.arm.y_plane, config.hit_radius, hold)

    def _meeting_mpc(self, backend: str) -> FixedTimeMPC | CatchingMPC:
        """The MPC that meets the ball on this back-end: the interception MPC, or for a
        catching arm that matches the ball's velocity, the catching MPC (lesson 11)."""
        catching = self.config.catching
        if catching is not None and catching.meets_moving_ball:
            return CatchingMPC(self.arm, self.config.mpc, backend, matching=catching.matching)
        return FixedTimeMPC(self.arm, self.config.mpc, backend)

    def _default_estimator(self) -> Estimator:
        """The estimator the configuration names (``ESTIMATORS``), around ``fit``."""
        cfg = self.config
        drag_k = (cfg.drag or AirDrag()).k  # the drag model assumes the world's air
        setting = EstimatorSetting(
            self.arm.y_plane, cfg.gravity_prior_std, cfg.noise_sigma, cfg.max_steps + 1, self.fit, drag_k
        )
        return ESTIMATORS[cfg.estimator](setting)

    @property
    def planners(self) -> Planners:
        """The MPCs the controller re-plans with (the controller holds them; replaceable)."""
        return self.controller.planners

    @planners.setter
    def planners(self, value: Planners) -> None:
        self.controller.planners = value

    @property
    def mpc(self) -> Any:
        """The primary MPC (replaceable: exercise 04 puts one built from the student's OCP here)."""
        return self.planners.primary

    @mpc.setter
    def mpc(self, value: Any) -> None:
        self.planners = Planners(value, self.planners.fallback, self.planners.closest)

    def close(self) -> None:
        self.world.close()

    def __enter__(self) -> InterceptionLoop:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def run(self, throw: BallState, seed: int = 0) -> Episode:
        """Run one throw to its end; never raises for a bad throw, it records why."""
        episode = Episode(throw=throw, seed=seed, config=self.config, backend=self.backend)
        try:
            self._execute(episode, np.random.default_rng(seed))
        except Exception as exc:  # a campaign must survive any one throw
            episode.outcome, episode.reason = Outcome.ERROR, Reason.ERROR
            episode.message = f"{type(exc).__name__}: {exc}"
        return episode

    def _execute(self, ep: Episode, rng: np.random.Generator) -> None:
        cfg, world, controller, referee = self.config, self.world, self.controller, self.referee
        world.reset(np.array(cfg.q_start, dtype=float), ep.throw)
        referee.reset()
        if self.catch_judge is not None:
            self.catch_judge.reset()
        controller.reset(self.new_estimator(), log=ep)
        camera, stamp = self.camera, self.camera_config.stamp
        camera.reset()
        record = self._record if self.catch_judge is not None else self._record_late  # the judge looks each step
        q, qdot, ball = record(ep, np.zeros(3))
        # the names the loop calls every physics step, looked up once
        observe, control, command = controller.observe, controller.step, self.drive.command
        try:
            for _ in range(cfg.max_steps):
                t_now = world.time  # the state just recorded is the state now
                for frame in camera.step(t_now, np.array(ball), rng):
                    observe(stamp(frame), frame.p, frame.cov)
                control(t_now, q, qdot)
                sent = command(controller, world, t_now, q, qdot)
                if sent.torque is not None:  # torque motors: what they gave, and whether at their limit
                    ep.tau.append(sent.torque.tau)
                    ep.n_saturated_steps += sent.torque.saturated and referee.crossing is None
                world.step()
                q, qdot, ball = record(ep, sent.qdot_cmd)
                if referee.finished(world.time):
                    break
        finally:
            if len(ep.ee) < len(ep.t):  # the last step's end effector, read late: read it now
                ep.ee.append(world.ee_floats(late=world.steps >= len(ep.t)))
            ep.as_arrays()
            self._copy_observations(ep)
            ep.n_frames, ep.n_frames_lost, ep.sight = camera.n_captured, camera.n_lost, camera.sight
        verdict = referee.judge(
            ep.feasibility,
            ep.abandoned_at is not None,
            bool(ep.plans),
            ep.solves[-1].status if ep.solves else None,
            cfg.t_max_s,
        )
        ep.outcome, ep.reason, ep.message = verdict.outcome, verdict.reason, verdict.message
        if self.catch_judge is not None:
            ep.catch = self.catch_judge.judge()
        self._judge_truth(ep)

    def _judge_truth(self, ep: Episode) -> None:
        """What the check says of the true crossing: from the start at t = 0 (the
        all-knowing bound), and from the controller's decision (its time and state)."""
        cfg = self.config
        q0 = np.array(cfg.q_start, dtype=float)
        ep.all_knowing = verdict_on_truth(
            self.arm, ep.crossing, 0.0, q0, np.zeros(3), cfg.mpc, cfg.failsafe_time_s, cfg.hit_radius
        )
        if ep.decided_at is not None and ep.decision_state is not None:
            q, qdot = ep.decision_state[:3], ep.decision_state[3:]
            ep.truth_at_decision = verdict_on_truth(
                self.arm, ep.crossing, ep.decided_at, q, qdot, cfg.mpc, cfg.failsafe_time_s, cfg.hit_radius
            )

    def _record(self, ep: Episode, qdot_cmd: np.ndarray | list[float]) -> tuple[Vector3, Vector3, Vector3]:
        """Write down the simulator's state after a step, and show it to the referee; the
        joints' (q, qdot) and the ball's position, for the next step.  Each is kept as the
        plain floats PyBullet gives (``Episode.as_arrays`` makes the series arrays at the
        end of the throw, all at once)."""
        world = self.world
        q, qdot, ball, ee = world.read_state()
        t = world.time
        ep.add_step(t, q, qdot, qdot_cmd, ball)
        ep.ee.append(ee)
        # the miss is measured as ever, on the flight the ball would have had (in a catching
        # world the ball itself may meet the cup's rim before its centre reaches the plane)
        referee = self.referee
        referee.watch(t, ball if world.ghost is None else world.ghost_position(), ee, q)
        ep.crossing = referee.crossing
        judge = self.catch_judge
        if judge is not None:
            touching = world.ball_touches_arm()
            rel = judge.track(world.ball_velocity(), world.ee_velocity())
            if judge.start(t, ep.crossing.t if ep.crossing else None, touching) is not None:
                judge.watch(t, np.array(ball), np.array(ee), q[1] + q[2], touching, rel)
        return q, qdot, ball

    def _record_late(self, ep: Episode, qdot_cmd: np.ndarray | list[float]) -> tuple[Vector3, Vector3, Vector3]:
        """``_record`` reading the end effector one step late (``World.read_state``'s
        ``late_ee``: half the cost of the read), for a world without a catcher (nothing
        else looks at the end effector every step): each step's end effector is written
        down at the next step, and the referee reads it at once only in the step in which
        the ball crosses the plane.  The loop writes down the last one when the throw ends."""
        world = self.world
        q, qdot, ball, ee_before = world.read_state(late_ee=True)
        t = world.time
        if ep.t:  # the step before's (the first record, after the reset, has none before it)
            ep.ee.append(ee_before)
        ep.add_step(t, q, qdot, qdot_cmd, ball)
        referee = self.referee
        referee.watch_late(t, ball, q, ee_before, world.ee_floats)
        ep.crossing = referee.crossing
        return q, qdot, ball

    def _copy_observations(self, ep: Episode) -> None:
        """The observations the estimator kept, and how many it dropped (the controller's
        decisions are in the episode already: it is the controller's log)."""
        estimator = self.controller.estimator
        if estimator is not None:
            t, p = estimator.observations()
            ep.obs_t, ep.obs_p = t.tolist(), list(p.copy())
            ep.n_dropped_observations = estimator.n_dropped


def run_episode(
    throw: BallState, seed: int = 0, config: LoopConfig = LoopConfig(), arm: ArmModel | None = None
) -> Episode:
    """One throw in a fresh world (convenient; a campaign reuses one InterceptionLoop)."""
    with InterceptionLoop(arm, config) as loop:
        return loop.run(throw, seed)
