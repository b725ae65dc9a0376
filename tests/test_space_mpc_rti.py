"""The real-time iteration on the 7-DOF meeting OCP (mpc.space_rti): from the shifted last plan
one or two Gauss-Newton QP steps land the cup on the re-predicted meeting point, inside every
limit, at nearly the full solve's cost; a guess they cannot finish goes to the full solve."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from space_mpc_fixtures import P_MEET, V_BALL

from lesson_lib.mpc.space_config import SpaceMPCConfig
from lesson_lib.mpc.space_mpc import SpaceFixedTimeMPC, ocp_parameters
from lesson_lib.mpc.space_ocp import held_still_guess

ELAPSED = 0.05  # one re-planning period


@pytest.fixture(scope="module")
def replan(catching_arm, catching_fatrop_warm):
    """A plan, then the re-plan problem 50 ms later with the prediction moved by 5 mm."""
    plan = catching_fatrop_warm.solve(catching_arm.q_start, np.zeros(7), P_MEET, V_BALL, 0.8)
    assert plan.success
    q, qdot, _ = plan.reference_at(ELAPSED)
    T = plan.T - ELAPSED
    return q, qdot, P_MEET + np.array([0.003, -0.004, 0.0]), T, plan.shifted(ELAPSED, q, qdot, T)


def _worst_violation(mpc, plan, q0, qdot0, p_meet, T):
    p = ocp_parameters(np.concatenate([q0, qdot0]), p_meet, V_BALL, T)
    return mpc.guess_violation(plan.w, p)


def test_a_re_plan_by_the_real_time_iteration_meets_the_moved_ball(
    catching_arm, catching_rti, catching_fatrop_warm, replan
):
    """One or two QP steps: the cup within ``rti_tolerance`` (1 mm) of the new meeting point,
    no constraint violated by more than that, from the measured state, and the cost within
    0.1 % of the full solve's (the step is not iterated to the optimum)."""
    q, qdot, p_meet, T, shifted = replan
    fast = catching_rti.solve(q, qdot, p_meet, V_BALL, T, warm=shifted, real_time=True)
    slow = catching_fatrop_warm.solve(q, qdot, p_meet, V_BALL, T, warm=shifted)
    assert fast.success and slow.success
    assert fast.status.startswith("real-time iteration") and 1 <= fast.iterations <= catching_rti.config.rti_max_steps
    tolerance = catching_rti.config.rti_tolerance
    assert np.linalg.norm(catching_arm.chain.position(fast.q[-1]) - p_meet) <= tolerance
    assert _worst_violation(catching_rti, fast, q, qdot, p_meet, T) <= tolerance
    assert np.abs(fast.q[0] - q).max() < 1e-9 and np.abs(fast.qdot[0] - qdot).max() < 1e-9
    assert fast.cost == pytest.approx(slow.cost, rel=1e-3)


def test_the_step_keeps_the_double_integrators_exactly(catching_rti, replan):
    """The dynamics are linear in w: the QP's linearisation of them is exact, so the stepped
    plan's gaps close to rounding, though the shifted guess's first gap is open (its first
    state is the measured one)."""
    q, qdot, p_meet, T, shifted = replan
    p = ocp_parameters(np.concatenate([q, qdot]), p_meet, V_BALL, T)
    n = catching_rti.boxes.dof

    def gaps(w: np.ndarray) -> np.ndarray:
        g = catching_rti.constraints(w, p)
        return np.concatenate([g[s : s + 2 * n] for s in catching_rti.ocp.gap_starts])

    step = catching_rti.rti.iterate(shifted, p)
    assert np.abs(gaps(shifted)).max() > 1e-4
    assert step.accepted and np.abs(gaps(step.w)).max() < 1e-9


def test_a_guess_the_steps_cannot_finish_goes_to_the_full_solve(
    catching_arm, catching_rti, catching_fatrop_warm, replan
):
    """With the meeting point moved 2 cm, a single step allowed and a 0.1 mm tolerance, the
    step leaves the cup further off: the plan is the full solve's (fatrop-warm's, to its
    tolerance)."""
    q, qdot, _, T, shifted = replan
    strict = replace(SpaceMPCConfig(), rti_max_steps=1, rti_tolerance=1e-4)
    one_step = SpaceFixedTimeMPC(catching_arm.chain, catching_arm.boxes, strict, backend="rti")
    moved = P_MEET + np.array([0.0, 0.02, 0.0])
    p = ocp_parameters(np.concatenate([q, qdot]), moved, V_BALL, T)
    step = one_step.rti.iterate(shifted, p)
    assert not step.accepted and "violated" in step.reason
    plan = one_step.solve(q, qdot, moved, V_BALL, T, warm=shifted, real_time=True)
    reference = catching_fatrop_warm.solve(q, qdot, moved, V_BALL, T, warm=shifted)
    assert plan.success and not plan.status.startswith("real-time")
    assert plan.terminal_error <= 1e-6 and plan.cost == pytest.approx(reference.cost, rel=1e-9)
    assert plan.solve_s >= step.solve_s  # the step's time is charged to the plan


