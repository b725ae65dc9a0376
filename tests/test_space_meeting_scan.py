"""How the scan over meeting times solves its candidates (mpc.space_config.ScanMethod): the
coarse scan the loop uses chooses a meeting nearly as cheap as the thorough one in fewer
solves; the continuation's QP steps give a candidate nearly the full solve's J(T), and hand
a candidate they do not finish to the full solve; the all-knowing bound scans thoroughly
whatever the loop's scan is.  The recorded cases are throws of PANDA_THROWS (seed 0) from the
loop's start pose at rest."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from lesson_lib.core.panda import PANDA_THROWS
from lesson_lib.mpc.space_config import ScanMethod, SpaceMPCConfig
from lesson_lib.mpc.space_feasibility import all_knowing_check
from lesson_lib.mpc.space_meeting import BallisticFlight, choose_meeting, stretched

LOOP_STOP = 3  # the loop's scan_stop_rising (loop.space_config)
# a candidate's J(T) by the continuation's two QP steps against the full solve's from the same
# guess: 2 steps leave it 0.1-2.3 % off on the recorded throws (docs/performance.md)
CONTINUATION_J_RTOL = 0.03
# the coarse scan's choice against the thorough one's: throws 0-2 2.1, 1.5 and 0.05 % dearer; on throws 0-19
# the median 0.05 %, the most 3.4 %
COARSE_J_RTOL = 0.03


def _flight(index: int) -> BallisticFlight:
    ball = PANDA_THROWS.throw(0, index)
    return BallisticFlight(ball.p, ball.v)


@pytest.fixture(scope="module")
def thorough_choice(catching_arm, catching_rti):
    """The thorough scan's choice on throw 0, the loop's stop rule."""
    config = replace(catching_rti.config, scan_stop_rising=LOOP_STOP)
    choice = choose_meeting(catching_rti, catching_arm, _flight(0), catching_arm.q_start, np.zeros(7), 0.0, config)
    assert choice.feasible
    return choice


@pytest.mark.parametrize("index", [0, 1, 2])
def test_the_coarse_scan_chooses_nearly_as_cheap_a_meeting_in_fewer_solves(catching_arm, catching_fatrop_warm, index):
    """``coarse_points`` = 6 candidates (cell centres) instead of 12, each solved in full,
    stopped at the first rise past the minimum: the chosen J(T)
    within 3 % of the thorough scan's (it may be lower: the parabola's refine lands
    elsewhere), its plan on the ball to the OCP's tolerance, in fewer solves."""
    mpc, arm, flight = catching_fatrop_warm, catching_arm, _flight(index)
    config = replace(mpc.config, scan_stop_rising=LOOP_STOP)
    thorough = choose_meeting(mpc, arm, flight, arm.q_start, np.zeros(7), 0.0, config)
    coarse = choose_meeting(mpc, arm, flight, arm.q_start, np.zeros(7), 0.0, config, scan=ScanMethod.COARSE)
    assert thorough.feasible and coarse.feasible
    assert coarse.J <= thorough.J * (1 + COARSE_J_RTOL)
    assert coarse.plan.terminal_error <= config.terminal_tolerance_m
    assert coarse.solves < thorough.solves
    assert len(coarse.candidates) <= config.coarse_points + 1  # and the refine


def test_a_continuation_candidate_costs_what_the_full_solve_from_its_guess_does(
    catching_arm, catching_rti, catching_fatrop_warm, thorough_choice
):
    """The candidate one grid step earlier than the thorough scan's best, from the best's plan
    stretched: two QP steps land the cup within ``continuation_tolerance`` (1 cm) of p(T)
    and their J(T) within 3 % of the full solve's from the same guess."""
    arm, best = catching_arm, thorough_choice.plan
    q0, qdot0 = arm.q_start, np.zeros(7)
    grid = sorted(c.T for c in thorough_choice.candidates)
    T = grid[0] if best.T == grid[0] else max(t for t in grid if t < best.T)
    flight, guess = _flight(0), stretched(best, T, q0, qdot0)
    p, v = flight.position(T), flight.velocity(T)
    steps = catching_rti.solve(q0, qdot0, p, v, T, warm=guess, continuation=True)
    full = catching_fatrop_warm.solve(q0, qdot0, p, v, T, warm=guess)
    assert steps.success and full.success
    assert steps.status.startswith("real-time iteration") and steps.iterations <= catching_rti.config.continuation_steps
    assert steps.terminal_error <= catching_rti.config.continuation_tolerance
    J = catching_rti.config.time_weight * T
    assert steps.cost + J == pytest.approx(full.cost + J, rel=CONTINUATION_J_RTOL)


