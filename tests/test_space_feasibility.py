"""The ``self_collision`` reason of the reach test in space (mpc.space_reach): the cup and the
wrist as capsules against the capsule of the Panda's base column, with the least distance
between segments computed exactly."""

from __future__ import annotations

import numpy as np
import pytest

from lesson_lib.mpc.space_arm import panda_model
from lesson_lib.mpc.space_config import SpaceMPCConfig
from lesson_lib.mpc.space_reach import nearest_cup_axis, reach_verdicts, segment_distance


def test_the_segment_distance_is_the_least_over_both_segments():
    """Against a brute-force minimum over 401 x 401 points of each pair of random segments
    (parallel and crossing ones among them): never above it, and within 1e-3 m of it."""
    rng = np.random.default_rng(7)
    a0, a1, b0, b1 = (rng.normal(size=(40, 3)) for _ in range(4))
    b1[:5] = b0[:5] + (a1[:5] - a0[:5])  # parallel pairs
    exact = segment_distance(a0, a1, b0, b1)
    s = np.linspace(0.0, 1.0, 401)
    for k in range(40):
        A = a0[k] + s[:, None] * (a1[k] - a0[k])
        B = b0[k] + s[:, None] * (b1[k] - b0[k])
        brute = np.linalg.norm(A[:, None, :] - B[None, :, :], axis=2).min()
        assert exact[k] <= brute + 1e-12 and exact[k] == pytest.approx(brute, abs=1e-3)


def test_the_cup_axis_is_the_nearest_one_in_the_cone():
    """u itself when it lies in the cone; else on the cone's edge (30 degrees from d), in the
    plane of d and u, on u's side."""
    d = np.array([[0.0, 0.0, 1.0]])
    u = np.array([0.1, 0.0, 1.0]) / np.linalg.norm([0.1, 0.0, 1.0])
    assert np.allclose(nearest_cup_axis(u[None], d, np.radians(30)), u[None])
    edge = nearest_cup_axis(np.array([[1.0, 0.0, 0.0]]), d, np.radians(30))
    assert np.allclose(edge, [[np.sin(np.radians(30)), 0.0, np.cos(np.radians(30))]])


@pytest.mark.parametrize(
    "offset, direction, verdict",
    [
        ((0.25, 0.0, -0.15), (1.0, 0.0, 0.0), "self_collision"),  # 0.25 m out: the cup's rim in the base
        ((0.50, 0.0, -0.15), (1.0, 0.0, 0.0), "feasible"),  # 0.5 m out: cup and wrist clear of it
        ((0.05, 0.0, 0.30), (0.0, 0.0, 1.0), "self_collision"),  # just over the shoulder, facing up
        ((0.00, 0.5, 0.30), (0.0, 1.0, 1.0), "feasible"),  # to the side, over the shoulder
    ],
)
def test_the_cup_in_the_base_is_self_collision_beyond_the_old_column(offset, direction, verdict):
    """Points relative to the shoulder: two the old stand-in (inside 0.15 m of the axis and
    under the shoulder) called feasible are in the base for the capsules, however the cup
    turns in its cone (its opening 0.25 m from the axis and 0.24 m over the column's top,
    under the 0.16 + 0.12 m of the two radii), and two clear of it stay feasible."""
    arm, config = panda_model(), SpaceMPCConfig()
    d = np.array(direction) / np.linalg.norm(direction)
    got = reach_verdicts(arm, np.array([arm.shoulder + np.array(offset)]), d[None], config)
    assert got.tolist() == [verdict]
