"""The feasibility check's two slider searches (lesson 05): each grid does one job, and a
coarser grid can only turn "feasible" into "no", never the reverse."""

from __future__ import annotations

import numpy as np
import pytest

from lesson_lib.feasibility import COARSE_SLIDER_GRIDS, SliderGrids, check_interception
from lesson_lib.outcomes import Reason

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


def test_a_coarse_grid_never_finds_what_the_fine_one_does_not(arm):
    rng = np.random.default_rng(7)
    verdicts = {"fine": 0, "coarse": 0}
    for _ in range(400):
        q, qdot = rng.uniform(arm.q_lower, arm.q_upper), rng.uniform(-0.5, 0.5, 3)
        target, T = np.array([rng.uniform(-3, 3), rng.uniform(0.1, 2.5)]), rng.uniform(0.2, 1.5)
        fine = check_interception(arm, q, qdot, target, T).feasible
        coarse = check_interception(arm, q, qdot, target, T, grids=COARSE_SLIDER_GRIDS).feasible
        assert fine or not coarse, (q, qdot, target, T)
        verdicts["fine"] += fine
        verdicts["coarse"] += coarse
    assert verdicts["coarse"] > 50  # the cases exercised both verdicts


@pytest.mark.parametrize("grids", [dict(reach=1), dict(in_time=0)])
def test_a_grid_of_fewer_than_two_points_is_refused(grids):
    with pytest.raises(ValueError, match="at least 2 positions"):
        SliderGrids(**grids)
