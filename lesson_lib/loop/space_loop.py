"""The Panda's loop (lesson 12): the world, the camera, the interceptor, the referee, the judge.

Every 240 Hz physics step, as in the plane (``interception``):

    throw -> SpaceWorld (PyBullet) -> camera (noise) -> SpaceInterceptor -> the motors

and beside the loop the ``SpaceReferee`` reads the truth (the ball's free flight and the cup's
opening) and, with catching, the ``SpaceCatchJudge``.  At the end the referee measures the
miss at the meeting time of the plan the arm followed last, and the all-knowing bound (the
feasibility check on the true flight from the start pose at t = 0; in air, the flight through
the drag model PyBullet's ball follows) is written into the record.
"""

from __future__ import annotations

import dataclasses
import math
from time import perf_counter
from typing import Any

import numpy as np

from lesson_lib.control.latency import NO_LATENCY
from lesson_lib.control.space_flight import DragFlight
from lesson_lib.control.space_interceptor import SpaceInterceptor
from lesson_lib.core.ballistics import PHYSICS_DT, AirDrag, BallState
from lesson_lib.core.outcomes import Outcome
from lesson_lib.estimation.registry import ESTIMATORS, EstimatorSetting
from lesson_lib.loop.space_config import SpaceLoopConfig
from lesson_lib.loop.space_episode import SpaceEpisode
from lesson_lib.mpc.space_arm import SpaceArm, panda_model
from lesson_lib.mpc.space_feasibility import BOUND_SCAN, MeetingCheck, all_knowing_check, check_meeting
from lesson_lib.mpc.space_meeting import BallisticFlight, SpaceMeetingPlanner
from lesson_lib.mpc.space_mpc import SpaceFixedTimeMPC
from lesson_lib.sensing.camera import IDEAL_CAMERA
from lesson_lib.sensing.observer import gaussian_observer
from lesson_lib.world.space_catch import SpaceCatchJudge
from lesson_lib.world.space_motors import PandaTorqueController
from lesson_lib.world.space_referee import SpaceReferee
from lesson_lib.world.space_world import SpaceWorld

CATCH_HOLD_AFTER_S = 0.55  # the judge watches 0.5 s from the meeting


def panda_arm(q_start: tuple[float, ...]) -> SpaceArm:
    """The planners' view of the Panda (meeting's ``panda_model``: the chain to the cup's
    opening of urdf/panda_cup.urdf, its published boxes, its shoulder, the reach test's
    numbers) with this start pose."""
    return dataclasses.replace(panda_model(), q_start=np.array(q_start, dtype=float))


