"""Air drag on the ball: PyBullet applies the model's force exactly, the write-up's throw
crosses later and lower, and a vacuum estimator that keeps re-fitting does not absorb it."""

from __future__ import annotations

import numpy as np
import pytest

from lesson_lib.campaign import run_campaign
from lesson_lib.core.ballistics import (
    DRAG_K,
    AirDrag,
    BallState,
    discrete_plane_crossing,
    drag_acceleration,
    propagate_with_drag,
)
from lesson_lib.core.scenarios import DEMO_THROW, START_POSE
from lesson_lib.loop.config import LoopConfig
from lesson_lib.world.sim import World


def test_the_drag_constant_is_the_tennis_ball_s():
    # rho C_d pi r^2 / (2 m) with 1.2 kg/m^3, 0.55, 3 cm, 57 g
    assert DRAG_K == pytest.approx(1.2 * 0.55 * np.pi * 0.03**2 / (2 * 0.057), rel=1e-12)
    v = np.array([3.0, -4.0, 0.0])
    np.testing.assert_allclose(drag_acceleration(v), -DRAG_K * 5.0 * v)


def test_pybullet_decelerates_the_ball_by_the_model_s_amount(arm):
    """After 1 s in PyBullet with the drag force, the ball is where the discrete model puts
    it (to 1e-12), and well short of where it would be in vacuum."""
    with World(arm, forces=[AirDrag(DRAG_K)]) as world:
        world.reset(np.array(START_POSE), DEMO_THROW)
        for _ in range(240):
            world.step()
        got = world.ball_state()
    model, vacuum = propagate_with_drag(DEMO_THROW, 240), propagate_with_drag(DEMO_THROW, 240, k=0.0)
    np.testing.assert_allclose(got.p, model.p, atol=1e-12)
    np.testing.assert_allclose(got.v, model.v, atol=1e-12)
    assert np.linalg.norm(model.p - vacuum.p) > 0.2


def _crossing_with_drag(throw: BallState) -> tuple[float, float]:
    b, k = throw, 0
    while True:
        nxt = propagate_with_drag(b, 1)
        if b.p[1] > 0 >= nxt.p[1]:
            s = b.p[1] / (b.p[1] - nxt.p[1])
            return (k + s) / 240.0, float(b.p[2] + s * (nxt.p[2] - b.p[2]))
        b, k = nxt, k + 1


def test_the_write_ups_throw_crosses_later_and_lower():
    """0.049 s later and 0.334 m lower than in vacuum (the issue's 0.05 s and 0.34 m, from the
    continuous model)."""
    t, z = _crossing_with_drag(DEMO_THROW)
    vacuum = discrete_plane_crossing(DEMO_THROW)
    assert t - vacuum.t == pytest.approx(0.049, abs=0.002)
    assert vacuum.point[2] - z == pytest.approx(0.334, abs=0.005)


def test_a_vacuum_estimator_misses_a_ball_in_air():
    """40 throws in air, estimated as if in vacuum: most attempts miss, by centimetres."""
    air = run_campaign(40, 0, LoopConfig(drag=AirDrag()), workers=2).summary
    assert air.predicted_feasible >= 10
    assert air.intercepted_of_feasible <= 0.5 * air.predicted_feasible
    assert air.miss_mm_attempted.median > 20.0


def test_the_drag_model_fit_recovers_the_throw():
    """On noise-free observations of a ball in air, the drag estimator's state is the throw's,
    and its predicted crossing is the true one (the vacuum fit is 0.3 m off)."""
    from lesson_lib.estimation import BatchEstimator
    from lesson_lib.estimation.drag import DragEstimator

    drag, vacuum = DragEstimator(), BatchEstimator(gravity_prior_std=0.05)
    b = DEMO_THROW
    for k in range(36):
        drag.update(k / 240.0, b.p)
        vacuum.update(k / 240.0, b.p)
        b = propagate_with_drag(b, 1)
    t0, state = drag.fit_state()
    np.testing.assert_allclose(state, np.concatenate([DEMO_THROW.p, DEMO_THROW.v]), atol=1e-6)
    t_true, z_true = _crossing_with_drag(DEMO_THROW)
    c = drag.predict(35 / 240.0)
    assert c.t_cross == pytest.approx(t_true, abs=1e-6) and c.point[2] == pytest.approx(z_true, abs=1e-5)
    assert abs(vacuum.predict(35 / 240.0).point[2] - z_true) > 0.1


