"""The optimal control problem, transcribed once.  Lessons 04 and 05.

Direct multiple shooting on N intervals of dt = T / N: decision variables are the states
x_k = [q_k; qdot_k] at the nodes and the accelerations u_k on the intervals, ordered stage
by stage, w = [x_0, u_0, x_1, u_1, ..., x_N] (structure-exploiting solvers need this).
The equalities are

    x_0 = measured state
    x_{k+1} = f(x_k, u_k, dt)         (the double integrator, ``dynamics``)
    FK(q_N) = target (x, z)           (fixed-time MPC; a cost instead for closest approach)

and the box limits hold at every node but the first (``node_bounds``).  The fixed-time,
closest-approach and free-time MPCs and the exercises' OCP are all built from these pieces.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from lesson_lib.core.dynamics import double_integrator_step
from lesson_lib.mpc.plans import NU, NX


def stage_variables(N: int) -> tuple[list[ca.MX], list[ca.MX]]:
    """Symbols X = [x_0 .. x_N] (6 each) and U = [u_0 .. u_{N-1}] (3 each)."""
    return [ca.MX.sym(f"x{k}", NX) for k in range(N + 1)], [ca.MX.sym(f"u{k}", NU) for k in range(N)]


def decision_vector(X: list[ca.MX], U: list[ca.MX]) -> ca.MX:
    """w = [x_0, u_0, x_1, u_1, ..., x_N]."""
    return ca.vertcat(*[v for k in range(len(U)) for v in (X[k], U[k])], X[-1])


def dynamics_equalities(X: list[ca.MX], U: list[ca.MX], x0: Any, T: Any) -> list[ca.MX]:
    """[x_0 - x0_measured, x_{k+1} - f(x_k, u_k, T / N) for k = 0 .. N-1]."""
    dt = T / len(U)
    g = [X[0] - x0]
    for k in range(len(U)):
        q_next, qdot_next = double_integrator_step(X[k][:3], X[k][3:], U[k], dt)
        g.append(X[k + 1] - ca.vertcat(q_next, qdot_next))
    return g


def terminal_gap(arm: Any, X: list[ca.MX], target: Any) -> ca.MX:
    """FK(q_N) - target: where the end effector ends, against where the ball crosses."""
    return arm.fk_casadi(X[-1][:3]) - target


def ocp_equalities(X: list[ca.MX], U: list[ca.MX], x0: Any, target: Any, T: Any, arm: Any) -> list[ca.MX]:
    """Every equality of the fixed-time OCP: the dynamics and FK(q_N) = target, in that order
    (exercise 04 asks for this function, with this signature)."""
    return dynamics_equalities(X, U, x0, T) + [terminal_gap(arm, X, target)]


def effort_cost(X: list[ca.MX], U: list[ca.MX], W: Any, terminal_velocity_weight: float) -> ca.MX:
    """sum_k u_k' W u_k + terminal_velocity_weight |qdot_N|^2."""
    Wm = ca.diag(ca.DM(W))
    cost = 0
    for u in U:
        cost += ca.mtimes([u.T, Wm, u])
    qdot_N = X[-1][3:]
    return cost + terminal_velocity_weight * ca.dot(qdot_N, qdot_N)


def node_bounds(arm: Any, N: int) -> tuple[np.ndarray, np.ndarray]:
    """Box limits on w = [x_0, u_0, ..., x_N]: q, qdot and u inside their limits at every
    node, none on x_0, which the initial constraint fixes to the measured state (a measured
    state just outside a limit must not make the problem infeasible)."""
    x_lo = np.concatenate([arm.q_lower, -arm.qdot_max])
    x_hi = np.concatenate([arm.q_upper, arm.qdot_max])
    free = np.full(NX, np.inf)
    lo = [np.concatenate([-free, -arm.qddot_max])] + [np.concatenate([x_lo, -arm.qddot_max])] * (N - 1) + [x_lo]
    hi = [np.concatenate([free, arm.qddot_max])] + [np.concatenate([x_hi, arm.qddot_max])] * (N - 1) + [x_hi]
    return np.concatenate(lo), np.concatenate(hi)