def test_a_cold_guess_is_solved_in_full(catching_arm, catching_rti, catching_fatrop_warm, monkeypatch):
    """From the arm held still (far from feasible: the cup 0.4 m off the ball) the real-time
    iteration is not even tried, though it is a re-plan: the full solve, fatrop-warm's plan."""
    x0 = np.concatenate([catching_arm.q_start, np.zeros(7)])
    guess = held_still_guess(x0, None, 0.8, catching_rti.config.N)

    def never(*args):
        raise AssertionError("the real-time iteration was tried on a cold guess")

    monkeypatch.setattr(catching_rti.rti, "iterate", never)
    cold = catching_rti.solve(catching_arm.q_start, np.zeros(7), P_MEET, V_BALL, 0.8, warm=guess, real_time=True)
    reference = catching_fatrop_warm.solve(catching_arm.q_start, np.zeros(7), P_MEET, V_BALL, 0.8, warm=guess)
    assert cold.success and not cold.status.startswith("real-time")
    assert np.abs(cold.q - reference.q).max() < 1e-12


def test_bad_settings_are_refused_with_a_reason(catching_arm):
    with pytest.raises(ValueError, match="max_steps"):
        SpaceFixedTimeMPC(
            catching_arm.chain, catching_arm.boxes, replace(SpaceMPCConfig(), rti_max_steps=0), backend="rti"
        )


def test_a_step_that_cannot_be_evaluated_is_a_reason_not_a_traceback(catching_rti, replan):
    """A guess with NaN in it (``solve`` never hands one over: it starts such a problem from
    the arm held still) makes CasADi refuse the QP's bounds: the step says so in words and is
    not accepted, so the full solve would take over."""
    q, qdot, p_meet, T, shifted = replan
    p = ocp_parameters(np.concatenate([q, qdot]), p_meet, V_BALL, T)
    broken = shifted.copy()
    broken[3] = np.nan
    step = catching_rti.rti.iterate(broken, p)
    assert not step.accepted and "could not be evaluated" in step.reason and "LBX" in step.reason


def test_a_solve_that_is_no_re_plan_is_solved_to_the_ocps_tolerance(catching_rti, catching_fatrop_warm, replan):
    """The same nearly feasible guess outside the receding horizon (a scan's candidate, the
    bound: ``real_time`` left False) gets no real-time iteration: fatrop-warm's plan, the cup
    on the ball to 1e-6 m."""
    q, qdot, p_meet, T, shifted = replan
    plan = catching_rti.solve(q, qdot, p_meet, V_BALL, T, warm=shifted)
    reference = catching_fatrop_warm.solve(q, qdot, p_meet, V_BALL, T, warm=shifted)
    assert plan.success and not plan.status.startswith("real-time") and plan.terminal_error <= 1e-6
    assert np.abs(plan.q - reference.q).max() < 1e-12


def test_the_qps_looser_residual_steps_to_nearly_the_tight_step(catching_arm, catching_rti, replan):
    """HPIPM stopped at ``rti_qp_residual`` (1e-5, two interior-point iterations fewer) lands
    where it does at its own 1e-8: both steps accepted, the cost within 2e-5 of the tight
    step's (which is itself 4e-5 above the full solve's; at 1e-2 the step is 1.5e-2 dearer),
    the cup as close to p(T); and the residual reaches HPIPM (the steps differ)."""
    q, qdot, p_meet, T, shifted = replan
    tight_config = replace(catching_rti.config, rti_qp_residual=1e-8)
    tight = SpaceFixedTimeMPC(catching_arm.chain, catching_arm.boxes, tight_config, backend="rti")
    p = ocp_parameters(np.concatenate([q, qdot]), p_meet, V_BALL, T)
    loose_step, tight_step = catching_rti.rti.iterate(shifted, p), tight.rti.iterate(shifted, p)
    assert catching_rti.config.rti_qp_residual == 1e-5
    assert loose_step.accepted and tight_step.accepted and loose_step.steps == tight_step.steps
    assert loose_step.cost == pytest.approx(tight_step.cost, rel=2e-5)
    assert loose_step.violation <= tight_step.violation + 1e-5
    assert np.abs(loose_step.w - tight_step.w).max() > 1e-9


def test_a_qp_residual_outside_zero_to_one_is_refused(catching_arm):
    for residual in (0.0, 1.0):
        with pytest.raises(ValueError, match="qp_residual"):
            config = replace(SpaceMPCConfig(), rti_qp_residual=residual)
            SpaceFixedTimeMPC(catching_arm.chain, catching_arm.boxes, config, backend="rti")


def test_the_step_bench_compares_each_residual_with_the_tightest():
    """``space_bench.rti_step_times`` on one throw's re-plans: the tightest residual is its own
    reference (cost 0 apart), 1e-5 stays within 1e-4 of it with as many plans accepted, and
    1e-2 (the QP stopped far off) shows dearer plans."""
    from lesson_lib.mpc.space_bench import format_rti_step_times, rti_step_times

    times = rti_step_times(n_throws=1, seed=0, residuals=(1e-8, 1e-5, 1e-2), passes=1)
    tight, loose, far = times["rows"]
    assert times["problems"] >= 3 and np.all(tight["cost_rel"] == 0.0)
    assert np.abs(loose["cost_rel"]).max() < 1e-4 and loose["accepted"] == tight["accepted"]
    assert far["cost_rel"].max() > 1e-3
    assert np.all(tight["cpu_ms"] > 0) and "residual 1e-05" in format_rti_step_times(times)