def test_the_drag_estimator_is_the_compensation():
    """40 throws in air with the drag model: nearly every attempt intercepted, millimetre misses."""
    air = run_campaign(40, 0, LoopConfig(drag=AirDrag(), estimator="drag"), workers=2).summary
    assert air.predicted_feasible >= 10
    assert air.intercepted_of_feasible >= 0.95 * air.predicted_feasible
    assert air.miss_mm_attempted.median < 4.0


def test_the_fit_added_to_observation_by_observation_is_the_fit_from_scratch():
    """The estimator adds each request's new observations to its normal equations; the state
    it reaches is the one a fresh fit of all of them finds (Gauss-Newton from the start), to
    ten micrometres, all along a noisy 60 Hz track."""
    from lesson_lib.estimation.drag import DragEstimator

    rng = np.random.default_rng(0)
    running, worst = DragEstimator(), 0.0
    for k in range(60):
        running.update(4 * k / 240.0, propagate_with_drag(DEMO_THROW, 4 * k).p + rng.normal(0.0, 0.005, 3))
        if k < 5:
            continue
        _, s = running.fit_state()
        fresh = DragEstimator()
        for t_i, p_i in zip(*running.observations(), strict=True):
            fresh.update(t_i, p_i)
        worst = max(worst, float(np.abs(s - fresh.fit_state()[1]).max()))
    assert worst < 1e-5, worst


def test_the_float_step_to_the_plane_is_the_array_step():
    """The prediction's fast loop (plain floats) steps the ball exactly as ``step_with_drag``."""
    from lesson_lib.estimation.drag import DragEstimator

    est = DragEstimator()
    s = np.concatenate([DEMO_THROW.p, DEMO_THROW.v])
    t_one, p_one, st_one = est._nominal_to_plane(s, 0.0, 0.0)
    t_arr, p_arr, st_arr = est._to_plane(s[None, :], 0.0, 0.0)
    assert st_one[0] == st_arr[0] == 0
    assert t_one[0] == pytest.approx(t_arr[0], abs=1e-12)
    np.testing.assert_allclose(p_one, p_arr, atol=1e-12)
    t_true, z_true = _crossing_with_drag(DEMO_THROW)
    assert t_one[0] == pytest.approx(t_true, abs=1e-9) and p_one[0, 2] == pytest.approx(z_true, abs=1e-9)


def test_the_drag_estimator_knows_its_uncertainty():
    """Its 16 sampled crossings spread as the truth's error does: over 30 noise seeds, the
    true crossing height lies within 2 of the estimate's standard deviations at least 80 %
    of the time, and the actual errors' RMS is within a factor 1.5 of the stated standard
    deviation (neither over- nor under-confident)."""
    from lesson_lib.estimation.drag import DragEstimator

    t_true, z_true = _crossing_with_drag(DEMO_THROW)
    inside, stds, errors = 0, [], []
    for seed in range(30):
        rng = np.random.default_rng(seed)
        est = DragEstimator()
        for k in range(36):
            est.update(k / 240.0, propagate_with_drag(DEMO_THROW, k).p + rng.normal(0.0, 0.005, 3))
        c = est.predict(35 / 240.0)
        z_std = float(c.std[2])
        stds.append(z_std)
        errors.append(c.point[2] - z_true)
        inside += abs(c.point[2] - z_true) <= 2.0 * z_std
    assert inside >= 24, inside
    ratio = float(np.sqrt(np.mean(np.square(errors))) / np.median(stds))
    assert 1 / 1.5 < ratio < 1.5, ratio


