"""Exercise 02, the plane crossing: its grading, all in this folder: ``checks`` (what its master's
test cells call); here, the library's answers to its questions (``LIBRARY_ANSWERS``), which
``grading.exercises`` gathers."""

from __future__ import annotations

# {question: (the library's names that answer it, the arm's methods that do)}
LIBRARY_ANSWERS = {
    "crossing_time": (frozenset({"crossing_time", "plane_crossing"}), frozenset()),
    "plane_crossing": (frozenset({"plane_crossing", "propagate", "crossing_time"}), frozenset()),
}
