"""Least-squares fit of noisy ball observations and the crossing it predicts.  Lesson 03.

Three independent models, fitted by least squares to observations (t_i, p_i):

    x(t) = x0 + vx t
    y(t) = y0 + vy t
    z(t) = z0 + vz t + a t^2 / 2        (a should come out near -9.81 m/s^2)

The predicted crossing of the plane y = y_plane is T_cross = (y_plane - y0) / vy, and the
crossing point is (x(T_cross), z(T_cross)).

With a short window the quadratic term a is poorly determined (lesson 03 measures it: after
0.15 s of 5 mm noise the crossing height is off by a quarter of a metre at the median).
We know roughly what a must be, so ``fit_trajectory`` can add that knowledge as one more
least-squares row, a prior a ~ N(-9.81, gravity_prior_std^2):

    minimise  sum_i (z_i - z(t_i))^2 / sigma^2  +  (a + 9.81)^2 / gravity_prior_std^2

(gravity_prior_std = None gives the write-up's plain fit).

The fit also says how well it knows each coefficient.  With independent noise of standard
deviation sigma on every axis, the covariance of the least-squares coefficients is
sigma^2 (A' A)^-1 (with the prior's row added to A' A for z), and ``predict_crossing``
carries it to the crossing, (t_cross, x, z), by the chain rule (first order).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from lesson_lib.core.ballistics import STANDARD_GRAVITY, NoCrossing, crossing_time
from lesson_lib.core.scenarios import OBSERVATION_SIGMA

# 16 fixed standard-normal draws of the 7 state errors, in antithetic pairs (z, -z): the
# samples of a crossing are reproducible and centred on the estimate
_HALF = np.random.default_rng(20261215).standard_normal((8, 7))
STATE_DRAWS = np.vstack([_HALF, -_HALF])
MIN_OBSERVATIONS = 5  # fewest observations a fit accepts: 3 parameters in z, and a margin
MIN_DISTINCT_TIMES = 3  # a quadratic in t needs three distinct time stamps
VY_SIGNIFICANCE = 3.0  # a fitted vy within this many standard deviations of 0 is not a speed


class EstimationError(ValueError):
    """The observations cannot be fitted (too few, not finite, or degenerate in time)."""


class AlreadyCrossed(Exception):
    """The ball crossed the arm's plane while it was being observed: too late to act."""


class IndistinctVelocity(NoCrossing):
    """The fitted vy cannot be told from zero: whether and when the ball reaches the plane
    is unknown (it may fly parallel to it, or sit in it)."""


