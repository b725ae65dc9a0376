"""Model predictive control of the arm towards the predicted crossing.  Lessons 04 and 05.

Each joint is a double integrator, state x = [q; qdot] (6), control u = qddot (3).  With
N intervals of length dt, the exact discretisation under piecewise-constant u is

    q_{k+1}    = q_k + qdot_k dt + u_k dt^2 / 2
    qdot_{k+1} = qdot_k + u_k dt

Fixed-time MPC (the course's controller): with the horizon fixed to the time left until
the ball crosses the plane, T, and dt = T / N,

    minimise    sum_k u_k' W u_k + 10 |qdot_N|^2,      W = diag(0.01, 1, 1)
    subject to  x_0 = measured state,  the dynamics above,
                FK(q_N) = predicted crossing (x, z),
                q, qdot, u inside their boxes at every node.

Free-time MPC (the first attempt, for lesson 04): T becomes a decision variable, the cost
is 10 T + 0.001 |U|^2 and the target is the ball's predicted position at time T, which
must also lie in the arm's plane.

The problem is built once as a CasADi NLP with parameters (x_0, target, T) and re-solved
every cycle from a warm start.  Decision variables are ordered stage by stage,
w = [x_0, u_0, x_1, u_1, ..., x_N], which structure-exploiting solvers need.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import casadi as ca
import numpy as np

from .robot import ArmModel

NX, NU = 6, 3


def double_integrator_step(q: Any, qdot: Any, u: Any, dt: Any) -> tuple[Any, Any]:
    """q+ = q + qdot dt + u dt^2 / 2,  qdot+ = qdot + u dt  (NumPy or CasADi)."""
    return q + qdot * dt + 0.5 * u * dt**2, qdot + u * dt


@dataclass(frozen=True)
class MPCConfig:
    """Horizon, weights and solver caps of the MPC."""

    N: int = 20
    W: tuple[float, float, float] = (0.01, 1.0, 1.0)
    terminal_velocity_weight: float = 10.0
    max_iter: int = 100
    max_time_s: float = 0.25


@dataclass
class MPCResult:
    """One solve: whether it succeeded and why, the plan (states X (N+1, 6), controls
    U (N, 3)) over horizon T, iteration count and wall time, and what a warm start of the
    next solve needs (primal w, duals lam_g and lam_x)."""

    success: bool
    status: str
    X: np.ndarray
    U: np.ndarray
    T: float
    iterations: int
    solve_time_s: float
    backend: str
    w: np.ndarray = field(repr=False)
    lam_g: np.ndarray = field(repr=False)
    lam_x: np.ndarray = field(repr=False)
    cost: float = math.nan
    terminal_error: float = math.nan

    @property
    def N(self) -> int:
        return self.U.shape[0]

    @property
    def dt(self) -> float:
        return self.T / self.N

    @property
    def node_times(self) -> np.ndarray:
        return np.linspace(0.0, self.T, self.N + 1)

    def state_at(self, t: float | np.ndarray) -> np.ndarray:
        """The planned state at time(s) t after the plan's start, exactly as the model
        moves between nodes (quadratic in q, linear in qdot); held at the end."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.T)
        k = np.minimum((t / self.dt).astype(int), self.N - 1)
        tau = (t - k * self.dt)[..., None]
        q, qdot, u = self.X[k, :3], self.X[k, 3:], self.U[k]
        q_t, qdot_t = double_integrator_step(q, qdot, u, tau)
        return np.concatenate([q_t, qdot_t], axis=-1)

    def position_at(self, t: float) -> np.ndarray:
        """The planned q at one time t (the loop's per-step query of ``state_at``)."""
        t = min(max(t, 0.0), self.T)
        k = min(int(t / self.dt), self.N - 1)
        tau = t - k * self.dt
        return self.X[k, :3] + self.X[k, 3:] * tau + 0.5 * self.U[k] * tau * tau

    def control_at(self, t: float | np.ndarray) -> np.ndarray:
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.T)
        k = np.minimum((t / self.dt).astype(int), self.N - 1)
        return self.U[k]


def pack(X: np.ndarray, U: np.ndarray) -> np.ndarray:
    """Stage-wise decision vector [x_0, u_0, x_1, u_1, ..., x_N]."""
    return np.concatenate([np.hstack([X[:-1], U]).ravel(), X[-1]])


