"""Exercise 04's pipeline: a fixed-time MPC built from the student's equalities and bounds
(``StudentFixedTimeMPC``), and the OCP's equalities written with the student's dynamics step
(``student_dynamics_in_mpc``)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from lesson_lib.core.robot import ArmModel

__all__ = [  # what the notebooks call, as grading.NAME
    "StudentFixedTimeMPC",
    "student_dynamics_in_mpc",
]


def StudentFixedTimeMPC(arm: ArmModel, ocp_equalities: Callable, node_bounds: Callable, config: Any = None) -> Any:
    """A fixed-time MPC built from the student's equalities and node bounds, with lesson 05's
    cost  sum_k u_k' W u_k + 10 |qdot_N|^2  and IPOPT: the course's own ``FixedTimeMPC``
    (one transcription), its equalities and bounds replaced by the student's, so it can
    replace the loop's MPC.  (A function, so that importing ``grading`` does not load CasADi.)"""
    from lesson_lib.mpc import FixedTimeMPC, MPCConfig, pack

    config = config or MPCConfig()
    X_lo, X_hi, U_lo, U_hi = (np.asarray(b, dtype=float) for b in node_bounds(arm, config.N))
    return FixedTimeMPC(
        arm,
        config,
        "ipopt",
        equalities=ocp_equalities,
        bounds=(pack(X_lo, U_lo), pack(X_hi, U_hi)),
        label="ipopt (your OCP)",
    )


def student_dynamics_in_mpc(dynamics_step: Callable) -> Callable:
    """Equalities of the OCP written with the student's dynamics step (for a pipeline run that
    isolates the dynamics)."""
    import casadi as ca

    def equalities(X: list, U: list, x0: Any, target: Any, T: Any, arm: ArmModel) -> list:
        dt = T / len(U)
        g = [X[0] - x0]
        for k in range(len(U)):
            q_next, qdot_next = dynamics_step(X[k][:3], X[k][3:], U[k], dt)
            g.append(X[k + 1] - ca.vertcat(q_next, qdot_next))
        g.append(arm.fk_casadi(X[-1][:3]) - target)
        return g

    return equalities
