"""Compute latency: a plan computed at t acts from t + latency; compensated, it is planned
from the state predicted for then; the solver starts nothing new while it is busy."""

from __future__ import annotations

import numpy as np
import pytest

from lesson_lib.campaign import run_campaign
from lesson_lib.control.latency import LatencyConfig
from lesson_lib.core.ballistics import PHYSICS_DT
from lesson_lib.core.scenarios import DEMO_THROW
from lesson_lib.loop import InterceptionLoop
from lesson_lib.loop.config import LoopConfig


def _first_move_after_decision(ep) -> float:
    t, q = np.array(ep.t), np.array(ep.q)
    k_dec = int(np.searchsorted(t, ep.decided_at))
    moved = np.abs(q[k_dec:] - q[k_dec]).max(axis=1) > 1e-4
    return float(t[k_dec + int(np.argmax(moved))])


@pytest.mark.parametrize("latency", [0.02, 0.05])
def test_the_latency_moves_the_plans_start(arm, latency):
    with InterceptionLoop(arm, LoopConfig()) as lp:
        now = lp.run(DEMO_THROW, seed=0)
    with InterceptionLoop(arm, LoopConfig(latency=LatencyConfig(latency))) as lp:
        late = lp.run(DEMO_THROW, seed=0)
    shift = _first_move_after_decision(late) - _first_move_after_decision(now)
    assert shift == pytest.approx(latency, abs=PHYSICS_DT + 1e-9), shift
    assert late.outcome.value == "intercepted"


def test_the_solver_starts_nothing_while_it_is_busy(arm):
    """With 120 ms of latency (more than the 50 ms cycle) the solves come at most every 120 ms."""
    with InterceptionLoop(arm, LoopConfig(latency=LatencyConfig(0.12))) as lp:
        ep = lp.run(DEMO_THROW, seed=0)
    gaps = np.diff([s.t for s in ep.solves if not s.status.startswith(("fallback", "closest"))])
    assert len(gaps) >= 3 and gaps.min() >= 0.12 - 1e-9, gaps


def test_compensation_is_what_makes_a_late_plan_work():
    """50 ms of latency on 40 throws: planned from the predicted state, nearly every attempt
    is intercepted; planned from the state at t, the arm is always a plan behind and most
    attempts are abandoned."""
    compensated = run_campaign(40, 0, LoopConfig(latency=LatencyConfig(0.05)), workers=2).summary
    behind = run_campaign(40, 0, LoopConfig(latency=LatencyConfig(0.05, handling="time-stamped")), workers=2).summary
    assert compensated.predicted_feasible >= 10
    assert compensated.intercepted_of_feasible >= 0.9 * compensated.predicted_feasible
    assert behind.intercepted_of_feasible <= 0.2 * behind.predicted_feasible
