"""Exercise 01, forward kinematics: the checks of ``fk_numpy`` and ``fk_casadi`` (against
lesson_lib's FK on two arms, and against PyBullet) and the usual slips they name."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from lesson_lib.core.robot import ArmModel, load_arm
from lesson_lib.grading.cases import DEMO_THROW, arm_parameters, arm_words, check_arms, random_joints
from lesson_lib.grading.feedback import as_array, as_pair, call_student, diagnose, fmt, fmt_q
from lesson_lib.grading.symbolic import symbolic_values

__all__ = [  # what the notebooks call, as grading.NAME
    "check_fk_numpy",
    "check_fk_casadi",
    "check_fk_against_simulator",
]


# ============================================================ 01 forward kinematics
def _fk_of(arm: ArmModel, q: np.ndarray) -> np.ndarray:
    """The FK of ``q`` from the arm's numbers (as the student computes it)."""
    q0, q1, q2 = q
    return np.array(
        [
            arm.x_base + q0 + arm.l1 * math.cos(q1) + arm.l2 * math.cos(q1 + q2),
            arm.z_base + arm.l1 * math.sin(q1) + arm.l2 * math.sin(q1 + q2),
        ]
    )


def _fk_mistakes(arm: ArmModel, q: np.ndarray) -> dict[str, np.ndarray]:
    q0, q1, q2 = q
    right = arm.fk(q)
    c, s = math.cos, math.sin
    return {
        f"z is low by z_base = {arm.z_base:.3f} m: the shoulder sits z_base above the rails "
        "(add arm.z_base to z).": right - [0.0, arm.z_base],
        "x ignores the slider: the whole arm rides on the carriage, add q0 to x.": right - [q0, 0.0],
        "the second link's angle is q1 + q2 (the elbow angle is relative to the upper arm), not q2.": np.array(
            [arm.x_base + q0 + arm.l1 * c(q1) + arm.l2 * c(q2), arm.z_base + arm.l1 * s(q1) + arm.l2 * s(q2)]
        ),
        "cos and sin are swapped: x uses cos, z uses sin.": np.array(
            [arm.x_base + q0 + arm.l1 * s(q1) + arm.l2 * s(q1 + q2), arm.z_base + arm.l1 * c(q1) + arm.l2 * c(q1 + q2)]
        ),
        "x is off by x_base: the shoulder sits at x_base + q0 along the rails (add arm.x_base to x).": right
        - [arm.x_base, 0.0],
        "the angles are already in radians (np.cos and np.sin take radians): no conversion.": _fk_of(
            arm, np.array([q0, math.radians(q1), math.radians(q2)])
        ),
        "the link lengths are arm.l1 and arm.l2 (read from the URDF), not 1.0 m.": np.array(
            [arm.x_base + q0 + c(q1) + c(q1 + q2), arm.z_base + s(q1) + s(q1 + q2)]
        ),
    }


def check_fk_numpy(fk_numpy: Callable, n: int = 5, seed: int = 0, atol: float = 1e-9) -> None:
    """fk_numpy(q, arm) must give the end effector's world (x, z) for joint values q, for the
    course's arm and for another (``check_arms``)."""
    for arm in check_arms():
        for q in random_joints(n, seed, arm):
            got = as_array(
                call_student(fk_numpy, q.copy(), arm_parameters(arm), what=f"fk_numpy(q = {fmt_q(q)}, arm)"),
                (2,),
                "fk_numpy(q, arm)",
            )
            _require_fk(got, q, arm, atol, f"forward kinematics of {arm_words(arm)}", "fk_numpy returned")


def _require_fk(got: np.ndarray, q: np.ndarray, arm: ArmModel, atol: float, what: str, returned: str) -> None:
    """Raise, in the lesson's terms, when a student's FK point is not the FK of q."""
    expected = arm.fk(q)
    if not np.allclose(got, expected, atol=atol, rtol=0):
        raise AssertionError(
            f"{what} at joint values q = {fmt_q(q)}: expected the end effector at (x, z) = "
            f"{fmt(expected)} m, {returned} {fmt(got)} m." + diagnose(got, _fk_mistakes(arm, q), 1e-6)
        )


def check_fk_casadi(fk_casadi: Callable, n: int = 5, seed: int = 1, atol: float = 1e-9) -> None:
    """fk_casadi(q, arm) must build a CasADi expression (x, z) from a symbolic 3-vector q
    (SX and MX, as the MPC uses) that evaluates to the same point as the FK.  The expression
    is built and evaluated beside the student's code (``symbolic``); the check judges the
    numbers."""
    for arm, kind in ((a, kind) for a in check_arms() for kind in ("SX", "MX")):
        Q = random_joints(n, seed, arm)
        what = f"fk_casadi(q, arm) with a symbolic {kind} q"
        shape, values = as_pair(symbolic_values(fk_casadi, "fk_casadi", arm_parameters(arm), kind, Q, what=what), what)
        shape = tuple(int(v) for v in as_array(shape, (2,), what + ": the shape of the expression"))
        if shape not in ((2, 1), (1, 2)):
            raise AssertionError(f"fk_casadi must return 2 entries (x, z); it returned a {shape} expression")
        values = as_array(values, (n, 2), what + " evaluated at the check's joint values")
        for q, got in zip(Q, values, strict=True):
            _require_fk(got, q, arm, atol, f"CasADi forward kinematics of {arm_words(arm)}", "fk_casadi gave")


def check_fk_against_simulator(fk_numpy: Callable, n: int = 5, seed: int = 2, atol: float = 1e-6) -> None:
    """The student's FK must agree with PyBullet's getLinkState of the end-effector link."""
    from lesson_lib.world.sim import World

    arm = load_arm()
    with World(arm) as world:
        for q in random_joints(n, seed, arm):
            world.reset(q, DEMO_THROW)
            sim = world.ee_position()
            call = f"fk_numpy(q = {fmt_q(q)}, arm)"
            got = as_array(call_student(fk_numpy, q.copy(), arm_parameters(arm), what=call), (2,), "fk_numpy(q, arm)")
            if not np.allclose(got, sim[[0, 2]], atol=atol, rtol=0):
                raise AssertionError(
                    f"at joint values q = {fmt_q(q)} PyBullet (getLinkState) puts the end "
                    f"effector at (x, z) = {fmt(sim[[0, 2]])} m, fk_numpy says {fmt(got)} m."
                    + diagnose(got, _fk_mistakes(arm, q), 1e-5)
                )
