"""Exercise 03, the estimator: its grading, all in this folder: ``checks`` (what its master's test
cells call), ``pipeline`` (the adapters its pipeline cells plug in); here, the library's answers
to its questions (``LIBRARY_ANSWERS``), which ``grading.exercises`` gathers."""

from __future__ import annotations

# {question: (the library's names that answer it, the arm's methods that do)}
LIBRARY_ANSWERS = {
    "fit_ball": (frozenset({"fit_trajectory", "BatchEstimator", "KalmanEstimator"}), frozenset()),
    "predicted_crossing": (frozenset({"predict_crossing", "crossing_time", "crossing_of"}), frozenset()),
}
