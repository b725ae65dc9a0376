"""An estimator whose model has air drag: nonlinear least squares on the ball's state.

The ball in air follows v' = g - k |v| v (``ballistics.DRAG_K``), which has no closed form.
The estimator fits the state s0 = (p0, v0) at the first observation's time t0 so that the
model, stepped exactly as PyBullet steps it (``ballistics.propagate_with_drag``), passes
through the observations:

    minimise  sum_i |p(t_i; s0) - p_i|^2

by Gauss-Newton: the Jacobian of the predicted positions with respect to s0 by finite
differences (the nominal trajectory and six perturbed ones are stepped side by side as one
array), warm-started from the last estimate (the first from the vacuum fit), iterated until
the step is below a micrometre (at most three iterations; one, once it has converged).  The
crossing is where the fitted trajectory, stepped on from the newest observation, reaches
the plane.

How well the fit knows the state is the Gauss-Newton covariance of the last iteration,
Sigma_s = sigma^2 (J' J)^-1 (independent noise sigma per axis, first order), carried to the
newest observation's time by the same finite differences (Sigma = Phi Sigma_s Phi', Phi the
state's sensitivity to s0).  Observations with their own covariances R_i (a stereo
tracker's) are weighed by them: A = sum J_i' R_i^-1 J_i, b = sum J_i' R_i^-1 r_i and
Sigma_s = A^-1, generalised least squares as in ``weighted.fit_weighted``.  There is no
closed form to carry it on to the crossing, so the crossing's uncertainty is sampled: 16
states s + L z_i (L L' = Sigma, the same fixed antithetic draws as the vacuum fit) are
stepped to the plane side by side, and the early rule checks their crossings as it checks
the vacuum fit's (``PredictedCrossing.samples``; their spread is the crossing's covariance).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from lesson_lib.core.ballistics import DRAG_K, GRAVITY, PHYSICS_DT, NoCrossing, step_with_drag
from lesson_lib.core.scenarios import OBSERVATION_SIGMA
from lesson_lib.estimation.batch import BatchEstimator
from lesson_lib.estimation.crossing import PredictedCrossing
from lesson_lib.estimation.fit import MIN_OBSERVATIONS, STATE_DRAWS, AlreadyCrossed, EstimationError, fit_trajectory

__all__ = ["DragEstimator", "DragStep"]

DragStep = Callable[[np.ndarray, np.ndarray, float, float], tuple[np.ndarray, np.ndarray]]

FD_STEP = np.array([1e-4, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4])  # finite-difference steps (m, m/s)
ITERATIONS = 3  # at most, per request
CONVERGED = 1e-6  # a Gauss-Newton step below this (m, m/s) ends the iterations
RELINEARISE = 5e-2  # a correction above this (m, m/s) redoes the fit about the new estimate
HORIZON_S = 10.0  # the furthest ahead a crossing is looked for
SAMPLE_STRIDE = 4  # the sampled crossings are stepped this many physics steps at a time


@dataclass
class Linearisation:
    """The fit's normal equations about a reference state s_ref at t0: A = sum_i J_i' J_i and
    b = sum_i J_i' r_i over the observations used so far (J_i = dp(t_i)/ds0 at s_ref, r_i =
    p_i - p(t_i; s_ref)), and the seven trajectories (s_ref and its six perturbations) at
    the newest observation's step, from which the next observations' rows are stepped."""

    t0: float
    s_ref: np.ndarray
    S_run: np.ndarray  # (7, 6): the trajectories' states at step k_run
    k_run: int
    A: np.ndarray
    b: np.ndarray
    n_used: int
    weighted: bool = False  # rows weighed by each observation's R^-1 (A is then the information itself)


class DragEstimator(BatchEstimator):
    """The ball's state fitted through a model with drag; an ``Estimator`` (it keeps its
    observations as ``BatchEstimator`` does, and predicts with its own model).

    Each request adds only the new observations' rows to the normal equations (stepping the
    seven trajectories on from the last one), and solves them: s0 = s_ref + A^-1 b.  When
    that correction exceeds ``RELINEARISE`` the whole fit is redone about the new estimate
    (Gauss-Newton, as above); near the answer the model is so close to linear (drag is a few
    per cent of gravity) that the two agree to a few micrometres."""

    def __init__(
        self,
        y_plane: float = 0.0,
        k: float = DRAG_K,
        dt: float = PHYSICS_DT,
        capacity: int = 1024,
        sigma: float = OBSERVATION_SIGMA,
        step: DragStep = step_with_drag,
    ):
        """``step(P, V, dt, k)``: the model's step of balls in air, one per row of P and V
        (``ballistics.step_with_drag``; exercise 10 plugs in the student's)."""
        super().__init__(y_plane, sigma=sigma, capacity=capacity)
        self.k, self.dt, self.step = k, dt, step
        self._state: np.ndarray | None = None  # (p0, v0) at t0, the last estimate
        self._state_cov: np.ndarray | None = None  # its covariance, sigma^2 (J' J)^-1
        self._lin: Linearisation | None = None
        self._latest: tuple[float, np.ndarray, np.ndarray | None, bool] | None = None

    # ------------------------------------------------------------ the fit
    def _advance(self, S: np.ndarray, n_steps: int) -> np.ndarray:
        """The states S (m, 6) after n_steps steps (the library's step in plain floats,
        ``advance_in_floats``: the fit's hot loop)."""
        if self.step is step_with_drag:
            return advance_in_floats(S, n_steps, self.dt, self.k)
        P, V = S[:, :3].copy(), S[:, 3:].copy()
        for _ in range(n_steps):
            P, V = self.step(P, V, self.dt, self.k)
        return np.hstack([P, V])

    def _rows(self, lin: Linearisation, t: np.ndarray, p: np.ndarray, W: np.ndarray | None = None) -> None:
        """Add the rows of observations (t, p) (sorted, none before lin's step) to lin,
        weighed by their information W (n, 3, 3) when given."""
        steps = np.rint((t - lin.t0) / self.dt).astype(int)
        for i, (step, p_i) in enumerate(zip(steps, p, strict=True)):
            lin.S_run = self._advance(lin.S_run, int(step) - lin.k_run)
            lin.k_run = int(step)
            X = lin.S_run[:, :3]
            J = ((X[1:] - X[0]) / FD_STEP[:, None]).T  # (3, 6)
            JtW = J.T if W is None else J.T @ W[i]
            lin.A += JtW @ J
            lin.b += JtW @ (p_i - X[0])
        lin.n_used += t.shape[0]

    def _linearise(self, t: np.ndarray, p: np.ndarray, s: np.ndarray, W: np.ndarray | None = None) -> Linearisation:
        """The normal equations of all observations (t, p) (sorted) about s."""
        lin = Linearisation(
            float(t[0]), s, np.vstack([s, s + np.diag(FD_STEP)]), 0, np.zeros((6, 6)), np.zeros(6), 0, W is not None
        )
        self._rows(lin, t, p, W)
        return lin

    def _solve(self, lin: Linearisation) -> np.ndarray:
        """The correction A^-1 b to lin's reference."""
        try:
            delta = np.linalg.lstsq(lin.A, lin.b, rcond=None)[0]
        except np.linalg.LinAlgError as exc:
            raise EstimationError("the drag model's fit did not converge") from exc
        if not np.all(np.isfinite(delta)):
            raise EstimationError("the drag model's fit did not converge")
        return delta

    def fit_state(self) -> tuple[float, np.ndarray]:
        """(t0, s0): the fitted state at the first observation's time."""
        t, p = self.observations()
        if t.shape[0] < MIN_OBSERVATIONS:
            raise EstimationError(
                f"need at least {MIN_OBSERVATIONS} observations to fit the ball's trajectory, got {t.shape[0]}"
            )
        R = self.covariances()
        W = None if R is None else np.linalg.inv(R)
        lin = self._lin
        new_t, new_p = t[lin.n_used :] if lin else t, p[lin.n_used :] if lin else p
        new_W = None if W is None else W[lin.n_used :] if lin else W
        in_order = (
            lin is not None
            and lin.weighted == (W is not None)
            and float(t.min()) == lin.t0
            and bool(np.all(np.diff(new_t) >= 0.0))
            and (new_t.shape[0] == 0 or np.rint((new_t[0] - lin.t0) / self.dt) >= lin.k_run)
        )
        if lin is not None and in_order:
            self._rows(lin, new_t, new_p, new_W)
            delta = self._solve(lin)
            if np.max(np.abs(delta)) > RELINEARISE:
                lin, delta = self._full_fit(t, p, lin.s_ref + delta, W)
        else:
            lin, delta = self._full_fit(t, p, self._state, W)
        self._lin = lin
        s = lin.s_ref + delta
        self._state = s
        # the newest observation's state: the reference trajectory moved by delta, to first order
        Phi = ((lin.S_run[1:] - lin.S_run[0]) / FD_STEP[:, None]).T  # d s_last / d s0
        s_last = lin.S_run[0] + Phi @ delta
        try:
            self._state_cov = np.linalg.inv(lin.A) if lin.weighted else self.sigma**2 * np.linalg.inv(lin.A)
            cov_last = Phi @ self._state_cov @ Phi.T
        except np.linalg.LinAlgError:
            self._state_cov = cov_last = None
        crossed = (self.y_plane - s[1]) * (self.y_plane - s_last[1]) < 0.0
        self._latest = (lin.t0 + lin.k_run * self.dt, s_last, cov_last, bool(crossed))
        return lin.t0, s

    def _full_fit(
        self, t: np.ndarray, p: np.ndarray, s: np.ndarray | None, W: np.ndarray | None = None
    ) -> tuple[Linearisation, np.ndarray]:
        """Gauss-Newton over every observation from s (None: the vacuum fit's state), until
        the step is below ``CONVERGED`` (at most ``ITERATIONS``): the last linearisation and
        its correction."""
        order = np.argsort(t, kind="stable")
        t, p = t[order], p[order]
        W = None if W is None else W[order]
        if s is None:
            vacuum = fit_trajectory(t, p)
            s = np.concatenate([vacuum.position(float(t[0])), vacuum.velocity(float(t[0]))])
        for i in range(ITERATIONS):
            lin = self._linearise(t, p, s, W)
            delta = self._solve(lin)
            if np.max(np.abs(delta)) < CONVERGED or i == ITERATIONS - 1:
                return lin, delta
            s = s + delta
        raise AssertionError("unreachable")

    def predict(self, t_now: float) -> PredictedCrossing:
        """Step the fitted trajectory on from the newest observation to the plane
        y = y_plane (at most 10 s ahead)."""
        self.fit_state()
        assert self._latest is not None
        t_last, s_last, cov_last, crossed_while_watched = self._latest
        if crossed_while_watched:
            raise AlreadyCrossed("the ball crossed the plane during the observation window")
        velocity = None
        if self.step is step_with_drag:  # the library's step: the fast loop in floats
            t, point, status = self._nominal_to_plane(s_last, t_last, t_now)
            velocity = self._nominal_velocity
        else:
            t, point, status = self._to_plane(s_last[None, :], t_last, t_now)
        if status[0] == _BEFORE_NOW:
            raise AlreadyCrossed("the ball crossed the plane during the observation window")
        if status[0] == _AWAY:
            raise NoCrossing(f"the ball does not approach the arm's plane (fitted vy = {s_last[4]:.3f} m/s)")
        if status[0] == _TOO_LATE:
            raise NoCrossing(f"the fitted ball does not reach the arm's plane within {HORIZON_S:.0f} s")
        t_cross, p_cross = float(t[0]), point[0]
        sampler = (
            None
            if cov_last is None
            else (lambda: self._crossing_samples(s_last, cov_last, t_last, t_now, t_cross, p_cross, velocity))
        )
        return PredictedCrossing(t_cross, p_cross, y_plane=self.y_plane, sampler=sampler, velocity=velocity)

    def _crossing_samples(
        self,
        s: np.ndarray,
        cov: np.ndarray,
        t_start: float,
        t_now: float,
        t_cross: float,
        p_cross: np.ndarray,
        velocity: np.ndarray | None = None,
    ) -> list[PredictedCrossing | None]:
        """The crossings of the states s + L z_i at t_start (``STATE_DRAWS``' first six
        columns); None for a drawn ball that moves away from the plane, crossed before now,
        or takes more than 10 s.

        They are stepped side by side with the fitted state s, ``SAMPLE_STRIDE`` physics
        steps at a time, and each is moved by what that coarser stepping does to s's own
        crossing (t_cross, p_cross, stepped exactly): the integration error is nearly the
        same for trajectories this close, so it cancels, at a quarter of the cost.  What is
        left, about a millimetre, is where each crosses within its coarser step
        (``tests/test_drag.py``); the spread the samples measure is centimetres.  Each
        carries the nominal crossing's ``velocity`` (the samples' own differ by a few cm/s)."""
        lam, E = np.linalg.eigh(cov)
        S = np.vstack([s, s + STATE_DRAWS[:, :6] @ (E * np.sqrt(np.maximum(lam, 0.0))).T])
        t, points, status = self._to_plane(S, t_start, t_now, SAMPLE_STRIDE)
        if status[0] != _CROSSES:  # the coarse nominal differs from the exact one: step exactly
            t, points, status = self._to_plane(S, t_start, t_now)
            dt_shift, p_shift = 0.0, np.zeros(3)
        else:
            dt_shift, p_shift = t_cross - t[0], p_cross - points[0]
        return [
            PredictedCrossing(float(ti + dt_shift), pi + p_shift, y_plane=self.y_plane, velocity=velocity)
            if st == _CROSSES
            else None
            for ti, pi, st in zip(t[1:], points[1:], status[1:], strict=True)
        ]

    def _nominal_to_plane(
        self, s: np.ndarray, t_start: float, t_now: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``_to_plane`` for the one fitted state, stepped in plain floats: the same step as
        ``ballistics.step_with_drag`` (v += (g - k |v| v) dt, p += v dt), without the cost of
        NumPy calls on a 3-vector (the predictions' hot loop; ``tests/test_drag.py`` holds
        the two steps to agree)."""
        x, y, z, vx, vy, vz = (float(c) for c in s)
        dt, k, gz, y_plane = self.dt, self.k, float(GRAVITY[2]), self.y_plane
        gap_start = gap = y_plane - y
        steps_now = round((t_now - t_start) / dt)
        status, t_cross, point = _TOO_LATE, np.nan, np.full(3, np.nan)
        self._nominal_velocity = np.full(3, np.nan)
        for i in range(int(HORIZON_S / dt)):
            c = k * math.sqrt(vx * vx + vy * vy + vz * vz)
            vx, vy, vz = vx + (-c * vx) * dt, vy + (-c * vy) * dt, vz + (gz - c * vz) * dt
            x_next, y_next, z_next = x + vx * dt, y + vy * dt, z + vz * dt
            gap_next = y_plane - y_next
            if gap * gap_next <= 0.0:
                f = gap / (gap - gap_next) if gap != gap_next else 0.0
                t_cross = t_start + (i + f) * dt
                point = np.array([x + f * (x_next - x), y_plane, z + f * (z_next - z)])
                self._nominal_velocity = np.array([vx, vy, vz])  # the step's (semi-implicit) velocity
                status = _CROSSES if i >= steps_now else _BEFORE_NOW
                break
            if gap_next * vy <= 0.0 and gap_next * gap_start > 0.0:
                status = _AWAY
                break
            x, y, z, gap = x_next, y_next, z_next, gap_next
        return np.array([t_cross]), point[None, :], np.array([status])

    def _to_plane(
        self, S: np.ndarray, t_start: float, t_now: float, stride: int = 1
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Step the states S (m, 6) at t_start until each reaches the plane, ``stride``
        physics steps at a time: crossing times (m,), points (m, 3) and a status per state
        (crosses, crossed before t_now, moves away, or not within 10 s).  The library's step
        goes one state at a time in plain floats (``_to_plane_in_floats``)."""
        if self.step is step_with_drag:
            return self._to_plane_in_floats(S, t_start, t_now, stride)
        dt = self.dt * stride
        P, V = S[:, :3].copy(), S[:, 3:].copy()
        m = S.shape[0]
        t_cross, points = np.full(m, np.nan), np.full((m, 3), np.nan)
        status = np.full(m, _TOO_LATE)
        open_ = np.ones(m, dtype=bool)
        gap_start = self.y_plane - P[:, 1]
        steps_now = round((t_now - t_start) / dt)
        gap = gap_start
        for k in range(int(HORIZON_S / dt)):
            P_next, V_next = self.step(P, V, dt, self.k)
            gap_next = self.y_plane - P_next[:, 1]
            crossed = (gap * gap_next <= 0.0) & open_
            if crossed.any():
                for i in np.flatnonzero(crossed):
                    f = gap[i] / (gap[i] - gap_next[i]) if gap[i] != gap_next[i] else 0.0
                    t_cross[i] = t_start + (k + f) * dt
                    points[i] = P[i] + f * (P_next[i] - P[i])
                    points[i, 1] = self.y_plane
                    status[i] = _CROSSES if k >= steps_now else _BEFORE_NOW
                open_ &= ~crossed
                if not open_.any():
                    break
            if (
                k % max(1, 24 // stride) == 0
            ):  # every 0.1 s: a ball whose vy points away from the plane never comes back
                away = open_ & (gap_next * V_next[:, 1] <= 0.0) & (gap_next * gap_start > 0.0)
                if away.any():
                    status[away] = _AWAY
                    open_ &= ~away
                    if not open_.any():
                        break
            P, V, gap = P_next, V_next, gap_next
        return t_cross, points, status

    def _to_plane_in_floats(
        self, S: np.ndarray, t_start: float, t_now: float, stride: int = 1
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``_to_plane`` with ``step_with_drag``, each state stepped alone in plain floats (as
        ``advance_in_floats``): the same tests at the same steps, so the same crossings."""
        dt = self.dt * stride
        k_drag, gz, y_plane = self.k, float(GRAVITY[2]), self.y_plane
        steps_now, look_away = round((t_now - t_start) / dt), max(1, 24 // stride)
        t_cross, points = np.full(S.shape[0], np.nan), np.full((S.shape[0], 3), np.nan)
        status = np.full(S.shape[0], _TOO_LATE)
        for i, (x, y, z, vx, vy, vz) in enumerate(S.tolist()):
            gap_start = gap = y_plane - y
            for k in range(int(HORIZON_S / dt)):
                c = k_drag * math.sqrt((vx * vx + vz * vz) + vy * vy)
                vx, vy, vz = vx + (0.0 - c * vx) * dt, vy + (0.0 - c * vy) * dt, vz + (gz - c * vz) * dt
                x_next, y_next, z_next = x + vx * dt, y + vy * dt, z + vz * dt
                gap_next = y_plane - y_next
                if gap * gap_next <= 0.0:
                    f = gap / (gap - gap_next) if gap != gap_next else 0.0
                    t_cross[i] = t_start + (k + f) * dt
                    points[i] = (x + f * (x_next - x), y_plane, z + f * (z_next - z))
                    status[i] = _CROSSES if k >= steps_now else _BEFORE_NOW
                    break
                if k % look_away == 0 and gap_next * vy <= 0.0 and gap_next * gap_start > 0.0:
                    status[i] = _AWAY  # every 0.1 s: a ball whose vy points away never comes back
                    break
                x, y, z, gap = x_next, y_next, z_next, gap_next
        return t_cross, points, status


_CROSSES, _BEFORE_NOW, _AWAY, _TOO_LATE = 0, 1, 2, 3


def advance_in_floats(S: np.ndarray, n_steps: int, dt: float, k: float = DRAG_K) -> np.ndarray:
    """``ballistics.step_with_drag`` n_steps times on each state (x, y, z, vx, vy, vz) of S
    (m, 6), one state at a time in plain floats (NumPy calls on a few 3-vectors cost more than
    the arithmetic): c = k |v|, v += (g - c v) dt, p += v dt, with the arrays' operations in
    their order, so the same numbers.  |v|^2 is summed as (vx^2 + vz^2) + vy^2, the order in
    which NumPy's einsum sums three squares on the course's machine (its vector units pair
    x with z); ``tests/test_drag.py`` holds the two steps equal to the bit, and would say so
    on a processor where einsum sums in another order."""
    gz = float(GRAVITY[2])
    out = []
    for x, y, z, vx, vy, vz in S.tolist():
        for _ in range(n_steps):
            c = k * math.sqrt((vx * vx + vz * vz) + vy * vy)
            vx, vy, vz = vx + (0.0 - c * vx) * dt, vy + (0.0 - c * vy) * dt, vz + (gz - c * vz) * dt
            x, y, z = x + vx * dt, y + vy * dt, z + vz * dt
        out.append((x, y, z, vx, vy, vz))
    return np.array(out, dtype=float).reshape(-1, 6)
