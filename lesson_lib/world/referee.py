"""The referee: the only part of the loop that reads the truth.  Lesson 06.

Every physics step it is shown the simulator's ball, end effector and joints.  It finds the
instant the ball really crosses the arm's plane, interpolating between the two steps that
bracket it, and there measures the miss: the in-plane distance between end effector and
ball.  Not against an estimate, and not at a later time.  At the end it gives the verdict
(``judge``) from that crossing and from what the controller did.

With the true crossing known, it also asks the course's feasibility check what an
all-knowing controller would have been told (``verdict_on_truth``): at t = 0 from the start
pose (the bound any controller is measured against), and at the controller's own decision,
from the state it decided in (was a "no" the world's or the estimate's?).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from lesson_lib.core.ballistics import crossing_fraction
from lesson_lib.core.outcomes import Outcome, Reason
from lesson_lib.core.robot import ArmModel
from lesson_lib.core.scenarios import BALL_RADIUS
from lesson_lib.mpc.config import MPCConfig
from lesson_lib.mpc.feasibility import Feasibility, check_interception

FALLEN_BELOW_Z = -5.0  # m: a ball this far under the ground and moving away will not come back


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


@dataclass(frozen=True)
class Verdict:
    """How the throw ended, why, and in words."""

    outcome: Outcome
    reason: Reason
    message: str


Point = np.ndarray | tuple[float, float, float]  # a position or joint vector: an array, or PyBullet's tuple


def interpolated_crossing(
    s: np.float64, before: tuple[float, Point, Point, Point], after: tuple[float, Point, Point, Point]
) -> TrueCrossing:
    """The crossing a fraction s into the step from ``before`` to ``after`` (each (t, ball,
    ee, q)): every quantity interpolated as (1 - s) a + s b, on arrays."""
    (t_a, ball_a, ee_a, q_a), (t_b, ball_b, ee_b, q_b) = before, after
    a, b = 1 - s, s
    return TrueCrossing(
        a * t_a + b * t_b,
        a * np.asarray(ball_a, dtype=float) + b * np.asarray(ball_b, dtype=float),
        a * np.asarray(ee_a, dtype=float) + b * np.asarray(ee_b, dtype=float),
        a * np.asarray(q_a, dtype=float) + b * np.asarray(q_b, dtype=float),
    )


class Referee:
    """Watches the simulator's truth, step by step, for one throw at a time."""

    def __init__(self, y_plane: float, hit_radius: float, hold_after_s: float):
        self.y_plane, self.hit_radius, self.hold_after_s = y_plane, hit_radius, hold_after_s
        self.reset()

    def reset(self) -> None:
        self.crossing: TrueCrossing | None = None
        self._before: tuple[float, Point, Point | None, Point] | None = None  # its end effector may come late
        self._y_before = float("nan")

    def watch(self, t: float, ball: Point, ee: Point, q: Point) -> None:
        """One physics step's truth: time, ball position, end effector and joint positions
        (each as an array or as the plain tuple the simulator gives)."""
        s = self._fraction(ball)
        if s is not None:
            self.crossing = interpolated_crossing(np.float64(s), self._before, (t, ball, ee, q))
        self._advance(t, ball, ee, q)

    def watch_late(self, t: float, ball: Point, q: Point, ee_before: Point, read_ee: Callable[[], Point]) -> None:
        """``watch`` for a loop that learns each step's end effector one step late:
        ``ee_before`` is the end effector of the step watched last, and ``read_ee()`` reads
        the one now, called only in the step in which the ball crosses the plane."""
        before = self._before
        if before is not None:
            self._before = (before[0], before[1], ee_before, before[3])
        s = self._fraction(ball)
        if s is not None:
            self.crossing = interpolated_crossing(np.float64(s), self._before, (t, ball, read_ee(), q))
        self._advance(t, ball, None, q)  # its own end effector comes with the next step

    def _fraction(self, ball: Point) -> float | None:
        """How far into the step from the last one watched the ball crossed the plane (None:
        it did not, or the crossing is known already)."""
        before = self._before
        if self.crossing is not None or before is None:
            return None
        return crossing_fraction(before[1][1] - self.y_plane, ball[1] - self.y_plane)

    def _advance(self, t: float, ball: Point, ee: Point | None, q: Point) -> None:
        before = self._before
        self._y_before = before[1][1] if before is not None else float("nan")
        self._before = (t, ball, ee, q)

    def finished(self, t: float) -> bool:
        """The episode can end: the hold time after the crossing has passed, or the ball
        will never reach the plane (moving away from it, far below the ground)."""
        if self.crossing is not None:
            return t >= self.crossing.t + self.hold_after_s
        if self._before is None:
            return False
        y, z = float(self._before[1][1]), float(self._before[1][2])
        receding = (self.y_plane - y) * (y - self._y_before) <= 0.0
        return receding and z < FALLEN_BELOW_Z

    def judge(
        self, feasibility: Feasibility | None, abandoned: bool, planned: bool, last_status: str | None, t_max_s: float
    ) -> Verdict:
        """The verdict, from the controller's last word on feasibility, whether it abandoned
        the attempt, whether any plan was followed, and the true crossing.  A crossing under
        one ball radius above the ground is a miss (``below_ground``) wherever the end
        effector was: the simulation has no floor, but a real ball would have landed."""
        if feasibility is None:
            return Verdict(
                Outcome.SKIPPED, Reason.TOO_SOON, "the ball crossed the plane before the observation window closed"
            )
        if not feasibility.feasible:
            outcome = Outcome.ABANDONED if abandoned else Outcome.SKIPPED
            return Verdict(outcome, feasibility.reason, feasibility.message)
        if not planned:
            return Verdict(
                Outcome.MISSED, Reason.SOLVER_FAILED, "no MPC solve succeeded: " + (last_status or "none attempted")
            )
        if self.crossing is None:
            return Verdict(
                Outcome.MISSED, Reason.NO_TRUE_CROSSING, f"the ball never crossed the plane within {t_max_s} s"
            )
        if self.crossing.ball[2] < BALL_RADIUS:  # the simulation has no floor; the world has
            return Verdict(
                Outcome.MISSED,
                Reason.BELOW_GROUND,
                f"the ball reached the plane at z = {self.crossing.ball[2]:.3f} m, under one radius "
                f"({BALL_RADIUS} m) above the ground: it would have landed first "
                f"(end effector {1e3 * self.crossing.miss:.1f} mm from where it passed)",
            )
        hit = self.crossing.miss <= self.hit_radius
        return Verdict(
            Outcome.INTERCEPTED if hit else Outcome.MISSED,
            Reason.HIT if hit else Reason.MISS,
            f"miss {1e3 * self.crossing.miss:.1f} mm at t = {self.crossing.t:.3f} s",
        )


def verdict_on_truth(
    arm: ArmModel,
    crossing: TrueCrossing | None,
    t: float,
    q: np.ndarray,
    qdot: np.ndarray,
    mpc: MPCConfig,
    failsafe_time: float,
    hit_radius: float,
) -> Feasibility:
    """The course's ``check_interception`` on the true crossing, for an arm at (q, qdot) at
    time t: T = t_true - t, target the ball's true (x, z) there.  No true crossing: the
    verdict is no_crossing."""
    if crossing is None:
        return Feasibility(Reason.NO_CROSSING, "the ball never crossed the arm's plane")
    return check_interception(
        arm, q, qdot, crossing.ball[[0, 2]], crossing.t - t, mpc, failsafe_time, ball_radius=hit_radius
    )
