"""The real-time iteration for the 7-DOF meeting OCP [Diehl 2005], its QP solved by HPIPM
[Frison 2020].  Lesson 12.

A re-plan 50 ms after the last one starts from that plan shifted in time, which is already
nearly the answer: the ball's prediction moved by millimetres.  Instead of solving the OCP
again to convergence, the real-time iteration takes one step of sequential quadratic
programming from the shifted plan w: it linearises every constraint there and solves the
quadratic programme

    minimise    1/2 dw' H dw + grad f(w)' dw
    subject to  lbg <= g(w) + J(w) dw <= ubg,   lbw <= w + dw <= ubw,

with J = dg/dw and H = d^2 f / dw^2, the Hessian of the cost alone (Gauss-Newton: the
effort is a sum of squares, so H is constant for a given T, diagonal and positive on the
accelerations; the OCP's nonlinear squared residuals w |r(w)|^2 (velocity matching, the
upright stop: ``MeetingOCP.residuals``) enter as 2 w J_r' J_r, so the QP stays convex
without any regularisation; the constraints' curvature
is left out, which slows the convergence of repeated steps, not the point they converge to).
The dynamics are linear, so the step keeps them exactly; the terminal equality
p_cup(q_N) = p(T) is met to second order in the step: a prediction that moved by 1 cm leaves
the cup about 0.1 mm off after one step, and a second step takes that to micrometres.

The QP has the OCP's stage structure (w = [x_0, u_0, ..., x_N], each gap x_{k+1} - f(x_k,
u_k) followed by stage k's own constraints), which HPIPM's Riccati recursion exploits: one QP
costs less than half a warm fatrop solve (``lesson_lib bench``'s solve section).

Up to ``SpaceMPCConfig.rti_max_steps`` steps are taken (two by default: one is nearly always
enough).  The plan is accepted when it violates no constraint by more than
``SpaceMPCConfig.rti_tolerance`` (the cup's distance from p(T) among them); else
``SpaceFixedTimeMPC`` solves the OCP in full from the same guess (``space_mpc``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from lesson_lib.mpc.space_ocp import MeetingOCP
from lesson_lib.mpc.space_solvers import compiled_function

#: HPIPM's options: "balance" solves a recorded re-plan's QP in 8 interior-point iterations to
#: 2e-5 of qrqp's step; "speed_abs" (5 iterations) stopped 0.05 rad away, "speed" far off
HPIPM_OPTIONS = {"mode": "balance", "iter_max": 50}
#: HPIPM's four stopping residuals (stationarity, equalities, inequalities, complementarity)
RESIDUALS = ("res_g_max", "res_b_max", "res_d_max", "res_m_max")


def hpipm_options(qp_residual: float) -> dict:
    """``HPIPM_OPTIONS`` stopping once each of HPIPM's residuals is at most ``qp_residual``
    (balance's own default is 1e-8: ``SpaceMPCConfig.rti_qp_residual`` says why not here)."""
    if not 0.0 < qp_residual < 1.0:
        raise ValueError(f"need 0 < qp_residual < 1, got {qp_residual}")
    return {**HPIPM_OPTIONS, **dict.fromkeys(RESIDUALS, qp_residual)}


@dataclass(frozen=True)
class RTIStep:
    """The outcome of ``MeetingRTI.iterate``: the stepped decision vector ``w``, its ``cost``
    f(w), the QP's multipliers ``lam_g``, ``lam_x``, how many ``steps`` were taken, the
    worst constraint ``violation`` left (m, rad or rad/s), whether it is ``accepted``, in
    words why not (``reason``), and the wall time ``solve_s``."""

    w: np.ndarray
    cost: float
    lam_g: np.ndarray
    lam_x: np.ndarray
    steps: int
    violation: float
    accepted: bool
    reason: str
    solve_s: float


class MeetingRTI:
    """Gauss-Newton SQP steps on a ``MeetingOCP`` whose parameters are ``parameters``
    (the module's docstring), each QP solved by HPIPM on the OCP's stage structure until its
    residuals are at most ``qp_residual``."""

    def __init__(
        self,
        ocp: MeetingOCP,
        parameters: ca.MX,
        n: int,
        N: int,
        tolerance: float,
        max_steps: int,
        compiled: bool = False,
        qp_residual: float = 1e-8,
    ):
        if max_steps < 1 or not tolerance > 0:
            raise ValueError(f"need max_steps >= 1 and tolerance > 0, got {max_steps} and {tolerance}")
        self.tolerance, self.max_steps = tolerance, max_steps
        n_g = ocp.g.numel()
        self.lbg, self.ubg, self.lbw, self.ubw = ocp.lbg, ocp.ubg, ocp.lbw, ocp.ubw
        self.terminal_rows = ocp.terminal_rows
        w, g = ocp.w, ocp.g
        J = ca.jacobian(g, w)
        # Gauss-Newton on the OCP's squared residuals (velocity matching, the upright stop): their
        # w |r|^2 contributes 2 w J_r' J_r, positive semi-definite, where its exact Hessian is not
        squares = sum((weight * ca.sumsqr(r) for weight, r in ocp.residuals), ca.MX(0))
        H = ca.hessian(ocp.f - squares, w)[0]
        for weight, r in ocp.residuals:
            J_r = ca.jacobian(r, w)
            H = H + 2.0 * weight * ca.mtimes(J_r.T, J_r)
        linearised = ca.Function("rti_lin", [w, parameters], [g, J, ca.gradient(ocp.f, w), H]).expand()
        g_f = ca.Function("rti_g", [w, parameters], [g, ocp.f]).expand()
        if compiled:  # C for the two (``space_solvers``): the linearisation was 0.4 ms of a 1-2 ms step
            linearised, g_f = compiled_function(linearised), compiled_function(g_f)
        if len(ocp.gap_starts) != N or sum(ocp.stage_rows) + 2 * n * N != n_g:
            raise ValueError(f"the OCP's rows are not laid out in {N} stages of {n} joints")
        structure = {"N": N, "nx": [2 * n] * (N + 1), "nu": [n] * N + [0], "ng": list(ocp.stage_rows)}
        try:
            qp = ca.conic(
                "rti_qp",
                "hpipm",
                {"h": H.sparsity(), "a": J.sparsity()},
                {**structure, "error_on_fail": False, "print_time": False, "hpipm": hpipm_options(qp_residual)},
            )
        except RuntimeError as exc:  # no HPIPM in this CasADi, or a layout it refuses
            last = str(exc).strip().splitlines()[-1][:200]
            raise RuntimeError(f"the real-time iteration needs CasADi's HPIPM QP solver: {last}") from None
        # one step as one Function, w -> w + dw (with the QP's multipliers) and the constraints and
        # cost at w + dw: called on bound buffers (a bare conic's buffer kept its first answer)
        g_k, J_k, grad_k, H_k = linearised(w, parameters)
        lba, uba = ca.DM(self.lbg) - g_k, ca.DM(self.ubg) - g_k
        sol = qp(h=H_k, g=grad_k, a=J_k, lba=lba, uba=uba, lbx=ca.DM(self.lbw) - w, ubx=ca.DM(self.ubw) - w)
        w_next = w + sol["x"]
        g_next, f_next = g_f(w_next, parameters)
        outputs = [w_next, sol["lam_a"], sol["lam_x"], ca.densify(g_next), f_next]
        self._step = BoundFunction(ca.Function("rti_step", [w, parameters], outputs))

    def violation(self, g: np.ndarray, w: np.ndarray) -> float:
        """max(lbg - g, g - ubg, lbw - w, w - ubw, |p_cup(q_N) - p(T)|, 0): the worst
        violated row, or the cup's distance from the meeting point."""
        rows = np.concatenate([self.lbg - g, g - self.ubg, self.lbw - w, w - self.ubw])
        return float(max(rows.max(), np.linalg.norm(g[self.terminal_rows]), 0.0))

    def iterate(
        self, w0: np.ndarray, p: np.ndarray, max_steps: int | None = None, tolerance: float | None = None
    ) -> RTIStep:
        """Up to ``max_steps`` QP steps from w0, stopping once the plan violates nothing by
        more than ``tolerance`` (defaults: the constructor's; the continuation scan,
        ``space_meeting``, passes its own); never raises (a failed QP or a non-finite step
        is a reason)."""
        start = time.perf_counter()
        max_steps = self.max_steps if max_steps is None else max_steps
        tolerance = self.tolerance if tolerance is None else tolerance
        w = np.array(w0, dtype=float)
        lam_g, lam_x = np.zeros(self.lbg.size), np.zeros(w.size)
        steps, violation, reason, cost = 0, math.inf, "", math.nan
        try:
            for steps in range(1, max_steps + 1):
                w, lam_g, lam_x, g, f = self._step(w, p)
                cost = float(f[0])
                if not (np.all(np.isfinite(w)) and math.isfinite(cost)):
                    reason = f"the QP of step {steps} gave no finite step"
                    break
                violation = self.violation(g, w)
                if violation <= tolerance:
                    break
        except RuntimeError as exc:  # CasADi refused an evaluation: hand the problem to the full solve
            reason = f"the real-time iteration could not be evaluated: {str(exc).splitlines()[-1][:200]}"
        accepted = not reason and violation <= tolerance
        if not reason and not accepted:
            reason = f"{steps} step(s) left a constraint violated by {violation:.1e} > {tolerance:.0e}"
        return RTIStep(w, cost, lam_g, lam_x, steps, violation, accepted, reason, time.perf_counter() - start)


class BoundFunction:
    """A casadi Function evaluated on preallocated NumPy arrays (as ``ParametricNLP`` does:
    a plain call converts every argument and result, about 25 us a vector)."""

    def __init__(self, function: ca.Function):
        self._in = [np.zeros(function.nnz_in(i)) for i in range(function.n_in())]
        self._out = [np.zeros(function.nnz_out(i)) for i in range(function.n_out())]
        self._buffer, self._evaluate = function.buffer()
        for i, array in enumerate(self._in):
            self._buffer.set_arg(i, memoryview(array))
        for i, array in enumerate(self._out):
            self._buffer.set_res(i, memoryview(array))

    def __call__(self, *args: np.ndarray) -> tuple[np.ndarray, ...]:
        """The outputs (flat copies) for the inputs in order."""
        for array, value in zip(self._in, args, strict=True):
            array[:] = value
        self._evaluate()
        return tuple(a.copy() for a in self._out)