def unpack(w: np.ndarray, N: int) -> tuple[np.ndarray, np.ndarray]:
    w = np.asarray(w, dtype=float).reshape(-1)
    body = w[: N * (NX + NU)].reshape(N, NX + NU)
    X = np.vstack([body[:, :NX], w[N * (NX + NU):][None, :]])
    return X, body[:, NX:].copy()


def straight_line_guess(x0: np.ndarray, q_goal: np.ndarray | None, T: float, N: int) -> np.ndarray:
    """A cold-start guess: joints move at constant speed from x0's q to q_goal in time T
    (or stay where they are when there is no usable q_goal)."""
    if q_goal is None or not np.all(np.isfinite(q_goal)):
        q_goal = x0[:3]
    s = np.linspace(0.0, 1.0, N + 1)[:, None]
    q = x0[:3] + s * (q_goal - x0[:3])
    qdot = np.repeat(((q_goal - x0[:3]) / max(T, 1e-6))[None, :], N + 1, axis=0)
    X = np.hstack([q, qdot])
    X[0] = x0
    return pack(X, np.zeros((N, NU)))


def shifted_guess(previous: MPCResult, elapsed: float, x0: np.ndarray, T: float) -> np.ndarray:
    """Warm start: the previous plan, re-sampled at the new nodes.

    The new horizon starts ``elapsed`` seconds into the previous plan and lasts T; node k
    falls at elapsed + k T / N on the previous plan's clock.  The first node is replaced by
    the measured state x0."""
    N = previous.N
    t_nodes = elapsed + np.linspace(0.0, T, N + 1)
    X = previous.state_at(t_nodes)
    X[0] = x0
    U = previous.control_at(t_nodes[:-1] + 0.5 * T / N)
    return pack(X, U)


# ------------------------------------------------------------------- solver back-ends
@dataclass(frozen=True)
class Backend:
    """How an NLP gets solved: a CasADi plugin and its options; whether the next solve
    reuses the duals (``dual_warm_start``); and whether it goes through ``casadi.Opti``
    (the write-up's way, kept as the measured baseline) rather than a prebuilt nlpsol
    Function.

    Time caps: IPOPT stops itself at ``max_wall_time``.  fatrop and sqpmethod have no time
    option; their iteration caps bound how long they can run, and a plan that arrives after
    ``MPCConfig.max_time_s`` is refused (``_ParametricNLP._capped``).  A Python iteration
    callback could stop them at the deadline, but it cost the SQP 17% of its median solve,
    while the iteration caps keep its slowest solve near 25 ms (``lesson_lib bench``)."""

    name: str
    plugin: str
    options: Callable[[MPCConfig], dict]
    dual_warm_start: bool = False
    via_opti: bool = False
    description: str = ""


def _ipopt_options(cfg: MPCConfig, expand: bool = True) -> dict:
    return {"expand": expand, "print_time": False, "error_on_fail": False,
            "ipopt": {"print_level": 0, "sb": "yes", "max_iter": cfg.max_iter,
                      "max_wall_time": cfg.max_time_s, "tol": 1e-8, "constr_viol_tol": 1e-8}}


def _opti_ipopt_options(cfg: MPCConfig) -> dict:
    return _ipopt_options(cfg, expand=False)


def _sqp_options(cfg: MPCConfig) -> dict:
    """SQP with qrqp, tuned on recorded closed-loop problems (``lesson_lib bench``):

    * eigen-clip convexification: with CasADi's default regularisation the SQP crawled;
    * full steps, no line search (``max_iter_ls = 0``): from a warm start the full step is
      accepted anyway, and on the hardest recorded problems the line search stalled more
      often than it helped;
    * at most 10 SQP iterations of at most 50 QP iterations: a warm solve takes 2-3, and
      a problem that needs more is nearly always one whose target has become impossible,
      which the loop then hands to the closest-approach MPC."""
    return {"expand": True, "print_time": False, "error_on_fail": False, "print_header": False,
            "print_iteration": False, "print_status": False, "max_iter": min(cfg.max_iter, 10),
            "max_iter_ls": 0, "qpsol": "qrqp", "convexify_strategy": "eigen-clip",
            "tol_pr": 1e-6, "tol_du": 1e-6,
            "qpsol_options": {"print_iter": False, "print_header": False, "print_info": False,
                              "error_on_fail": False, "max_iter": 50}}


