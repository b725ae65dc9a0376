"""Exercise 04's symbolic questions, evaluated beside the student's code (``grading.symbolic``):
``dynamics_step`` on CasADi symbols, as the OCP calls it, and ``ocp_equalities`` built on symbols,
each evaluated at the grader's points."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from lesson_lib.core.robot import ArmModel
from lesson_lib.grading.feedback import as_pair, call_student


def dynamics_step_values(step: Callable, points: list[tuple[Any, ...]]) -> np.ndarray:
    """Build dynamics_step on CasADi symbols (as the OCP calls it) and evaluate the resulting
    Function at each (q, qdot, u, dt): an (n, 6) array of (q+, qdot+)."""
    import casadi as ca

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
