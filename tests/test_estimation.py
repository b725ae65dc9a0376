"""The least-squares estimator and its crossing prediction."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lesson_lib.core.ballistics import PHYSICS_DT, BallState, NoCrossing, propagate, propagate_discrete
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
    from lesson_lib.core.scenarios import DEMO_THROW
    from lesson_lib.estimation import BatchEstimator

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


# ------------------------------------------------------------------ degenerate data
def test_two_distinct_time_stamps_cannot_fit_a_quadratic(rng):
    """Ten observations on two time stamps determine a line, not a parabola: an error,
    not g = -224341 m/s^2."""
    t = np.repeat([0.0, 0.1], 5)
    p = propagate(THROW, t) + rng.normal(0, 0.005, (10, 3))
    with pytest.raises(EstimationError, match="only 2 distinct time stamps"):
        fit_trajectory(t, p)
    fit_trajectory(np.r_[t, 0.05], np.vstack([p, propagate(THROW, 0.05)]))  # a third stamp suffices


def test_unsorted_times_give_the_sorted_fit(rng):
    t, p = _observe(36, rng)
    order = rng.permutation(36)
    shuffled, ordered = fit_trajectory(t[order], p[order], 0.05), fit_trajectory(t, p, 0.05)
    assert shuffled.t_last == t.max() == ordered.t_last
    for a, b in ((shuffled.cx, ordered.cx), (shuffled.cy, ordered.cy), (shuffled.cz, ordered.cz)):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)
    assert predict_crossing(shuffled).t_cross == pytest.approx(predict_crossing(ordered).t_cross, rel=1e-12)


@pytest.mark.parametrize("t", [["a"] * 6, [object()] * 6, ["0.1", "0.2", "zero", "0.4", "0.5", "0.6"]])
def test_times_that_are_not_numbers_are_an_estimation_error(rng, t):
    with pytest.raises(EstimationError, match="must be numbers"):
        fit_trajectory(t, rng.normal(size=(6, 3)))


def test_a_perfect_sensor_fits_exactly_with_or_without_the_prior():
    """sigma = 0 is a sensor without noise: the prior then weighs nothing and the fit is exact
    (it used to divide by zero and give a crossing of nan)."""
    t = np.arange(36) * PHYSICS_DT
    p = propagate(THROW, t)
    for prior in (None, 0.05):
        fit = fit_trajectory(t, p, prior, sigma=0.0)
        np.testing.assert_allclose(fit.cz, [THROW.p[2], THROW.v[2], -9.81], atol=1e-9)
        crossing = predict_crossing(fit)
        assert np.isfinite(crossing.point).all() and crossing.t_cross == pytest.approx(1.0, abs=1e-9)
        assert crossing.std is not None and np.all(crossing.std == 0.0)


@pytest.mark.parametrize("sigma", [-0.005, float("nan"), float("inf")])
def test_a_negative_or_non_finite_sigma_is_refused(rng, sigma):
    t, p = _observe(36, rng)
    with pytest.raises(EstimationError, match="sigma must be a finite number >= 0"):
        fit_trajectory(t, p, 0.05, sigma)


# ------------------------------------------------------------------ the crossing's uncertainty
MONTE_CARLO_THROWS = [
    THROW,  # the write-up's demo throw
    BallState(np.array([1.2, 0.5, 1.0]), np.array([0.0, -0.25, 9.79])),  # nearly vertical, crosses at 2 s
    BallState(np.array([-2.0, -3.0, 1.2]), np.array([3.0, 4.0, 4.0])),  # from the other side, along +x
]


def _monte_carlo(throw, prior, spread_of=lambda crossing, fit: crossing.std, draws=600, seed=11):
    """Draw the observation noise (and g from the prior, when there is one) ``draws`` times;
    return the ratio of the crossing error's empirical spread to the median predicted one."""
    n, sigma = 36, 0.005
    t = np.arange(n) * PHYSICS_DT
    rng = np.random.default_rng(seed)
    errors, predicted = [], []
    for _ in range(draws):
        g = -9.81 + (rng.normal(0.0, prior) if prior else 0.0)
        acc = np.array([0.0, 0.0, g])
        truth = throw.p + throw.v * t[:, None] + 0.5 * acc * t[:, None] ** 2
        fit = fit_trajectory(t, truth + rng.normal(0, sigma, truth.shape), prior, sigma)
        crossing = predict_crossing(fit)
        tc = -throw.p[1] / throw.v[1]
        true_point = throw.p + throw.v * tc + 0.5 * acc * tc**2
        errors.append([crossing.t_cross - tc, crossing.point[0] - true_point[0], crossing.point[2] - true_point[2]])
        predicted.append(spread_of(crossing, fit))
    return np.std(errors, axis=0) / np.median(predicted, axis=0)


