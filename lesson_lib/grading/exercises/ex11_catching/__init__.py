"""Exercise 11, catching: its grading, all in this folder: ``checks`` (what its master's test cells
call); here, the library's answers to its questions (``LIBRARY_ANSWERS``), which
``grading.exercises`` gathers."""

from __future__ import annotations

# {question: (the library's names that answer it, the arm's methods that do)}
LIBRARY_ANSWERS = {
    "cup_velocity": (frozenset({"cup_velocity_casadi"}), frozenset({"jacobian"})),
}
