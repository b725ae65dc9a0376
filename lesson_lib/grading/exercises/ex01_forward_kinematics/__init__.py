"""Exercise 01, forward kinematics: its grading, all in this folder: ``checks`` (what its master's
test cells call), ``pipeline`` (the adapters its pipeline cells plug in), ``symbolic`` (its
CasADi questions, evaluated beside the student's code); here, the library's answers to its
questions (``LIBRARY_ANSWERS``) and its symbolic adapters (``ADAPTERS``), which
``grading.exercises`` gathers."""

from __future__ import annotations

from lesson_lib.grading.exercises.ex01_forward_kinematics.symbolic import fk_casadi_values

# {question: (the library's names that answer it, the arm's methods that do)}
LIBRARY_ANSWERS = {
    "fk_numpy": (frozenset({"planar_fk"}), frozenset({"fk", "fk_world", "fk_casadi"})),
    "fk_casadi": (frozenset({"planar_fk"}), frozenset({"fk_casadi", "fk"})),
}

# {adapter a check names: the function that evaluates the student's expression}
ADAPTERS = {
    "fk_casadi": fk_casadi_values,
}