@pytest.mark.parametrize("throw", MONTE_CARLO_THROWS, ids=["demo", "vertical", "mirrored"])
@pytest.mark.parametrize("prior", [None, 0.05], ids=["plain", "prior"])
def test_predicted_crossing_spread_matches_a_monte_carlo(throw, prior):
    """The crossing's predicted standard deviations (t, x, z) are within 10 % of the spread
    of its error over 600 draws of the observation noise (the write-up's 0.15 s window).
    With the prior, each draw's g comes from the prior too: the covariance is the Bayesian
    posterior's, which counts what is not known about g."""
    ratio = _monte_carlo(throw, prior)
    assert np.all(np.abs(ratio - 1.0) < 0.10), ratio


def test_the_monte_carlo_comparison_fails_on_a_wrong_covariance():
    """Negative control: a covariance that forgets the uncertainty of vy (the crossing
    time's main source) is caught by the same comparison."""
    from lesson_lib.estimation import crossing_covariance

    def forgetting_vy(crossing, fit):
        wrong = dataclasses.replace(fit, cov_xy=fit.cov_xy * np.array([[1.0, 0.0], [0.0, 0.0]]))
        return np.sqrt(np.diag(crossing_covariance(wrong, crossing.t_cross)))

    ratio = _monte_carlo(THROW, 0.05, forgetting_vy, draws=200)
    assert abs(ratio[0] - 1.0) > 0.10, ratio


def test_a_speed_that_cannot_be_told_from_zero_is_not_a_crossing(rng):
    """vy = 0 (the ball flies parallel to the plane, or sits in it): the estimator says the
    speed is indistinct instead of predicting a crossing thousands of seconds away or calling
    a ball in the plane "too soon"."""
    from lesson_lib.estimation import BatchEstimator, IndistinctVelocity

    for y0 in (3.0, 0.0):
        est = BatchEstimator(gravity_prior_std=0.05)
        throw = BallState(np.array([1.0, y0, 1.0]), np.array([0.0, 0.0, 3.0]))
        for k in range(36):
            est.update(k * PHYSICS_DT, propagate_discrete(throw, k) + rng.normal(0, 0.005, 3))
        with pytest.raises(IndistinctVelocity, match="cannot be told from zero"):
            est.predict(35 * PHYSICS_DT)


def test_the_plane_test_tells_a_flight_in_the_plane_from_one_that_crosses_or_runs_beside_it():
    """flies_in_plane: true for most fits of a ball in the plane (the 3-sigma rule misreads
    about 0.5 %), false for every fit of a ball crossing it at 3 m/s and of one flying
    parallel to it 5 cm away; it needs the fit's covariances."""
    from lesson_lib.estimation import flies_in_plane

    def fits(y0, vy, n=200):
        throw = BallState(np.array([3.0, y0, 1.0]), np.array([-3.0, vy, 4.0]))
        rngs = (np.random.default_rng(s) for s in range(n))
        return [fit_trajectory(*_observe(36, r, throw=throw), gravity_prior_std=0.05) for r in rngs]

    in_plane = [flies_in_plane(f) for f in fits(0.0, 0.0)]
    assert sum(in_plane) >= 0.97 * len(in_plane)
    assert not any(flies_in_plane(f) for f in fits(2.0, -3.0))
    assert not any(flies_in_plane(f) for f in fits(0.05, 0.0))
    no_covariance = dataclasses.replace(fits(0.0, 0.0, n=1)[0], cov_xy=None)
    with pytest.raises(EstimationError, match="covariances"):
        flies_in_plane(no_covariance)
    not_a_number = dataclasses.replace(fits(0.0, 0.0, n=1)[0], cy=np.array([np.nan, 0.0]))
    with pytest.raises(EstimationError, match="not finite"):
        flies_in_plane(not_a_number)
    t = np.arange(36) * PHYSICS_DT  # a perfect sensor (sigma 0) on a ball in the plane
    exact = propagate_discrete(BallState(np.array([3.0, 0.0, 1.0]), np.array([-3.0, 0.0, 4.0])), np.arange(36))
    assert flies_in_plane(fit_trajectory(t, exact, sigma=0.0))
