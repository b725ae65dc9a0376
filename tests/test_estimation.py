"""The least-squares estimator and its crossing prediction."""

from __future__ import annotations

import numpy as np
import pytest

from lesson_lib.ballistics import PHYSICS_DT, BallState, NoCrossing, propagate, propagate_discrete
from lesson_lib.estimation import EstimationError, fit_trajectory, predict_crossing

THROW = BallState(np.array([4.0, 3.0, 1.5]), np.array([-4.0, -3.0, 5.0]))


def _observe(n, rng, sigma=0.005, throw=THROW):
    t = np.arange(n) * PHYSICS_DT
    return t, propagate_discrete(throw, np.arange(n)) + rng.normal(0, sigma, (n, 3))


def test_exact_data_gives_the_exact_trajectory():
    t = np.linspace(0, 0.3, 20)
    fit = fit_trajectory(t, propagate(THROW, t))
    np.testing.assert_allclose(fit.cx, [4.0, -4.0], atol=1e-10)
    np.testing.assert_allclose(fit.cy, [3.0, -3.0], atol=1e-10)
    np.testing.assert_allclose(fit.cz, [1.5, 5.0, -9.81], atol=1e-8)
    c = predict_crossing(fit)
    assert c.t_cross == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_allclose(c.point, propagate(THROW, 1.0), atol=1e-8)


def test_noisy_fit_predicts_the_crossing(rng):
    t, p = _observe(200, rng)
    c = predict_crossing(fit_trajectory(t, p))
    assert c.t_cross == pytest.approx(1.0, abs=2e-3)
    assert np.linalg.norm(c.xz - propagate_discrete(THROW, 240)[[0, 2]]) < 0.02


def test_gravity_prior_helps_a_short_window():
    """After 0.15 s the plain quadratic fit is far off in z; a prior on a fixes most of it."""
    plain, prior = [], []
    truth = propagate_discrete(THROW, 240)[2]
    for seed in range(40):
        t, p = _observe(36, np.random.default_rng(seed))
        plain.append(abs(predict_crossing(fit_trajectory(t, p)).point[2] - truth))
        prior.append(abs(predict_crossing(fit_trajectory(t, p, gravity_prior_std=0.1)).point[2] - truth))
    assert np.median(plain) > 0.05
    assert np.median(prior) < 0.5 * np.median(plain)


def test_fewer_than_five_observations_is_an_error(rng):
    t, p = _observe(4, rng)
    with pytest.raises(EstimationError, match="at least 5 observations"):
        fit_trajectory(t, p)
    fit_trajectory(*_observe(5, rng))  # five is enough


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_observations_are_an_error(rng, bad):
    t, p = _observe(20, rng)
    p[7, 2] = bad
    with pytest.raises(EstimationError, match="not finite, the first is #7"):
        fit_trajectory(t, p)


def test_shape_and_time_errors(rng):
    t, p = _observe(10, rng)
    with pytest.raises(EstimationError, match="expected times"):
        fit_trajectory(t, p[:, :2])
    with pytest.raises(EstimationError, match="same time stamp"):
        fit_trajectory(np.zeros(10), p)


def test_ball_moving_away_is_no_crossing(rng):
    away = BallState(np.array([4.0, 3.0, 1.5]), np.array([-4.0, 3.0, 5.0]))
    t, p = _observe(36, rng, throw=away)
    with pytest.raises(NoCrossing, match="moves away"):
        predict_crossing(fit_trajectory(t, p))


def test_batch_estimator_is_the_fit_of_every_kept_observation():
    """Past its initial capacity it grows; NaN and malformed observations are dropped and
    counted; its prediction is predict_crossing of fit_trajectory on what it kept."""
    from lesson_lib.estimation import BatchEstimator
    from lesson_lib.scenarios import DEMO_THROW

    rng = np.random.default_rng(3)
    est = BatchEstimator(gravity_prior_std=0.05, capacity=4)
    kept_t, kept_p = [], []
    for k in range(40):
        p = propagate_discrete(DEMO_THROW, k) + rng.normal(0.0, 0.005, 3)
        if k % 7 == 3:
            p = np.array([np.nan, 0.0, 0.0]) if k % 2 else np.zeros(2)
        elif est.update(k * PHYSICS_DT, p):
            kept_t.append(k * PHYSICS_DT)
            kept_p.append(p)
            continue
        assert not est.update(k * PHYSICS_DT, p)
    assert est.n_observations == len(kept_t) == 34 and est.n_dropped == 6
    t, p = est.observations()
    np.testing.assert_array_equal(t, kept_t)
    np.testing.assert_array_equal(p, kept_p)
    expected = predict_crossing(fit_trajectory(np.array(kept_t), np.array(kept_p), 0.05))
    got = est.predict(kept_t[-1])
    assert got.t_cross == expected.t_cross and np.array_equal(got.point, expected.point)
