"""Choosing the meeting time in space: the scan over meeting times (mpc.space_meeting) and the
free-time OCP (mpc.space_free_time) minimise the same J(T) = effort + w_v |qdot_N|^2 + w_T T;
on an easy throw they agree, and the receding horizon keeps the cup on the moving estimate."""

from __future__ import annotations

import numpy as np
import pytest

from lesson_lib.course.data import load_or_compute
from lesson_lib.mpc.space_config import SpaceMPCConfig
from lesson_lib.mpc.space_free_time import FlightParabola, SpaceFreeTimeMPC
from lesson_lib.mpc.space_meeting import (
    BallisticFlight,
    MeetingChoice,
    SpaceMeetingPlanner,
    choose_meeting,
    meeting_cost,
    rechoose_meeting,
)
from lesson_lib.mpc.space_table import WAYS, meeting_rows, summary_rows


def easy_throw() -> BallisticFlight:
    """Thrown from 4 m out at 1.2 m, through (0.32, 0.145, 1.017) 0.72 s later: it passes
    in front of the arm, within reach for about 0.2 s."""
    target, t_flight, azimuth = np.array([0.32, 0.145, 1.017]), 0.72, -0.155
    p0 = np.array([4.0 * np.cos(azimuth), 4.0 * np.sin(azimuth), 1.2])
    v0 = (target - p0) / t_flight + np.array([0.0, 0.0, 0.5 * 9.81 * t_flight])
    return BallisticFlight(p0, v0)


def test_the_scan_and_the_free_time_ocp_agree_on_an_easy_throw(ready_arm, ready_fatrop):
    """The same meeting time to 5 ms and the same cost to 0.5 %, from a guess 0.1 s early;
    each plan puts the cup on the ball at its own T to 1e-6 m.  (From a guess of 0.85 s the
    free-time OCP finds a worse local optimum, J 0.77 at 0.65 s: the table counts such cases.)"""
    flight = easy_throw()
    scan = choose_meeting(ready_fatrop, ready_arm, flight, ready_arm.q_start, np.zeros(7), 0.0)
    free = SpaceFreeTimeMPC(ready_arm.chain, ready_arm.boxes, ready_fatrop.config).solve(
        ready_arm.q_start, np.zeros(7), FlightParabola.from_prediction(flight, 0.0), scan.T - 0.1
    )
    assert scan.feasible and free.success, (scan.reason, free.plan.status)
    assert free.T == pytest.approx(scan.T, abs=5e-3)
    assert free.J == pytest.approx(scan.J, rel=5e-3)
    for plan in (scan.plan, free.plan):
        assert np.linalg.norm(ready_arm.chain.position(plan.q[-1]) - flight.position(plan.T)) <= 1e-6


def test_the_scan_keeps_the_cheapest_candidate(ready_arm, ready_fatrop):
    """No candidate the scan solved is cheaper than the one it chose, the chosen cost is the
    plan's J, and the candidates beside it are dearer (a minimum inside the window)."""
    scan = choose_meeting(ready_fatrop, ready_arm, easy_throw(), ready_arm.q_start, np.zeros(7), 0.0)
    costs = [c.J for c in scan.candidates]
    assert scan.J == min(costs) == pytest.approx(meeting_cost(scan.plan, ready_fatrop.config), abs=1e-12)
    Ts = [c.T for c in scan.candidates]
    i = Ts.index(scan.T)
    assert 0 < i < len(Ts) - 1 and costs[i - 1] > scan.J and costs[i + 1] > scan.J


