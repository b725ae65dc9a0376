"""Answers that call the library's own implementation score zero (lesson_lib.grading.delegation),
decided from the submission's code in the grader's process; the course's own solutions, and
code that merely uses what an exercise says to use, are not flagged."""

from __future__ import annotations

import json
from pathlib import Path

import nbformat
import pytest

from lesson_lib import grading
from lesson_lib.grading.delegation import delegations, without_delegations
from lesson_lib.grading.runner import EXERCISES, SubmissionGrade


def notebook(tmp_path: Path, *cells: str) -> Path:
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell(c) for c in cells]
    path = tmp_path / "sub.ipynb"
    nbformat.write(nb, path)
    return path


@pytest.mark.parametrize(
    "exercise, cells, question, words",
    [
        (
            "03_estimator",
            [
                "from lesson_lib.estimation import fit_trajectory as fit",
                "def fit_ball(t, p):\n    f = fit(t, p)\n    return f.cx, f.cy, f.cz",
            ],
            "fit_ball",
            "lesson_lib's own fit_trajectory",
        ),
        (
            "01_forward_kinematics",
            ["def fk_numpy(q, arm):\n    return arm.fk(q)"],
            "fk_numpy",
            "the arm's own method .fk",
        ),
        (
            "10_real_robot",
            [
                "import lesson_lib.control as c",
                "def late_plan_start(plan, plan_t0, t_now, latency, q):\n"
                "    return c.late_plan_start(plan, plan_t0, t_now, latency, q)",
            ],
            "late_plan_start",
            "lesson_lib's own late_plan_start",
        ),
        (
            "11_catching",
            [
                "%matplotlib inline\nfrom lesson_lib import grading",
                "def passage(vy, o, r, lip):\n    return grading.reference_passage(vy, o, r, lip)",
            ],
            "passage",
            "lesson_lib's own reference_passage",
        ),
        (
            "11_catching",
            ["def cup_velocity(q, qdot, arm):\n    return arm.jacobian(q) @ qdot"],
            "cup_velocity",
            ".jacobian",
        ),
        (
            "02_plane_crossing",
            [
                "from lesson_lib.core.ballistics import crossing_time as ct",
                "def crossing_time(y0, vy, y_plane=0.0):\n    return ct(y0, vy, y_plane)",
            ],
            "crossing_time",
            "lesson_lib's own crossing_time",
        ),
    ],
)
def test_an_answer_that_calls_the_library_is_found(tmp_path, exercise, cells, question, words):
    found = delegations(notebook(tmp_path, *cells), exercise)
    assert question in found and words in found[question] and "scores 0" in found[question], found


def test_what_an_exercise_says_to_use_is_not_flagged(tmp_path):
    """Exercise 04 tells the student to use arm.fk_casadi and their own dynamics_step;
    exercise 02's plane_crossing may call the student's own crossing_time."""
    ocp = notebook(
        tmp_path,
        "def dynamics_step(q, qdot, u, dt):\n    return q + qdot * dt + 0.5 * u * dt**2, qdot + u * dt",
        "def ocp_equalities(X, U, x0, target, T, arm):\n    g = [X[0] - x0]\n"
        "    g.append(arm.fk_casadi(X[-1][:3]) - target)\n    return g",
    )
    assert delegations(ocp, "04_ocp_dynamics_constraints") == {}
    own = notebook(
        tmp_path,
        "from lesson_lib.core.ballistics import crossing_time",  # imported, then shadowed by the student's own
        "def crossing_time(y0, vy, y_plane=0.0):\n    return (y_plane - y0) / vy",
        "def plane_crossing(p0, v0, y_plane=0.0):\n    t = crossing_time(p0[1], v0[1], y_plane)\n"
        "    return t, p0 + v0 * t",
    )
    assert delegations(own, "02_plane_crossing") == {}
    (tmp_path / "bad.ipynb").write_text("[]")
    assert delegations(tmp_path / "bad.ipynb", "01_forward_kinematics") == {}


@pytest.mark.parametrize("exercise", EXERCISES)
def test_the_courses_solutions_are_not_flagged(exercise):
    assert delegations(grading.master_path(exercise), exercise) == {}


def test_a_delegating_question_scores_zero_in_the_gradebook(tmp_path):
    path = notebook(tmp_path, "def fk_numpy(q, arm):\n    return arm.fk(q)", "def fk_casadi(q, arm):\n    return 0")
    g = SubmissionGrade(
        str(path),
        "01_forward_kinematics",
        "graded",
        {"fk_numpy": 3.0, "fk_casadi": 0.0},
        {"fk_numpy": 3.0, "fk_casadi": 2.0},
    )
    out = without_delegations(g)
    assert out.points == {"fk_numpy": 0.0, "fk_casadi": 0.0} and "arm's own method .fk" in out.failures["fk_numpy"]
    assert "fk_casadi" not in out.failures
    row = next(iter(json.loads(json.dumps([out.points]))))
    assert row["fk_numpy"] == 0.0
