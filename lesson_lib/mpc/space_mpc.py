"""Fixed-time MPC for a 7-DOF arm: the cup's opening on the ball at exactly T, facing it.
Lesson 12.

With the meeting time T fixed (chosen by ``space_meeting``), dt = T / N and the ball's
predicted position p(T) and velocity v(T) at the meeting,

    minimise    sum_k dt sum_i (u_ki / a_i)^2 + w_v sum_i (qdot_Ni / v_i)^2
                + w_m |J(q_N) qdot_N - alpha v(T)|^2
    subject to  x_0 = measured state, the double-integrator dynamics,
                p_cup(q_N) = p(T),   a_cup(q_N) . (-v(T) / |v(T)|) >= cos(half angle),
                the cup and the links above the table (k >= 1 and at the braking's end),
                a stop in s_b within the limits,  the joints' boxes

(``space_ocp`` writes it down).  The arm has seven joints and the meeting pins five numbers
(three of position, two of direction): the two left over are the arm's null space, and the
effort decides what they do.  Built once as a CasADi NLP with parameters
(x_0, p(T), direction, T, v(T)) (``ocp_parameters``) and re-solved from warm starts.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from lesson_lib.core.dynamics import double_integrator_step
from lesson_lib.mpc.backends import solver_status
from lesson_lib.mpc.space_config import JointBoxes, SpaceMPCConfig
from lesson_lib.mpc.space_ocp import held_still_guess, link_height_function, meeting_ocp, pack, unpack
from lesson_lib.mpc.space_rti import BoundFunction, MeetingRTI
from lesson_lib.mpc.space_solvers import COMPILED_SUFFIX, RTI_BACKEND, SpaceNLP, compiler_available, split_backend

# the real-time iteration from the shifted last plan (space_rti), fatrop-warm for every other
# guess and when the iteration is not accepted: the same outcomes as fatrop-warm on 30 throws
# of PANDA_THROWS, a re-plan in one QP step (docs/performance.md).  Compiled where gcc is
# (``space_solvers``: built once a machine, about 20 s of processor time, then loaded from the
# cache): the same iterations and plans as interpreted (bit for bit on the 81 solves of
# ``bench --arm panda``'s throws), in 15 % less processor time
DEFAULT_SPACE_BACKEND = "rti" + COMPILED_SUFFIX * compiler_available()


@dataclass
class SpacePlan:
    """One solve: node ``times`` (N+1,) from the plan's start, joint positions ``q`` and
    velocities ``qdot`` (N+1, n), accelerations ``qddot`` (N, n) held over each interval;
    ``success``, the solver's ``status`` and, when it failed, a ``reason``; ``solve_s`` the
    wall time.  ``effort`` and ``cost`` are the OCP's (the effort alone, and with the terminal
    velocity term); ``terminal_error`` |p_cup(q_N) - p_meet| (m), ``cone_deg`` the angle
    between the cup's axis and the ball's incoming direction at T, ``min_height`` the lowest
    the cup's opening gets at the nodes (m).  ``w``, ``lam_g``, ``lam_x`` warm-start the next
    solve."""

    times: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    qddot: np.ndarray
    success: bool
    status: str
    reason: str
    solve_s: float
    T: float
    effort: float = math.nan
    cost: float = math.nan
    terminal_error: float = math.nan
    cone_deg: float = math.nan
    min_height: float = math.nan
    iterations: int = 0
    backend: str = ""
    w: np.ndarray = field(default=None, repr=False)
    lam_g: np.ndarray = field(default=None, repr=False)
    lam_x: np.ndarray = field(default=None, repr=False)

    @property
    def N(self) -> int:
        return self.qddot.shape[0]

    def reference_at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, qdot, qddot) planned at time t after the plan's start, exactly as the double
        integrators move between nodes; held at the last node after T."""
        t = min(max(float(t), 0.0), self.T)
        dt = self.T / self.N
        k = min(int(t / dt), self.N - 1)
        q, qdot = double_integrator_step(self.q[k], self.qdot[k], self.qddot[k], t - k * dt)
        if t >= self.T:
            return self.q[-1].copy(), self.qdot[-1].copy(), np.zeros_like(self.qddot[-1])
        return q, qdot, self.qddot[k].copy()

    def position_at(self, t: float) -> np.ndarray:
        """``reference_at(t)``'s q alone (the velocity motors' per-step query), the same numbers:
        q_k + qdot_k tau + u_k tau^2 / 2 in the node k that holds t, q_N from T on."""
        t = min(max(float(t), 0.0), self.T)
        if t >= self.T:
            return self.q[-1].copy()
        dt = self.T / self.N
        k = min(int(t / dt), self.N - 1)
        tau = t - k * dt
        return self.q[k] + self.qdot[k] * tau + 0.5 * self.qddot[k] * tau**2

    def references_at(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``reference_at`` at many times at once (row i at times[i]), the same numbers: each
        time clamped to [0, T], its node k and tau = t - k dt, held at the last node from T on."""
        t = np.minimum(np.maximum(np.asarray(times, dtype=float).reshape(-1), 0.0), self.T)
        dt = self.T / self.N
        k = np.minimum((t / dt).astype(int), self.N - 1)
        tau = (t - k * dt)[:, None]
        q, qdot = double_integrator_step(self.q[k], self.qdot[k], self.qddot[k], tau)
        u = self.qddot[k]
        end = t >= self.T
        q[end], qdot[end], u[end] = self.q[-1], self.qdot[-1], 0.0
        return q, qdot, u

    def shifted(self, elapsed: float, q0: np.ndarray, qdot0: np.ndarray, T: float) -> np.ndarray:
        """A warm start for a horizon T that starts ``elapsed`` into this plan: the plan
        re-sampled at the new nodes, its first state replaced by the measured one."""
        t_nodes = elapsed + np.linspace(0.0, T, self.N + 1)
        q, qdot, _ = self.references_at(t_nodes)
        X = np.hstack([q, qdot])
        X[0] = np.concatenate([q0, qdot0])
        U = self.references_at(t_nodes[:-1] + 0.5 * T / self.N)[2]
        return pack(X, U)


def incoming_direction(v_ball: np.ndarray) -> np.ndarray:
    """d = -v / |v|: the direction the ball comes from, which the cup's opening should face."""
    v = np.asarray(v_ball, dtype=float).reshape(3)
    speed = float(np.linalg.norm(v))
    if not speed > 0.0:
        raise ValueError(f"the ball's velocity must be nonzero to face it, got {v.tolist()}")
    return -v / speed


def ocp_parameters(x0: np.ndarray, p_meet: np.ndarray, v_ball: np.ndarray, T: float) -> np.ndarray:
    """The fixed-time OCP's parameter vector (x_0, p(T), d = -v / |v|, T, v(T))."""
    return np.concatenate([x0, p_meet, incoming_direction(v_ball), [T], v_ball])


class SpaceFixedTimeMPC:
    """Minimum-effort motion of an n-joint chain that puts the cup's opening on p_meet at
    exactly T, its axis within the cone around the ball's incoming direction.

    ``chain`` is a ``core.chain.KinematicChain`` (anything with ``casadi_pose()``, q -> 4x4,
    and ``dof``), ``limits`` the joints' boxes (``JointBoxes``, or an object with q_min,
    q_max, qdot_max, qddot_max).  Built once; ``solve`` re-parameterises it.  ``backend`` is
    one of ``space_solvers.SPACE_BACKENDS`` (with "-c": compiled); "fatrop-warm" holds two
    fatrop solvers, the default one for a cold guess and one from a small barrier parameter
    for a guess within ``config.warm_violation`` of feasible (``guess_violation``), which
    hands a guess it finds no plan from to the default one (the plan counts both solves'
    time and iterations); "rti" (the default) first gives such a guess of a re-plan
    (``solve(..., real_time=True)``) the real-time iteration (``space_rti``: its plan when
    accepted, else what "fatrop-warm" does, charged the iteration's time)."""

    def __init__(
        self, chain: Any, limits: Any, config: SpaceMPCConfig = SpaceMPCConfig(), backend: str = DEFAULT_SPACE_BACKEND
    ):
        self.chain, self.boxes, self.config = chain, JointBoxes.from_limits(limits), config
        self.pose = chain.casadi_pose()
        n = self.boxes.dof
        if chain.dof != n:
            raise ValueError(f"the chain has {chain.dof} joints, the limits {n}")
        x0, p_meet, direction, T = ca.MX.sym("x0", 2 * n), ca.MX.sym("p", 3), ca.MX.sym("d", 3), ca.MX.sym("T")
        v_ball, self.link_heights = ca.MX.sym("v", 3), link_height_function(chain)
        ocp, _, _ = meeting_ocp(
            self.pose, self.boxes, config, x0, p_meet, direction, T, v_ball=v_ball, link_heights=self.link_heights
        )
        self.ocp = ocp
        self._effort = ca.Function("effort", [ocp.w, T], [ocp.effort])
        # on bound arrays: a plain call converts each argument and result (of every solve, the scans' too)
        self._plan_numbers = BoundFunction(self._plan_numbers_function(ocp.w.numel(), config.N))
        label, parameters = f"space_fixed_{n}_{config.N}", ca.vertcat(x0, p_meet, direction, T, v_ball)
        base, compiled = split_backend(backend)

        def nlp(name: str, plugin_options: dict) -> SpaceNLP:
            bounds = (ocp.lbg, ocp.ubg, ocp.lbw, ocp.ubw)
            return SpaceNLP(label, ocp.w, parameters, ocp.f, ocp.g, bounds, config.solver, name, plugin_options)

        # "rti": the real-time iteration from a nearly feasible guess, else (and when it is not
        # accepted) what "fatrop-warm" does
        self.rti = None
        if base == RTI_BACKEND:
            rti_args = (config.rti_tolerance, config.rti_max_steps, compiled, config.rti_qp_residual)
            self.rti = MeetingRTI(ocp, parameters, n, config.N, *rti_args)
            base = "fatrop-warm"
        mu = {"mu_init": config.fatrop_mu_init} if base.startswith("fatrop") and config.fatrop_mu_init else {}
        # "fatrop-warm": fatrop as it is from a cold guess, from a small mu from a nearly feasible one
        full = base + COMPILED_SUFFIX * compiled
        self.nlp = nlp("fatrop" + COMPILED_SUFFIX * compiled if base == "fatrop-warm" else full, mu)
        self.warm_nlp = nlp(full, {}) if base == "fatrop-warm" else None
        if self.warm_nlp is not None:  # g(w, p) evaluated on bound arrays (``ParametricNLP._bind_buffers``)
            self._g = BoundFunction(ca.Function("g", [ocp.w, parameters], [ocp.g]).expand())
        self.backend = backend

    def solve(
        self,
        q0: np.ndarray,
        qdot0: np.ndarray,
        p_meet: np.ndarray,
        v_ball: np.ndarray,
        T: float,
        warm: SpacePlan | np.ndarray | None = None,
        q_goal: np.ndarray | None = None,
        real_time: bool = False,
        continuation: bool = False,
        full_after_steps: bool = True,
    ) -> SpacePlan:
        """Plan from (q0, qdot0) to the cup's opening at p_meet at time T, facing -v_ball.

        ``warm``: the last plan (its decision vector and duals; for a plan that started
        earlier pass ``plan.shifted(...)``) or a decision vector; else a straight line in
        joint space to ``q_goal`` when given, else the arm held still.  ``real_time``: a
        re-plan of the receding horizon, which the "rti" back-end gives the real-time
        iteration (within ``config.rti_tolerance``); every other solve (a scan's candidate,
        the bound) is solved to the OCP's own tolerance.  ``continuation``: a guess from a
        neighbouring problem (a candidate of the continuation scan, ``space_meeting``), which
        the "rti" back-end gives ``config.continuation_steps`` QP steps whatever its
        violation, its plan accepted (a success) within ``config.continuation_tolerance``;
        else the full solve from the same guess, charged the steps' time, or with
        ``full_after_steps`` False no plan (a candidate of the re-choice, which keeps its
        meeting without it)."""
        n, N = self.boxes.dof, self.config.N
        q0, qdot0 = (np.asarray(a, dtype=float).reshape(-1) for a in (q0, qdot0))
        p_meet = np.asarray(p_meet, dtype=float).reshape(-1)
        v_ball = np.asarray(v_ball, dtype=float).reshape(-1)
        problem = (q0.size == n and qdot0.size == n and p_meet.size == 3 and v_ball.size == 3) and bool(
            np.all(np.isfinite(np.concatenate([q0, qdot0, p_meet, v_ball]))) and math.isfinite(T) and T > 0
        )
        if not problem or not np.linalg.norm(v_ball) > 0:
            return self._refused(f"invalid problem data: q0 {q0}, qdot0 {qdot0}, p {p_meet}, v {v_ball}, T {T}", T)
        x0 = np.concatenate([q0, qdot0])
        lam_g = lam_x = None
        if isinstance(warm, SpacePlan):
            w0 = warm.w if warm.w is not None and warm.w.size == self.nlp.n_w else None
            lam_g, lam_x = (warm.lam_g, warm.lam_x) if w0 is not None else (None, None)
        else:
            w0 = None if warm is None else np.asarray(warm, dtype=float).reshape(-1)
        p = ocp_parameters(x0, p_meet, v_ball, T)
        if w0 is None or w0.size != self.nlp.n_w or not np.all(np.isfinite(w0)):
            w0 = held_still_guess(x0, q_goal, T, N)
        elif self.warm_nlp is not None:
            start = time.perf_counter()
            nearly_feasible = self.guess_violation(w0, p) <= self.config.warm_violation
            check_s = time.perf_counter() - start  # charged to the solve
            if self.rti is not None and (continuation or (nearly_feasible and real_time)):
                cfg = self.config
                loose = (cfg.continuation_steps, cfg.continuation_tolerance) if continuation else ()
                step = self.rti.iterate(w0, p, *loose)
                if step.accepted:
                    return self._rti_plan(step, check_s, p_meet, v_ball, T, *loose[1:])
                check_s += step.solve_s  # not accepted: the full solve below, charged the step's time
                if continuation and not full_after_steps:
                    failed = self._refused(f"no plan by the steps alone: {step.reason}", T)
                    failed.reason, failed.solve_s, failed.iterations = "solver_failed", check_s, step.steps
                    return failed
            if nearly_feasible:
                out, stats, elapsed = self.warm_nlp.solve(p, w0, lam_g, lam_x)
                plan = self.plan_from_solution(out, stats, elapsed + check_s, p_meet, v_ball, T)
                if plan.success:
                    return plan
                # no plan from the small mu: fatrop from its default start, as "fatrop" would
                out, stats, elapsed = self.nlp.solve(p, w0, lam_g, lam_x)
                again = self.plan_from_solution(out, stats, plan.solve_s + elapsed, p_meet, v_ball, T)
                again.iterations += plan.iterations
                return again
            if continuation:  # charged the steps' time
                out, stats, elapsed = self.nlp.solve(p, w0, lam_g, lam_x)
                return self.plan_from_solution(out, stats, elapsed + check_s, p_meet, v_ball, T)
        out, stats, elapsed = self.nlp.solve(p, w0, lam_g, lam_x)
        return self.plan_from_solution(out, stats, elapsed, p_meet, v_ball, T)

    def _rti_plan(
        self, step: Any, check_s: float, p_meet: np.ndarray, v_ball: np.ndarray, T: float, within: float | None = None
    ) -> SpacePlan:
        """The plan of an accepted real-time iteration (``space_rti``): a success when its
        cup is within ``within`` (default ``config.rti_tolerance``) of p_meet (it violates
        nothing by more)."""
        out = {"x": step.w, "f": step.cost, "lam_g": step.lam_g, "lam_x": step.lam_x}
        stats = {"success": True, "return_status": f"real-time iteration, {step.steps} QP step(s)"}
        stats["iter_count"] = step.steps
        within = self.config.rti_tolerance if within is None else within
        tolerance = max(within, self.config.terminal_tolerance_m) * (1 + 1e-9)
        return self.plan_from_solution(
            out, stats, step.solve_s + check_s, p_meet, v_ball, T, backend=self.backend, tolerance=tolerance
        )

    def _plan_numbers_function(self, n_w: int, N: int) -> ca.Function:
        """(w, T) -> (z_cup at nodes 1..N, p_cup(q_N), a_cup(q_N), effort), one flat function."""
        n = self.boxes.dof
        w, T = ca.MX.sym("w", n_w), ca.MX.sym("T")
        poses = [self.pose(w[3 * n * k : 3 * n * k + n]) for k in range(N + 1)]  # x_k starts at 3nk
        heights = ca.vertcat(*[pose[2, 3] for pose in poses[1:]])
        outputs = [heights, poses[-1][:3, 3], poses[-1][:3, 2], self._effort(w, T)]
        return ca.Function("plan_numbers", [w, T], outputs).expand()

    def constraints(self, w: np.ndarray, p: np.ndarray) -> np.ndarray:
        """g(w, p), the OCP's constraint rows (with a fatrop-warm or rti back-end)."""
        return self._g(w, p)[0]

    def guess_violation(self, w: np.ndarray, p: np.ndarray) -> float:
        """max(lbg - g(w, p), g(w, p) - ubg, lbw - w, w - ubw, 0): how far a guess is from
        satisfying every constraint (rad, rad/s or m, whichever row is worst)."""
        g = self.constraints(w, p)
        rows = np.concatenate([self.ocp.lbg - g, g - self.ocp.ubg, self.ocp.lbw - w, w - self.ocp.ubw])
        return float(max(rows.max(), 0.0))

    def plan_from_solution(
        self,
        out: dict,
        stats: dict,
        elapsed: float,
        p_meet: np.ndarray,
        v_ball: np.ndarray,
        T: float,
        cost: float | None = None,
        backend: str | None = None,
        tolerance: float | None = None,
    ) -> SpacePlan:
        """The SpacePlan of a solver's output ``out`` (x: this OCP's decision vector, f, lam_g,
        lam_x) and ``stats``: the terminal error, the cone's angle and the lowest height
        evaluated from the plan, and no success unless the cup is on p_meet within the
        tolerance (``config.terminal_tolerance_m`` unless ``tolerance``; ``cost`` and
        ``backend`` replace the output's f and this solver's name)."""
        n, N = self.boxes.dof, self.config.N
        success, status, iterations = solver_status(stats)
        w = np.asarray(out["x"]).reshape(-1)[: self.nlp.n_w]
        X, U = unpack(w, n, N)
        heights, p_end, axis, effort = self._plan_numbers(w, T)
        terminal_error = float(np.linalg.norm(p_end - p_meet))
        cone = float(np.degrees(np.arccos(np.clip(axis @ incoming_direction(v_ball), -1.0, 1.0))))
        reason = ""
        if not success:
            reason = "solver_failed"
        elif not (terminal_error <= (tolerance or self.config.terminal_tolerance_m) and math.isfinite(w.sum())):
            success, reason = False, "solver_failed"
            status = f"{status} but the terminal error is {terminal_error:.2e} m"
        return SpacePlan(
            np.linspace(0.0, T, N + 1),
            X[:, :n],
            X[:, n:],
            U,
            success,
            status,
            reason,
            elapsed,
            float(T),
            float(effort[0]),
            float(out["f"]) if cost is None else float(cost),
            terminal_error,
            cone,
            float(heights.min()),
            iterations,
            self.backend if backend is None else backend,
            w,
            np.asarray(out["lam_g"]).reshape(-1),
            np.asarray(out["lam_x"]).reshape(-1),
        )

    def _refused(self, status: str, T: float) -> SpacePlan:
        n, N = self.boxes.dof, self.config.N
        nan = np.full((N + 1, n), np.nan)
        times, qddot = np.full(N + 1, np.nan), np.full((N, n), np.nan)
        return SpacePlan(times, nan, nan.copy(), qddot, False, status, "invalid_input", 0.0, float(T))
