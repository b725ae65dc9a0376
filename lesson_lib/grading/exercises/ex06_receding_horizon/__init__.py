"""Exercise 06, the receding horizon: its grading, all in this folder: ``checks`` (what its
master's test cells call), ``pipeline`` (the adapters its pipeline cells plug in); here, the
library's answers to its questions (``LIBRARY_ANSWERS``), which ``grading.exercises`` gathers."""

from __future__ import annotations

# {question: (the library's names that answer it, the arm's methods that do)}
LIBRARY_ANSWERS = {
    "plan_state_at": (frozenset({"MPCResult"}), frozenset({"state_at", "position_at", "reference_at"})),
    "shifted_warm_start": (frozenset({"shifted_guess"}), frozenset()),
}
