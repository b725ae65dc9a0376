"""The 7-DOF fixed-time OCP (mpc.space_mpc): the cup's opening on the ball at exactly T,
facing it within the cone, every joint inside its boxes, the cup above the table; and the
feasibility check's reasons (mpc.space_feasibility)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from space_mpc_fixtures import MEETING_ALONE, P_MEET, V_BALL

from lesson_lib.core.dynamics import double_integrator_step
from lesson_lib.mpc.space_feasibility import all_knowing_check, check_meeting
from lesson_lib.mpc.space_meeting import BallisticFlight
from lesson_lib.mpc.space_mpc import SpaceFixedTimeMPC, incoming_direction, ocp_parameters
from lesson_lib.mpc.space_ocp import held_still_guess


@pytest.fixture(scope="module")
def plan(ready_arm, ready_fatrop):
    return ready_fatrop.solve(ready_arm.q_start, np.zeros(7), P_MEET, V_BALL, 0.8)


def test_the_plan_puts_the_cup_on_the_ball_at_T(ready_arm, plan):
    """FK of the plan's last node, evaluated afresh by the chain, is p(T) to 1e-6 m, and the
    plan ends at exactly T."""
    assert plan.success, plan.status
    assert plan.times[-1] == pytest.approx(0.8, abs=1e-12)
    assert np.linalg.norm(ready_arm.chain.position(plan.q[-1]) - P_MEET) <= 1e-6


def test_the_plan_starts_at_the_measured_state_and_follows_the_double_integrators(ready_arm, plan):
    assert np.allclose(plan.q[0], ready_arm.q_start, atol=1e-9) and np.allclose(plan.qdot[0], 0.0, atol=1e-9)
    dt = plan.T / plan.N
    q_next, qdot_next = double_integrator_step(plan.q[:-1], plan.qdot[:-1], plan.qddot, dt)
    assert np.abs(q_next - plan.q[1:]).max() < 1e-8 and np.abs(qdot_next - plan.qdot[1:]).max() < 1e-8


def test_every_limit_holds_at_every_node_of_a_fast_plan(ready_arm, ready_fatrop):
    """In 0.62 s (0.60 s is infeasible) joints 3 and 5 accelerate and move at their limits:
    positions, velocities and accelerations stay inside the Panda's published boxes, to
    1e-7 (fatrop's bounds hold to 1e-8 relative), with the limits reached to 1e-4 (so a wrong box would show)."""
    fast = ready_fatrop.solve(ready_arm.q_start, np.zeros(7), P_MEET, V_BALL, 0.62)
    assert fast.success, fast.status
    b, eps = ready_arm.boxes, 1e-7
    assert np.all(fast.q[1:] >= b.q_min - eps) and np.all(fast.q[1:] <= b.q_max + eps)
    assert np.all(np.abs(fast.qdot[1:]) <= b.qdot_max + eps)
    assert np.all(np.abs(fast.qddot) <= b.qddot_max + eps)
    assert np.abs(fast.qddot).max(axis=0)[[2, 4]] == pytest.approx(b.qddot_max[[2, 4]], rel=1e-4)
    assert np.abs(fast.qdot).max(axis=0)[[2, 4, 5]] == pytest.approx(b.qdot_max[[2, 4, 5]], rel=1e-4)


def test_the_cup_stays_above_the_table(ready_arm, ready_fatrop):
    """Towards (0.3, 0.3, 1.0) the path with the table at 0.55 m dips 1 cm under the start's
    height: with the table's top raised to 3 mm over that dip, the plan keeps every node after
    the first above it, and touches it."""
    target = np.array([0.3, 0.3, 1.0])
    low = ready_fatrop.solve(ready_arm.q_start, np.zeros(7), target, V_BALL, 0.8)
    assert low.success and low.min_height < ready_arm.chain.position(ready_arm.q_start)[2] - 5e-3
    top = low.min_height + 3e-3
    raised = replace(MEETING_ALONE, cup_min_height_m=top)
    table = SpaceFixedTimeMPC(ready_arm.chain, ready_arm.boxes, raised, backend="fatrop")
    high = table.solve(ready_arm.q_start, np.zeros(7), target, V_BALL, 0.8)
    heights = np.array([ready_arm.chain.position(q)[2] for q in high.q[1:]])
    assert high.success and np.linalg.norm(ready_arm.chain.position(high.q[-1]) - target) <= 1e-6
    assert heights.min() >= top - 1e-7 and heights.min() == pytest.approx(top, abs=1e-5)


def test_the_cup_faces_the_ball_within_the_cone(ready_arm, plan):
    """The angle between the cup's +z axis at T and -v_ball is at most the cone's 30 degrees;
    here the cone is active (the unconstrained optimum would face elsewhere), so the angle is
    the bound itself, which a plan that ignored the cone would not hit."""
    axis = ready_arm.chain.pose(plan.q[-1])[:3, 2]
    angle = np.degrees(np.arccos(np.clip(axis @ incoming_direction(V_BALL), -1, 1)))
    assert angle <= 30.0 + 1e-5
    assert angle == pytest.approx(30.0, abs=1e-3)
    assert plan.cone_deg == pytest.approx(angle, abs=1e-9)


def test_a_wider_cone_is_cheaper_and_still_meets_the_ball(ready_arm, plan):
    """Loosening the cone to 60 degrees: the same meeting point, a lower effort, an angle
    over 30 degrees (the 30 degree cone did constrain the plan)."""
    loose = SpaceFixedTimeMPC(
        ready_arm.chain, ready_arm.boxes, replace(MEETING_ALONE, cone_half_angle_deg=60.0), backend="fatrop"
    )
    wide = loose.solve(ready_arm.q_start, np.zeros(7), P_MEET, V_BALL, 0.8)
    assert wide.success and np.linalg.norm(ready_arm.chain.position(wide.q[-1]) - P_MEET) <= 1e-6
    assert wide.cost < plan.cost - 1e-3 and 30.0 + 1e-3 < wide.cone_deg <= 60.0 + 1e-5


def test_a_warm_started_re_plan_is_the_same_optimum(ready_arm, ready_fatrop, plan):
    """After 50 ms on the plan, the shifted plan warm-starts the solve towards the same
    meeting (T - 50 ms later): the same terminal point, fewer iterations than cold."""
    q, qdot, _ = plan.reference_at(0.05)
    again = ready_fatrop.solve(q, qdot, P_MEET, V_BALL, plan.T - 0.05, warm=plan.shifted(0.05, q, qdot, plan.T - 0.05))
    cold = ready_fatrop.solve(q, qdot, P_MEET, V_BALL, plan.T - 0.05)
    assert again.success and cold.success
    assert np.linalg.norm(ready_arm.chain.position(again.q[-1]) - P_MEET) <= 1e-6
    assert again.iterations < cold.iterations
    assert again.cost == pytest.approx(cold.cost, rel=1e-5)


def test_bad_problem_data_is_refused_with_a_reason(ready_arm, ready_fatrop):
    bad = ready_fatrop.solve(ready_arm.q_start, np.zeros(7), [np.nan, 0, 1], V_BALL, 0.5)
    assert not bad.success and bad.reason == "invalid_input"
    assert ready_fatrop.solve(ready_arm.q_start, np.zeros(6), P_MEET, V_BALL, 0.5).reason == "invalid_input"
    assert ready_fatrop.solve(ready_arm.q_start, np.zeros(7), P_MEET, [0, 0, 0], 0.5).reason == "invalid_input"


def _throw_through(target: np.ndarray, t_flight: float, azimuth: float, distance: float = 4.0):
    """A ballistic throw from ``distance`` m out, at 1.2 m, that passes through target at t_flight."""
    p0 = np.array([distance * np.cos(azimuth), distance * np.sin(azimuth), 1.2])
    v0 = (target - p0) / t_flight + np.array([0.0, 0.0, 0.5 * 9.81 * t_flight])
    return p0, v0


def test_a_throw_through_the_workspace_is_met(ready_arm, ready_fatrop):
    p0, v0 = _throw_through(np.array([0.45, 0.1, 1.0]), 0.85, 0.3)
    check = all_knowing_check(ready_fatrop, ready_arm, p0, v0)
    assert check.feasible, check.message
    t = check.choice.t_meet
    ball = BallisticFlight(p0, v0).position(t)
    assert np.linalg.norm(ready_arm.chain.position(check.choice.plan.q[-1]) - ball) <= 1e-6


def test_a_throw_that_passes_far_away_is_out_of_reach(ready_arm, ready_fatrop):
    p0, v0 = _throw_through(np.array([0.5, 2.0, 1.0]), 0.85, 0.6)  # 2 m to the side of the base
    check = all_knowing_check(ready_fatrop, ready_arm, p0, v0)
    assert check.reason == "out_of_reach" and check.choice.solves == 0, check.message


def test_a_throw_that_comes_within_reach_only_under_the_table_is_below_table(ready_arm, ready_fatrop):
    """A flat, fast throw at 0.45-0.5 m, under the 0.55 m table top, straight past the base."""
    check = all_knowing_check(ready_fatrop, ready_arm, np.array([1.5, 0.3, 0.45]), np.array([-8.0, 0.0, 1.0]))
    assert check.reason == "below_table", check.message


def test_a_ball_that_is_in_reach_only_right_now_is_not_in_time(ready_arm, ready_fatrop):
    """The prediction puts the ball in reach for the first 0.2 s from now only (it is
    passing the arm fast): the reach test passes, no plan makes it in time, and the first
    point of that window could be met had the arm 1 s to get there."""
    flight = BallisticFlight(np.array([0.6, -0.5, 1.1]), np.array([0.0, 5.0, 0.0]))  # leaves reach after ~0.2 s
    check = check_meeting(ready_fatrop, ready_arm, flight, ready_arm.q_start, np.zeros(7), 0.0)
    assert check.reason == "not_in_time", check.message
    assert check.choice.solves > 0 and max(c.T for c in check.choice.candidates) < 0.25
    t = check.choice.candidates[0].T
    slow = ready_fatrop.solve(ready_arm.q_start, np.zeros(7), flight.position(t), flight.velocity(t), 1.0)
    assert slow.success


def test_fatrop_warm_re_plans_to_the_same_optimum_in_fewer_iterations(ready_arm, ready_fatrop, ready_fatrop_warm, plan):
    """The shifted plan of a re-plan 50 ms on is nearly feasible (under ``warm_violation``):
    fatrop-warm starts it from the small barrier parameter and reaches fatrop's plan (the
    same cost to 2e-6, the same joints to 5e-4 rad, the cup on the ball to 1e-6 m) in at
    most two thirds of fatrop's iterations (7 against 14 here).  Two solves to fatrop's 1e-6
    differ by that much since the stop constraints (braking, ``space_ocp``) joined: the
    optimum is flat along the null space (1.0e-6 in cost and 2e-4 rad apart here)."""
    q, qdot, _ = plan.reference_at(0.05)
    T = plan.T - 0.05
    shifted = plan.shifted(0.05, q, qdot, T)
    p = ocp_parameters(np.concatenate([q, qdot]), P_MEET, V_BALL, T)
    assert ready_fatrop_warm.guess_violation(shifted, p) <= ready_fatrop_warm.config.warm_violation
    slow, fast = (m.solve(q, qdot, P_MEET, V_BALL, T, warm=shifted) for m in (ready_fatrop, ready_fatrop_warm))
    assert slow.success and fast.success
    assert np.linalg.norm(ready_arm.chain.position(fast.q[-1]) - P_MEET) <= 1e-6
    assert fast.cost == pytest.approx(slow.cost, rel=2e-6) and np.abs(fast.q - slow.q).max() < 5e-4
    assert fast.iterations <= 2 * slow.iterations / 3


def test_fatrop_warm_solves_a_cold_guess_as_fatrop_does(ready_arm, ready_fatrop, ready_fatrop_warm, plan):
    """From the arm held still (a guess far from feasible: the cup 0.4 m off the ball)
    fatrop-warm keeps fatrop's default barrier parameter: the same iterations and plan."""
    x0 = np.concatenate([ready_arm.q_start, np.zeros(7)])
    p = ocp_parameters(x0, P_MEET, V_BALL, 0.8)
    guess = held_still_guess(x0, None, 0.8, ready_fatrop_warm.config.N)
    assert ready_fatrop_warm.guess_violation(guess, p) > 10 * ready_fatrop_warm.config.warm_violation
    cold = ready_fatrop_warm.solve(ready_arm.q_start, np.zeros(7), P_MEET, V_BALL, 0.8, warm=guess)
    assert cold.success and cold.iterations == plan.iterations
    assert np.abs(cold.q - plan.q).max() < 1e-12
