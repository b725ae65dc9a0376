"""The estimators by name (``LoopConfig.estimator``): a new one is one entry here."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from lesson_lib.core.ballistics import DRAG_K
from lesson_lib.estimation.batch import BatchEstimator, Estimator
from lesson_lib.estimation.drag import DragEstimator
from lesson_lib.estimation.fit import Fit, fit_trajectory
from lesson_lib.estimation.kalman import KalmanEstimator


@dataclass(frozen=True)
class EstimatorSetting:
    """What an estimator is built from: the plane it predicts the crossing of (y, m), the
    prior on g (m/s^2; None for the plain fit), the sensor's noise (m), how many
    observations it must hold, and the fit (the exercises plug theirs in)."""

    y_plane: float
    gravity_prior_std: float | None
    sigma: float
    capacity: int
    fit: Fit = fit_trajectory
    drag_k: float = DRAG_K  # the air drag the drag model assumes (1/m): the world's, when it has one


def batch(setting: EstimatorSetting) -> Estimator:
    """The write-up's: the least-squares fit of every observation so far, at each request."""
    s = setting
    return BatchEstimator(s.y_plane, s.gravity_prior_std, s.sigma, s.fit, capacity=s.capacity)


def kalman(setting: EstimatorSetting) -> Estimator:
    """The recursive filter: the batch fit's answers at a fixed cost per observation."""
    s = setting
    return KalmanEstimator(s.y_plane, s.gravity_prior_std, s.sigma, capacity=s.capacity)


def drag(setting: EstimatorSetting) -> Estimator:
    """Nonlinear least squares through a model with air drag (for ``LoopConfig.drag``)."""
    return DragEstimator(setting.y_plane, setting.drag_k, capacity=setting.capacity, sigma=setting.sigma)


ESTIMATORS: dict[str, Callable[[EstimatorSetting], Estimator]] = {"batch": batch, "kalman": kalman, "drag": drag}
