"""The ball's predicted flight in space, from the course's estimators (lesson 12).

The meeting planners ask a prediction for p(t) and v(t) at any time (``BallPrediction``):

* the batch fit and the Kalman filter give a ``TrajectoryFit`` (x, y linear, z quadratic in
  t), which is one;
* the drag model (``DragEstimator``, for a world with air) gives a state s0 = (p0, v0) at its
  first observation's time and no closed form: ``DragFlight`` steps it on exactly as PyBullet
  steps the ball (``ballistics.step_with_drag``), once, over the next ``HORIZON_S``, and
  interpolates between the steps.

For the early rule's samples (``sampled_flights``) a ``DragFlight`` borrows the spread of the
vacuum fit of the same observations: each sample is the drag flight plus the difference
between a sampled vacuum flight and the vacuum fit (the uncertainty is the noise's, nearly the
same in both models; drag moves the mean).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from lesson_lib.core.ballistics import GRAVITY, PHYSICS_DT
from lesson_lib.core.scenarios import GRAVITY_PRIOR_STD
from lesson_lib.estimation.fit import TrajectoryFit, fit_trajectory
from lesson_lib.mpc.space_meeting import BallisticFlight

HORIZON_S = 3.0  # a drag flight is stepped this far past its state's time


def drag_steps(s0: np.ndarray, k: float, dt: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities (n, 3) of a ball in air from s0 = (p0, v0), stepped n - 1 times
    as ``ballistics.step_with_drag`` steps it, v += (g - k |v| v) dt, p += v dt: the same
    numbers, in plain floats (a flight is 720 steps, a NumPy call on a 3-vector each cost more
    than the arithmetic).  |v|^2 is summed as ``step_with_drag``'s ``einsum`` sums it,
    (vx^2 + vz^2) + vy^2 (``tests/test_space_hot_path.py`` holds the two to the bit)."""
    px, py, pz, vx, vy, vz = (float(c) for c in s0)
    gx, gy, gz = (float(g) for g in GRAVITY)
    P, V = [px, py, pz], [vx, vy, vz]  # flat, row after row
    for _ in range(n - 1):
        c = k * math.sqrt((vx * vx + vz * vz) + vy * vy)
        vx, vy, vz = vx + (gx - c * vx) * dt, vy + (gy - c * vy) * dt, vz + (gz - c * vz) * dt
        px, py, pz = px + vx * dt, py + vy * dt, pz + vz * dt
        P += (px, py, pz)
        V += (vx, vy, vz)
    return np.array(P).reshape(n, 3), np.array(V).reshape(n, 3)


class DragFlight:
    """p(t), v(t) of the drag model from state s0 at t0, stepped at ``dt`` and interpolated;
    ``vacuum`` is the vacuum fit of the same observations (for the samples' spread)."""

    def __init__(self, t0: float, s0: np.ndarray, k: float, vacuum: TrajectoryFit | None, dt: float = PHYSICS_DT):
        n = int(round(HORIZON_S / dt)) + 1
        P, V = drag_steps(np.asarray(s0, dtype=float), k, dt, n)
        self.t0, self.dt, self._P, self._V, self.vacuum = float(t0), dt, P, V, vacuum

    def _at(self, series: np.ndarray, t: Any) -> np.ndarray:
        s = np.clip((np.asarray(t, dtype=float) - self.t0) / self.dt, 0.0, series.shape[0] - 1.000001)
        k = np.floor(s).astype(int)
        w = (s - k)[..., None]
        return (1.0 - w) * series[k] + w * series[k + 1]

    def position(self, t: Any) -> np.ndarray:
        return self._at(self._P, t)

    def velocity(self, t: float) -> np.ndarray:
        return self._at(self._V, t)


class ShiftedFlight:
    """A flight plus the difference between two others: ``base`` + (``sample`` - ``mean``)."""

    def __init__(self, base: Any, sample: Any, mean: Any):
        self.base, self.sample, self.mean = base, sample, mean

    def position(self, t: Any) -> np.ndarray:
        return self.base.position(t) + self.sample.position(t) - self.mean.position(t)

    def velocity(self, t: float) -> np.ndarray:
        return self.base.velocity(t) + self.sample.velocity(t) - self.mean.velocity(t)


def flight_of(estimator: Any) -> TrajectoryFit | DragFlight:
    """The estimator's predicted flight: the Kalman filter's own fit (``fit()``), the drag
    model's state stepped on (``DragFlight``), or the batch fit of all observations."""
    if hasattr(estimator, "information"):  # the Kalman filter holds its own fit
        return estimator.fit()
    t, p = estimator.observations()
    if hasattr(estimator, "fit_state"):  # the drag model
        t0, s0 = estimator.fit_state()
        vacuum = fit_trajectory(t, p, GRAVITY_PRIOR_STD, estimator.sigma)
        return DragFlight(t0, s0, estimator.k, vacuum, estimator.dt)
    return estimator.fit(t, p, estimator.gravity_prior_std, estimator.sigma)


def sampled_flights(prediction: TrajectoryFit | DragFlight) -> list[Any]:
    """The 16 flights drawn from the fit's uncertainty (``TrajectoryFit.state_draws``), each
    from its state at the fit's newest observation with its own vertical acceleration; for a
    drag flight, the vacuum fit's samples shifted onto it (the module's docstring)."""
    fit = prediction.vacuum if isinstance(prediction, DragFlight) else prediction
    flights = []
    for x, vx, y, vy, z, vz, a in fit.state_draws():
        p, v, g = np.array([x, y, z]), np.array([vx, vy, vz]), np.array([0.0, 0.0, a])
        flights.append(BallisticFlight(p, v, fit.t_last, g))
    if isinstance(prediction, DragFlight):
        return [ShiftedFlight(prediction, flight, fit) for flight in flights]
    return flights