def _fatrop_options(cfg: MPCConfig) -> dict:
    return {"expand": True, "print_time": False, "error_on_fail": False,
            "structure_detection": "auto", "debug": False,
            "fatrop": {"print_level": 0, "max_iter": cfg.max_iter, "tol": 1e-8}}


BACKENDS: dict[str, Backend] = {
    "opti-ipopt": Backend("opti-ipopt", "ipopt", _opti_ipopt_options, via_opti=True,
                          description="the write-up's configuration: casadi.Opti, IPOPT, primal warm start"),
    "ipopt": Backend("ipopt", "ipopt", _ipopt_options,
                     description="IPOPT on the expanded (SX) NLP, called as a prebuilt Function"),
    "fatrop": Backend("fatrop", "fatrop", _fatrop_options,
                      description="fatrop, the structure-exploiting interior-point OCP solver"),
    "sqp-qrqp": Backend("sqp-qrqp", "sqpmethod", _sqp_options, dual_warm_start=True,
                        description="SQP with the active-set QP solver qrqp, primal and dual warm start"),
}
DEFAULT_BACKEND = "sqp-qrqp"  # the fastest back-end that is as robust as IPOPT on the campaign (lesson_lib bench)


def node_bounds(arm: ArmModel, N: int) -> tuple[np.ndarray, np.ndarray]:
    """Box limits on w = [x_0, u_0, ..., x_N]: q, qdot and u inside their limits at every
    node, none on x_0, which the initial constraint fixes to the measured state (a measured
    state just outside a limit must not make the problem infeasible)."""
    x_lo = np.concatenate([arm.q_lower, -arm.qdot_max])
    x_hi = np.concatenate([arm.q_upper, arm.qdot_max])
    free = np.full(NX, np.inf)
    lo = [np.concatenate([-free, -arm.qddot_max])] + [np.concatenate([x_lo, -arm.qddot_max])] * (N - 1) + [x_lo]
    hi = [np.concatenate([free, arm.qddot_max])] + [np.concatenate([x_hi, arm.qddot_max])] * (N - 1) + [x_hi]
    return np.concatenate(lo), np.concatenate(hi)


