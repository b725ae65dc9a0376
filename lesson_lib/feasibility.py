"""Can this throw be intercepted from this state, and if not, why not?  Lesson 05.

Checked before the MPC is asked, in this order:

1. the crossing is above the ground (the ball's centre at least one radius up);
2. there is time left to plan and move: T >= the failsafe threshold;
3. the crossing point is within reach: some joint vector inside the position limits puts
   the end effector there (``ArmModel.ik_nearest``);
4. it is reachable in time.  The joints are independent double integrators, so the set of
   joint vectors reachable at time T is a box: joint i can end anywhere in
   [q_i^min(T), q_i^max(T)].  The extremes come from accelerating as hard as the limits
   allow as early as possible (the weight of u_k in q_N falls with k), on the MPC's own
   grid of N steps:  u_k = min(a, (v_max - v_k) / dt).  The throw is feasible in time
   when some elbow-up IK solution lies inside that box.

The check is exact for the MPC's discretisation (the same N, dt, limits), up to the rare
case of a joint that first moves away and would touch a position limit on the way.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from .mpc import MPCConfig, double_integrator_step
from .robot import JOINT_NAMES, ArmModel

BALL_RADIUS = 0.03
FAILSAFE_TIME = 0.1


class Reason(str, Enum):
    """Why a throw is not attempted (or, for FEASIBLE, that it is)."""

    FEASIBLE = "feasible"
    NO_CROSSING = "no_crossing"
    BELOW_GROUND = "below_ground"
    TOO_SOON = "too_soon"
    OUT_OF_REACH = "out_of_reach"
    NOT_IN_TIME = "not_in_time"
    ESTIMATION_FAILED = "estimation_failed"


@dataclass(frozen=True)
class Feasibility:
    """The verdict: ``reason`` (FEASIBLE when it is), a message in words, and for a
    feasible throw the joint vector ``q_goal`` it found (a good initial guess for the MPC)."""

    reason: Reason
    message: str
    q_goal: np.ndarray | None = None

    @property
    def feasible(self) -> bool:
        return self.reason is Reason.FEASIBLE


def reachable_interval(q: float, qdot: float, lower: float, upper: float, v_max: float, a_max: float,
                       T: float, N: int) -> tuple[float, float]:
    """[q^min, q^max] where one joint can be after N steps of T / N from (q, qdot)."""
    dt = T / N

    def furthest(sign: float) -> float:
        p, v = float(q) * sign, float(qdot) * sign
        for _ in range(N):
            u = min(max((v_max - v) / dt, -a_max), a_max)
            p, v = double_integrator_step(p, v, u, dt)
        return p * sign

    hi, lo = furthest(1.0), furthest(-1.0)
    return max(lo, lower), min(hi, upper)


def reachable_box(arm: ArmModel, q: np.ndarray, qdot: np.ndarray, T: float, N: int) -> np.ndarray:
    """Per-joint reachable intervals at time T, shape (3, 2)."""
    return np.array([reachable_interval(q[i], qdot[i], lim.lower, lim.upper, lim.velocity, lim.acceleration, T, N)
                     for i, lim in enumerate(arm.limits)])


def check_interception(arm: ArmModel, q: np.ndarray, qdot: np.ndarray, target_xz: np.ndarray, T: float,
                       config: MPCConfig = MPCConfig(), failsafe_time: float = FAILSAFE_TIME,
                       ball_radius: float = BALL_RADIUS, n_slider: int = 2001) -> Feasibility:
    """Decide whether the arm, at state (q, qdot), can put its end effector on target_xz
    in exactly T seconds under its position, velocity and acceleration limits."""
    x, z = (float(v) for v in np.asarray(target_xz, dtype=float).reshape(2))
    if not (np.isfinite(x) and np.isfinite(z) and np.isfinite(T)):
        return Feasibility(Reason.ESTIMATION_FAILED, f"the predicted crossing ({x}, {z}) at T = {T} is not finite")
    if z < ball_radius:
        return Feasibility(Reason.BELOW_GROUND, f"the ball reaches the plane at z = {z:.3f} m: it would hit "
                           f"the ground before it gets there")
    if T < failsafe_time:
        return Feasibility(Reason.TOO_SOON, f"only {T:.3f} s left before the crossing, under the "
                           f"{failsafe_time} s needed to plan and move")
    reach = arm.ik_nearest(target_xz, float(q[0]), n_slider // 2)
    if not reach.reachable:
        return Feasibility(Reason.OUT_OF_REACH, f"the crossing ({x:.3f}, {z:.3f}) m is out of reach: {reach.reason}")
    box = reachable_box(arm, np.asarray(q, dtype=float), np.asarray(qdot, dtype=float), T, config.N)
    q0s = np.linspace(box[0, 0], box[0, 1], n_slider)
    ik, ok = arm.ik_batch(target_xz, q0s)
    with np.errstate(invalid="ignore"):
        in_time = ok & np.all((ik >= box[:, 0] - 1e-9) & (ik <= box[:, 1] + 1e-9), axis=1)
    if not in_time.any():
        return Feasibility(Reason.NOT_IN_TIME, _too_slow_message(arm, reach.q, box, T, x, z))
    candidates = ik[in_time]
    effort = ((candidates - q) ** 2) @ np.asarray(config.W)
    return Feasibility(Reason.FEASIBLE, f"reachable in {T:.3f} s", candidates[int(np.argmin(effort))])


def _too_slow_message(arm: ArmModel, q_reach: np.ndarray, box: np.ndarray, T: float, x: float, z: float) -> str:
    worst = [f"{name} would need {q_reach[i]:.2f} but can only reach [{box[i, 0]:.2f}, {box[i, 1]:.2f}]"
             for i, name in enumerate(JOINT_NAMES) if not box[i, 0] - 1e-9 <= q_reach[i] <= box[i, 1] + 1e-9]
    detail = "; ".join(worst) if worst else "no slider position within reach in time suits the other joints"
    return (f"the crossing ({x:.3f}, {z:.3f}) m is within reach but not in {T:.3f} s under the joint "
            f"velocity and acceleration limits ({detail})")
