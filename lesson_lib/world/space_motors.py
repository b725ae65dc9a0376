"""Torque motors for the Panda (lesson 12): the planar course's computed torque in 7 joints.

With the plan's reference (q_r, qdot_r, qddot_r) at time t and the measured (q, qdot),

    tau = M(q) a + c(q, qdot) + g(q),   a = qddot_r + Kp (q_r - q) + Kd (qdot_r - qdot),

(``feedforward``; the inverse dynamics is PyBullet's, from the URDF's inertias), or lesson 10's
plain PD without the model, tau = M0 (Kp e + Kd e'), M0 the mass matrix's diagonal at the
start pose.  Either is clipped to the Panda's
published joint torques |tau_i| <= tau_max_i (``core.panda.PANDA_LIMITS``) times
``effort_scale``.  The gains are lesson 10's: Kp = omega^2, Kd = 2 zeta omega.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from lesson_lib.core.dynamics import Reference
from lesson_lib.core.panda import PANDA_LIMITS
from lesson_lib.world.motors import BANDWIDTH_RAD_S, DAMPING_RATIO, TorqueCommand

InverseDynamics = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


def mass_matrix_diagonal(inverse_dynamics: InverseDynamics, q: np.ndarray) -> np.ndarray:
    """diag M(q): M e_j = ID(q, 0, e_j) - ID(q, 0, 0), one column at a time."""
    q = np.asarray(q, dtype=float)
    zero = np.zeros_like(q)
    bias = np.asarray(inverse_dynamics(q, zero, zero), dtype=float)
    columns = [np.asarray(inverse_dynamics(q, zero, e), dtype=float) - bias for e in np.eye(q.size)]
    return np.array([column[j] for j, column in enumerate(columns)])


class PandaTorqueController:
    """Computed torque (or plain PD) tracking of the plan, within the Panda's torques."""

    def __init__(
        self,
        inverse_dynamics: InverseDynamics,
        q_nominal: np.ndarray,
        feedforward: bool = True,
        effort_scale: float = 1.0,
        bandwidth: float = BANDWIDTH_RAD_S,
        damping_ratio: float = DAMPING_RATIO,
        inverse_dynamics_floats: Callable[..., Sequence[float]] | None = None,
    ):
        self.inverse_dynamics, self.feedforward = inverse_dynamics, feedforward
        self.effort = np.asarray(PANDA_LIMITS.tau_max, dtype=float) * effort_scale
        self.Kp, self.Kd = bandwidth**2, 2.0 * damping_ratio * bandwidth
        self.M0 = mass_matrix_diagonal(inverse_dynamics, q_nominal)
        self._M0, self._effort = self.M0.tolist(), self.effort.tolist()  # as plain floats, for ``torques``
        # the inverse dynamics from and to lists of floats, when the caller has one (the world's)
        self.inverse_dynamics_floats = inverse_dynamics_floats

    def command(self, ref: Reference, q: np.ndarray, qdot: np.ndarray) -> TorqueCommand:
        e, e_dot = ref.q - q, ref.qdot - qdot
        if self.feedforward:
            tau = np.asarray(self.inverse_dynamics(q, qdot, ref.qddot + self.Kp * e + self.Kd * e_dot), dtype=float)
        else:
            tau = self.M0 * (self.Kp * e + self.Kd * e_dot)
        return TorqueCommand(np.clip(tau, -self.effort, self.effort), bool(np.any(np.abs(tau) > self.effort)))

    def torques(self, ref: Reference, q: np.ndarray, qdot: np.ndarray) -> tuple[list[float], bool]:
        """``command`` in plain floats (the loop's per-step call), the same numbers: joint by
        joint e = q_r - q, e' = qdot_r - qdot, tau = ID(q, qdot, qddot_r + Kp e + Kd e') (or
        M0 (Kp e + Kd e')), clipped to +-effort; and whether any was clipped."""
        Kp, Kd = self.Kp, self.Kd
        q_now, qdot_now = q.tolist(), qdot.tolist()
        e = [r - x for r, x in zip(ref.q.tolist(), q_now, strict=True)]
        d = [r - x for r, x in zip(ref.qdot.tolist(), qdot_now, strict=True)]
        if self.feedforward:
            a = [u + Kp * ei + Kd * di for u, ei, di in zip(ref.qddot.tolist(), e, d, strict=True)]
            if self.inverse_dynamics_floats is not None:
                tau = list(self.inverse_dynamics_floats(q_now, qdot_now, a))
            else:
                tau = np.asarray(self.inverse_dynamics(q, qdot, np.array(a)), dtype=float).tolist()
        else:
            tau = [m * (Kp * ei + Kd * di) for m, ei, di in zip(self._M0, e, d, strict=True)]
        clipped = [min(max(t, -limit), limit) for t, limit in zip(tau, self._effort, strict=True)]
        return clipped, any(abs(t) > limit for t, limit in zip(tau, self._effort, strict=True))