class _ParametricNLP:
    """An NLP min f(w, p) s.t. lbw <= w <= ubw, lbg <= g(w, p) <= ubg, solved by a chosen
    back-end, with warm starts and caps.  Shared by the fixed-T and free-T problems."""

    def __init__(self, w: ca.MX, p: ca.MX, f: ca.MX, g: ca.MX, lbg: np.ndarray, ubg: np.ndarray,
                 lbw: np.ndarray, ubw: np.ndarray, config: MPCConfig, backend: str):
        if backend not in BACKENDS:
            raise ValueError(f"unknown MPC back-end {backend!r}; choose one of {sorted(BACKENDS)}")
        self.config, self.backend = config, BACKENDS[backend]
        self.lbg, self.ubg, self.lbw, self.ubw = lbg, ubg, lbw, ubw
        self.n_w, self.n_g, self.n_p = w.numel(), g.numel(), p.numel()
        opts = self.backend.options(config)
        if self.backend.plugin == "fatrop":
            opts["equality"] = [bool(lo == hi) for lo, hi in zip(lbg, ubg)]
        if self.backend.via_opti:
            self._build_opti(w, p, f, g, opts)
        else:
            self.solver = ca.nlpsol("mpc_" + backend.replace("-", "_"), self.backend.plugin,
                                    {"x": w, "p": p, "f": f, "g": g}, opts)
            self._bind_buffers()

    def _bind_buffers(self) -> None:
        """Evaluate the solver on preallocated NumPy arrays (``Function.buffer``).

        A plain call converts every argument from NumPy to a CasADi matrix and back, about
        25 us per vector: for the six inputs, a quarter of a warm SQP solve.  The buffers
        are bound once; the constant bounds are written once; a solve only copies x0, p and
        the duals in and the results out."""
        s = self.solver
        self._args = {s.name_in(i): np.zeros(s.nnz_in(i)) for i in range(s.n_in())}
        self._res = {s.name_out(i): np.zeros(s.nnz_out(i)) for i in range(s.n_out())}
        self._buffer, self._evaluate = s.buffer()
        for i in range(s.n_in()):
            self._buffer.set_arg(i, memoryview(self._args[s.name_in(i)]))
        for i in range(s.n_out()):
            self._buffer.set_res(i, memoryview(self._res[s.name_out(i)]))
        for name, value in (("lbx", self.lbw), ("ubx", self.ubw), ("lbg", self.lbg), ("ubg", self.ubg)):
            self._args[name][:] = value

    def _build_opti(self, w: ca.MX, p: ca.MX, f: ca.MX, g: ca.MX, opts: dict) -> None:
        """The same NLP written the Opti way: variables, parameters, subject_to."""
        fg = ca.Function("fg", [w, p], [f, g])
        opti = ca.Opti()
        self._w, self._p = opti.variable(self.n_w), opti.parameter(self.n_p)
        f_o, g_o = fg(self._w, self._p)
        opti.minimize(f_o)
        self._g = g_o
        opti.subject_to(g_o == 0) if np.all(self.lbg == self.ubg) else opti.subject_to(
            opti.bounded(self.lbg, g_o, self.ubg))
        finite = np.flatnonzero(np.isfinite(self.lbw) | np.isfinite(self.ubw))
        opti.subject_to(opti.bounded(self.lbw[finite], self._w[finite.tolist()], self.ubw[finite]))
        opti.solver(self.backend.plugin, {k: v for k, v in opts.items() if k != "ipopt"}, opts["ipopt"])
        self.opti = opti

    def solve(self, p: np.ndarray, w0: np.ndarray, lam_g0: np.ndarray | None,
              lam_x0: np.ndarray | None) -> tuple[dict, dict, float]:
        if self.backend.via_opti:
            return self._solve_opti(p, w0)
        args = self._args
        start = time.perf_counter()
        args["x0"][:], args["p"][:] = w0, p
        if self.backend.dual_warm_start and lam_g0 is not None and lam_g0.shape == (self.n_g,):
            args["lam_g0"][:], args["lam_x0"][:] = lam_g0, lam_x0
        else:
            args["lam_g0"][:], args["lam_x0"][:] = 0.0, 0.0
        self._evaluate()
        out = {name: value.copy() for name, value in self._res.items()}  # the buffers are reused
        out["f"] = float(out["f"][0])
        elapsed = time.perf_counter() - start
        return out, self._capped(self._buffer.stats(), elapsed), elapsed

    def _capped(self, stats: dict, elapsed: float) -> dict:
        """A plan that arrives after its deadline is not used, whichever back-end made it
        (only IPOPT stops itself at the deadline; see ``Backend``).
        fatrop reports a bare return code; it is put into words here."""
        status = str(stats.get("return_status", ""))
        if self.backend.plugin == "fatrop" and status.lstrip("-").isdigit():
            status = "Solve_Succeeded" if status == "0" else f"fatrop return code {status}"
            stats = {**stats, "return_status": status}
        if elapsed > self.config.max_time_s:
            return {**stats, "return_status": f"time cap of {self.config.max_time_s} s reached "
                    f"({elapsed:.3f} s)", "success": False}
        return stats

    def _solve_opti(self, p: np.ndarray, w0: np.ndarray) -> tuple[dict, dict, float]:
        opti = self.opti
        start = time.perf_counter()
        opti.set_value(self._p, p)
        opti.set_initial(self._w, w0)
        try:
            opti.solve_limited()
        except RuntimeError:  # solve_limited raises only on errors inside CasADi itself
            pass
        out = {"x": opti.debug.value(self._w), "g": np.atleast_1d(opti.debug.value(self._g)),
               "lam_g": opti.debug.value(opti.lam_g),
               "lam_x": np.zeros(self.n_w), "f": opti.debug.value(opti.f)}
        elapsed = time.perf_counter() - start
        return out, self._capped(opti.stats(), elapsed), elapsed


def _status(stats: dict) -> tuple[bool, str, int]:
    """(success, return status, iteration count) from a CasADi solver's stats."""
    return bool(stats.get("success", False)), str(stats.get("return_status", "unknown")), int(stats.get("iter_count", 0))


