"""Exercise 09, the Kalman filter: the checks of ``information_update`` and ``crossing_time_std``,
their references and the usual slips."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from lesson_lib.core import scenarios
from lesson_lib.grading.cases import DEMO_THROW, ballistic_observations, write_up_throws
from lesson_lib.grading.feedback import as_array, as_pair, call_student, case_seed, diagnose, fmt

__all__ = [  # what the notebooks call, as grading.NAME
    "reference_information_update",
    "check_information_update",
    "reference_crossing_time_std",
    "check_crossing_time_std",
]


# ============================================================ 09 the Kalman filter
def reference_information_update(
    Y: np.ndarray, y: np.ndarray, tau: float, p: float, sigma: float
) -> tuple[np.ndarray, np.ndarray]:
    """Y + h h' / sigma^2, y + h p / sigma^2 with h = (1, tau, tau^2 / 2)."""
    h = np.array([1.0, tau, 0.5 * tau * tau])
    return Y + np.outer(h, h) / sigma**2, y + h * p / sigma**2


def _update_mistakes(Y: np.ndarray, y: np.ndarray, tau: float, p: float, sigma: float) -> dict[str, np.ndarray]:
    """What the usual slips of information_update return (Y and y side by side)."""
    h, h_full = np.array([1.0, tau, 0.5 * tau * tau]), np.array([1.0, tau, tau * tau])
    both = lambda Y2, y2: np.concatenate([np.asarray(Y2).ravel(), np.asarray(y2).ravel()])  # noqa: E731
    return {
        "the third entry of h is tau^2 / 2 (the model is z0 + vz tau + a tau^2 / 2), not tau^2.": both(
            Y + np.outer(h_full, h_full) / sigma**2, y + h_full * p / sigma**2
        ),
        "the observation's row is divided by sigma^2: it is information, one over a variance.": both(
            Y + np.outer(h, h), y + h * p
        ),
        "the information is added to what is already known (Y + ..., y + ...), not put in its place.": both(
            np.outer(h, h) / sigma**2, h * p / sigma**2
        ),
        "Y gains h h' (a 3 x 3 matrix, the outer product), not h' h.": both(
            Y + (h @ h) / sigma**2, y + h * p / sigma**2
        ),
    }


def call_update(
    fn: Callable, Y: np.ndarray, y: np.ndarray, tau: float, p: float, sigma: float
) -> tuple[np.ndarray, np.ndarray]:
    call = f"information_update(Y, y, tau={tau:.4f}, p={p:.4f}, sigma={sigma:g})"
    Y2, y2 = as_pair(call_student(fn, Y.copy(), y.copy(), tau, p, sigma, what=call), call)
    return as_array(Y2, (3, 3), call + ": Y"), as_array(y2, (3,), call + ": y")


def check_information_update(information_update: Callable, hidden: bool = False) -> None:
    """One update against the formula (with the usual slips diagnosed), then a whole window of
    observations accumulated with the gravity prior, which must give the batch fit."""
    from lesson_lib.estimation.fit import fit_trajectory

    rng = np.random.default_rng(case_seed(9 if hidden else 0))
    cases = [(np.zeros((3, 3)), np.zeros(3), 0.1, 1.5, 0.005)]
    if hidden:  # start from information already there, other sigmas
        for _ in range(4):
            A = rng.normal(size=(3, 3))
            cases.append(
                (
                    A @ A.T,
                    rng.normal(size=3),
                    float(rng.uniform(0, 0.5)),
                    float(rng.uniform(0, 2)),
                    float(rng.uniform(0.002, 0.02)),
                )
            )
    for Y, y, tau, p, sigma in cases:
        got_Y, got_y = call_update(information_update, Y, y, tau, p, sigma)
        ref_Y, ref_y = reference_information_update(Y, y, tau, p, sigma)
        if not (np.allclose(got_Y, ref_Y, rtol=1e-9, atol=1e-9) and np.allclose(got_y, ref_y, rtol=1e-9, atol=1e-9)):
            got = np.concatenate([got_Y.ravel(), got_y.ravel()])
            scale = max(1.0, float(np.max(np.abs(got))))
            raise AssertionError(
                f"one observation p = {p:.4f} m at tau = {tau:.4f} s (sigma = {sigma:g} m): expected Y to gain "
                f"{fmt(np.outer([1, tau, tau * tau / 2], [1, tau, tau * tau / 2]).ravel() / sigma**2, 1)} and y "
                f"{fmt(np.array([1, tau, tau * tau / 2]) * p / sigma**2, 1)}; information_update gave Y - Y_before = "
                f"{fmt((got_Y - Y).ravel(), 1)}, y - y_before = {fmt(got_y - y, 1)}."
                + diagnose(got, _update_mistakes(Y, y, tau, p, sigma), 1e-9 * scale)
            )
    # a whole window, from the gravity prior: the filter's estimate Y^-1 y is the batch fit's
    sigma, prior = 0.005, scenarios.GRAVITY_PRIOR_STD
    for throw in [DEMO_THROW] + (write_up_throws(3, 11) if hidden else []):
        t, obs = ballistic_observations(throw, 36, sigma, 1)
        Y, y = np.diag([0.0, 0.0, 1.0 / prior**2]), np.array([0.0, 0.0, -9.81 / prior**2])
        for tk, pk in zip(t, obs[:, 2], strict=True):
            Y, y = call_update(information_update, Y, y, float(tk - t[0]), float(pk), sigma)
        try:
            state = np.linalg.solve(Y, y)
        except np.linalg.LinAlgError:
            raise AssertionError(
                "after 36 observations and the prior, Y cannot be inverted: does every observation add h h'?"
            ) from None
        ref = fit_trajectory(t - t[0], obs, prior, sigma).cz
        if not np.allclose(state, ref, rtol=1e-7, atol=1e-9):
            raise AssertionError(
                f"36 observations of z, from the prior a ~ N(-9.81, {prior}^2): Y^-1 y should be the batch fit "
                f"(z0, vz, a) = {fmt(ref)}, it is {fmt(state)}. A single update from nothing looks right, so check "
                f"that each update adds to the Y and y it is given: what the prior and the earlier observations "
                f"said must be kept."
            )


