"""The estimator protocol, and the write-up's estimator: re-fit every observation at each
request (``BatchEstimator``).  Lesson 03."""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from lesson_lib.core.scenarios import OBSERVATION_SIGMA
from lesson_lib.estimation.crossing import PredictedCrossing, crossing_of
from lesson_lib.estimation.fit import MIN_OBSERVATIONS, EstimationError, Fit, fit_trajectory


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
