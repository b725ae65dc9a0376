"""Free-time meeting OCP for the 7-DOF arm: T a decision variable (way (a)).  Lesson 12.

The fixed-time OCP of ``space_mpc`` with T free in ``T_bounds`` and the meeting moving with it,

    minimise    effort + w_v |qdot_N|^2 + w_m |J(q_N) qdot_N - alpha v(t_now + T)|^2 + w_T T
    subject to  the fixed-time OCP's constraints with dt = T / N,
                p_cup(q_N) = p(t_now + T),   a_cup(q_N) . d(t_now + T) >= cos(half angle),

the ball's flight from now given as a parabola, p(t_now + s) = p_0 + v_0 s + a s^2 / 2 with
its state (p_0, v_0) and acceleration a at t_now (the prediction's own; a = (0, 0, -g) for a
fit without drag), and d = -v / |v| the incoming direction.  Its optimum over T is the
minimum the scan (``space_meeting``) looks for on a grid; the lesson measures which of the
two finds it, how often and at what cost.

T is one number shared by every stage, which breaks the stage structure fatrop exploits, so
this OCP is solved by IPOPT.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from lesson_lib.mpc.space_config import SpaceMPCConfig
from lesson_lib.mpc.space_mpc import SpaceFixedTimeMPC, SpacePlan
from lesson_lib.mpc.space_ocp import held_still_guess, meeting_ocp
from lesson_lib.mpc.space_solvers import SpaceNLP

ACCELERATION_STEP_S = 1e-3  # the prediction's acceleration, from its velocity this far apart (s)


@dataclass(frozen=True)
class FlightParabola:
    """The ball from t_now: p(t_now + s) = p0 + v0 s + a s^2 / 2 (world m, m/s, m/s^2)."""

    p0: np.ndarray
    v0: np.ndarray
    a: np.ndarray

    @classmethod
    def from_prediction(cls, prediction: Any, t_now: float) -> FlightParabola:
        """Any prediction with position(t) and velocity(t), its acceleration a finite
        difference of its velocity (exact for a parabola)."""
        v0 = np.asarray(prediction.velocity(t_now), dtype=float)
        a = (np.asarray(prediction.velocity(t_now + ACCELERATION_STEP_S), dtype=float) - v0) / ACCELERATION_STEP_S
        return cls(np.asarray(prediction.position(t_now), dtype=float).reshape(3), v0.reshape(3), a.reshape(3))

    def coefficients(self) -> np.ndarray:
        return np.concatenate([self.p0, self.v0, self.a])

    def at(self, s: Any) -> tuple[Any, Any]:
        """(p, v) s after t_now (NumPy or CasADi)."""
        return self.p0 + self.v0 * s + 0.5 * self.a * s**2, self.v0 + self.a * s


@dataclass(frozen=True)
class FreeTimeMeeting:
    """A free-time solve: the plan (its ``cost`` without the w_T T term, as the scan's), the
    meeting time ``T`` it chose (from now), and J = cost + w_T T."""

    plan: SpacePlan
    T: float
    J: float

    @property
    def success(self) -> bool:
        return self.plan.success


class SpaceFreeTimeMPC:
    """The free-time meeting OCP of the module's docstring, built once; ``solve`` from a
    guess of T.  ``chain`` and ``limits`` as for ``SpaceFixedTimeMPC``."""

    def __init__(self, chain: Any, limits: Any, config: SpaceMPCConfig = SpaceMPCConfig(), backend: str = "ipopt"):
        self.fixed = SpaceFixedTimeMPC(chain, limits, config, backend="ipopt")
        self.config, self.boxes, self.backend = config, self.fixed.boxes, backend
        n = self.boxes.dof
        x0, c, T = ca.MX.sym("x0", 2 * n), ca.MX.sym("ball", 9), ca.MX.sym("T")
        ball = FlightParabola(c[0:3], c[3:6], c[6:9])
        p_meet, v_meet = ball.at(T)
        direction = -v_meet / ca.norm_2(v_meet)
        heights = self.fixed.link_heights
        extra = config.time_weight * T
        ocp, _, _ = meeting_ocp(self.fixed.pose, self.boxes, config, x0, p_meet, direction, T, extra, v_meet, heights)
        lbw = np.append(ocp.lbw, config.T_bounds[0])
        ubw = np.append(ocp.ubw, config.T_bounds[1])
        self.nlp = SpaceNLP(
            f"space_free_{n}_{config.N}",
            ca.vertcat(ocp.w, T),
            ca.vertcat(x0, c),
            ocp.f,
            ocp.g,
            (ocp.lbg, ocp.ubg, lbw, ubw),
            config.solver,
            backend,
        )

    def solve(
        self,
        q0: np.ndarray,
        qdot0: np.ndarray,
        flight: FlightParabola,
        T_guess: float,
        warm: np.ndarray | None = None,
        q_goal: np.ndarray | None = None,
    ) -> FreeTimeMeeting:
        """Plan from (q0, qdot0) to the ball's flight, the search starting at T_guess from
        ``warm`` (a fixed-time decision vector for T_guess) or a straight line to q_goal or the
        arm held still."""
        q0, qdot0 = np.asarray(q0, dtype=float).reshape(-1), np.asarray(qdot0, dtype=float).reshape(-1)
        c = flight.coefficients()
        if not (np.all(np.isfinite(np.concatenate([q0, qdot0, c]))) and math.isfinite(T_guess) and T_guess > 0):
            raise ValueError(f"invalid problem data: q0 {q0}, qdot0 {qdot0}, ball {c}, T_guess {T_guess}")
        x0 = np.concatenate([q0, qdot0])
        lo, hi = self.config.T_bounds
        T_guess = min(max(float(T_guess), lo), hi)
        w0 = held_still_guess(x0, q_goal, T_guess, self.config.N) if warm is None else np.asarray(warm, dtype=float)
        out, stats, elapsed = self.nlp.solve(np.concatenate([x0, c]), np.append(w0, T_guess), None, None)
        T = float(np.asarray(out["x"]).reshape(-1)[-1])
        p_meet, v_meet = flight.at(T)
        cost = float(out["f"]) - self.config.time_weight * T
        plan = self.fixed.plan_from_solution(out, stats, elapsed, p_meet, v_meet, T, cost, f"free-time {self.backend}")
        return FreeTimeMeeting(plan, T, cost + self.config.time_weight * T)
