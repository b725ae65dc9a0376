"""The catching MPC: meet the ball moving with it, then brake to rest.  Lesson 11.

The interception MPC (``fixed_time``) brings the cup to the crossing with only a penalty on
its speed (10 |qdot_N|^2), and the ball arrives at several m/s within the arm's plane: it hits
the cup's side (on the write-up's throw at 6.5 m/s, the cup moving up while the ball falls).  Catching asks
for more at the crossing and after it.  One plan, two phases on one decision vector:

* to the crossing, N intervals of dt = T / N: the double integrator, FK(q_N) = the
  predicted crossing (x, z), and the cup's in-plane velocity J(q_N) qdot_N equal to the
  ball's predicted in-plane velocity v = (vx, vz) there (``matching="constraint"``), or close
  to it through a cost w_v |J(q_N) qdot_N - v|^2 (``matching="cost"``);
* after it, M intervals of dt_b = T_b / M: braking, ending at rest, qdot_{N+M} = 0, with
  every box limit still holding, so that the arm stops inside its joint limits with the
  ball in the cup.

The cost is the effort of both phases as an integral, sum_k u_k' W u_k dt_k (unlike the
interception MPC's sum without dt, lesson 05, so that the two phases weigh by their
duration), plus the matching cost when it is one.  The braking phase is the plan's
``after``: the controller plays it when the crossing has passed.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from lesson_lib.core.robot import ArmModel
from lesson_lib.mpc.backends import DEFAULT_BACKEND, ParametricNLP, solver_status
from lesson_lib.mpc.config import MPCConfig
from lesson_lib.mpc.ocp import decision_vector, dynamics_equalities, node_bounds, stage_variables, terminal_gap
from lesson_lib.mpc.plans import NU, NX, MPCResult, failed_plan, pack, straight_line_guess, unpack

MATCHINGS = ("constraint", "cost")


def cup_velocity_casadi(arm: ArmModel, q: ca.MX, qdot: ca.MX) -> ca.MX:
    """The cup's in-plane velocity J(q) qdot = d FK(q)/dt (x, z), as a CasADi expression
    (J from ``fk_casadi`` by automatic differentiation)."""
    q_sym = ca.MX.sym("q", 3)
    jacobian = ca.Function("J", [q_sym], [ca.jacobian(arm.fk_casadi(q_sym), q_sym)])
    return ca.mtimes(jacobian(q), qdot)


class CatchingMPC:
    """Catch the ball: at time T the cup on the crossing and moving with the ball, then at
    rest ``brake_time`` later, within every limit.  ``solve(x0, target_xz, T,
    target_velocity_xz, warm_start, previous)``, as ``FixedTimeMPC.solve`` with the ball's
    in-plane velocity at the crossing."""

    matches_velocity = True  # the controller hands it the ball's velocity at the crossing

    def __init__(
        self,
        arm: ArmModel,
        config: MPCConfig = MPCConfig(),
        backend: str = DEFAULT_BACKEND,
        matching: str = "cost",
    ):
        if matching not in MATCHINGS:
            raise ValueError(f"matching must be one of {MATCHINGS}, not {matching!r}")
        self.arm, self.config, self.matching = arm, config, matching
        self.brake_time, self.M = float(config.catch_brake_time_s), int(config.catch_brake_intervals)
        N, M = config.N, self.M
        x0, target, v_ball, T = ca.MX.sym("x0", NX), ca.MX.sym("target", 2), ca.MX.sym("v", 2), ca.MX.sym("T")
        X, U = stage_variables(N + M)
        to_crossing = dynamics_equalities(X[: N + 1], U[:N], x0, T)
        braking = dynamics_equalities(X[N:], U[N:], X[N], self.brake_time)[1:]  # x_N is shared, not fixed
        mismatch = cup_velocity_casadi(arm, X[N][:3], X[N][3:]) - v_ball
        at_crossing = [terminal_gap(arm, X[: N + 1], target)] + ([mismatch] if matching == "constraint" else [])
        # stage by stage (fatrop's structure detection needs it): the crossing's rows at x_N
        g = ca.vec(ca.vertcat(*to_crossing, braking[0], *at_crossing, *braking[1:]))
        Wm = ca.diag(ca.DM(config.W))
        dt, dt_b = T / N, self.brake_time / M
        cost = sum(ca.mtimes([u.T, Wm, u]) * (dt if k < N else dt_b) for k, u in enumerate(U))
        if matching == "cost":
            cost = cost + config.catch_matching_weight * ca.dot(mismatch, mismatch)
        lbw, ubw = node_bounds(arm, N + M)
        ubw[-3:] = lbw[-3:] = 0.0  # at rest at the end of braking
        self.lbw, self.ubw = lbw, ubw
        self._nlp = ParametricNLP(
            decision_vector(X, U),
            ca.vertcat(x0, target, v_ball, T),
            cost,
            g,
            np.zeros(g.numel()),
            np.zeros(g.numel()),
            lbw,
            ubw,
            config,
            backend,
        )

    @property
    def backend(self) -> str:
        return f"catch-{self.matching}:{self._nlp.backend.name}"

    def solve(
        self,
        x0: np.ndarray,
        target_xz: np.ndarray,
        T: float,
        target_velocity_xz: np.ndarray,
        warm_start: np.ndarray | None = None,
        previous: MPCResult | None = None,
        q_goal: np.ndarray | None = None,
    ) -> MPCResult:
        """Solve for horizon T from x0: the cup on ``target_xz`` at T moving at
        ``target_velocity_xz``, then braking.  ``warm_start`` is a guess for the phase to the
        crossing (``shifted_guess``'s vector) or for the whole plan; the braking phase is
        guessed from ``previous.after`` when there is one, else as the crossing's state held."""
        x0 = np.asarray(x0, dtype=float).reshape(NX)
        target_xz = np.asarray(target_xz, dtype=float).reshape(2)
        v = np.asarray(target_velocity_xz, dtype=float).reshape(2)
        N, M = self.config.N, self.M
        data = np.concatenate([x0, target_xz, v, [T]])
        if not np.all(np.isfinite(data)) or T <= 0:
            problem = f"x0 {x0}, target {target_xz}, velocity {v}, T {T}"
            return failed_plan(f"invalid problem data: {problem}", T, N, self.backend)
        if warm_start is None:
            warm_start = straight_line_guess(x0, q_goal, T, N)
        w0 = self._whole_guess(np.asarray(warm_start, dtype=float), previous)
        same = previous is not None and previous.backend == self.backend
        out, stats, elapsed = self._nlp.solve(
            data, w0, previous.lam_g if same else None, previous.lam_x if same else None
        )
        success, status, iterations = solver_status(stats)
        w = np.asarray(out["x"]).reshape(-1)
        X, U = unpack(w, N + M)
        terminal_error = math.hypot(*(self.arm.fk(X[N, :3]) - target_xz))
        if success and not (terminal_error <= self.config.terminal_tolerance_m and math.isfinite(w.sum())):
            success, status = False, f"{status} but the terminal error is {terminal_error:.2e} m"
        lam_g, lam_x = np.asarray(out["lam_g"]).reshape(-1), np.asarray(out["lam_x"]).reshape(-1)
        after = MPCResult(
            success, status, X[N:], U[N:], self.brake_time, iterations, 0.0, self.backend, w, lam_g, lam_x
        )
        return MPCResult(
            success,
            status,
            X[: N + 1],
            U[:N],
            float(T),
            iterations,
            elapsed,
            self.backend,
            w,
            lam_g,
            lam_x,
            float(out["f"]),
            float(terminal_error),
            after=after,
        )

    def _whole_guess(self, w_guess: np.ndarray, previous: MPCResult | None) -> np.ndarray:
        """A guess for both phases from a guess of the first (or of both)."""
        N, M = self.config.N, self.M
        if w_guess.size == (N + M) * (NX + NU) + NX:
            return w_guess
        X1, U1 = unpack(w_guess, N)
        if previous is not None and previous.after is not None and np.all(np.isfinite(previous.after.X)):
            X2, U2 = previous.after.X.copy(), previous.after.U.copy()
            X2 += X1[-1] - X2[0]  # moved to start where the new first phase ends
            X2[-1, 3:] = 0.0
        else:
            X2 = np.repeat(np.concatenate([X1[-1, :3], np.zeros(3)])[None, :], M + 1, axis=0)
            U2 = np.zeros((M, NU))
        X2[0] = X1[-1]
        return pack(np.vstack([X1, X2[1:]]), np.vstack([U1, U2]))
