"""Free-time MPC: the write-up's first attempt, with the interception time T a decision
variable.  Lesson 04.

    minimise    10 T + 0.001 sum_k |u_k|^2
    subject to  x_0 = measured state,  the double-integrator dynamics with dt = T / N,
                FK(q_N) = ball(t_now + T) in x and z,   ball_y(t_now + T) = y_plane,
                the box limits,  T in [0.05, 3] s,

the ball given by a fitted trajectory (its coefficients are the NLP's parameters).

For a ball that flies in the arm's plane the plane equality is degenerate: with the true
y = 0 it reads 0 = 0 for every T, and with a fit it reads y0_hat + vy_hat T = y_plane, two
noises that pin T to their ratio.  ``solve(..., in_plane=True)`` leaves it out, so the arm
may meet the ball anywhere on its arc; ``estimation.flies_in_plane`` says from the fit when
to do that.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from lesson_lib.core.robot import ArmModel
from lesson_lib.mpc.backends import ParametricNLP, solver_status
from lesson_lib.mpc.config import MPCConfig
from lesson_lib.mpc.ocp import decision_vector, dynamics_equalities, node_bounds, stage_variables, terminal_gap
from lesson_lib.mpc.plans import NX, MPCResult, straight_line_guess, unpack


@dataclass(frozen=True)
class FreeTimeResult:
    """A free-time solve: the plan, and the interception time T the solver chose."""

    result: MPCResult
    T: float


def ball_at(coefficients: Any, T: Any) -> Any:
    """The fitted ball T after now: (c0 + c1 T, c2 + c3 T, c4 + c5 T + c6 T^2 / 2)."""
    c = coefficients
    return ca.vertcat(c[0] + c[1] * T, c[2] + c[3] * T, c[4] + c[5] * T + 0.5 * c[6] * T**2)


class FreeTimeMPC:
    """T is a decision variable: cost free_time_weight T + free_time_effort_weight |U|^2,
    terminal constraint FK(q_N) = ball(t_now + T) in x and z, and ball_y(t_now + T) = y_plane
    (left out for a ball in the plane), the ball given by a fitted quadratic trajectory
    (parameters: its coefficients).  The two problems are built once each, the in-plane one
    when first asked for."""

    def __init__(
        self,
        arm: ArmModel,
        config: MPCConfig = MPCConfig(),
        T_bounds: tuple[float, float] | None = None,
        backend: str = "ipopt",
    ):
        self.arm, self.config, self.backend = arm, config, backend
        self.T_bounds = config.free_time_T_bounds if T_bounds is None else T_bounds
        lbw, ubw = node_bounds(arm, config.N)
        self.lbw = np.append(lbw, self.T_bounds[0])
        self.ubw = np.append(ubw, self.T_bounds[1])
        self._nlps = {False: self._build(in_plane=False)}

    def _build(self, in_plane: bool) -> ParametricNLP:
        """The NLP, with the plane equality ball_y(T) = y_plane unless ``in_plane``."""
        arm, config = self.arm, self.config
        x0 = ca.MX.sym("x0", NX)
        coeffs = ca.MX.sym("ball", 7)  # x0 vx y0 vy z0 vz a, in time since now
        T = ca.MX.sym("T")
        X, U = stage_variables(config.N)
        cost = config.free_time_weight * T
        for u in U:
            cost += config.free_time_effort_weight * ca.dot(u, u)
        ball = ball_at(coeffs, T)
        g = dynamics_equalities(X, U, x0, T) + [terminal_gap(arm, X, ball[[0, 2]])]
        if not in_plane:
            g.append(ball[1] - arm.y_plane)
        w = ca.vertcat(decision_vector(X, U), T)
        g = ca.vertcat(*g)
        n_g = g.numel()
        return ParametricNLP(
            w, ca.vertcat(x0, coeffs), cost, g, np.zeros(n_g), np.zeros(n_g), self.lbw, self.ubw, config, self.backend
        )

    def solve(
        self,
        x0: np.ndarray,
        ball_coefficients: Sequence[float],
        T_guess: float,
        q_goal: np.ndarray | None = None,
        warm_start: np.ndarray | None = None,
        previous: MPCResult | None = None,
        in_plane: bool = False,
    ) -> FreeTimeResult:
        """Solve from state x0 for a ball x = c0 + c1 t, y = c2 + c3 t,
        z = c4 + c5 t + c6 t^2 / 2 (t from now), starting the search at T_guess.

        The initial guess is ``warm_start`` (the fixed-time layout's decision vector, for
        example ``shifted_guess`` of the last plan, with T_guess appended here) when given,
        else a straight line to ``q_goal`` in T_guess.  ``previous`` supplies duals for
        back-ends that warm-start them.  As for the fixed-time MPC, a solve whose end
        effector ends farther than ``terminal_tolerance_m`` from the ball is not a success,
        whatever the solver says (``terminal_error`` is that distance).

        ``in_plane=True`` takes the ball to fly in the arm's plane and leaves out the
        equality ball_y(T) = y_plane (see the module's docstring)."""
        x0 = np.asarray(x0, dtype=float).reshape(NX)
        N = self.config.N
        coefficients = np.asarray(ball_coefficients, dtype=float).reshape(7)
        if not (np.all(np.isfinite(x0)) and np.all(np.isfinite(coefficients)) and math.isfinite(T_guess)):
            raise ValueError(f"invalid problem data: x0 {x0}, ball {coefficients}, T_guess {T_guess}")
        if warm_start is None:
            warm_start = straight_line_guess(x0, q_goal, T_guess, N)
        guess = np.append(np.asarray(warm_start, dtype=float).reshape(-1), T_guess)
        p = np.concatenate([x0, coefficients])
        in_plane = bool(in_plane)
        if in_plane not in self._nlps:
            self._nlps[in_plane] = self._build(in_plane=True)
        nlp = self._nlps[in_plane]
        same = previous is not None and previous.backend == nlp.backend.name
        out, stats, elapsed = nlp.solve(p, guess, previous.lam_g if same else None, previous.lam_x if same else None)
        success, status, iterations = solver_status(stats)
        w = np.asarray(out["x"]).reshape(-1)
        T = float(w[-1])
        X, U = unpack(w[:-1], N)
        c = coefficients
        ball_xz = np.array([c[0] + c[1] * T, c[4] + c[5] * T + 0.5 * c[6] * T * T])
        terminal_error = math.hypot(*(self.arm.fk(X[-1, :3]) - ball_xz))
        if success and not (terminal_error <= self.config.terminal_tolerance_m and math.isfinite(w.sum())):
            success, status = False, f"{status} but the terminal error is {terminal_error:.2e} m"
        result = MPCResult(
            success,
            status,
            X,
            U,
            T,
            iterations,
            elapsed,
            nlp.backend.name,
            w,
            np.asarray(out["lam_g"]).reshape(-1),
            np.asarray(out["lam_x"]).reshape(-1),
            float(out["f"]),
            float(terminal_error),
        )
        return FreeTimeResult(result, T)


def fit_coefficients_from_now(fit: Any, t_now: float) -> np.ndarray:
    """A TrajectoryFit re-expressed in time since t_now, as FreeTimeMPC takes it."""
    p, v = fit.position(t_now), fit.velocity(t_now)
    return np.array([p[0], v[0], p[1], v[1], p[2], v[2], fit.gravity])
