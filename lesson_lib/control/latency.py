"""Compute latency (lesson 10): where a plan computed now starts when it acts only later."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from lesson_lib.mpc.plans import MPCResult


def late_plan_start(
    plan: MPCResult | None, plan_t0: float, t_now: float, latency: float, q: np.ndarray
) -> tuple[float, np.ndarray]:
    """Where a plan computed now should start, when it will act only after ``latency``:

        t_plan = t_now + latency,   x0 = x_plan(t_plan - plan_t0),

    the state the plan being followed (started at ``plan_t0``) puts the arm in at t_plan,
    because that plan is what the arm does while the new one is being computed.  With no
    plan to follow the arm holds q, at rest.  Returns (t_plan, x0) with x0 = [q; qdot]."""
    t_plan = t_now + latency
    if plan is None:
        return t_plan, np.concatenate([q, np.zeros(3)])
    return t_plan, plan.state_at(t_plan - plan_t0)


PlanStart = Callable[[MPCResult | None, float, float, float, np.ndarray], tuple[float, np.ndarray]]