@dataclass(frozen=True)
class TrajectoryFit:
    """Fitted coefficients: x = cx[0] + cx[1] t, y = cy[0] + cy[1] t,
    z = cz[0] + cz[1] t + cz[2] t^2 / 2, with t in simulation seconds.  ``residual_rms``
    is the RMS of the fit residuals (m), ``n`` the number of observations used and
    ``t_last`` the time of the newest one.

    ``cov_xy`` (2, 2) is the covariance of (position, velocity) at t_last, the same for x
    and y (they share the design and the noise); ``cov_z`` (3, 3) that of (z, vz, a) at
    t_last.  None when the fit did not compute them (a student's fit, say)."""

    cx: np.ndarray
    cy: np.ndarray
    cz: np.ndarray
    residual_rms: float
    n: int
    t_last: float
    cov_xy: np.ndarray | None = None
    cov_z: np.ndarray | None = None

    def position(self, t: float | np.ndarray) -> np.ndarray:
        """Predicted ball position at time(s) t; shape (..., 3)."""
        t = np.asarray(t, dtype=float)[..., None]
        p0 = np.array([self.cx[0], self.cy[0], self.cz[0]])
        v0 = np.array([self.cx[1], self.cy[1], self.cz[1]])
        return p0 + v0 * t + np.array([0.0, 0.0, 0.5 * self.cz[2]]) * t * t

    def velocity(self, t: float) -> np.ndarray:
        return np.array([self.cx[1], self.cy[1], self.cz[1] + self.cz[2] * t])

    @property
    def gravity(self) -> float:
        """The fitted vertical acceleration a (m/s^2)."""
        return float(self.cz[2])

    def state_draws(self, draws: np.ndarray | None = None) -> np.ndarray:
        """States at t_last, (x, vx, y, vy, z, vz, a), drawn from N(estimate, covariance):
        m + L z_i for the rows z_i of ``draws`` (default ``STATE_DRAWS``), L L' = S."""
        assert self.cov_xy is not None and self.cov_z is not None
        z = STATE_DRAWS if draws is None else draws
        mean = np.concatenate([self.position(self.t_last), self.velocity(self.t_last), [self.gravity]])
        mean = mean[[0, 3, 1, 4, 2, 5, 6]]  # (x, vx, y, vy, z, vz, a)
        L = np.zeros((7, 7))
        for block, cov in ((slice(0, 2), self.cov_xy), (slice(2, 4), self.cov_xy), (slice(4, 7), self.cov_z)):
            lam, E = np.linalg.eigh(cov)
            L[block, block] = E * np.sqrt(np.maximum(lam, 0.0))
        return mean + z @ L.T

    def crossing_samples(self, y_plane: float = 0.0, draws: np.ndarray | None = None) -> list[PredictedCrossing | None]:
        """The exact crossing of each drawn state (``state_draws``): tau = (y_plane - y) / vy,
        then (t_last + tau, x + vx tau, z + vz tau + a tau^2 / 2); None where the drawn ball
        moves away from the plane.  Exact per draw, so it holds where the first-order
        covariance of ``predict_crossing`` does not (a handful of observations, vy barely
        known)."""
        out: list[PredictedCrossing | None] = []
        for x, vx, y, vy, z, vz, a in self.state_draws(draws):
            gap = y_plane - y
            tau = gap / vy if vy != 0.0 else math.inf
            if not (math.isfinite(tau) and tau >= 0.0):
                out.append(None)
                continue
            point = np.array([x + vx * tau, y_plane, z + vz * tau + 0.5 * a * tau * tau])
            out.append(PredictedCrossing(self.t_last + tau, point, velocity=np.array([vx, vy, vz + a * tau])))
        return out

    @property
    def vy_std(self) -> float | None:
        """Standard deviation of the fitted vy (m/s), or None without covariances."""
        return None if self.cov_xy is None else float(np.sqrt(self.cov_xy[1, 1]))


