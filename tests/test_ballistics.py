"""Ballistics: PyBullet's integrator, its damping, and the plane crossing."""

from __future__ import annotations

import numpy as np
import pytest

from lesson_lib.core.ballistics import (
    GRAVITY,
    PHYSICS_DT,
    BallState,
    NoCrossing,
    crossing_time,
    discrete_plane_crossing,
    plane_crossing,
    propagate,
    propagate_discrete,
)
from lesson_lib.world.sim import pb

THROW = BallState(np.array([4.0, 3.0, 1.5]), np.array([-4.0, -3.0, 5.0]))


def _fly(world, ball, n_steps):
    world.reset(np.array([0.0, 1.2, -1.8]), ball)
    out = []
    for _ in range(n_steps):
        world.step()
        out.append(world.ball_state().p)
    return np.array(out)


def test_undamped_ball_follows_the_discrete_model(world):
    """Over a 2 s flight the simulated ball matches semi-implicit Euler to 1e-6 m."""
    n = int(2.0 / PHYSICS_DT)
    sim = _fly(world, THROW, n)
    predicted = propagate_discrete(THROW, np.arange(1, n + 1))
    assert np.abs(sim - predicted).max() < 1e-6


def test_continuous_model_is_off_by_half_g_dt_t(world):
    n = int(1.0 / PHYSICS_DT)
    sim = _fly(world, THROW, n)
    gap = sim[-1, 2] - propagate(THROW, 1.0)[2]
    # discrete = continuous + g dt t / 2: 20 mm lower after 1 s
    assert gap == pytest.approx(GRAVITY[2] * PHYSICS_DT * 1.0 / 2, rel=1e-6)


def test_default_damping_makes_the_ball_late_and_low(world):
    """PyBullet damps every body by default: with PyBullet's default damping (0.04) the throw is not ballistic."""
    pb.changeDynamics(world.ball, -1, linearDamping=0.04, angularDamping=0.04, physicsClientId=world.client)
    try:
        sim = _fly(world, THROW, int(1.2 / PHYSICS_DT))
    finally:
        pb.changeDynamics(world.ball, -1, linearDamping=0.0, angularDamping=0.0, physicsClientId=world.client)
    k = int(np.argmax(sim[:, 1] <= 0.0))
    assert k > 0, "the damped ball still reaches the plane within 1.2 s"
    t_cross_damped = (k + 1) * PHYSICS_DT
    assert t_cross_damped - 1.0 > 0.1, "crosses more than 0.1 s late"
    assert propagate(THROW, 1.0)[2] - sim[k, 2] > 0.5, "and more than half a metre low"


def test_crossing_time_formula():
    assert crossing_time(3.0, -3.0) == pytest.approx(1.0)
    assert crossing_time(-2.0, 4.0) == pytest.approx(0.5), "from the other side of the plane"
    assert crossing_time(1.0, -2.0, y_plane=0.5) == pytest.approx(0.25)


def test_plane_crossing_point():
    c = plane_crossing(THROW)
    assert c.t == pytest.approx(1.0)
    np.testing.assert_allclose(c.point, [0.0, 0.0, 1.5 + 5.0 - 9.81 / 2], atol=1e-12)


def test_discrete_crossing_matches_simulator(world):
    n = int(1.2 / PHYSICS_DT)
    sim = _fly(world, THROW, n)
    c = discrete_plane_crossing(THROW)
    k = int(np.argmax(sim[:, 1] <= 0.0))
    a, b = sim[k - 1], sim[k]
    s = a[1] / (a[1] - b[1])
    np.testing.assert_allclose(a + s * (b - a), c.point, atol=1e-9)


@pytest.mark.parametrize(
    "p, v, words",
    [
        ([4, 3, 1.5], [-4, 0.0, 5], "vy = 0"),
        ([4, 3, 1.5], [-4, 3.0, 5], "moves away"),
        ([4, -3, 1.5], [-4, -3.0, 5], "moves away"),
    ],
)
def test_no_crossing_is_reported(p, v, words):
    with pytest.raises(NoCrossing, match=words):
        plane_crossing(BallState(np.array(p, float), np.array(v, float)))


def test_ball_state_rejects_bad_numbers():
    with pytest.raises(ValueError, match="finite"):
        BallState(np.array([np.nan, 0, 0]), np.zeros(3))
    with pytest.raises(ValueError, match="3 components"):
        BallState(np.zeros(2), np.zeros(3))
