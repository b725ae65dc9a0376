"""The vocabulary of results: how a throw ended (``Outcome``) and why (``Reason``).

One enum of reasons serves the feasibility check (why a throw is not attempted), the loop
(why an attempt ended as it did) and the campaign records, whose ``reason`` field holds
``Reason.value``.
"""

from __future__ import annotations

from enum import Enum


class Outcome(str, Enum):
    """How a throw ended."""

    INTERCEPTED = "intercepted"  # the end effector was within the hit radius at the true crossing
    MISSED = "missed"  # attempted, but farther than the hit radius (or no plan, or no crossing)
    SKIPPED = "skipped"  # not attempted: the decision at the end of the window said no
    ABANDONED = "abandoned"  # attempted, then given up when a better estimate made it impossible
    ERROR = "error"  # something raised inside the episode; the message says what


class Reason(str, Enum):
    """Why: a verdict of the feasibility check, or how an attempt ended."""

    # verdicts of the feasibility check
    FEASIBLE = "feasible"
    NO_CROSSING = "no_crossing"
    BELOW_GROUND = "below_ground"
    TOO_SOON = "too_soon"
    OUT_OF_REACH = "out_of_reach"
    NOT_IN_TIME = "not_in_time"
    ESTIMATION_FAILED = "estimation_failed"
    # verdicts on the estimate itself, before the check
    VY_UNCERTAIN = "vy_uncertain"  # the fitted vy cannot be told from zero
    BEYOND_HORIZON = "beyond_horizon"  # the crossing is predicted after the episode's end
    CROSSING_UNCERTAIN = "crossing_uncertain"  # the check says no, a plausible crossing says yes
    # how an attempt ended
    HIT = "hit"
    MISS = "miss"
    SOLVER_FAILED = "solver_failed"
    NO_TRUE_CROSSING = "no_true_crossing"
    # an exception inside the episode (the message names it)
    ERROR = "error"
    # the campaign's process running the throw died (killed, out of memory, a crash)
    WORKER_DIED = "worker_died"