def test_a_continuation_that_does_not_get_within_its_tolerance_goes_to_the_full_solve(
    catching_arm, catching_rti, catching_fatrop_warm, thorough_choice, monkeypatch
):
    """With a tolerance no two steps reach (1e-9 m), the candidate is the full solve's from
    the same guess (fatrop's plan to its own tolerance), charged the steps' time."""
    arm, best = catching_arm, thorough_choice.plan
    q0, qdot0, T = arm.q_start, np.zeros(7), best.T - 0.02
    flight, guess = _flight(0), stretched(best, T, q0, qdot0)
    p, v = flight.position(T), flight.velocity(T)
    monkeypatch.setattr(catching_rti, "config", replace(catching_rti.config, continuation_tolerance=1e-9))
    taken = []
    iterate = catching_rti.rti.iterate
    monkeypatch.setattr(catching_rti.rti, "iterate", lambda *a: taken.append(iterate(*a)) or taken[-1])
    plan = catching_rti.solve(q0, qdot0, p, v, T, warm=guess, continuation=True)
    full = catching_fatrop_warm.solve(q0, qdot0, p, v, T, warm=guess)
    assert len(taken) == 1 and not taken[0].accepted and "violated" in taken[0].reason
    assert plan.success and not plan.status.startswith("real-time") and plan.terminal_error <= 1e-6
    assert plan.cost == pytest.approx(full.cost, rel=1e-9)
    assert plan.solve_s >= taken[0].solve_s


@pytest.mark.parametrize("steps, within, j_rtol", [(2, 0.01, CONTINUATION_J_RTOL), (1, 0.05, None)])
def test_the_continuation_scan_chooses_a_meeting_the_re_plans_can_follow(
    catching_arm, catching_rti, thorough_choice, monkeypatch, steps, within, j_rtol
):
    """The whole continuation scan on throw 0: with its defaults a meeting whose J(T) is
    within 3 % of the thorough scan's; with candidates taken after a single step up to 5 cm
    off (their J 4 % dearer), its plan all the same brought within the re-plans'
    ``rti_tolerance`` (1 mm; the loose candidate was 2 cm off)."""
    arm = catching_arm
    config = replace(
        catching_rti.config, scan_stop_rising=LOOP_STOP, continuation_steps=steps, continuation_tolerance=within
    )
    monkeypatch.setattr(catching_rti, "config", config)
    chosen = choose_meeting(catching_rti, arm, _flight(0), arm.q_start, np.zeros(7), 0.0, scan=ScanMethod.CONTINUATION)
    assert chosen.feasible and chosen.plan.terminal_error <= config.rti_tolerance
    assert j_rtol is None or chosen.J == pytest.approx(thorough_choice.J, rel=j_rtol)
    assert any(c.J != t.J for c, t in zip(chosen.candidates, thorough_choice.candidates, strict=False))


