"""How an NLP gets solved: the solver back-ends, their options, warm starts and time caps.

Five back-ends solve the same parametric NLP (``lesson_lib bench`` compares them):
``opti-ipopt`` (the write-up's way, the measured baseline), ``ipopt`` on a prebuilt
Function, ``fatrop`` (structure-exploiting interior point), ``sqp-qrqp`` (SQP with an
active-set QP solver, primal and dual warm start: the default) and ``sqp-rti`` (the same SQP
stopped after one iteration: the real-time iteration, lesson 10).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from lesson_lib.mpc.config import MPCConfig


@dataclass(frozen=True)
class Backend:
    """How an NLP gets solved: a CasADi plugin and its options; whether the next solve
    reuses the duals (``dual_warm_start``); and whether it goes through ``casadi.Opti``
    (the write-up's way, kept as the measured baseline) rather than a prebuilt nlpsol
    Function.

    Time caps: IPOPT stops itself at ``max_cpu_time``.  fatrop and sqpmethod have no time
    option; their iteration caps bound how long they can run, and a plan that took more than
    ``MPCConfig.max_time_s`` of the solving thread's CPU time is refused
    (``ParametricNLP._capped``).  CPU time, not wall time: a solve that the operating system
    set aside while other processes ran is not charged for their time, so a campaign's records
    do not depend on the machine's load (throw i depends only on (seed, i)).  A Python iteration
    callback could stop them at the deadline, but it cost the SQP 17% of its median solve,
    while the iteration caps keep its slowest solve near 25 ms (``lesson_lib bench``)."""

    name: str
    plugin: str
    options: Callable[[MPCConfig], dict]
    dual_warm_start: bool = False
    via_opti: bool = False
    description: str = ""
    single_iteration: bool = False  # a real-time iteration: its one step is the plan


def ipopt_options(cfg: MPCConfig, expand: bool = True) -> dict:
    """IPOPT, silent, capped at ``max_iter`` iterations and ``max_time_s`` of CPU time."""
    return {
        "expand": expand,
        "print_time": False,
        "error_on_fail": False,
        "ipopt": {
            "print_level": 0,
            "sb": "yes",
            "max_iter": cfg.max_iter,
            "max_cpu_time": cfg.max_time_s,
            "tol": cfg.ipopt_tol,
            "constr_viol_tol": cfg.ipopt_tol,
        },
    }


def _opti_ipopt_options(cfg: MPCConfig) -> dict:
    return ipopt_options(cfg, expand=False)


def _sqp_options(cfg: MPCConfig) -> dict:
    """SQP with qrqp, tuned on recorded closed-loop problems (``lesson_lib bench``):

    * eigen-clip convexification: with CasADi's default regularisation the SQP crawled;
    * full steps, no line search (``max_iter_ls = 0``): from a warm start the full step is
      accepted anyway, and on the hardest recorded problems the line search stalled more
      often than it helped;
    * at most 10 SQP iterations of at most 50 QP iterations: a warm solve takes 2-3, and
      a problem that needs more is nearly always one whose target has become impossible,
      which the loop then hands to the closest-approach MPC."""
    return {
        "expand": True,
        "print_time": False,
        "error_on_fail": False,
        "print_header": False,
        "print_iteration": False,
        "print_status": False,
        "max_iter": min(cfg.max_iter, cfg.sqp_max_iter),
        "max_iter_ls": 0,
        "qpsol": "qrqp",
        "convexify_strategy": "eigen-clip",
        "tol_pr": cfg.sqp_tol,
        "tol_du": cfg.sqp_tol,
        "qpsol_options": {
            "print_iter": False,
            "print_header": False,
            "print_info": False,
            "error_on_fail": False,
            "max_iter": cfg.qp_max_iter,
        },
    }


def _rti_options(cfg: MPCConfig) -> dict:
    """The SQP above stopped after its first iteration: one QP per cycle (the real-time
    iteration of Diehl, Bock and Schloeder, 2005), warm-started from the shifted last plan and
    its duals."""
    return {**_sqp_options(cfg), "max_iter": 1}


def _fatrop_options(cfg: MPCConfig) -> dict:
    return {
        "expand": True,
        "print_time": False,
        "error_on_fail": False,
        "structure_detection": "auto",
        "debug": False,
        "fatrop": {"print_level": 0, "max_iter": cfg.max_iter, "tol": cfg.fatrop_tol},
    }


BACKENDS: dict[str, Backend] = {
    "opti-ipopt": Backend(
        "opti-ipopt",
        "ipopt",
        _opti_ipopt_options,
        via_opti=True,
        description="the write-up's configuration: casadi.Opti, IPOPT, primal warm start",
    ),
    "ipopt": Backend(
        "ipopt", "ipopt", ipopt_options, description="IPOPT on the expanded (SX) NLP, called as a prebuilt Function"
    ),
    "fatrop": Backend(
        "fatrop", "fatrop", _fatrop_options, description="fatrop, the structure-exploiting interior-point OCP solver"
    ),
    "sqp-qrqp": Backend(
        "sqp-qrqp",
        "sqpmethod",
        _sqp_options,
        dual_warm_start=True,
        description="SQP with the active-set QP solver qrqp, primal and dual warm start",
    ),
    "sqp-rti": Backend(
        "sqp-rti",
        "sqpmethod",
        _rti_options,
        dual_warm_start=True,
        single_iteration=True,
        description="one SQP iteration per cycle (real-time iteration), accepted when it lands within 1 cm",
    ),
}
DEFAULT_BACKEND = "sqp-qrqp"  # the fastest back-end that is as robust as IPOPT on the campaign (lesson_lib bench)


class ParametricNLP:
    """An NLP min f(w, p) s.t. lbw <= w <= ubw, lbg <= g(w, p) <= ubg, solved by a chosen
    back-end, with warm starts and caps.  Shared by the fixed-T and free-T problems."""

    def __init__(
        self,
        w: ca.MX,
        p: ca.MX,
        f: ca.MX,
        g: ca.MX,
        lbg: np.ndarray,
        ubg: np.ndarray,
        lbw: np.ndarray,
        ubw: np.ndarray,
        config: MPCConfig,
        backend: str,
    ):
        if backend not in BACKENDS:
            raise ValueError(f"unknown MPC back-end {backend!r}; choose one of {sorted(BACKENDS)}")
        self.config, self.backend = config, BACKENDS[backend]
        self.lbg, self.ubg, self.lbw, self.ubw = lbg, ubg, lbw, ubw
        self.n_w, self.n_g, self.n_p = w.numel(), g.numel(), p.numel()
        opts = self.backend.options(config)
        if self.backend.plugin == "fatrop":
            opts["equality"] = [bool(lo == hi) for lo, hi in zip(lbg, ubg, strict=False)]
        if self.backend.via_opti:
            self._build_opti(w, p, f, g, opts)
        else:
            self.solver = ca.nlpsol(
                "mpc_" + backend.replace("-", "_"), self.backend.plugin, {"x": w, "p": p, "f": f, "g": g}, opts
            )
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
            opti.bounded(self.lbg, g_o, self.ubg)
        )
        finite = np.flatnonzero(np.isfinite(self.lbw) | np.isfinite(self.ubw))
        opti.subject_to(opti.bounded(self.lbw[finite], self._w[finite.tolist()], self.ubw[finite]))
        opti.solver(self.backend.plugin, {k: v for k, v in opts.items() if k != "ipopt"}, opts["ipopt"])
        self.opti = opti

    def solve(
        self, p: np.ndarray, w0: np.ndarray, lam_g0: np.ndarray | None, lam_x0: np.ndarray | None
    ) -> tuple[dict, dict, float]:
        if self.backend.via_opti:
            return self._solve_opti(p, w0)
        args = self._args
        cpu_start, start = time.thread_time(), time.perf_counter()  # the CPU clock's system call outside the wall time
        args["x0"][:], args["p"][:] = w0, p
        same_problem = lam_g0 is not None and lam_g0.shape == (self.n_g,)
        same_problem = same_problem and lam_x0 is not None and lam_x0.shape == (self.n_w,)
        if self.backend.dual_warm_start and same_problem:  # duals of another problem are dropped
            args["lam_g0"][:], args["lam_x0"][:] = lam_g0, lam_x0
        else:
            args["lam_g0"][:], args["lam_x0"][:] = 0.0, 0.0
        self._evaluate()
        out = {name: value.copy() for name, value in self._res.items()}  # the buffers are reused
        out["f"] = float(out["f"][0])
        elapsed, cpu = time.perf_counter() - start, time.thread_time() - cpu_start
        return out, self._capped(self._buffer.stats(), cpu), elapsed

    def _capped(self, stats: dict, cpu_s: float) -> dict:
        """A plan that took more than ``max_time_s`` of CPU time is not used, whichever
        back-end made it (only IPOPT stops itself at the cap; see ``Backend``).
        fatrop reports a bare return code; it is put into words here."""
        status = str(stats.get("return_status", ""))
        if self.backend.plugin == "fatrop" and status.lstrip("-").isdigit():
            status = "Solve_Succeeded" if status == "0" else f"fatrop return code {status}"
            stats = {**stats, "return_status": status}
        if cpu_s > self.config.max_time_s:
            return {
                **stats,
                "return_status": f"time cap of {self.config.max_time_s} s of CPU time reached ({cpu_s:.3f} s)",
                "success": False,
            }
        return stats

    def _solve_opti(self, p: np.ndarray, w0: np.ndarray) -> tuple[dict, dict, float]:
        opti = self.opti
        cpu_start, start = time.thread_time(), time.perf_counter()
        opti.set_value(self._p, p)
        opti.set_initial(self._w, w0)
        try:
            opti.solve_limited()
        except RuntimeError:  # solve_limited raises only on errors inside CasADi itself
            pass
        out = {
            "x": opti.debug.value(self._w),
            "g": np.atleast_1d(opti.debug.value(self._g)),
            "lam_g": opti.debug.value(opti.lam_g),
            "lam_x": np.zeros(self.n_w),
            "f": opti.debug.value(opti.f),
        }
        elapsed, cpu = time.perf_counter() - start, time.thread_time() - cpu_start
        return out, self._capped(opti.stats(), cpu), elapsed


def solver_status(stats: dict) -> tuple[bool, str, int]:
    """(success, return status, iteration count) from a CasADi solver's stats."""
    return (
        bool(stats.get("success", False)),
        str(stats.get("return_status", "unknown")),
        int(stats.get("iter_count", 0)),
    )
