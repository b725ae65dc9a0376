"""Following a 7-DOF plan between solves, and braking after the meeting.  Lesson 12.

Between re-plans the arm follows the plan it has: each physics step the velocity motors get

    qdot_cmd = (q_plan(t + dt) - q) / dt,

the velocity that lands each joint on the plan's next point (clipped to 1.1 times the limits,
as the planar interceptor does), and torque motors get the plan's (q, qdot, qddot) at t.

A meeting plan ends at T with the joints moving: the OCP asks the cup to meet the ball
moving with a fraction of its velocity (``space_ocp``'s velocity matching).  After T the arm
brakes to rest in s_b (``SpaceMPCConfig.brake_s``), every joint decelerating uniformly,

    qdot(T + s) = qdot_N (1 - s / s_b),   q(T + s) = q_N + qdot_N (s - s^2 / (2 s_b)),   s <= s_b,

so the joints stop together at q_stop = q_N + qdot_N s_b / 2 and the joint velocity keeps its
direction: the cup slows down along the direction it met the ball with, and the ball, pressed
on the back plate, slows down with it.  The OCP kept |qdot_Ni| <= a_i s_b and q_stop within
the boxes and above the table; a plan that ends faster than that (none should) brakes in
max_i |qdot_Ni| / a_i instead, never beyond a joint's acceleration limit.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from lesson_lib.control.interceptor import COMMAND_MARGIN
from lesson_lib.core.dynamics import Reference


def braking_time(qdot_end: np.ndarray, a_max: np.ndarray, brake_s: float) -> float:
    """s_b, or longer when a joint could not stop in s_b at its limit: max(s_b, max_i |qdot_i| / a_i)."""
    slowest = np.abs(np.asarray(qdot_end, dtype=float)) / np.asarray(a_max, dtype=float)
    return max(float(brake_s), float(np.max(slowest)))


def braking_reference(
    q_end: np.ndarray, qdot_end: np.ndarray, a_max: np.ndarray, s: float, brake_s: float
) -> Reference:
    """(q, qdot, qddot) s seconds after the plan's end: every joint decelerating uniformly from
    qdot_end to rest in the same ``braking_time`` s_stop (the module's docstring)."""
    v0 = np.asarray(qdot_end, dtype=float)
    stop = braking_time(v0, a_max, brake_s)
    s = min(max(float(s), 0.0), stop)
    q = np.asarray(q_end, dtype=float) + v0 * (s - 0.5 * s * s / stop)
    if s >= stop:
        return Reference(q, np.zeros_like(v0), np.zeros_like(v0))
    return Reference(q, v0 * (1.0 - s / stop), -v0 / stop)


class PlanFollower:
    """The plan being followed (any plan with ``T``, ``reference_at(t)`` and ``position_at(t)``,
    a ``SpacePlan``) from the time it started, or a pose held at rest."""

    def __init__(self, q_hold: np.ndarray, qdot_max: np.ndarray, qddot_max: np.ndarray, dt: float, brake_s: float):
        self.v_max = COMMAND_MARGIN * np.asarray(qdot_max, dtype=float)
        self._v_min = -self.v_max
        self.a_max = np.asarray(qddot_max, dtype=float)
        self.dt, self.brake_s = dt, brake_s
        self.hold(q_hold)

    def hold(self, q: np.ndarray) -> None:
        """Stop following any plan; hold pose q."""
        self.plan: Any = None
        self.t0 = 0.0
        self.q_hold = np.asarray(q, dtype=float).copy()

    def follow(self, plan: Any, t0: float) -> None:
        """Follow ``plan`` from time t0 (s, the simulation's clock)."""
        self.plan, self.t0 = plan, float(t0)
        self._stop: float | None = None  # the plan's braking time, once asked for

    def reference(self, t: float) -> Reference:
        """The plan's (q, qdot, qddot) at t; after its end, braking; without a plan, the hold."""
        if self.plan is None:
            zero = np.zeros_like(self.q_hold)
            return Reference(self.q_hold.copy(), zero, zero.copy())
        s = t - self.t0
        if s <= self.plan.T:
            return Reference(*self.plan.reference_at(s))
        return braking_reference(self.plan.q[-1], self.plan.qdot[-1], self.a_max, s - self.plan.T, self.brake_s)

    def position(self, t: float) -> np.ndarray:
        """``reference(t).q`` alone, the same numbers (the velocity motors' per-step query):
        the plan's ``position_at``, the braking's q with its stop time found once a plan."""
        plan = self.plan
        if plan is None:
            return self.q_hold.copy()
        s = t - self.t0
        if s <= plan.T:
            return plan.position_at(s)
        v0 = plan.qdot[-1]
        if self._stop is None:
            self._stop = braking_time(v0, self.a_max, self.brake_s)
        stop = self._stop
        s = min(max(float(s - plan.T), 0.0), stop)
        return plan.q[-1] + v0 * (s - 0.5 * s * s / stop)

    def velocity_command(self, t: float, q: np.ndarray) -> np.ndarray:
        """qdot_cmd = (q_ref(t + dt) - q) / dt, clipped to +-1.1 qdot_max."""
        q_next = self.position(t + self.dt)
        return np.minimum(np.maximum((q_next - np.asarray(q, dtype=float)) / self.dt, self._v_min), self.v_max)
