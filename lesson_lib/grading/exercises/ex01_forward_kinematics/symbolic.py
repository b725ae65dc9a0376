"""Exercise 01's symbolic question, evaluated beside the student's code (``grading.symbolic``):
``fk_casadi`` built on a symbolic q and evaluated at the grader's joint values."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from lesson_lib.core.robot import ArmModel
from lesson_lib.grading.feedback import call_student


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
