"""Every typical mistake a check knows, fed back to that check in-process: a student's
function that returns exactly what the mistake gives must fail, and the message must name
that mistake (not another one that happens to give the same numbers first).

The mistakes are the checks' own catalogues (``_fk_mistakes``, ``_step_mistakes``, ...), so
a mistake added there is tested here without writing it twice; the end-to-end batch
(``test_exercises``) grades one hand-written mistake per exercise through the sandbox."""

from __future__ import annotations

import numpy as np
import pytest

from lesson_lib import grading
from lesson_lib.grading.exercises.ex01_forward_kinematics import checks as ex01
from lesson_lib.grading.exercises.ex04_ocp_dynamics_constraints import checks as ex04
from lesson_lib.grading.exercises.ex05_fixed_horizon_feasibility import checks as ex05
from lesson_lib.grading.exercises.ex09_kalman_filter import checks as ex09
from lesson_lib.grading.exercises.ex10_real_robot import checks as ex10
from lesson_lib.grading.exercises.ex11_catching import checks as ex11


def _arm_of(params):
    """The check arm whose numbers the student's function was given."""
    return next(
        a
        for a in grading.check_arms()
        if (a.l1, a.l2, a.x_base, a.z_base) == (params.l1, params.l2, params.x_base, params.z_base)
    )


def _hints(catalogue, *args) -> list[str]:
    return list(catalogue(*args))


def _fk_hints() -> list[str]:
    return _hints(ex01._fk_mistakes, grading.check_arms()[1], np.array([0.3, 0.7, -1.1]))


@pytest.mark.parametrize("hint", _fk_hints())
def test_each_fk_mistake_is_named(hint):
    def wrong(q, arm):
        return ex01._fk_mistakes(_arm_of(arm), np.asarray(q))[hint]

    with pytest.raises(AssertionError) as failed:
        grading.check_fk_numpy(wrong, n=5, seed=3)
    assert hint in str(failed.value), str(failed.value)


@pytest.mark.parametrize("hint", _hints(ex04._step_mistakes, np.zeros(3), np.ones(3), np.ones(3), 0.1))
def test_each_dynamics_step_mistake_is_named(hint):
    def wrong(q, qdot, u, dt):
        out = ex04._step_mistakes(q, qdot, u, dt)[hint]
        return out[:3], out[3:]

    with pytest.raises(AssertionError) as failed:
        grading.check_dynamics_step(wrong)
    assert hint in str(failed.value), str(failed.value)


@pytest.mark.parametrize("hint", _hints(ex05._interval_mistakes, ex05.INTERVAL_CASES[0]))
def test_each_reachable_interval_mistake_is_named(hint):
    def wrong(*case):
        return tuple(ex05._interval_mistakes(case)[hint])

    with pytest.raises(AssertionError) as failed:
        grading.check_reachable_interval(wrong, cases=ex05.INTERVAL_CASES)
    assert hint in str(failed.value), str(failed.value)


@pytest.mark.parametrize("hint", _hints(ex09._update_mistakes, np.eye(3), np.zeros(3), 0.1, 1.0, 0.005))
def test_each_information_update_mistake_is_named(hint):
    def wrong(Y, y, tau, p, sigma):
        out = ex09._update_mistakes(Y, y, tau, p, sigma)[hint]
        return out[:9].reshape(3, 3), out[9:]

    with pytest.raises(AssertionError) as failed:
        grading.check_information_update(wrong, hidden=True)  # the public case starts from nothing
    assert hint in str(failed.value), str(failed.value)


@pytest.mark.parametrize("hint", _hints(ex10._drag_mistakes, np.zeros((1, 3)), np.ones((1, 3)), 0.01, 0.02))
def test_each_drag_step_mistake_is_named(hint):
    def wrong(P, V, dt, k):
        out = ex10._drag_mistakes(P, V, dt, k)[hint]
        return out[: P.size].reshape(P.shape), out[P.size :].reshape(V.shape)

    with pytest.raises(AssertionError) as failed:
        grading.check_drag_step(wrong)
    assert hint in str(failed.value), str(failed.value)


@pytest.mark.parametrize("hint", _hints(ex11._passage_mistakes, -3.0, 0.2, 0.03, 0.01))
def test_each_passage_mistake_is_named(hint):
    def wrong(vy, opening, r, lip):
        return tuple(ex11._passage_mistakes(vy, opening, r, lip)[hint])

    with pytest.raises(AssertionError) as failed:
        grading.check_passage(wrong)
    assert hint in str(failed.value), str(failed.value)


@pytest.mark.parametrize(
    "hint", _hints(ex11._cup_mistakes, grading.check_arms()[0], np.array([0.1, 0.5, -1.0]), np.ones(3))
)
def test_each_cup_velocity_mistake_is_named(hint):
    def wrong(q, qdot, arm):
        return ex11._cup_mistakes(_arm_of(arm), np.asarray(q), np.asarray(qdot))[hint]

    with pytest.raises(AssertionError) as failed:
        grading.check_cup_velocity(wrong)
    assert hint in str(failed.value), str(failed.value)