def test_the_re_choice_near_the_kept_meeting_moves_it_downhill(ready_arm, ready_fatrop):
    """Kept 60 ms off the scan's best time, the re-choice (three or four solves from the kept
    plan) lands on a cheaper meeting, nearer the best, and its plan meets the ball there."""
    flight = easy_throw()
    scan = choose_meeting(ready_fatrop, ready_arm, flight, ready_arm.q_start, np.zeros(7), 0.0)
    off = scan.T + 0.06
    kept = ready_fatrop.solve(
        ready_arm.q_start, np.zeros(7), flight.position(off), flight.velocity(off), off, warm=scan.plan.w
    )
    again = rechoose_meeting(ready_fatrop, flight, ready_arm.q_start, np.zeros(7), 0.0, off, kept.w)
    assert kept.success and again.feasible and again.solves <= 4
    assert again.J < meeting_cost(kept, ready_fatrop.config) and abs(again.T - scan.T) < abs(off - scan.T)
    assert np.linalg.norm(ready_arm.chain.position(again.plan.q[-1]) - flight.position(again.t_meet)) <= 1e-6


def test_the_receding_horizon_follows_a_changing_estimate_to_the_meeting(ready_arm, ready_fatrop):
    """Re-planned every 50 ms from the plan's own state while the estimate's error shrinks by
    1 cm a step to none: each plan meets its estimate's p(t_meet) to 1e-6 m; the meeting time
    is kept between re-scans; within 0.1 s of the meeting the plan is frozen; and the cup,
    following the last plan, is on the true ball at t_meet to 1e-6 m."""
    planner = SpaceMeetingPlanner(ready_fatrop, ready_arm, SpaceMPCConfig(rescan_every=4))
    truth = easy_throw()
    q, qdot, t = ready_arm.q_start.copy(), np.zeros(7), 0.0
    kept, frozen = [], 0
    while not kept or t < kept[-1]:
        k = len(kept)
        estimate = BallisticFlight(truth.p0 + np.array([0.0, 0.01 * max(5 - k, 0), 0.0]), truth.v0)
        before = planner.choice
        choice = planner.plan(estimate, q, qdot, t)
        assert choice.feasible, (k, choice.reason)
        frozen += choice is before
        if choice is not before:
            assert (
                np.linalg.norm(ready_arm.chain.position(choice.plan.q[-1]) - estimate.position(choice.t_meet)) <= 1e-6
            )
        kept.append(choice.t_meet)
        t += 0.05
        q, qdot, _ = choice.plan.reference_at(t - planner.t_plan)
    assert kept[1] == kept[2] == kept[3]  # no re-scan between the first and the fifth
    assert frozen >= 1 and kept[-1] - (t - 0.05) < 0.1
    q_meet, _, _ = planner.choice.plan.reference_at(kept[-1] - planner.t_plan)
    assert np.linalg.norm(ready_arm.chain.position(q_meet) - truth.position(kept[-1])) <= 1e-6


def _without_timings(value):
    if isinstance(value, dict):
        return {k: _without_timings(v) for k, v in value.items() if k not in ("solve_ms", "wall_ms", "replan_ms")}
    return value


def test_the_stored_table_is_what_its_command_computes():
    """data/12_meeting_choice.json's first two rows, but the solve times, are what
    ``meeting_rows`` computes now for those throws (to 1e-6 in the costs and times)."""
    stored = load_or_compute("12_meeting_choice", ["space-meeting", "--n", "100", "--seed", "0"])
    fresh = meeting_rows(2, stored["seed"]).rows
    for old, new in zip(stored["rows"][:2], fresh, strict=True):
        old, new = _without_timings(old), _without_timings(new)
        assert old.keys() == new.keys()
        for key in old:
            if isinstance(old[key], dict):
                for field, value in old[key].items():
                    assert new[key][field] == (pytest.approx(value, abs=1e-6) if isinstance(value, float) else value)
            else:
                assert new[key] == pytest.approx(old[key], abs=1e-9) if key == "window" else new[key] == old[key]


def test_the_table_says_which_way_meets_how_often():
    """The summary of the stored rows: every way is counted over the same throws, the scan
    meets each of them, and its median choice costs more solve time than one free-time solve
    (from the catching start pose the free-time OCP meets them all too: data/README.md)."""
    rows = load_or_compute("12_meeting_choice", ["space-meeting", "--n", "100", "--seed", "0"])["rows"]
    table = {t.way: t for t in summary_rows(rows)}
    assert {table[w].throws for w in WAYS} == {sum(any(r.get(w, {}).get("met") for w in WAYS) for r in rows)}
    scan, free = table["scan (fatrop)"], table["free-time (mid guess)"]
    assert scan.met == scan.throws
    assert scan.median_ms > free.median_ms and scan.median_solves > free.median_solves


