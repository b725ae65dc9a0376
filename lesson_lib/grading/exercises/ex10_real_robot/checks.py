"""Exercise 10, towards a real robot: the checks of ``late_plan_start`` and ``drag_step`` and the
usual slips."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from lesson_lib.core import scenarios
from lesson_lib.core.ballistics import PHYSICS_DT
from lesson_lib.grading.cases import reference_plan
from lesson_lib.grading.feedback import as_array, as_pair, call_student, case_seed, diagnose, fmt, fmt_q

__all__ = [  # what the notebooks call, as grading.NAME
    "check_late_plan_start",
    "check_drag_step",
]


# ============================================================ 10 towards a real robot
def _call_plan_start(fn: Callable, plan: Any, plan_t0: float, t_now: float, latency: float, q: np.ndarray) -> Any:
    what = "None" if plan is None else f"a plan started at plan_t0 = {plan_t0:.3f} s"
    call = f"late_plan_start({what}, t_now = {t_now:.3f} s, latency = {latency:.3f} s, q = {fmt_q(q)})"
    out = as_pair(call_student(fn, plan, plan_t0, t_now, latency, q.copy(), what=call), call)
    return float(as_array(out[0], (), call + ": t_plan")), as_array(out[1], (6,), call + ": x0"), call


def check_late_plan_start(late_plan_start: Callable, hidden: bool = False) -> None:
    """late_plan_start(plan, plan_t0, t_now, latency, q) -> (t_plan, x0): the new plan starts
    when it will act, t_now + latency, from the state the plan being followed gives then
    (its own clock starts at plan_t0); with no plan, from q at rest."""
    from lesson_lib.control.latency import late_plan_start as reference

    plan = reference_plan()
    rng = np.random.default_rng(case_seed(17 if hidden else 5))
    cases = [(0.15, 0.35, 0.03)]
    if hidden:
        cases += [
            (float(t0), float(t0 + rng.uniform(0.0, 0.5)), float(rng.uniform(0.002, 0.12)))
            for t0 in rng.uniform(0, 1, 5)
        ]
        cases.append((0.15, 0.15 + plan.T - 0.01, 0.05))  # acts after the plan's end: the plan holds its last state
    q = np.array(scenarios.START_POSE) + np.array([0.1, -0.05, 0.08])
    for plan_t0, t_now, latency in cases:
        t_plan, x0, call = _call_plan_start(late_plan_start, plan, plan_t0, t_now, latency, q)
        ref_t, ref_x = reference(plan, plan_t0, t_now, latency, q)
        if math.isclose(t_plan, ref_t, abs_tol=1e-12) and np.allclose(x0, ref_x, atol=1e-9, rtol=0):
            continue
        hints = {
            "t_plan is when the plan will act, t_now + latency, not t_now: the arm will have moved on by then.": (
                np.concatenate([[t_now], plan.state_at(t_now - plan_t0)])
            ),
            "x0 is the state at t_plan, but the plan was computed for t_now: use t_plan - plan_t0.": np.concatenate(
                [[ref_t], plan.state_at(t_now - plan_t0)]
            ),
            "the plan's clock starts at plan_t0: the state at t_plan is plan.state_at(t_plan - plan_t0), "
            "not plan.state_at(t_plan).": np.concatenate([[ref_t], plan.state_at(ref_t)]),
            "x0 is where the plan puts the arm when the new plan acts, not where the arm is now "
            "(the arm follows the old plan meanwhile).": np.concatenate([[ref_t], q, np.zeros(3)]),
        }
        raise AssertionError(
            f"{call}: the new plan acts at t_plan = {ref_t:.3f} s, from the old plan's state then, "
            f"q = {fmt(ref_x[:3])}, qdot = {fmt(ref_x[3:])}; late_plan_start gave t_plan = {t_plan:.3f} s, "
            f"q = {fmt(x0[:3])}, qdot = {fmt(x0[3:])}." + diagnose(np.concatenate([[t_plan], x0]), hints, 1e-9)
        )
    for t_now, latency in [(0.2, 0.03)] + ([(0.6, 0.08)] if hidden else []):
        t_plan, x0, call = _call_plan_start(late_plan_start, None, 0.0, t_now, latency, q)
        ref_t, ref_x = reference(None, 0.0, t_now, latency, q)
        if not (math.isclose(t_plan, ref_t, abs_tol=1e-12) and np.allclose(x0, ref_x, atol=1e-12, rtol=0)):
            raise AssertionError(
                f"{call}: with no plan to follow the arm holds q at rest, so the new plan starts at t_plan = "
                f"{ref_t:.3f} s from q = {fmt(q)}, qdot = 0; late_plan_start gave t_plan = {t_plan:.3f} s, "
                f"x0 = {fmt(x0)}."
            )


def _drag_mistakes(P: np.ndarray, V: np.ndarray, dt: float, k: float) -> dict[str, np.ndarray]:
    """What the usual slips of drag_step return (P and V side by side)."""
    from lesson_lib.core.ballistics import GRAVITY

    speed = np.linalg.norm(V, axis=1, keepdims=True)
    both = lambda P2, V2: np.concatenate([P2.ravel(), V2.ravel()])  # noqa: E731
    V_new = V + (GRAVITY - k * speed * V) * dt
    return {
        "the position moves with the new velocity (PyBullet's semi-implicit Euler: v first, then "
        "p += v_new dt), not the old one.": both(P + V * dt, V_new),
        "the drag opposes the motion: a = g - k |v| v (the minus sign).": both(
            P + (V + (GRAVITY + k * speed * V) * dt) * dt, V + (GRAVITY + k * speed * V) * dt
        ),
        "the drag's size is k |v|^2 along -v / |v|, that is -k |v| v; -k |v|^2 v has one |v| too many.": both(
            P + (V + (GRAVITY - k * speed**2 * V) * dt) * dt, V + (GRAVITY - k * speed**2 * V) * dt
        ),
        "gravity is missing: in air the ball still falls, a = g - k |v| v.": both(
            P + (V - k * speed * V * dt) * dt, V - k * speed * V * dt
        ),
        "|v| is each ball's own speed (the norm of its row: axis=1, keepdims=True), not one norm of "
        "the whole array.": both(
            P + (V + (GRAVITY - k * np.linalg.norm(V) * V) * dt) * dt, V + (GRAVITY - k * np.linalg.norm(V) * V) * dt
        ),
    }


def check_drag_step(drag_step: Callable, hidden: bool = False) -> None:
    """drag_step(P, V, dt, k): one PyBullet step of m balls in air (rows of P and V):
    v += (g - k |v| v) dt, then p += v dt; and stepped on, the demo throw's crossing."""
    from lesson_lib.core.ballistics import DRAG_K, step_with_drag

    rng = np.random.default_rng(case_seed(23 if hidden else 7))
    cases = [(np.array([[4.0, 3.0, 1.5]]), np.array([[-4.0, -3.0, 5.0]]), PHYSICS_DT, DRAG_K)]
    cases.append((rng.uniform(-3, 3, (4, 3)), rng.uniform(-8, 8, (4, 3)), PHYSICS_DT, DRAG_K))
    if hidden:
        cases += [(rng.uniform(-3, 3, (3, 3)), rng.uniform(-10, 10, (3, 3)), 0.01, float(rng.uniform(0.005, 0.05)))]
    for P, V, dt, k in cases:
        call = f"drag_step(P of {P.shape[0]} ball(s), V = {fmt(V[0])}..., dt = {dt:g}, k = {k:.4f})"
        out = as_pair(call_student(drag_step, P.copy(), V.copy(), dt, k, what=call), call)
        got_P, got_V = as_array(out[0], P.shape, call + ": P"), as_array(out[1], V.shape, call + ": V")
        ref_P, ref_V = step_with_drag(P, V, dt, k)
        if not (
            np.allclose(got_P, ref_P, atol=1e-12, rtol=1e-12) and np.allclose(got_V, ref_V, atol=1e-12, rtol=1e-12)
        ):
            raise AssertionError(
                f"{call}: expected V = {fmt(ref_V[0], 6)}, P = {fmt(ref_P[0], 6)} for the first ball; drag_step "
                f"gave V = {fmt(got_V[0], 6)}, P = {fmt(got_P[0], 6)}."
                + diagnose(np.concatenate([got_P.ravel(), got_V.ravel()]), _drag_mistakes(P, V, dt, k), 1e-10)
            )
