"""The CasADi questions, evaluated where the student's code is: a student's function that
builds a CasADi expression (``fk_casadi``, ``dynamics_step`` on symbols, ``ocp_equalities``)
cannot send that expression to the grader as data, so it is built and evaluated beside the
student's code, at points the grader chose, and only the numbers go back.  The grader then
judges the numbers as it judges any other answer (``ex01_forward_kinematics``,
``ex04_ocp``).

``symbolic_values(fn, adapter, *args)`` is what a check calls: for a function of the
submission's confined process (``harness.RemoteFunction``) it asks that process to run the
adapter; for a function in this process (the in-process unit tests) it runs it here."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from lesson_lib.core.robot import ArmModel
from lesson_lib.grading.feedback import RemoteCall, call_student


def fk_casadi_values(
    fk_casadi: Callable, arm: ArmModel, kind: str, Q: np.ndarray
) -> tuple[tuple[int, int], np.ndarray]:
    """Build fk_casadi(q, arm) on a symbolic q (``kind`` "SX" or "MX"), then evaluate it at
    each row of Q: (the expression's shape, an (n, entries) array)."""
    import casadi as ca

    sym = {"SX": ca.SX, "MX": ca.MX}[kind]
    q_sym = sym.sym("q", 3)
    expr = call_student(fk_casadi, q_sym, arm, what=f"fk_casadi(q, arm) with a symbolic {kind} q", seconds=None)
    try:
        if isinstance(expr, (list, tuple, np.ndarray)):
            expr = ca.vertcat(*list(np.asarray(expr, dtype=object).reshape(-1)))
        f = ca.Function("fk", [q_sym], [expr])
    except Exception as exc:
        raise AssertionError(
            f"fk_casadi must return a CasADi expression built from the symbolic q "
            f"(use ca.cos, ca.sin and ca.vertcat); building a Function from what it "
            f"returned ({str(expr)[:200]}) failed: {exc}"
        ) from None
    shape = tuple(int(n) for n in f.size_out(0))
    values = np.array([np.asarray(f(q), dtype=float).reshape(-1) for q in np.asarray(Q, dtype=float)])
    return (shape[0], shape[1]), values


def dynamics_step_values(step: Callable, points: list[tuple[Any, ...]]) -> np.ndarray:
    """Build dynamics_step on CasADi symbols (as the OCP calls it) and evaluate the resulting
    Function at each (q, qdot, u, dt): an (n, 6) array of (q+, qdot+)."""
    import casadi as ca

    from lesson_lib.grading.feedback import as_pair

    x, u, dt = ca.SX.sym("x", 6), ca.SX.sym("u", 3), ca.SX.sym("dt")
    out = call_student(
        step, x[:3], x[3:], u, dt, what="dynamics_step on CasADi symbols (as the OCP calls it)", seconds=None
    )
    try:
        f = ca.Function("step", [x, u, dt], [ca.vertcat(*as_pair(out, "dynamics_step"))])
    except AssertionError:
        raise
    except Exception as exc:
        raise AssertionError(
            f"dynamics_step must also work on CasADi symbols (use only +, -, *, /, **): {exc}"
        ) from None
    rows = []
    for q, qdot, uu, h in points:
        rows.append(np.asarray(f(np.concatenate([q, qdot]), uu, h), dtype=float).reshape(-1))
    return np.array(rows)


def ocp_equalities_values(
    ocp_equalities: Callable, arm: ArmModel, N: int, points: list[tuple[Any, ...]]
) -> tuple[int, np.ndarray]:
    """Build ocp_equalities(X, U, x0, target, T, arm) on symbols and evaluate g at each
    (w = (X, U) flattened, x0, target, T): (the number of equalities, an (n, that) array)."""
    import casadi as ca

    X = [ca.MX.sym(f"x{k}", 6) for k in range(N + 1)]
    U = [ca.MX.sym(f"u{k}", 3) for k in range(N)]
    x0, target, T = ca.MX.sym("x0", 6), ca.MX.sym("target", 2), ca.MX.sym("T")
    g = call_student(
        ocp_equalities,
        X,
        U,
        x0,
        target,
        T,
        arm,
        what=f"ocp_equalities(X, U, x0, target, T, arm) with N = {N}",
        seconds=None,
    )
    try:
        g = ca.vertcat(*g) if isinstance(g, (list, tuple)) else g
        f = ca.Function("g", [ca.vertcat(*X, *U), x0, target, T], [ca.vec(g)])
    except Exception as exc:
        raise AssertionError(
            "ocp_equalities must return a list of CasADi expressions (or one vertcat) built "
            f"from X, U, x0, target and T: {exc}"
        ) from None
    n = int(f.numel_out(0))
    if n == 0:
        return 0, np.zeros((len(points), 0))
    return n, np.array([np.asarray(f(w, a, b, t), dtype=float).reshape(-1) for w, a, b, t in points])


ADAPTERS: dict[str, Callable[..., Any]] = {
    "fk_casadi": fk_casadi_values,
    "dynamics_step": dynamics_step_values,
    "ocp_equalities": ocp_equalities_values,
}


def symbolic_values(fn: Any, adapter: str, *args: Any, what: str, seconds: float = 10.0) -> Any:
    """``ADAPTERS[adapter](fn, *args)``, run where ``fn`` lives: in the submission's confined
    process for a remote function, here for a local one."""
    if not callable(fn):
        raise AssertionError(f"{what}: the function is not defined (run its cell first)")
    if isinstance(fn, RemoteCall):
        return fn.symbolic(adapter, args, what=what, seconds=seconds)
    return ADAPTERS[adapter](fn, *args)
