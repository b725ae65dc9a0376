"""The re-planning policy, one cycle as one function (``replan``) with five branches
(``Branch``): a new plan, a fall-back solver's plan, the last plan kept, the closest approach,
or abandoning.  It calls only the planners it is given, so each branch is tested with
planners that fail on demand (``tests/test_replan.py``)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np

from lesson_lib.mpc.feasibility import Feasibility
from lesson_lib.mpc.plans import MPCResult


class Branch(str, Enum):
    """How one re-planning cycle ended."""

    NEW_PLAN = "new_plan"  # the MPC solved: follow its plan
    FALLBACK_PLAN = "fallback_plan"  # it failed on a possible problem; the fall-back solver solved it
    KEEP_LAST_PLAN = "keep_last_plan"  # both failed on a possible problem (or there is no fall-back)
    CLOSEST_APPROACH = "closest_approach"  # impossible now; the closest approach is within the hit radius
    ABANDON = "abandon"  # impossible now, and even the closest approach is too far: stop


@dataclass(frozen=True)
class Planners:
    """The MPCs a cycle may call: the primary fixed-time MPC, a fall-back on another solver
    (or None), and the closest-approach MPC.  Each has ``solve(x0, target_xz, T, ...)``."""

    primary: Any
    fallback: Any | None
    closest: Any


@dataclass(frozen=True)
class Replan:
    """A cycle's result: the branch taken, the plan to follow from now (None: keep the last,
    or stop when abandoning), every solve made (with a label), and the feasibility verdict
    when the first solve failed."""

    branch: Branch
    plan: MPCResult | None
    solves: list[tuple[str, MPCResult]]
    verdict: Feasibility | None = None


def replan(
    planners: Planners,
    x0: np.ndarray,
    target_xz: np.ndarray,
    T: float,
    guess: np.ndarray,
    previous: MPCResult | None,
    still_possible: Callable[[], Feasibility],
    hit_radius: float,
    target_velocity: np.ndarray | None = None,
) -> Replan:
    """The re-planning policy, one cycle:

    1. solve the fixed-time MPC, warm-started from ``guess`` (and the previous plan's duals):
       success -> NEW_PLAN;
    2. else ask ``still_possible()`` (the feasibility check on time and reach only: the
       ground was judged when deciding to try).  If the problem is possible, the solver was
       at fault: solve again with the fall-back solver from the same guess; success ->
       FALLBACK_PLAN, failure (or no fall-back) -> KEEP_LAST_PLAN;
    3. else the better estimate has made the exact interception impossible (the arm set off
       for an earlier, noisier prediction): solve the closest-approach MPC; if it ends
       within ``hit_radius`` of the target -> CLOSEST_APPROACH, else -> ABANDON.

    ``target_velocity``: the ball's in-plane velocity at the crossing, for the catching MPCs
    (primary and fall-back; ``mpc.catching``), which meet the ball moving with it."""
    moving = {} if target_velocity is None else {"target_velocity_xz": target_velocity}
    result = planners.primary.solve(x0, target_xz, T, warm_start=guess, previous=previous, **moving)
    solves = [("", result)]
    if result.success:
        return Replan(Branch.NEW_PLAN, result, solves)
    verdict = still_possible()
    if verdict.feasible:
        if planners.fallback is None:
            return Replan(Branch.KEEP_LAST_PLAN, None, solves, verdict)
        result = planners.fallback.solve(x0, target_xz, T, warm_start=guess, **moving)
        solves.append(("fallback: ", result))
        if result.success:
            return Replan(Branch.FALLBACK_PLAN, result, solves, verdict)
        return Replan(Branch.KEEP_LAST_PLAN, None, solves, verdict)
    result = planners.closest.solve(x0, target_xz, T, warm_start=guess)
    solves.append(("closest approach: ", result))
    if not result.success or result.terminal_error > hit_radius:
        return Replan(Branch.ABANDON, None, solves, verdict)
    return Replan(Branch.CLOSEST_APPROACH, result, solves, verdict)
