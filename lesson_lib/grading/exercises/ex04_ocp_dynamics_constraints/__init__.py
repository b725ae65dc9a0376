"""Exercise 04, the OCP's dynamics and constraints: its grading, all in this folder: ``checks``
(what its master's test cells call), ``pipeline`` (the adapters its pipeline cells plug in),
``symbolic`` (its CasADi questions, evaluated beside the student's code); here, the library's
answers to its questions (``LIBRARY_ANSWERS``) and its symbolic adapters (``ADAPTERS``), which
``grading.exercises`` gathers."""

from __future__ import annotations

from lesson_lib.grading.exercises.ex04_ocp_dynamics_constraints.symbolic import (
    dynamics_step_values,
    ocp_equalities_values,
)

# {question: (the library's names that answer it, the arm's methods that do)}
LIBRARY_ANSWERS = {
    "dynamics_step": (frozenset({"double_integrator_step", "rollout"}), frozenset()),
    "ocp_equalities": (frozenset({"ocp_equalities", "dynamics_equalities", "terminal_gap"}), frozenset()),
    "node_bounds": (frozenset({"node_bounds"}), frozenset()),
}

# {adapter a check names: the function that evaluates the student's expression}
ADAPTERS = {
    "dynamics_step": dynamics_step_values,
    "ocp_equalities": ocp_equalities_values,
}