def reference_crossing_time_std(y: float, vy: float, cov_y: np.ndarray, y_plane: float = 0.0) -> float:
    """sqrt(J P J') with J = (-1 / vy, -tau / vy), tau = (y_plane - y) / vy."""
    tau = (y_plane - y) / vy
    J = np.array([-1.0 / vy, -tau / vy])
    return float(np.sqrt(J @ cov_y @ J))


def check_crossing_time_std(crossing_time_std: Callable, hidden: bool = False) -> None:
    """The first-order standard deviation of T_cross = (y_plane - y) / vy from the covariance
    of (y, vy), on cases where the correlation matters."""
    rng = np.random.default_rng(case_seed(13 if hidden else 3))
    cases = [(3.0, -3.0, np.array([[2.5e-5, -1.5e-4], [-1.5e-4, 1.4e-3]]), 0.0)]
    for _ in range(6 if hidden else 1):
        sy, sv, rho = rng.uniform(0.002, 0.03), rng.uniform(0.01, 0.5), rng.uniform(-0.95, 0.95)
        cov = np.array([[sy * sy, rho * sy * sv], [rho * sy * sv, sv * sv]])
        y0 = float(rng.uniform(1, 4)) * (1 if rng.random() < 0.5 else -1)
        cases.append((y0, -np.sign(y0) * float(rng.uniform(0.5, 4)), cov, float(rng.uniform(-0.2, 0.2))))
    for y0, vy, cov, y_plane in cases:
        call = f"crossing_time_std(y={y0:.3f}, vy={vy:.3f}, cov_y={fmt(cov.ravel(), 6)}, y_plane={y_plane:.3f})"
        got = float(as_array(call_student(crossing_time_std, y0, vy, cov.copy(), y_plane, what=call), (), call))
        ref = reference_crossing_time_std(y0, vy, cov, y_plane)
        if not math.isclose(got, ref, rel_tol=1e-7, abs_tol=1e-12):
            tau = (y_plane - y0) / vy
            J = np.array([-1.0 / vy, -tau / vy])
            hints = {
                "this is the variance: the standard deviation is its square root.": np.array(ref * ref),
                "the covariance of y and vy is left out: J P J' has the cross term 2 J_1 J_2 P_12.": np.array(
                    math.sqrt(J[0] ** 2 * cov[0, 0] + J[1] ** 2 * cov[1, 1])
                ),
                "only the uncertainty of y is counted; vy's (usually the larger) is missing.": np.array(
                    abs(J[0]) * math.sqrt(cov[0, 0])
                ),
                "d tau / d vy = -tau / vy (tau = (y_plane - y) / vy), not -1 / vy^2.": np.array(
                    math.sqrt(np.array([-1 / vy, -1 / vy**2]) @ cov @ np.array([-1 / vy, -1 / vy**2]))
                ),
            }
            raise AssertionError(
                f"{call}: T_cross - t = {tau:.4f} s and its first-order standard deviation is {ref:.6f} s; "
                f"crossing_time_std gave {got:.6f} s." + diagnose(np.array(got), hints, 1e-9)
            )
