"""The Kalman filter (information form) against the batch least-squares fit it must equal."""

from __future__ import annotations

import numpy as np
import pytest

from lesson_lib.core.ballistics import PHYSICS_DT, BallState, propagate_discrete
from lesson_lib.estimation import BatchEstimator, EstimationError, fit_trajectory
from lesson_lib.estimation.kalman import KalmanEstimator, transition

THROWS = [
    BallState(np.array([4.0, 3.0, 1.5]), np.array([-4.0, -3.0, 5.0])),
    BallState(np.array([-2.0, -3.0, 1.2]), np.array([3.0, 4.0, 4.0])),
    BallState(np.array([1.2, 0.5, 1.0]), np.array([0.0, -0.25, 9.79])),
]


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))


@pytest.mark.parametrize("prior", [None, 0.05], ids=["plain", "prior"])
@pytest.mark.parametrize("throw", THROWS, ids=["demo", "mirrored", "vertical"])
def test_the_filter_is_the_batch_fit_at_every_step(throw, prior):
    """After every observation from the 5th on, the filter's state, covariance and
    predicted crossing equal the batch fit's on the same data (1e-9 relative)."""
    rng = np.random.default_rng(7)
    kf = KalmanEstimator(gravity_prior_std=prior)
    batch = BatchEstimator(gravity_prior_std=prior)
    for k in range(120):
        p = propagate_discrete(throw, k) + rng.normal(0, 0.005, 3)
        kf.update(k * PHYSICS_DT, p)
        batch.update(k * PHYSICS_DT, p)
        if k < 4:
            continue
        t, obs = batch.observations()
        ref, got = fit_trajectory(t, obs, prior), kf.fit()
        for a, b in ((got.cx, ref.cx), (got.cy, ref.cy), (got.cz, ref.cz)):
            assert _rel(a, b) < 1e-9, (k, a, b)
        assert _rel(got.cov_xy, ref.cov_xy) < 1e-9 and _rel(got.cov_z, ref.cov_z) < 1e-9
        if k % 10 == 0:
            c_kf, c_b = kf.predict(k * PHYSICS_DT), batch.predict(k * PHYSICS_DT)
            assert abs(c_kf.t_cross - c_b.t_cross) <= 1e-9 * max(1.0, abs(c_b.t_cross))
            assert _rel(c_kf.point, c_b.point) < 1e-9 and _rel(c_kf.cov, c_b.cov) < 1e-9


def test_the_comparison_sees_a_filter_that_forgets_the_prior():
    """Negative control: the same comparison fails for a filter built without the prior."""
    rng = np.random.default_rng(7)
    kf = KalmanEstimator(gravity_prior_std=None)
    t = np.arange(36) * PHYSICS_DT
    obs = np.array([propagate_discrete(THROWS[0], k) for k in range(36)]) + rng.normal(0, 0.005, (36, 3))
    for ti, pi in zip(t, obs, strict=True):
        kf.update(ti, pi)
    assert _rel(kf.fit().cz, fit_trajectory(t, obs, 0.05).cz) > 1e-3


def test_dropped_and_unsorted_observations_and_a_perfect_sensor():
    rng = np.random.default_rng(2)
    throw = THROWS[0]
    order = rng.permutation(40)
    kf, batch = KalmanEstimator(gravity_prior_std=0.05), BatchEstimator(gravity_prior_std=0.05)
    for k in order:
        p = propagate_discrete(throw, k) + rng.normal(0, 0.005, 3)
        assert kf.update(k * PHYSICS_DT, p) and batch.update(k * PHYSICS_DT, p)
    assert not kf.update(0.5, np.array([np.nan, 0, 0])) and not kf.update(float("nan"), np.zeros(3))
    assert kf.n_dropped == 2 and kf.n_observations == 40
    t, obs = batch.observations()
    assert _rel(kf.fit().cz, fit_trajectory(t, obs, 0.05).cz) < 1e-9
    exact = KalmanEstimator(gravity_prior_std=0.05, sigma=0.0)
    for k in range(10):
        exact.update(k * PHYSICS_DT, propagate_discrete(throw, k))
    np.testing.assert_allclose(exact.fit().cz[2], -9.81, atol=1e-6)
    assert np.all(exact.predict(9 * PHYSICS_DT).std < 1e-9)


def test_too_few_or_degenerate_observations_are_an_estimation_error():
    kf = KalmanEstimator()
    for k in range(4):
        kf.update(k * PHYSICS_DT, np.zeros(3))
    with pytest.raises(EstimationError, match="at least 5 observations"):
        kf.predict(0.1)
    twice = KalmanEstimator()
    for k in range(10):
        twice.update(0.1 * (k % 2), np.zeros(3))
    with pytest.raises(EstimationError, match="only 2 distinct time stamps"):
        twice.predict(0.1)
    with pytest.raises(EstimationError, match="sigma"):
        KalmanEstimator(sigma=-1.0)


def test_the_transition_moves_a_parabola_along_itself():
    s = np.array([1.0, 2.0, -9.81])
    dt = 0.37
    np.testing.assert_allclose(transition(dt) @ s, [1 + 2 * dt - 9.81 * dt**2 / 2, 2 - 9.81 * dt, -9.81])
    np.testing.assert_allclose(transition(-dt) @ transition(dt), np.eye(3), atol=1e-15)


def test_the_vectorised_feasibility_is_the_check_itself(arm):
    """feasible_many (all samples of a crossing at once) gives check_interception's verdict
    for every one of 4800 random crossings and arm states; reachable_boxes gives
    reachable_interval's numbers exactly."""
    from lesson_lib.core.dynamics import reachable_boxes, reachable_interval
    from lesson_lib.mpc.feasibility import SliderGrids, check_interception, feasible_many

    rng = np.random.default_rng(1)
    disagreements, feasible = 0, 0
    for _ in range(300):
        q, qdot = rng.uniform(arm.q_lower, arm.q_upper), rng.uniform(-0.5, 0.5, 3)
        targets = np.column_stack([rng.uniform(-3, 3, 16), rng.uniform(-0.5, 2.8, 16)])
        T = rng.uniform(0.0, 1.5, 16)
        grids = SliderGrids(reach=50, in_time=101)
        ref = np.array([check_interception(arm, q, qdot, targets[i], T[i], grids=grids).feasible for i in range(16)])
        disagreements += int((feasible_many(arm, q, qdot, targets, T, grids=grids) != ref).sum())
        feasible += int(ref.sum())
        boxes = reachable_boxes(arm, q, qdot, T, 20)
        for i in range(0, 16, 5):
            exact = [
                reachable_interval(q[j], qdot[j], lim.lower, lim.upper, lim.velocity, lim.acceleration, T[i], 20)
                for j, lim in enumerate(arm.limits)
            ]
            assert np.array_equal(boxes[i], np.array(exact))
    assert disagreements == 0
    assert 500 < feasible < 4300  # both verdicts were exercised