class FixedTimeMPC:
    """Minimum-effort motion that puts the end effector on a target at exactly time T.

    Built once; ``solve(x0, target_xz, T, warm_start)`` re-parameterises and solves it.

    With ``closest_approach=True`` the terminal equality becomes the main cost,
    J = |FK(q_N) - target|^2 / (1 mm)^2 + 1e-4 (the effort above): always feasible, it gives
    the nearest the arm can get in time T, effort only breaking ties (the loop's fall-back
    when the exact interception has become impossible)."""

    def __init__(self, arm: ArmModel, config: MPCConfig = MPCConfig(), backend: str = DEFAULT_BACKEND,
                 closest_approach: bool = False):
        self.arm, self.config, self.closest_approach = arm, config, closest_approach
        N = config.N
        x0, target, T = ca.MX.sym("x0", NX), ca.MX.sym("target", 2), ca.MX.sym("T")
        dt = T / N
        Xs = [ca.MX.sym(f"x{k}", NX) for k in range(N + 1)]
        Us = [ca.MX.sym(f"u{k}", NU) for k in range(N)]
        W = ca.diag(ca.DM(config.W))
        cost, g = 0, [Xs[0] - x0]
        for k in range(N):
            q_next, qdot_next = double_integrator_step(Xs[k][:3], Xs[k][3:], Us[k], dt)
            g.append(Xs[k + 1] - ca.vertcat(q_next, qdot_next))
            cost += ca.mtimes([Us[k].T, W, Us[k]])
        qdot_N = Xs[N][3:]
        cost += config.terminal_velocity_weight * ca.dot(qdot_N, qdot_N)
        terminal_gap = arm.fk_casadi(Xs[N][:3]) - target
        if closest_approach:
            cost = 1e6 * ca.dot(terminal_gap, terminal_gap) + 1e-4 * cost
        else:
            g.append(terminal_gap)
        w = ca.vertcat(*[v for k in range(N) for v in (Xs[k], Us[k])], Xs[N])
        n_g = NX * (N + 1) + (0 if closest_approach else 2)
        self.lbw, self.ubw = node_bounds(arm, N)
        self._nlp = _ParametricNLP(w, ca.vertcat(x0, target, T), cost, ca.vertcat(*g),
                                   np.zeros(n_g), np.zeros(n_g), self.lbw, self.ubw, config, backend)

    @property
    def backend(self) -> str:
        return self._nlp.backend.name

    def solve(self, x0: np.ndarray, target_xz: np.ndarray, T: float,
              warm_start: np.ndarray | None = None, previous: MPCResult | None = None,
              q_goal: np.ndarray | None = None) -> MPCResult:
        """Solve for horizon T from state x0 to target (x, z).

        The initial guess is ``warm_start`` (a decision vector) when given, else a straight
        line to ``q_goal`` (for example the IK of the target), else the state held still.
        ``previous`` supplies duals for back-ends that warm-start them."""
        x0 = np.asarray(x0, dtype=float).reshape(NX)
        target_xz = np.asarray(target_xz, dtype=float).reshape(2)
        N = self.config.N
        if not (np.all(np.isfinite(x0)) and np.all(np.isfinite(target_xz)) and math.isfinite(T)) or T <= 0:
            return self._failed(f"invalid problem data: x0 {x0}, target {target_xz}, T {T}", T)
        if warm_start is None:
            warm_start = straight_line_guess(x0, q_goal, T, N)
        p = np.concatenate([x0, target_xz, [T]])
        same = previous is not None and previous.backend == self.backend  # duals from this solver only
        lam_g = previous.lam_g if same else None
        lam_x = previous.lam_x if same else None
        out, stats, elapsed = self._nlp.solve(p, warm_start, lam_g, lam_x)
        success, status, iterations = _status(stats)
        w = np.asarray(out["x"]).reshape(-1)
        X, U = unpack(w, N)
        # |FK(q_N) - target|: the NLP's terminal constraint, last in g, evaluated at the solution
        terminal_gap = self.arm.fk(X[-1, :3]) - target_xz if self.closest_approach else out["g"][-2:]
        terminal_error = math.hypot(*terminal_gap)
        if success and not self.closest_approach and not (terminal_error <= 1e-5 and math.isfinite(w.sum())):
            success, status = False, f"{status} but the terminal error is {terminal_error:.2e} m"
        return MPCResult(success, status, X, U, float(T), iterations, elapsed, self.backend, w,
                         np.asarray(out["lam_g"]).reshape(-1), np.asarray(out["lam_x"]).reshape(-1),
                         float(out["f"]), float(terminal_error))

    def _failed(self, status: str, T: float) -> MPCResult:
        N = self.config.N
        nan = np.full(1, np.nan)
        return MPCResult(False, status, np.full((N + 1, NX), np.nan), np.full((N, NU), np.nan),
                         float(T), 0, 0.0, self.backend, nan, nan, nan)


