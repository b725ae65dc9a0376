"""The feasibility check's two slider searches (lesson 05): each grid does one job, and
whatever the grids a "feasible" verdict is never wrong."""

from __future__ import annotations

import numpy as np
import pytest

from lesson_lib.core.outcomes import Reason
from lesson_lib.mpc.feasibility import COARSE_SLIDER_GRIDS, SliderGrids, check_interception

STILL = np.zeros(3)
Q = np.array([0.5, 1.0, -1.0])
# 0.5 mm under the top of the workspace: only a window of slider positions a few centimetres
# wide puts the end effector there, narrower than a 50-point grid's 8 cm step
NARROW = np.array([0.07, 2.0593])


def test_the_reach_grid_decides_out_of_reach(arm):
    assert check_interception(arm, Q, STILL, NARROW, 2.0).feasible
    coarse_reach = check_interception(arm, Q, STILL, NARROW, 2.0, grids=SliderGrids(reach=50, in_time=2001))
    assert coarse_reach.reason is Reason.OUT_OF_REACH, coarse_reach.message


def test_the_in_time_grid_decides_not_in_time(arm):
    target = np.array([0.123, 2.0588])
    assert check_interception(arm, Q, STILL, target, 2.0).feasible
    coarse_time = check_interception(arm, Q, STILL, target, 2.0, grids=SliderGrids(reach=1000, in_time=3))
    assert coarse_time.reason is Reason.NOT_IN_TIME, coarse_time.message


def test_a_feasible_verdict_on_any_grid_comes_with_a_joint_vector_that_is(arm):
    """Whatever the grids, "feasible" is never wrong: the joint vector found puts the end
    effector on the crossing, inside the joint limits and inside the box reachable in T."""
    from lesson_lib.core.dynamics import reachable_box

    rng = np.random.default_rng(7)
    found = {"default": 0, "coarse": 0}
    for _ in range(300):
        q, qdot = rng.uniform(arm.q_lower, arm.q_upper), rng.uniform(-0.5, 0.5, 3)
        target, T = np.array([rng.uniform(-3, 3), rng.uniform(0.1, 2.5)]), rng.uniform(0.2, 1.5)
        box = reachable_box(arm, q, qdot, T, 20)
        for name, grids in (("default", SliderGrids()), ("coarse", COARSE_SLIDER_GRIDS)):
            verdict = check_interception(arm, q, qdot, target, T, grids=grids)
            if verdict.feasible:
                found[name] += 1
                np.testing.assert_allclose(arm.fk(verdict.q_goal), target, atol=1e-9)
                assert np.all(verdict.q_goal >= box[:, 0] - 1e-9) and np.all(verdict.q_goal <= box[:, 1] + 1e-9)
    assert min(found.values()) > 40, found  # the cases exercised the verdict on both grids


def test_grids_of_different_sizes_are_not_nested(arm):
    """The 50-point reach grid is not a subset of the 1000-point one: on a window of slider
    positions narrower than both steps, the coarse grid can be the one that finds it."""
    q = np.array([0.945, np.pi / 2 + 0.025, -0.05])
    target, T = np.array([1.2653061, 2.0593747]), 0.4
    assert check_interception(arm, q, STILL, target, T).reason is Reason.OUT_OF_REACH
    assert check_interception(arm, q, STILL, target, T, grids=COARSE_SLIDER_GRIDS).feasible


@pytest.mark.parametrize("grids", [dict(reach=1), dict(in_time=0)])
def test_a_grid_of_fewer_than_two_points_is_refused(grids):
    with pytest.raises(ValueError, match="at least 2 positions"):
        SliderGrids(**grids)


def test_reachable_boxes_are_the_lessons_interval_to_the_bit(arm, rng, monkeypatch):
    """``reachable_boxes`` (as arrays for many horizons, in floats for few) gives each joint's
    ``reachable_interval``, the lesson's loop of u = clip((v_max - v) / dt, -a, a), exactly."""
    from lesson_lib.core import dynamics

    for few in (dynamics.FEW_HORIZONS, 0):  # the float path, then every call as arrays
        monkeypatch.setattr(dynamics, "FEW_HORIZONS", few)
        for _ in range(60):
            q = rng.uniform(arm.q_lower, arm.q_upper)
            qdot = rng.uniform(-arm.qdot_max, arm.qdot_max) * rng.integers(0, 2)  # at rest, or moving
            T = rng.uniform(0.02, 2.5, size=rng.integers(1, 8))
            boxes = dynamics.reachable_boxes(arm, q, qdot, T, 20)
            for m, horizon in enumerate(T):
                for j, lim in enumerate(arm.limits):
                    interval = dynamics.reachable_interval(
                        q[j], qdot[j], lim.lower, lim.upper, lim.velocity, lim.acceleration, horizon, 20
                    )
                    assert tuple(boxes[m, j]) == interval


def test_ik_grid_is_the_formula_on_the_whole_grid(arm, rng):
    """``ik_grid`` computes the angles only where the target is within the links' reach
    (|c2| <= 1): the same joint vectors, to the bit, as the two-link formula evaluated on every
    slider position (NaN outside the reach), and the same mask."""
    from lesson_lib.core.robot import within_bounds

    for _ in range(40):
        M, n = rng.integers(1, 20), rng.integers(1, 200)
        targets = np.column_stack([rng.uniform(-2.5, 3.0, M), rng.uniform(-0.8, 2.5, M)])
        q0 = rng.uniform(arm.q_lower[0] - 0.3, arm.q_upper[0] + 0.3, (M, n))
        dx, dz = targets[:, :1] - arm.x_base - q0, targets[:, 1:] - arm.z_base
        c2 = (dx * dx + dz * dz - arm.l1**2 - arm.l2**2) / (2 * arm.l1 * arm.l2)
        with np.errstate(invalid="ignore"):
            q2 = -np.arccos(np.where(np.abs(c2) <= 1.0, c2, np.nan))
        q1 = np.arctan2(dz, dx) - np.arctan2(arm.l2 * np.sin(q2), arm.l1 + arm.l2 * np.cos(q2))
        ik, ok = arm.ik_grid(targets, q0)
        np.testing.assert_array_equal(ik, np.stack([q0, q1, q2], axis=-1))  # NaN where NaN
        np.testing.assert_array_equal(ok, within_bounds((q0, q1, q2), arm.q_lower - 1e-9, arm.q_upper + 1e-9))
        assert 0 < np.isnan(q2).sum() < q2.size or M * n < 20