def test_the_coarsely_stepped_samples_are_the_exact_ones():
    """The 16 sampled crossings are stepped four physics steps at a time and moved by what
    that does to the estimate's own crossing: they agree with exact stepping to about a
    millimetre and 0.1 ms (what is left is where each crosses within its coarser step), where
    the spread they measure is centimetres."""
    from lesson_lib.estimation.drag import _CROSSES, DragEstimator

    rng = np.random.default_rng(4)
    est = DragEstimator()
    for k in range(0, 60, 4):
        est.update(k / 240.0, propagate_with_drag(DEMO_THROW, k).p + rng.normal(0.0, 0.005, 3))
    c = est.predict(59 / 240.0)
    coarse = c.samples()
    t_last, s_last, cov_last, _ = est._latest
    lam, E = np.linalg.eigh(cov_last)
    from lesson_lib.estimation import STATE_DRAWS

    S = s_last + STATE_DRAWS[:, :6] @ (E * np.sqrt(np.maximum(lam, 0.0))).T
    t, points, status = est._to_plane(S, t_last, 59 / 240.0)
    assert np.all(status == _CROSSES) and all(s is not None for s in coarse)
    assert max(abs(a.t_cross - b) for a, b in zip(coarse, t, strict=True)) < 1e-4
    assert max(np.abs(a.point - b).max() for a, b in zip(coarse, points, strict=True)) < 1.5e-3
    assert np.std([s.point[2] for s in coarse]) > 5e-3


def _random_states(rng: np.random.Generator, m: int) -> np.ndarray:
    """Balls on either side of the plane, towards it, away from it, slow, fast or at rest."""
    P = np.column_stack([rng.uniform(-2, 2, m), rng.uniform(-6, 6, m), rng.uniform(0, 3, m)])
    V = rng.normal(size=(m, 3)) * rng.uniform(0.0, 15.0, (m, 1))
    V[rng.random(m) < 0.1] = 0.0
    return np.hstack([P, V])


def test_the_fits_float_steps_are_the_array_steps(rng):
    """The drag fit's hot loops step the library's model in plain floats (``advance_in_floats``,
    ``_to_plane_in_floats``): the same states, crossings and statuses as ``step_with_drag`` on
    arrays, bit for bit, for every kind of ball and stride."""
    from lesson_lib.core.ballistics import PHYSICS_DT, step_with_drag
    from lesson_lib.estimation.drag import DragEstimator, advance_in_floats

    for _ in range(300):
        S, n = _random_states(rng, int(rng.integers(1, 18))), int(rng.integers(0, 9))
        P, V = S[:, :3].copy(), S[:, 3:].copy()
        for _ in range(n):
            P, V = step_with_drag(P, V, PHYSICS_DT)
        np.testing.assert_array_equal(advance_in_floats(S, n, PHYSICS_DT), np.hstack([P, V]))
    library, as_arrays = DragEstimator(), DragEstimator(step=lambda P, V, dt, k: step_with_drag(P, V, dt, k))
    statuses = set()
    for _ in range(12):
        S = _random_states(rng, 17)
        for stride in (1, 4):
            t_cross = as_arrays._to_plane(S, 0.1, 0.1, stride)[0]
            k_cross = np.floor((t_cross[np.isfinite(t_cross)][:1] - 0.1) / (stride * PHYSICS_DT))
            # now: at the start, later, and the very step in which a ball crosses
            for t_now in [0.0, 0.05, 0.3, *(k_cross * stride * PHYSICS_DT)]:
                floats = library._to_plane(S, 0.1, 0.1 + t_now, stride)
                for a, b in zip(floats, as_arrays._to_plane(S, 0.1, 0.1 + t_now, stride), strict=True):
                    np.testing.assert_array_equal(a, b)
                statuses |= set(floats[2].tolist())
    assert statuses == {0, 1, 2, 3}  # crosses, crossed before now, moves away, too late: all seen
