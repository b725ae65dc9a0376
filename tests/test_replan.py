"""The re-planning policy, branch by branch, with planners that fail on demand.

The planners are real MPCs (the course's FixedTimeMPC); ``FailingPlanner`` wraps one and
turns its answer into a failure when told to, the way a solver that ran out of iterations
would answer.  Each test drives ``replan`` down one branch and checks which solves were
made, in which order, and what the loop is told to do; the last test drives the whole loop
down the abandon branch and checks what the arm then does.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lesson_lib.control import Branch, Planners, replan
from lesson_lib.core.outcomes import Outcome
from lesson_lib.core.scenarios import DEMO_THROW, HIT_RADIUS, START_POSE
from lesson_lib.loop import InterceptionLoop, LoopConfig
from lesson_lib.mpc import FixedTimeMPC, MPCResult, straight_line_guess
from lesson_lib.mpc.feasibility import Feasibility, Reason, check_interception

X0 = np.concatenate([START_POSE, np.zeros(3)])
TARGET, T = np.array([0.0, 1.5746]), 0.85  # the demo throw's crossing, 0.15 s into the flight


class FailingPlanner:
    """A real MPC whose next ``fail`` solves are reported as failures."""

    def __init__(self, mpc: FixedTimeMPC, fail: int = 0, name: str = "", succeed_first: int = 0):
        self.mpc, self.fail, self.name, self.calls = mpc, fail, name or "primary", 0
        self.succeed_first = succeed_first
        self.backend = mpc.backend

    def solve(self, *args, **kwargs) -> MPCResult:
        self.calls += 1
        result = self.mpc.solve(*args, **kwargs)
        if self.calls > self.succeed_first and self.fail > 0:
            self.fail -= 1
            return dataclasses.replace(result, success=False, status=f"{self.name} made to fail")
        return result


@pytest.fixture(scope="module")
def mpcs(arm):
    return {
        "primary": FixedTimeMPC(arm),
        "fallback": FixedTimeMPC(arm, backend="fatrop"),
        "closest": FixedTimeMPC(arm, backend="ipopt", closest_approach=True),
    }


def planners(mpcs, primary=0, fallback=0, closest=0, with_fallback=True):
    p = FailingPlanner(mpcs["primary"], primary, "primary")
    f = FailingPlanner(mpcs["fallback"], fallback, "fallback") if with_fallback else None
    c = FailingPlanner(mpcs["closest"], closest, "closest")
    return Planners(p, f, c)


def guess(arm, target=TARGET, T=T):
    q_goal = check_interception(arm, X0[:3], X0[3:], target, T).q_goal
    return straight_line_guess(X0, q_goal, T, 20)


POSSIBLE = Feasibility(Reason.FEASIBLE, "reachable")
IMPOSSIBLE = Feasibility(Reason.NOT_IN_TIME, "not in time any more")


def test_a_successful_solve_is_the_new_plan(arm, mpcs):
    pl = planners(mpcs)
    asked = []
    out = replan(pl, X0, TARGET, T, guess(arm), None, lambda: asked.append(1) or POSSIBLE, HIT_RADIUS)
    assert out.branch is Branch.NEW_PLAN and out.plan is not None and out.plan.success
    assert [label for label, _ in out.solves] == [""] and not asked, "no check, no other solver"
    assert pl.fallback.calls == 0 and pl.closest.calls == 0


def test_a_failure_on_a_possible_problem_goes_to_the_fallback(arm, mpcs):
    pl = planners(mpcs, primary=1)
    out = replan(pl, X0, TARGET, T, guess(arm), None, lambda: POSSIBLE, HIT_RADIUS)
    assert out.branch is Branch.FALLBACK_PLAN and out.plan is not None and out.plan.backend == "fatrop"
    assert [label for label, _ in out.solves] == ["", "fallback: "]
    assert not out.solves[0][1].success and out.solves[1][1].success and pl.closest.calls == 0


@pytest.mark.parametrize("with_fallback", [True, False])
def test_when_both_fail_the_last_plan_is_kept(arm, mpcs, with_fallback):
    pl = planners(mpcs, primary=1, fallback=1, with_fallback=with_fallback)
    out = replan(pl, X0, TARGET, T, guess(arm), None, lambda: POSSIBLE, HIT_RADIUS)
    assert out.branch is Branch.KEEP_LAST_PLAN and out.plan is None
    assert len(out.solves) == (2 if with_fallback else 1) and pl.closest.calls == 0


def test_an_impossible_target_gets_the_closest_approach_when_it_is_close_enough(arm, mpcs):
    """The demo's crossing in 0.42 s: just too soon for the arm (in 0.45 s it is possible).
    The exact MPC fails for real, the check says not in time, and the closest approach ends
    within the ball's radius of the target; asked for a smaller radius, the cycle abandons."""
    assert check_interception(arm, X0[:3], X0[3:], TARGET, 0.42).reason is Reason.NOT_IN_TIME
    assert check_interception(arm, X0[:3], X0[3:], TARGET, 0.45).feasible

    def still_possible():
        return check_interception(arm, X0[:3], X0[3:], TARGET, 0.42, check_ground=False)

    near = replan(planners(mpcs), X0, TARGET, 0.42, guess(arm, T=0.42), None, still_possible, HIT_RADIUS)
    assert [label for label, _ in near.solves] == ["", "closest approach: "]
    assert not near.solves[0][1].success, "the exact problem is infeasible"
    assert near.branch is Branch.CLOSEST_APPROACH and near.plan is near.solves[1][1]
    assert near.verdict is not None and near.verdict.reason is Reason.NOT_IN_TIME
    gap = near.plan.terminal_error
    assert 1e-3 < gap < HIT_RADIUS, gap  # measured: 21 mm
    far = replan(planners(mpcs), X0, TARGET, 0.42, guess(arm, T=0.42), None, still_possible, gap / 2)
    assert far.branch is Branch.ABANDON and far.plan is None