@dataclass(frozen=True)
class PredictedCrossing:
    """Predicted crossing: absolute simulation time ``t_cross`` (s) and world ``point``, and
    the fit it was predicted from (with the plane's y), if any, and the ball's velocity
    there when the estimator gives it (``velocity_xz``: the catching MPC's target)."""

    t_cross: float
    point: np.ndarray
    fit: TrajectoryFit | None = None
    y_plane: float = 0.0
    velocity: np.ndarray | None = None  # the ball's predicted velocity at the crossing (m/s), if known

    sampler: Callable[[], list[PredictedCrossing | None]] | None = field(default=None, compare=False, repr=False)

    @functools.cached_property
    def cov(self) -> np.ndarray | None:
        """The covariance (3, 3) of (t_cross, x, z): ``crossing_covariance`` when the fit has
        covariances, else the spread of the ``sampler``'s crossings about this one (an
        estimator without a closed form, ``drag_fit``); computed when first asked (most
        predictions never need it)."""
        fit = self.fit
        if fit is not None and fit.cov_xy is not None and fit.cov_z is not None:
            return crossing_covariance(fit, self.t_cross)
        if self.sampler is None:
            return None
        drawn = [c for c in self.samples() if c is not None]
        if len(drawn) < 4:
            return None
        centre = np.array([self.t_cross, self.point[0], self.point[2]])
        d = np.array([[c.t_cross, c.point[0], c.point[2]] for c in drawn]) - centre
        return d.T @ d / len(drawn)

    @property
    def xz(self) -> np.ndarray:
        return self.point[[0, 2]]

    @property
    def velocity_xz(self) -> np.ndarray | None:
        """The ball's predicted in-plane velocity (vx, vz) at the crossing (m/s): the given
        ``velocity``, else the fit's at t_cross; None when neither is known."""
        if self.velocity is not None:
            return np.asarray(self.velocity, dtype=float)[[0, 2]]
        if self.fit is not None:
            return self.fit.velocity(self.t_cross)[[0, 2]]
        return None

    @property
    def std(self) -> np.ndarray | None:
        """Standard deviations of (t_cross, x, z): s, m, m (None without a covariance)."""
        return None if self.cov is None else np.sqrt(np.maximum(np.diag(self.cov), 0.0))

    def samples(self) -> list[PredictedCrossing | None]:
        """Crossings of 16 trajectories drawn from the fit's own distribution
        (``TrajectoryFit.crossing_samples``, or the estimator's ``sampler``), None for a drawn
        ball that never reaches the plane.  Empty when the crossing was predicted with
        neither covariances nor a sampler.  Computed once, when first asked."""
        return self._samples

    @functools.cached_property
    def _samples(self) -> list[PredictedCrossing | None]:
        if self.sampler is not None:
            return self.sampler()
        if self.fit is None or self.fit.cov_xy is None or self.fit.cov_z is None:
            return []
        return self.fit.crossing_samples(self.y_plane)

    def plausible_crossings(self, k: float = 2.0, per_axis: int = 4) -> list[PredictedCrossing]:
        """Crossings out to k standard deviations along the covariance's principal axes:
        (t, x, z) + (j k / per_axis) sqrt(lambda_i) e_i for j = +-1 .. +-per_axis and each
        eigenpair (lambda_i, e_i) of cov; 6 per_axis of them, nearest first.  A grid, not
        only the ends: the feasible region can be narrower than the spread.  Empty without
        a covariance."""
        if self.cov is None:
            return []
        lam, E = np.linalg.eigh(self.cov)
        centre = np.array([self.t_cross, self.point[0], self.point[2]])
        points = []
        for j in range(1, per_axis + 1):
            for i in range(3):
                step = (j * k / per_axis) * np.sqrt(max(float(lam[i]), 0.0)) * E[:, i]
                for sign in (1.0, -1.0):
                    t, x, z = centre + sign * step
                    points.append(PredictedCrossing(float(t), np.array([x, self.point[1], z])))
        return points