class SpaceLoop:
    """Owns the Panda's world, its interceptor, referee and judge, built once for many throws."""

    def __init__(self, config: SpaceLoopConfig = SpaceLoopConfig()):
        self.config = cfg = config
        self.arm = panda_arm(cfg.q_start)
        self.mpc = SpaceFixedTimeMPC(self.arm.chain, self.arm.boxes, cfg.mpc, cfg.backend)
        self.planner = SpaceMeetingPlanner(self.mpc, self.arm, cfg.mpc)
        forces = [cfg.drag] if cfg.drag is not None else []
        self.world = SpaceWorld(motors=cfg.motors.mode, catching=cfg.catching, forces=forces)
        self.camera_config = cfg.camera or IDEAL_CAMERA
        self.camera = self.camera_config.build(gaussian_observer(cfg.noise_sigma), PHYSICS_DT)
        failsafe_step = cfg.max_steps - 1
        self.controller = SpaceInterceptor(
            self.arm,
            self.mpc,
            self.planner,
            check_meeting,
            cfg.decision,
            cfg.window_samples,
            cfg.steps_per_solve,
            cfg.failsafe_time_s,
            PHYSICS_DT,
            last_look_step=min(failsafe_step, cfg.window_samples - 1),
            latency=cfg.latency or NO_LATENCY,
        )
        self.torque = None
        if cfg.motors.mode == "torque":
            q0, motors, world = np.array(cfg.q_start, dtype=float), cfg.motors, self.world
            self.torque = PandaTorqueController(
                world.inverse_dynamics,
                q0,
                motors.feedforward,
                motors.effort_scale,
                inverse_dynamics_floats=world.inverse_dynamics_floats,
            )
        self.referee = SpaceReferee(cfg.hit_tolerance)
        self.judge = SpaceCatchJudge() if cfg.catching else None

    def close(self) -> None:
        self.world.close()

    def __enter__(self) -> SpaceLoop:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _estimator(self) -> Any:
        cfg = self.config
        drag_k = (cfg.drag or AirDrag()).k
        setting = EstimatorSetting(0.0, cfg.gravity_prior_std, cfg.noise_sigma, cfg.max_steps + 1, drag_k=drag_k)
        return ESTIMATORS[cfg.estimator](setting)

    def run(self, throw: BallState, seed: int = 0, index: int | None = None, bound: bool = True) -> SpaceEpisode:
        """One throw to its end; never raises for a bad throw, it records why.  ``bound``:
        compute the all-knowing bound (a scan on the true flight)."""
        ep = SpaceEpisode(throw=throw, seed=seed, index=index)
        start = perf_counter()
        try:
            self._execute(ep, np.random.default_rng(seed))
            ep.loop_wall_s = perf_counter() - start
            if bound:
                check = self._all_knowing(throw)
                ep.all_knowing_reason = check.reason
                ep.all_knowing_t_meet = check.choice.t_meet if check.feasible else None
                if ep.outcome is not Outcome.INTERCEPTED and ep.decided_at is not None and check.feasible:
                    ep.truth_at_decision_reason = self._truth_at_decision(ep)
        except Exception as exc:  # a campaign survives any one throw
            ep.outcome, ep.verdict_reason, ep.verdict_message = Outcome.ERROR, "error", f"{type(exc).__name__}: {exc}"
        ep.wall_s = perf_counter() - start
        return ep

    def _true_flight(self, throw: BallState) -> BallisticFlight | DragFlight:
        """The ball's true flight: ballistic in vacuum, stepped through the drag model in air."""
        p0, v0 = np.asarray(throw.p, dtype=float), np.asarray(throw.v, dtype=float)
        if self.config.drag is None:
            return BallisticFlight(p0, v0)
        return DragFlight(0.0, np.concatenate([p0, v0]), self.config.drag.k, None)

    def _all_knowing(self, throw: BallState) -> MeetingCheck:
        """The all-knowing bound: the check on the true flight, from the start pose at rest at t = 0."""
        if self.config.drag is None:
            return all_knowing_check(self.mpc, self.arm, throw.p, throw.v, self.config.mpc)
        q0 = np.asarray(self.arm.q_start, dtype=float)
        truth, at_rest = self._true_flight(throw), np.zeros_like(q0)
        return check_meeting(self.mpc, self.arm, truth, q0, at_rest, 0.0, self.config.mpc, scan=BOUND_SCAN)

    def _truth_at_decision(self, ep: SpaceEpisode) -> str:
        """The check on the true flight from the state the controller decided in, at its
        time: was a "no" the world's by then, or the estimate's?"""
        n = self.arm.boxes.dof
        assert ep.decided_at is not None and ep.decision_state is not None
        truth = self._true_flight(ep.throw)
        q, qdot = ep.decision_state[:n], ep.decision_state[n:]
        return check_meeting(self.mpc, self.arm, truth, q, qdot, ep.decided_at, self.config.mpc, scan=BOUND_SCAN).reason

    def _execute(self, ep: SpaceEpisode, rng: np.random.Generator) -> None:
        cfg, world, ctl, referee, judge = self.config, self.world, self.controller, self.referee, self.judge
        world.reset(np.array(cfg.q_start, dtype=float), ep.throw)
        referee.reset()
        if judge is not None:
            judge.reset()
        ctl.reset(self._estimator(), log=ep)
        self.camera.reset()
        stamp = self.camera_config.stamp
        self._record(ep)
        for _ in range(cfg.max_steps):
            t_now, q = ep.t[-1], ep.q[-1]
            qdot = self._qdot
            for frame in self.camera.step(t_now, ep.ball[-1].copy(), rng):
                ctl.observe(stamp(frame), frame.p)
            ctl.step(t_now, q, qdot)
            if self.torque is not None:
                tau, saturated = self.torque.torques(ctl.reference(t_now), q, qdot)
                world.apply_torques_floats(tau)
                ep.n_saturated_steps += saturated
            else:
                world.command(ctl.velocity_command(t_now, q))
            world.step()
            self._record(ep)
            if self._finished(ep, world.time):
                break
        verdict = referee.judge(ep.reason, ep.abandoned_at is not None, ep.t_meet if ep.plans else None)
        ep.outcome, ep.verdict_reason, ep.verdict_message = verdict.outcome, verdict.reason, verdict.message
        if ep.t_meet is not None:
            ep.meeting = referee.meeting(ep.t_meet)
        ep.closest = referee.closest_approach()
        ep.arm_in_table_steps, ep.arm_in_table_at = referee.arm_in_table_steps, referee.arm_in_table_at
        if judge is not None:
            ep.catch = judge.judge()

    def _finished(self, ep: SpaceEpisode, t: float) -> bool:
        """The episode ends once the meeting is past (and the judge's hold), or, with no plan
        to follow, once the decision is made and the ball is below the table."""
        hold = CATCH_HOLD_AFTER_S if self.judge is not None else self.config.hold_after_s
        if ep.plans and ep.abandoned_at is None:
            return ep.t_meet is not None and t >= ep.t_meet + hold
        return ep.decided_at is not None and ep.ball[-1][2] < 0.0

    def _record(self, ep: SpaceEpisode) -> None:
        world = self.world
        q, self._qdot = world.joint_state()
        ball = world.ball_position()
        ghost = ball if world.ghost is None else world.ghost_position()  # without catching the ball is its own ghost
        judge = self.judge
        if judge is not None:
            cup, rotation, cup_velocity = world.cup_state()
        else:  # the cup's rotation is the judge's alone
            cup = world.cup_position()
        ep.t.append(world.time)
        ep.q.append(q)
        ep.cup.append(cup)
        ep.ball.append(ball)
        self.referee.watch(world.time, ghost, cup, q, world.arm_touches_table_at(q))
        if judge is not None:
            touching = world.ball_touches_cup()
            rel = judge.track(world.ball_velocity(), cup_velocity)
            t_meet = ep.t_meet if ep.plans and ep.abandoned_at is None else math.inf
            if judge.start(world.time, t_meet, touching) is not None:
                judge.watch(world.time, ball, cup, rotation, touching, rel)


def run_space_episode(throw: BallState, seed: int = 0, config: SpaceLoopConfig = SpaceLoopConfig()) -> SpaceEpisode:
    """One throw in a fresh world."""
    with SpaceLoop(config) as loop:
        return loop.run(throw, seed)
