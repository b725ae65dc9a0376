"""An estimator whose model has air drag: nonlinear least squares on the ball's state.

The ball in air follows v' = g - k |v| v (``ballistics.DRAG_K``), which has no closed form.
The estimator fits the state s0 = (p0, v0) at the first observation's time t0 so that the
model, stepped exactly as PyBullet steps it (``ballistics.propagate_with_drag``), passes
through the observations:

    minimise  sum_i |p(t_i; s0) - p_i|^2

by Gauss-Newton: the Jacobian of the predicted positions with respect to s0 by finite
differences (the nominal trajectory and six perturbed ones are stepped side by side as one
array), three iterations per request, each warm-started from the last estimate (the first
from the vacuum fit).  The crossing is where the fitted trajectory, stepped on, reaches the
plane.  It gives no covariance, so the early decision rule sees only its verdict on the
predicted crossing.
"""

from __future__ import annotations

import numpy as np

from .ballistics import DRAG_K, PHYSICS_DT, step_with_drag
from .estimation import (
    MIN_OBSERVATIONS,
    AlreadyCrossed,
    BatchEstimator,
    EstimationError,
    NoCrossing,
    PredictedCrossing,
    fit_trajectory,
)

__all__ = ["DragEstimator"]

FD_STEP = np.array([1e-4, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4])  # finite-difference steps (m, m/s)
ITERATIONS = 3


class DragEstimator(BatchEstimator):
    """The ball's state fitted through a model with drag; an ``Estimator`` (it keeps its
    observations as ``BatchEstimator`` does, and predicts with its own model)."""

    def __init__(self, y_plane: float = 0.0, k: float = DRAG_K, dt: float = PHYSICS_DT, capacity: int = 1024):
        super().__init__(y_plane, capacity=capacity)
        self.k, self.dt = k, dt
        self._state: np.ndarray | None = None  # (p0, v0) at t0, the last estimate

    # ------------------------------------------------------------ the fit
    def _trajectories(self, S: np.ndarray, steps: np.ndarray) -> np.ndarray:
        """Positions (m, len(steps), 3) of the m states S (m, 6) at t0 after ``steps`` steps."""
        P, V = S[:, :3].copy(), S[:, 3:].copy()
        out = np.empty((S.shape[0], steps.shape[0], 3))
        j = 0
        for k in range(int(steps.max()) + 1):
            while j < steps.shape[0] and steps[j] == k:
                out[:, j] = P
                j += 1
            P, V = step_with_drag(P, V, self.dt, self.k)
        return out

    def fit_state(self) -> tuple[float, np.ndarray]:
        """(t0, s0): the fitted state at the first observation's time."""
        t, p = self.observations()
        if t.shape[0] < MIN_OBSERVATIONS:
            raise EstimationError(
                f"need at least {MIN_OBSERVATIONS} observations to fit the ball's trajectory, got {t.shape[0]}"
            )
        order = np.argsort(t, kind="stable")
        t, p = t[order], p[order]
        t0 = float(t[0])
        steps = np.rint((t - t0) / self.dt).astype(int)
        if self._state is None:
            vacuum = fit_trajectory(t, p)
            self._state = np.concatenate([vacuum.position(t0), vacuum.velocity(t0)])
        s = self._state
        for _ in range(ITERATIONS):
            S = np.vstack([s, s + np.diag(FD_STEP)])
            X = self._trajectories(S, steps)
            residual = (p - X[0]).ravel()
            J = ((X[1:] - X[0]) / FD_STEP[:, None, None]).reshape(6, -1).T
            try:
                delta = np.linalg.lstsq(J, residual, rcond=None)[0]
            except np.linalg.LinAlgError as exc:
                raise EstimationError("the drag model's fit did not converge") from exc
            s = s + delta
        if not np.all(np.isfinite(s)):
            raise EstimationError("the drag model's fit did not converge")
        self._state = s
        return t0, s

    def predict(self, t_now: float) -> PredictedCrossing:
        """Step the fitted trajectory on to the plane y = y_plane (at most 10 s ahead)."""
        t0, s = self.fit_state()
        P, V = s[None, :3].copy(), s[None, 3:].copy()
        gap0 = self.y_plane - P[0, 1]
        t, steps_now = t0, int(round((t_now - t0) / self.dt))
        for k in range(int(10.0 / self.dt)):
            P_next, V_next = step_with_drag(P, V, self.dt, self.k)
            gap, gap_next = self.y_plane - P[0, 1], self.y_plane - P_next[0, 1]
            if gap == 0.0 or gap * gap_next < 0.0:
                if k < steps_now:
                    raise AlreadyCrossed("the ball crossed the plane during the observation window")
                f = gap / (gap - gap_next) if gap != gap_next else 0.0
                point = P[0] + f * (P_next[0] - P[0])
                return PredictedCrossing(t + f * self.dt, point)
            if k > steps_now and gap * V_next[0, 1] <= 0.0 and gap * gap0 > 0.0:
                raise NoCrossing(f"the ball does not approach the arm's plane (fitted vy = {V_next[0, 1]:.3f} m/s)")
            P, V, t = P_next, V_next, t + self.dt
        raise NoCrossing("the fitted ball does not reach the arm's plane within 10 s")