def validate_observations(t: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Check types, shapes, finiteness, count and distinct times; return float arrays t (n,)
    and p (n, 3)."""
    try:
        t = np.asarray(t, dtype=float).reshape(-1)
        p = np.asarray(p, dtype=float)
    except (TypeError, ValueError) as exc:
        raise EstimationError(f"observation times and positions must be numbers: {exc}") from None
    if t.shape[0] < MIN_OBSERVATIONS:
        raise EstimationError(
            f"need at least {MIN_OBSERVATIONS} observations to fit the ball's trajectory, got {t.shape[0]}"
        )
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] != t.shape[0]:
        raise EstimationError(f"expected times (n,) and positions (n, 3), got {t.shape} and {p.shape}")
    if not np.isfinite(t.sum() + p.sum()):  # a nan or inf somewhere (or a sum that overflowed)
        bad = ~np.isfinite(t) | ~np.all(np.isfinite(p), axis=1)
        if bad.any():
            i = int(np.argmax(bad))
            raise EstimationError(
                f"{int(bad.sum())} observation(s) are not finite, the first is #{i}: t = {t[i]}, p = {p[i]}"
            )
    if np.ptp(t) <= 0.0:
        raise EstimationError("all observations carry the same time stamp: no velocity can be fitted")
    others = t[t != t[0]]  # ptp > 0, so at least one
    distinct = 2 if np.all(others == others[0]) else MIN_DISTINCT_TIMES  # (3 means "3 or more")
    if distinct < MIN_DISTINCT_TIMES:
        raise EstimationError(
            f"the observations carry only {distinct} distinct time stamps: a quadratic in t needs {MIN_DISTINCT_TIMES}"
        )
    return t, p


def fit_trajectory(
    t: np.ndarray, p: np.ndarray, gravity_prior_std: float | None = None, sigma: float = OBSERVATION_SIGMA
) -> TrajectoryFit:
    """Least-squares fit of x, y (linear in t) and z (quadratic in t) to observations.

    The three axes share one design matrix A, whose rows are (1, t_i, t_i^2 / 2).  Each axis
    solves its normal equations  (A' A) c = A' b:  x and y with the first two columns only,
    z with all three.  With a gravity prior, z's equations gain the prior's row:

        (A' A / sigma^2 + e3 e3' / s_a^2) c = A' z / sigma^2 - 9.81 e3 / s_a^2,

    with s_a = gravity_prior_std and e3 = (0, 0, 1) picking the quadratic coefficient."""
    t, p = validate_observations(t, p)
    if gravity_prior_std is not None and not gravity_prior_std > 0:
        raise EstimationError(f"gravity_prior_std must be positive, got {gravity_prior_std}")
    if not (math.isfinite(sigma) and sigma >= 0):
        raise EstimationError(f"sigma must be a finite number >= 0, got {sigma}")
    t_ref = float(t.max())  # centre times on the newest sample: well-conditioned normal equations
    s = t - t_ref
    A = np.column_stack([np.ones_like(s), s, 0.5 * s * s])
    AtA, Atp = A.T @ A, A.T @ p  # (3, 3) and (3, 3): one column of A' b per axis
    # multiplied through by sigma^2, so that sigma = 0 (a perfect sensor) is the plain fit
    normal, rhs = AtA.copy(), Atp[:, 2].copy()
    if gravity_prior_std is not None:
        ratio = (sigma / gravity_prior_std) ** 2
        normal[2, 2] += ratio
        rhs[2] -= STANDARD_GRAVITY * ratio
    try:
        inv_xy = np.linalg.inv(AtA[:2, :2])
        inv_z = np.linalg.inv(normal)
    except np.linalg.LinAlgError as exc:
        raise EstimationError("the observation times cannot determine a quadratic in z") from exc
    if not (np.all(np.isfinite(inv_xy)) and np.all(np.isfinite(inv_z))):
        raise EstimationError("the observation times cannot determine a quadratic in z")
    bxy = inv_xy @ Atp[:2, :2]  # columns: (x0, vx), (y0, vy) at t_ref
    bz = inv_z @ rhs
    coefficients = np.zeros((3, 3))  # column per axis, rows (constant, t, t^2 / 2)
    coefficients[:2, :2], coefficients[:, 2] = bxy, bz
    residuals = p - A @ coefficients
    # shift the coefficients from time origin t_ref back to t = 0
    bx, by = bxy[:, 0], bxy[:, 1]
    cx = np.array([bx[0] - bx[1] * t_ref, bx[1]])
    cy = np.array([by[0] - by[1] * t_ref, by[1]])
    cz = np.array([bz[0] - bz[1] * t_ref + 0.5 * bz[2] * t_ref**2, bz[1] - bz[2] * t_ref, bz[2]])
    return TrajectoryFit(
        cx,
        cy,
        cz,
        float(np.sqrt(np.mean(residuals * residuals))),
        int(t.shape[0]),
        t_ref,
        cov_xy=sigma**2 * inv_xy,
        cov_z=sigma**2 * inv_z,
    )


def predict_crossing(fit: TrajectoryFit, y_plane: float = 0.0) -> PredictedCrossing:
    """T_cross = (y_plane - y0) / vy from the fit, and the fitted position then.

    The time is absolute (simulation seconds).  Raises NoCrossing when the fitted ball
    moves parallel to or away from the plane at the newest observation.  With the fit's
    covariances, the crossing's covariance is J S J', J the Jacobian of (t_cross, x, z)
    with respect to the state at t_last, (x, vx, y, vy, z, vz, a), and S that state's
    covariance (``crossing_covariance``)."""
    y_now = float(fit.position(fit.t_last)[1])
    t_cross = fit.t_last + crossing_time(y_now, float(fit.cy[1]), y_plane)
    return PredictedCrossing(t_cross, fit.position(t_cross), fit, y_plane)


def crossing_covariance(fit: TrajectoryFit, t_cross: float) -> np.ndarray:
    """Covariance of (t_cross, x, z), to first order, from the fit's covariances.

    With tau = t_cross - t_last = (y_plane - y) / vy and the state at t_last:

        d tau / dy = -1 / vy,   d tau / dvy = -tau / vy
        x_c = x + vx tau                  ->  (1, tau) in (x, vx), plus vx d tau
        z_c = z + vz tau + a tau^2 / 2    ->  (1, tau, tau^2 / 2) in (z, vz, a), plus vz_c d tau

    where vz_c = vz + a tau is the vertical speed at the crossing.  The three axes'
    errors are independent, so S is block-diagonal (cov_xy, cov_xy, cov_z)."""
    assert fit.cov_xy is not None and fit.cov_z is not None
    tau = t_cross - fit.t_last
    vx, vy = float(fit.cx[1]), float(fit.cy[1])
    vz_c = float(fit.velocity(t_cross)[2])
    dtau = np.array([-1.0 / vy, -tau / vy])  # with respect to (y, vy)
    J = np.zeros((3, 7))  # rows t_cross, x, z; columns x, vx, y, vy, z, vz, a
    J[0, 2:4] = dtau
    J[1, 0:2] = (1.0, tau)
    J[1, 2:4] = vx * dtau
    J[2, 2:4] = vz_c * dtau
    J[2, 4:7] = (1.0, tau, 0.5 * tau * tau)
    S = np.zeros((7, 7))
    S[0:2, 0:2] = fit.cov_xy
    S[2:4, 2:4] = fit.cov_xy
    S[4:7, 4:7] = fit.cov_z
    return J @ S @ J.T


Fit = Callable[..., TrajectoryFit]


class Estimator(Protocol):
    """What the controller needs of an estimator: observations in, a predicted crossing out.

    ``update(t, p)`` takes one observation (time s, world position m) and returns whether it
    was kept (a non-finite or malformed one is dropped and counted); ``predict(t_now)``
    gives the predicted crossing of the arm's plane, or raises ``EstimationError`` (cannot
    fit), ``NoCrossing`` (the ball does not approach the plane) or ``AlreadyCrossed``."""

    n_observations: int
    n_dropped: int

    def update(self, t: float, p: np.ndarray) -> bool: ...

    def predict(self, t_now: float) -> PredictedCrossing: ...

    def observations(self) -> tuple[np.ndarray, np.ndarray]: ...


class BatchEstimator:
    """The write-up's estimator: keep every observation, re-fit them all on each request.

    ``fit(t, p, gravity_prior_std, sigma)`` is the least-squares fit (``fit_trajectory``, or
    a student's); ``predict`` fits and returns ``predict_crossing`` of the fit, provided the
    fitted ball is still approaching the plane y = y_plane at t_now."""

    def __init__(
        self,
        y_plane: float = 0.0,
        gravity_prior_std: float | None = None,
        sigma: float = OBSERVATION_SIGMA,
        fit: Fit = fit_trajectory,
        capacity: int = 1024,
    ):
        self.y_plane, self.gravity_prior_std, self.sigma, self.fit = y_plane, gravity_prior_std, sigma, fit
        self._t, self._p = np.empty(capacity), np.empty((capacity, 3))
        self.n_observations = 0
        self.n_dropped = 0

    def update(self, t: float, p: np.ndarray) -> bool:
        """Keep observation (t, p) if p is a finite 3-vector; else count it as dropped."""
        p = np.asarray(p, dtype=float)
        if p.shape != (3,) or not math.isfinite(p.sum()):  # any nan or inf makes the sum non-finite
            self.n_dropped += 1
            return False
        n = self.n_observations
        if n == self._t.shape[0]:
            self._t = np.concatenate([self._t, np.empty_like(self._t)])
            self._p = np.concatenate([self._p, np.empty_like(self._p)])
        self._t[n], self._p[n] = t, p
        self.n_observations = n + 1
        return True

    def observations(self) -> tuple[np.ndarray, np.ndarray]:
        """The kept observations: times (n,) and positions (n, 3) (views, not copies)."""
        n = self.n_observations
        return self._t[:n], self._p[:n]

    def predict(self, t_now: float) -> PredictedCrossing:
        """Fit all observations; T_cross = (y_plane - y(t_last)) / vy + t_last, if approaching.

        Raises ``IndistinctVelocity`` when the fitted vy is within ``VY_SIGNIFICANCE``
        standard deviations of zero: then the data cannot say whether the ball comes."""
        t, p = self.observations()
        if t.shape[0] < MIN_OBSERVATIONS:  # the fit says so too; said here for a student's fit
            raise EstimationError(
                f"need at least {MIN_OBSERVATIONS} observations to fit the ball's trajectory, got {t.shape[0]}"
            )
        return crossing_of(self.fit(t, p, self.gravity_prior_std, self.sigma), float(t.min()), t_now, self.y_plane)


def crossing_of(fit: TrajectoryFit, t_first: float, t_now: float, y_plane: float) -> PredictedCrossing:
    """The crossing a fit predicts, as an estimator reports it at t_now: ``predict_crossing``
    when the fitted ball approaches the plane; else ``IndistinctVelocity`` (vy within
    ``VY_SIGNIFICANCE`` standard deviations of zero), ``AlreadyCrossed`` (it was on the other
    side at the first observation, t_first) or ``NoCrossing`` (it moves away)."""
    vy, vy_std = float(fit.cy[1]), fit.vy_std
    if vy_std is not None and abs(vy) < VY_SIGNIFICANCE * vy_std:
        raise IndistinctVelocity(
            f"the fitted vy = {vy:.3f} +- {vy_std:.3f} m/s cannot be told from zero after "
            f"{fit.n} observations: whether and when the ball reaches the plane is unknown"
        )
    if approaching(fit, t_now, y_plane):
        return predict_crossing(fit, y_plane)
    side_first = np.sign(float(fit.position(t_first)[1]) - y_plane)
    if side_first != np.sign(float(fit.position(t_now)[1]) - y_plane):
        raise AlreadyCrossed("the ball crossed the plane during the observation window")
    raise NoCrossing(
        f"the ball does not approach the arm's plane (fitted vy = {fit.cy[1]:.3f} m/s "
        f"at y = {fit.position(t_now)[1]:.3f} m)"
    )


def approaching(fit: TrajectoryFit, t_now: float, y_plane: float) -> bool:
    """Whether the fitted ball, at t_now, is on the plane or moving towards it."""
    gap = y_plane - float(fit.position(t_now)[1])
    return gap == 0.0 or gap * float(fit.cy[1]) > 0.0


def flies_in_plane(fit: TrajectoryFit, y_plane: float = 0.0, k: float = VY_SIGNIFICANCE) -> bool:
    """Whether the fit cannot tell the ball's flight from the plane y = y_plane: its vy and
    its y at t_last are both within k standard deviations of the plane's,

        |vy_hat| <= k sigma_vy   and   |y_hat(t_last) - y_plane| <= k sigma_y.

    Then "when does it cross" has no answer (``IndistinctVelocity``), and the free-time
    MPC's plane equality would pin T to the ratio of two noises: it is left out
    (``FreeTimeMPC.solve(..., in_plane=True)``).  Needs the fit's covariances."""
    if fit.cov_xy is None:
        raise EstimationError("flies_in_plane needs the fit's covariances (fit_trajectory computes them)")
    y_std, vy_std = np.sqrt(np.diag(fit.cov_xy))
    y_gap, vy = float(fit.position(fit.t_last)[1]) - y_plane, float(fit.cy[1])
    if not all(math.isfinite(v) for v in (y_gap, vy, y_std, vy_std)):
        raise EstimationError(f"the fit is not finite (y - y_plane = {y_gap}, vy = {vy}): no plane test on it")
    return abs(vy) <= k * vy_std and abs(y_gap) <= k * y_std  # <=: with sigma = 0, y = vy = 0 is in the plane


__all__ = [
    "EstimationError",
    "AlreadyCrossed",
    "NoCrossing",
    "IndistinctVelocity",
    "flies_in_plane",
    "crossing_covariance",
    "crossing_of",
    "VY_SIGNIFICANCE",
    "TrajectoryFit",
    "PredictedCrossing",
    "fit_trajectory",
    "predict_crossing",
    "validate_observations",
    "approaching",
    "Estimator",
    "BatchEstimator",
    "MIN_OBSERVATIONS",
    "OBSERVATION_SIGMA",
]