def test_a_failed_closest_approach_abandons(arm, mpcs):
    pl = planners(mpcs, primary=1, closest=1)
    out = replan(pl, X0, TARGET, T, guess(arm), None, lambda: IMPOSSIBLE, HIT_RADIUS)
    assert out.branch is Branch.ABANDON and out.plan is None and out.verdict is IMPOSSIBLE
    assert [label for label, _ in out.solves] == ["", "closest approach: "] and pl.fallback.calls == 0


def test_the_loop_abandons_and_holds_the_arm_still(arm):
    """In the loop: the primary MPC solves its first 5 cycles, then fails; the check then
    says 'not in time' and the closest approach is made to fail too.  The attempt is
    abandoned at the 6th cycle, recorded with the check's reason, and the arm, which was
    moving, stops where it was."""
    calls = {"n": 0}

    def check(*args, **kwargs):
        calls["n"] += 1  # the first call is the decision; later ones come after a failed solve
        verdict = check_interception(*args, **kwargs)
        return verdict if calls["n"] == 1 else Feasibility(Reason.NOT_IN_TIME, "made impossible by the test")

    with InterceptionLoop(arm, LoopConfig(), check=check) as loop:
        primary = FailingPlanner(loop.planners.primary, succeed_first=5, fail=99)
        loop.mpc = primary
        loop.planners = Planners(primary, loop.planners.fallback, FailingPlanner(loop.planners.closest, fail=99))
        ep = loop.run(DEMO_THROW, seed=0)
    assert ep.outcome is Outcome.ABANDONED and ep.reason is Reason.NOT_IN_TIME, ep.message
    assert "made impossible by the test" in ep.message
    assert len(ep.plans) == 5 and ep.best_effort_solves == 1
    assert [s.status.split(":")[0] for s in ep.solves[-2:]] == ["primary made to fail", "closest approach"]
    k = int(round(ep.abandoned_at / loop.world.dt))
    assert np.abs(ep.qdot[k]).max() > 0.1, "the arm was moving when the attempt was abandoned"
    q_after = np.array(ep.q[k + 24 :])  # from 0.1 s after abandoning, the arm stands still
    assert len(q_after) > 10 and np.ptp(q_after, axis=0).max() < 1e-3