@dataclass(frozen=True)
class FreeTimeResult:
    """A free-time solve: the plan, and the interception time T the solver chose."""

    result: MPCResult
    T: float


class FreeTimeMPC:
    """The write-up's first attempt: T is a decision variable, cost 10 T + 0.001 |U|^2,
    terminal constraint FK(q_N) = ball(t_now + T) in x and z, and ball_y(t_now + T) = y_plane,
    the ball given by a fitted quadratic trajectory (parameters: its coefficients)."""

    def __init__(self, arm: ArmModel, config: MPCConfig = MPCConfig(),
                 T_bounds: tuple[float, float] = (0.05, 3.0), backend: str = "ipopt"):
        self.arm, self.config, self.T_bounds = arm, config, T_bounds
        N = config.N
        x0 = ca.MX.sym("x0", NX)
        coeffs = ca.MX.sym("ball", 7)  # x0 vx y0 vy z0 vz a, in time since now
        T = ca.MX.sym("T")
        dt = T / N
        Xs = [ca.MX.sym(f"x{k}", NX) for k in range(N + 1)]
        Us = [ca.MX.sym(f"u{k}", NU) for k in range(N)]
        cost, g = 10 * T, [Xs[0] - x0]
        for k in range(N):
            q_next, qdot_next = double_integrator_step(Xs[k][:3], Xs[k][3:], Us[k], dt)
            g.append(Xs[k + 1] - ca.vertcat(q_next, qdot_next))
            cost += 0.001 * ca.dot(Us[k], Us[k])
        ball = ca.vertcat(coeffs[0] + coeffs[1] * T, coeffs[2] + coeffs[3] * T,
                          coeffs[4] + coeffs[5] * T + 0.5 * coeffs[6] * T**2)
        g.append(arm.fk_casadi(Xs[N][:3]) - ball[[0, 2]])
        g.append(ball[1] - arm.y_plane)
        w = ca.vertcat(*[v for k in range(N) for v in (Xs[k], Us[k])], Xs[N], T)
        n_g = NX * (N + 1) + 3
        lbw, ubw = node_bounds(arm, N)
        self.lbw = np.append(lbw, T_bounds[0])
        self.ubw = np.append(ubw, T_bounds[1])
        self._nlp = _ParametricNLP(w, ca.vertcat(x0, coeffs), cost, ca.vertcat(*g),
                                   np.zeros(n_g), np.zeros(n_g), self.lbw, self.ubw, config, backend)

    def solve(self, x0: np.ndarray, ball_coefficients: Sequence[float], T_guess: float,
              q_goal: np.ndarray | None = None) -> FreeTimeResult:
        """Solve from state x0 for a ball x = c0 + c1 t, y = c2 + c3 t,
        z = c4 + c5 t + c6 t^2 / 2 (t from now), starting the search at T_guess."""
        x0 = np.asarray(x0, dtype=float).reshape(NX)
        N = self.config.N
        coefficients = np.asarray(ball_coefficients, dtype=float).reshape(7)
        if not (np.all(np.isfinite(x0)) and np.all(np.isfinite(coefficients)) and math.isfinite(T_guess)):
            raise ValueError(f"invalid problem data: x0 {x0}, ball {coefficients}, T_guess {T_guess}")
        guess = np.append(straight_line_guess(x0, q_goal, T_guess, N), T_guess)
        p = np.concatenate([x0, coefficients])
        out, stats, elapsed = self._nlp.solve(p, guess, None, None)
        success, status, iterations = _status(stats)
        w = np.asarray(out["x"]).reshape(-1)
        T = float(w[-1])
        X, U = unpack(w[:-1], N)
        result = MPCResult(success, status, X, U, T, iterations, elapsed, self._nlp.backend.name, w,
                           np.asarray(out["lam_g"]).reshape(-1), np.asarray(out["lam_x"]).reshape(-1),
                           float(out["f"]))
        return FreeTimeResult(result, T)


def fit_coefficients_from_now(fit: Any, t_now: float) -> np.ndarray:
    """A TrajectoryFit re-expressed in time since t_now, as FreeTimeMPC takes it."""
    p, v = fit.position(t_now), fit.velocity(t_now)
    return np.array([p[0], v[0], p[1], v[1], p[2], v[2], fit.gravity])
