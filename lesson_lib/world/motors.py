"""Torque-limited motors: how a plan becomes joint torques.  Lesson 10.

The write-up's motors are ideal: each joint is velocity-controlled with up to 500 N m, so
the dead-beat command ``(q_plan(t + dt) - q) / dt`` lands every joint on its plan after each
step.  Real motors deliver a torque, and only so much of it (the URDF's ``effort``).  This
module turns the plan's reference (q_r, qdot_r, qddot_r) at time t into torques.

* **Computed torque** (``feedforward=True``): the arm's inverse dynamics, evaluated at the
  measured state, for the plan's acceleration corrected by a PD term,

      tau = M(q) a + c(q, qdot) + g(q),   a = qddot_r + Kp (q_r - q) + Kd (qdot_r - qdot),

  which makes every joint's tracking error e = q_r - q obey  e'' + Kd e' + Kp e = 0  while no
  torque saturates (Kp = omega^2, Kd = 2 zeta omega: a critically damped second-order error
  with bandwidth omega).  M, c and g come from the URDF's inertias through PyBullet's
  ``calculateInverseDynamics`` (recursive Newton-Euler), so the model is the simulator's.
* **Plain PD** (``feedforward=False``): tau = M0 (Kp e + Kd e'), with M0 the diagonal of the
  mass matrix at the start pose, a constant.  No model of gravity, of the coupling between
  joints, or of the acceleration the plan asks for: what an untuned servo loop does.

Both are clipped to the effort limits |tau_j| <= effort_j (``effort_scale`` times the
URDF's), as a motor's current limit clips them.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from lesson_lib.core.dynamics import Reference
from lesson_lib.core.robot import ArmModel

# (q, qdot, qddot) -> tau, as an array or as plain floats (``World.inverse_dynamics_floats``)
InverseDynamics = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray | Sequence[float]]

BANDWIDTH_RAD_S = 40.0  # omega: 6.4 Hz, 0.16 of the 240 Hz loop's rate (omega dt = 0.17)
DAMPING_RATIO = 1.0  # zeta: critically damped, no overshoot


class TorqueCommand(NamedTuple):
    """The torques sent to the motors (after clipping) and whether any joint asked for more
    than its effort (and was clipped).  (Named tuples: the loop makes these every step; its
    drive keeps the torques as the plain floats it sent.)"""

    tau: np.ndarray | list[float]
    saturated: bool


class TorqueController:
    """Computed-torque (or plain PD) tracking of a reference, within effort limits.

    ``inverse_dynamics(q, qdot, qddot)`` returns the torques (3,) that give the arm the
    acceleration qddot at state (q, qdot); the loop passes the simulator's
    (``World.inverse_dynamics``)."""

    def __init__(
        self,
        arm: ArmModel,
        inverse_dynamics: InverseDynamics,
        feedforward: bool = True,
        effort_scale: float = 1.0,
        bandwidth: float = BANDWIDTH_RAD_S,
        damping_ratio: float = DAMPING_RATIO,
        q_nominal: np.ndarray | None = None,
    ):
        self.arm, self.inverse_dynamics, self.feedforward = arm, inverse_dynamics, feedforward
        self.effort = arm.effort_max * effort_scale
        self.Kp, self.Kd = bandwidth**2, 2.0 * damping_ratio * bandwidth
        q0 = np.zeros(3) if q_nominal is None else np.asarray(q_nominal, dtype=float)
        self.M0 = np.diag(mass_matrix(inverse_dynamics, q0)).copy()
        self._M0, self._effort = self.M0.tolist(), self.effort.tolist()  # as plain floats, for ``torques``

    def command(self, ref: Reference, q: np.ndarray, qdot: np.ndarray) -> TorqueCommand:
        """tau = ID(q, qdot, qddot_r + Kp e + Kd e')  (or M0 (Kp e + Kd e') without the
        feed-forward), clipped to +-effort."""
        tau, saturated = self.torques(ref.q.tolist(), ref.qdot.tolist(), ref.qddot.tolist(), q, qdot)
        return TorqueCommand(np.array(tau), saturated)

    def torques(
        self,
        q_r: Sequence[float],
        qdot_r: Sequence[float],
        qddot_r: Sequence[float],
        q: Sequence[float] | np.ndarray,
        qdot: Sequence[float] | np.ndarray,
    ) -> tuple[list[float], bool]:
        """``command`` from and to plain floats (the motors' per-step call): e = q_r - q,
        e' = qdot_r - qdot, a = qddot_r + Kp e + Kd e', tau = ID(q, qdot, a) (or
        M0 (Kp e + Kd e')), each clipped to +-effort; and whether any was clipped."""
        # joint by joint in plain floats (the arithmetic NumPy would do, without its cost on 3-vectors)
        Kp, Kd = self.Kp, self.Kd
        q_now, qdot_now = _floats(q), _floats(qdot)
        (r0, r1, r2), (x0, x1, x2) = q_r, q_now
        (w0, w1, w2), (v0, v1, v2) = qdot_r, qdot_now
        e0, e1, e2 = r0 - x0, r1 - x1, r2 - x2
        d0, d1, d2 = w0 - v0, w1 - v1, w2 - v2
        if self.feedforward:
            a0, a1, a2 = qddot_r
            a = [a0 + Kp * e0 + Kd * d0, a1 + Kp * e1 + Kd * d1, a2 + Kp * e2 + Kd * d2]
            t0, t1, t2 = _floats(self.inverse_dynamics(q_now, qdot_now, a))
        else:
            m0, m1, m2 = self._M0
            t0, t1, t2 = m0 * (Kp * e0 + Kd * d0), m1 * (Kp * e1 + Kd * d1), m2 * (Kp * e2 + Kd * d2)
        l0, l1, l2 = self._effort
        clipped = [min(max(t0, -l0), l0), min(max(t1, -l1), l1), min(max(t2, -l2), l2)]
        return clipped, abs(t0) > l0 or abs(t1) > l1 or abs(t2) > l2


def _floats(v: np.ndarray | Sequence[float]) -> list[float] | tuple[float, ...]:
    """A vector's elements as plain floats: a list or tuple (the simulator's) as it is."""
    if type(v) is list or type(v) is tuple:
        return v
    return np.asarray(v, dtype=float).tolist()


def mass_matrix(inverse_dynamics: InverseDynamics, q: np.ndarray) -> np.ndarray:
    """M(q), column by column: M e_j = ID(q, 0, e_j) - ID(q, 0, 0)."""
    q = np.asarray(q, dtype=float)
    zero = np.zeros(3)
    bias = np.asarray(inverse_dynamics(q, zero, zero), dtype=float)
    return np.column_stack([np.asarray(inverse_dynamics(q, zero, e), dtype=float) - bias for e in np.eye(3)])


def torque_envelope(arm: ArmModel, inverse_dynamics: InverseDynamics, n_grid: int = 25) -> np.ndarray:
    """max |tau_j| the MPC's box limits can ask for: inverse dynamics over a grid of
    shoulder and elbow angles (the slider's position does not enter the dynamics) and every
    combination of qdot_j in {-qdot_max, 0, +qdot_max} and qddot_j in {-qddot_max, 0,
    +qddot_max}.  tau is linear in qddot, so the acceleration's extremes are at the box's
    corners; in qdot it is quadratic, and the three levels sample it."""
    levels = np.array(np.meshgrid([-1.0, 0.0, 1.0], [-1.0, 0.0, 1.0], [-1.0, 0.0, 1.0])).reshape(3, -1).T
    worst = np.zeros(3)
    for q1 in np.linspace(arm.q_lower[1], arm.q_upper[1], n_grid):
        for q2 in np.linspace(arm.q_lower[2], arm.q_upper[2], n_grid):
            q = np.array([0.0, q1, q2])
            for sv in levels:
                for sa in levels:
                    tau = inverse_dynamics(q, sv * arm.qdot_max, sa * arm.qddot_max)
                    worst = np.maximum(worst, np.abs(tau))
    return worst


# ---------------------------------------------------------------- the motors as a part of LoopConfig
class VelocityDrive:
    """Each step, the controller's velocity command to the world's ideal velocity servos."""

    def command(self, controller: Any, world: Any, t: float, q: np.ndarray, qdot: np.ndarray) -> Drive:
        qdot_cmd = controller.velocity_floats(t, q)
        world.command_floats(qdot_cmd)
        return Drive(qdot_cmd, None)


class TorqueDrive:
    """Each step, the plan's reference through a ``TorqueController`` to the world's torques."""

    def __init__(self, servo: TorqueController):
        self.servo = servo

    def command(self, controller: Any, world: Any, t: float, q: np.ndarray, qdot: np.ndarray) -> Drive:
        """The reference at t, its torques, sent: in plain floats from the plan to the motors,
        unless ``servo.command`` is not ``TorqueController.command`` itself (lesson 10 replaces
        it on the servo to record the tracking error; a subclass may override it), which then
        sees the reference as arrays, as it always has."""
        servo = self.servo
        if getattr(servo.command, "__func__", None) is not TorqueController.command:  # through the seam
            reference = controller.reference(t)
            torque = servo.command(reference, q, qdot)
            world.apply_torques(torque.tau)
            return Drive(reference.qdot, torque)
        q_r, qdot_r, qddot_r = controller.reference_floats(t)
        tau, saturated = servo.torques(q_r, qdot_r, qddot_r, q, qdot)
        world.apply_torques_floats(tau)
        return Drive(qdot_r, TorqueCommand(tau, saturated))


class Drive(NamedTuple):
    """What one step sent: the joints' velocity (commanded, or the reference's with torque
    motors) and, with torque motors, the torques."""

    qdot_cmd: np.ndarray | list[float]  # the velocity servos' command comes as plain floats
    torque: TorqueCommand | None


@dataclass(frozen=True)
class VelocityMotors:
    """The write-up's ideal servos (``LoopConfig.motors``' default): the dead-beat velocity
    command, up to 500 N m."""

    mode = "velocity"

    @classmethod
    def from_options(cls, feedforward: bool = True) -> VelocityMotors:
        """The part from the command line's motor options (ideal servos take none)."""
        return cls()

    def build(self, arm: ArmModel, inverse_dynamics: InverseDynamics, q_start: np.ndarray) -> VelocityDrive:
        return VelocityDrive()

    def describe(self, config: object = None) -> str | None:
        return None  # nothing to say: the ideal world's motors

    def to_json(self) -> dict[str, object]:
        return {"motors": self.mode, "motor_feedforward": True, "motor_effort_scale": 1.0}


@dataclass(frozen=True)
class TorqueMotors:
    """Torque-limited motors (lesson 10): torques within the URDF's efforts times
    ``effort_scale``, by computed torque (``feedforward``) or plain PD (``TorqueController``)."""

    feedforward: bool = True
    effort_scale: float = 1.0
    mode = "torque"

    @classmethod
    def from_options(cls, feedforward: bool = True) -> TorqueMotors:
        """The part from the command line's motor options."""
        return cls(feedforward=feedforward)

    def __post_init__(self) -> None:
        scale = self.effort_scale
        if not isinstance(scale, (int, float)) or not math.isfinite(scale) or not scale > 0:
            raise ValueError(f"TorqueMotors.effort_scale must be a finite number > 0, got {scale!r}")

    def build(self, arm: ArmModel, inverse_dynamics: InverseDynamics, q_start: np.ndarray) -> TorqueDrive:
        return TorqueDrive(
            TorqueController(arm, inverse_dynamics, self.feedforward, self.effort_scale, q_nominal=q_start)
        )

    def describe(self, config: object = None) -> str | None:
        scale = "" if self.effort_scale == 1.0 else f" x {self.effort_scale:g}"
        return f"torque motors{scale} ({'computed torque' if self.feedforward else 'plain PD'})"

    def to_json(self) -> dict[str, object]:
        return {"motors": self.mode, "motor_feedforward": self.feedforward, "motor_effort_scale": self.effort_scale}


Motors = VelocityMotors | TorqueMotors
MOTORS: dict[str, type[VelocityMotors] | type[TorqueMotors]] = {"velocity": VelocityMotors, "torque": TorqueMotors}
