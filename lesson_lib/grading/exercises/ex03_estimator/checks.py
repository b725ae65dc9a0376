"""Exercise 03, the estimator: the checks of ``fit_ball`` and ``predicted_crossing`` (on
``cases.ballistic_observations``) and the usual slips."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from lesson_lib.core.ballistics import BallState
from lesson_lib.grading.cases import DEMO_THROW, ballistic_observations, write_up_throws
from lesson_lib.grading.feedback import as_array, as_pair, call_student, case_seed, diagnose, fmt

__all__ = [  # what the notebooks call, as grading.NAME
    "check_fit_exact",
    "check_fit_least_squares",
    "check_predicted_crossing",
]


# ============================================================ 03 estimator
def _call_fit(fit_ball: Callable, t: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    call = f"fit_ball(t, p) with {len(t)} observations"
    out = call_student(fit_ball, t.copy(), p.copy(), what=call)
    if not isinstance(out, (tuple, list)) or len(out) != 3:
        raise AssertionError(f"{call} must return three coefficient arrays (cx, cy, cz); it returned {out!r}")
    return (
        as_array(out[0], (2,), call + ": cx = (x0, vx)"),
        as_array(out[1], (2,), call + ": cy = (y0, vy)"),
        as_array(out[2], (3,), call + ": cz = (z0, vz, a)"),
    )


def check_fit_exact(fit_ball: Callable, throws: int = 2, seed: int = 0) -> None:
    """On noise-free observations the fit must recover the throw: x0, vx, y0, vy, z0, vz, a = -9.81."""
    cases = [(throw, 0.0) for throw in [DEMO_THROW] + write_up_throws(throws - 1, seed)]
    cases.append((DEMO_THROW, 0.5))  # a window that starts later: the coefficients stay in simulation time
    for throw, t_first in cases:
        t, p = ballistic_observations(throw, 36, 0.0, 0, t_first)
        cx, cy, cz = _call_fit(fit_ball, t, p)
        got = np.concatenate([cx, cy, cz])
        expected = np.array([throw.p[0], throw.v[0], throw.p[1], throw.v[1], throw.p[2], throw.v[2], -9.81])
        if not np.allclose(got, expected, atol=1e-6, rtol=0):
            x0, vx, y0, vy, z0, vz, a = expected
            hints = {
                "z was fitted as z0 + vz t + a t^2 (the model is z0 + vz t + a t^2 / 2: the column of a is t^2 / 2).": np.concatenate(
                    [expected[:6], [-9.81 / 2]]
                ),
                "the coefficients are in np.polyfit's order, highest power first; the exercise asks for "
                "(x0, vx), (y0, vy), (z0, vz, a), constant first, and a is twice polyfit's t^2 coefficient.": np.array(
                    [vx, x0, vy, y0, a / 2, vz, z0]
                ),
                "the coefficients are reversed, highest power first (np.polyfit's order); the exercise asks for "
                "(x0, vx), (y0, vy), (z0, vz, a), constant first.": np.array([vx, x0, vy, y0, a, vz, z0]),
            }
            if t_first > 0.0:
                from lesson_lib.core.ballistics import propagate

                s0 = BallState(propagate(throw, np.array([t_first]))[0], throw.v + np.array([0, 0, -9.81 * t_first]))
                shifted = np.array([s0.p[0], s0.v[0], s0.p[1], s0.v[1], s0.p[2], s0.v[2], -9.81])
                hints[
                    "the coefficients are fitted against t - t[0]; they are in simulation time (x = x0 + vx t, "
                    "x0 the position at t = 0): fit against t itself."
                ] = shifted
            raise AssertionError(
                f"noise-free observations (0.15 s from t = {t_first:g} s) of the ball thrown at t = 0 from {fmt(throw.p, 3)} m at "
                f"{fmt(throw.v, 3)} m/s: expected (x0, vx, y0, vy, z0, vz, a) = {fmt(expected, 3)}, "
                f"fit_ball gave {fmt(got, 3)}." + diagnose(got, hints, 1e-4)
            )


def check_fit_least_squares(fit_ball: Callable, seeds: Sequence[int] = (0,)) -> None:
    """On noisy observations the fit must be the least-squares one (as estimation.fit_trajectory
    without the gravity prior)."""
    from lesson_lib.estimation.fit import fit_trajectory

    for seed in seeds:
        t, p = ballistic_observations(DEMO_THROW, 48, 0.005, seed)
        cx, cy, cz = _call_fit(fit_ball, t, p)
        ref = fit_trajectory(t, p, None)
        got, expected = np.concatenate([cx, cy, cz]), np.concatenate([ref.cx, ref.cy, ref.cz])
        if not np.allclose(got, expected, atol=1e-6, rtol=1e-6):
            raise AssertionError(
                f"48 observations with 5 mm noise (seed {seed}): the least-squares coefficients "
                f"(x0, vx, y0, vy, z0, vz, a) are {fmt(expected, 4)}, fit_ball gave {fmt(got, 4)} "
                f"(fit x and y linear in t, z quadratic, each by np.linalg.lstsq)."
            )


def check_predicted_crossing(predicted_crossing: Callable, seeds: Sequence[int] = (0,)) -> None:
    """predicted_crossing(cx, cy, cz) = (T_cross, point) with T_cross = (y_plane - y0) / vy."""
    from lesson_lib.estimation.crossing import predict_crossing
    from lesson_lib.estimation.fit import TrajectoryFit

    for seed in seeds:
        rng = np.random.default_rng(case_seed(seed))
        cx, cy = (
            np.array([rng.uniform(3.5, 5), rng.uniform(-5, -3)]),
            np.array([rng.uniform(2, 4), rng.uniform(-4, -2)]),
        )
        cz = np.array([rng.uniform(1, 2), rng.uniform(3, 6), -9.81 + rng.normal(0, 0.3)])
        fitted = f"cx = {fmt(cx, 3)}, cy = {fmt(cy, 3)}, cz = {fmt(cz, 3)}"
        call = f"predicted_crossing({fitted})"
        t, point = as_pair(call_student(predicted_crossing, cx.copy(), cy.copy(), cz.copy(), what=call), call)
        t, point = float(as_array(t, (), call + ": the time")), as_array(point, (3,), call + ": the point")
        ref = predict_crossing(TrajectoryFit(cx, cy, cz, 0.0, 10, 0.0))
        if not math.isclose(t, ref.t_cross, abs_tol=1e-9) or not np.allclose(point, ref.point, atol=1e-9, rtol=0):
            tc = ref.t_cross
            no_half = np.array([cx[0] + cx[1] * tc, cy[0] + cy[1] * tc, cz[0] + cz[1] * tc + cz[2] * tc**2])
            hint = (
                " Probably: the sign of T_cross is wrong: T_cross = (y_plane - y0) / vy."
                if math.isclose(t, -tc)
                else " Probably: the 1/2 is missing: z(t) = z0 + vz t + a t^2 / 2."
                if math.isclose(t, tc, abs_tol=1e-9) and np.allclose(point, no_half, atol=1e-9, rtol=0)
                else ""
            )
            raise AssertionError(
                f"the fitted ball {fitted} crosses y = 0 at T_cross = {ref.t_cross:.4f} s, at "
                f"(x, y, z) = {fmt(ref.point)} m; predicted_crossing gave t = {t:.4f} s, "
                f"{fmt(point)} m.{hint}"
            )