def test_the_planner_adopts_a_meeting_chosen_elsewhere(ready_arm, ready_fatrop):
    """After ``adopt`` the next call is one warm fixed-time re-plan towards the adopted
    meeting time; a choice without a plan is refused with its reason."""
    flight = easy_throw()
    scan = choose_meeting(ready_fatrop, ready_arm, flight, ready_arm.q_start, np.zeros(7), 0.0)
    planner = SpaceMeetingPlanner(ready_fatrop, ready_arm)
    planner.adopt(scan, 0.0)
    q, qdot, _ = scan.plan.reference_at(0.05)
    again = planner.plan(flight, q, qdot, 0.05)
    assert again.feasible and again.solves == 1 and again.t_meet == scan.t_meet
    with pytest.raises(ValueError, match="not_in_time"):
        planner.adopt(MeetingChoice(np.nan, np.nan, None, "not_in_time"), 0.0)


@pytest.mark.parametrize("index", [2, 3])
def test_the_scan_stopped_after_a_miss_chooses_what_the_whole_scan_does(ready_arm, ready_fatrop, index):
    """Throws 2 and 3 of ``PANDA_THROWS`` (seed 0, the true flight from the start pose): the
    whole scan finds plans for a run of late candidates and none before it (throw 3 also none
    for its two latest).  Stopped at the first miss after a plan (``scan_stop_after = 1``) it
    chooses the same meeting, plan and cost in fewer solves (at most half before the OCP
    asked for a stop within the limits; since, a run of late candidates has no plan: 11 of
    13 and 10 of 12 solves)."""
    from dataclasses import replace

    from lesson_lib.core.panda import PANDA_THROWS

    ball = PANDA_THROWS.throw(0, index)
    flight = BallisticFlight(ball.p, ball.v)
    whole = choose_meeting(ready_fatrop, ready_arm, flight, ready_arm.q_start, np.zeros(7), 0.0)
    stopped = choose_meeting(
        ready_fatrop,
        ready_arm,
        flight,
        ready_arm.q_start,
        np.zeros(7),
        0.0,
        replace(ready_fatrop.config, scan_stop_after=1),
    )
    assert whole.feasible and stopped.feasible
    assert stopped.T == whole.T and stopped.J == whole.J and np.array_equal(stopped.plan.q, whole.plan.q)
    assert stopped.solves < whole.solves


@pytest.mark.parametrize("index", [0, 3])
def test_the_scan_stopped_past_its_minimum_chooses_what_the_whole_scan_does(catching_arm, catching_fatrop_warm, index):
    """Throws 0 and 3 of ``PANDA_THROWS`` (seed 0, the true flight from the loop's start pose):
    J(T) has one minimum over the scan.  Stopped once two candidates in a row cost more than
    the one before (``scan_stop_rising = 2``) the scan chooses the same meeting, plan and cost
    (after the same refinement) in at most 10 of the whole scan's 13 solves, never looking at
    its earliest candidates."""
    from dataclasses import replace

    from lesson_lib.core.panda import PANDA_THROWS

    ball = PANDA_THROWS.throw(0, index)
    flight, mpc, arm = BallisticFlight(ball.p, ball.v), catching_fatrop_warm, catching_arm
    whole = choose_meeting(mpc, arm, flight, arm.q_start, np.zeros(7), 0.0)
    stopped = choose_meeting(mpc, arm, flight, arm.q_start, np.zeros(7), 0.0, replace(mpc.config, scan_stop_rising=2))
    assert whole.feasible and stopped.feasible
    assert stopped.T == whole.T and stopped.J == whole.J and np.array_equal(stopped.plan.q, whole.plan.q)
    assert stopped.solves <= 10 < whole.solves
    assert min(c.T for c in stopped.candidates) > min(c.T for c in whole.candidates)