def test_the_bound_scans_thoroughly_whatever_the_loops_scan(catching_arm, catching_fatrop_warm):
    """``all_knowing_check`` with a configuration that asks for the coarse scan: the same
    meeting, candidates and solves as with the thorough one (the bound does not move with the
    loop's cheaper choice)."""
    ball, arm, mpc = PANDA_THROWS.throw(0, 1), catching_arm, catching_fatrop_warm
    config = replace(mpc.config, scan_stop_rising=LOOP_STOP)
    thorough = all_knowing_check(mpc, arm, ball.p, ball.v, config)
    loops = all_knowing_check(mpc, arm, ball.p, ball.v, replace(config, scan=ScanMethod.COARSE))
    assert thorough.feasible and loops.feasible
    assert loops.choice.solves == thorough.choice.solves and loops.choice.t_meet == thorough.choice.t_meet
    assert [c.T for c in loops.choice.candidates] == [c.T for c in thorough.choice.candidates]


def test_a_scan_method_is_named_or_refused_with_the_choices():
    assert SpaceMPCConfig(scan="coarse").scan is ScanMethod.COARSE
    with pytest.raises(ValueError, match="thorough.*coarse.*continuation"):
        SpaceMPCConfig(scan="golden")
    with pytest.raises(ValueError, match="continuation_steps"):
        SpaceMPCConfig(continuation_steps=0)


def test_the_coarse_candidates_are_the_centres_of_equal_cells():
    """Half a cell inside either edge of the window: the window's edges are where the reach
    test passes but a cold solve fails slowly (the ball leaving reach, or not yet in time)."""
    from lesson_lib.mpc.space_meeting import scan_times

    config = SpaceMPCConfig()
    centres = scan_times(config, (0.5, 1.1), 6, centred=True)
    assert np.allclose(centres, [0.55, 0.65, 0.75, 0.85, 0.95, 1.05], atol=1e-12)
    assert np.allclose(scan_times(config, (0.5, 1.1), 4), [0.5, 0.7, 0.9, 1.1], atol=1e-12)


def test_a_planner_told_never_to_re_choose_keeps_its_meeting_time(catching_arm, catching_rti, monkeypatch):
    """``rescan_every = 0``: every re-plan goes to the kept meeting time, none re-chooses it."""
    import lesson_lib.mpc.space_meeting as meeting

    config = replace(catching_rti.config, rescan_every=0)
    planner = meeting.SpaceMeetingPlanner(catching_rti, catching_arm, config)
    flight, q0 = _flight(0), catching_arm.q_start
    first = planner.plan(flight, q0, np.zeros(7), 0.0)
    assert first.feasible

    def never(*args, **kwargs):
        raise AssertionError("re-chose the meeting time")

    monkeypatch.setattr(meeting, "rechoose_meeting", never)
    for k in range(1, 6):
        t = 0.05 * k
        q, qdot, _ = planner.choice.plan.reference_at(t - planner.t_plan)
        again = planner.plan(flight, q, qdot, t)
        assert again.feasible and again.t_meet == first.t_meet


def test_the_coarse_re_choice_tries_the_other_times_by_steps_alone(catching_rti, thorough_choice, monkeypatch):
    """The loop's re-choice (``ScanMethod.COARSE``): the kept T as a re-plan, T -/+ h by the
    continuation's steps alone.  With a tolerance the steps never reach (1e-9 m) neither side
    has a plan, no full solve is made for them, and the kept meeting stays."""
    from lesson_lib.mpc.space_meeting import rechoose_meeting

    plan = thorough_choice.plan
    config = replace(catching_rti.config, scan=ScanMethod.COARSE, continuation_tolerance=1e-9)
    monkeypatch.setattr(catching_rti, "config", config)
    full = []
    for nlp in (catching_rti.nlp, catching_rti.warm_nlp):
        monkeypatch.setattr(nlp, "solve", lambda *a, solve=nlp.solve: full.append(1) or solve(*a))
    t = 0.05
    q, qdot, _ = plan.reference_at(t)
    warm = plan.shifted(t, q, qdot, plan.T - t)
    choice = rechoose_meeting(catching_rti, _flight(0), q, qdot, t, plan.T, warm, config)
    assert choice.feasible and choice.t_meet == plan.T and choice.plan.status.startswith("real-time")
    sides = [c for c in choice.candidates if c.T != choice.T]
    assert len(sides) == 2 and all(c.J == np.inf for c in sides) and not full
