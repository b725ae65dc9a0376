"""The fixed-time MPC: the plan meets its constraints; warm starts help; failures are clean."""

from __future__ import annotations

import numpy as np
import pytest

from lesson_lib.mpc import BACKENDS, FixedTimeMPC, FreeTimeMPC, MPCConfig, double_integrator_step, shifted_guess

X0 = np.array([0.0, 1.2, -1.8, 0.0, 0.0, 0.0])
TARGET = np.array([1.2, 1.4])


@pytest.fixture(scope="module")
def mpc(arm):
    return FixedTimeMPC(arm)


@pytest.fixture(scope="module")
def plan(arm, mpc):
    result = mpc.solve(X0, TARGET, 0.8, q_goal=arm.ik_nearest(TARGET).q)
    assert result.success, result.status
    return result


def test_plan_reaches_the_target_in_time(arm, plan):
    np.testing.assert_allclose(arm.fk(plan.X[-1, :3]), TARGET, atol=1e-6)
    np.testing.assert_allclose(plan.X[0], X0, atol=1e-9)
    assert plan.T == 0.8 and plan.U.shape == (20, 3) and plan.X.shape == (21, 6)


def test_plan_follows_the_double_integrator(plan):
    for k in range(plan.N):
        q, qdot = double_integrator_step(plan.X[k, :3], plan.X[k, 3:], plan.U[k], plan.dt)
        np.testing.assert_allclose(plan.X[k + 1], np.concatenate([q, qdot]), atol=1e-8)


def test_plan_respects_the_boxes(arm, plan):
    tol = 1e-6
    assert np.all(plan.X[:, :3] >= arm.q_lower - tol) and np.all(plan.X[:, :3] <= arm.q_upper + tol)
    assert np.all(np.abs(plan.X[:, 3:]) <= arm.qdot_max + tol)
    assert np.all(np.abs(plan.U) <= arm.qddot_max + tol)


def test_cost_is_the_writeups(plan):
    W = np.diag([0.01, 1.0, 1.0])
    expected = sum(u @ W @ u for u in plan.U) + 10 * plan.X[-1, 3:] @ plan.X[-1, 3:]
    assert plan.cost == pytest.approx(expected, rel=1e-9)


def test_slider_is_cheap(arm):
    """With W = diag(0.01, 1, 1) the slider does more of the work than with equal weights."""
    cheap = FixedTimeMPC(arm).solve(X0, TARGET, 0.8, q_goal=arm.ik_nearest(TARGET).q)
    equal = FixedTimeMPC(arm, MPCConfig(W=(1.0, 1.0, 1.0))).solve(X0, TARGET, 0.8, q_goal=arm.ik_nearest(TARGET).q)
    assert cheap.success and equal.success
    assert abs(cheap.X[-1, 0]) > abs(equal.X[-1, 0]) + 0.05


def test_state_at_interpolates_exactly(plan):
    np.testing.assert_allclose(plan.state_at(plan.node_times), plan.X, atol=1e-9)
    mid = plan.state_at(0.5 * plan.dt)
    q, qdot = double_integrator_step(plan.X[0, :3], plan.X[0, 3:], plan.U[0], 0.5 * plan.dt)
    np.testing.assert_allclose(mid, np.concatenate([q, qdot]), atol=1e-12)
    np.testing.assert_allclose(plan.state_at(plan.T + 1.0), plan.X[-1])


def test_warm_start_needs_fewer_iterations(arm, mpc, plan):
    elapsed = 0.05
    x_now = plan.state_at(elapsed)
    warm = mpc.solve(
        x_now, TARGET + 0.01, plan.T - elapsed, warm_start=shifted_guess(plan, elapsed, x_now, plan.T - elapsed)
    )
    cold = mpc.solve(x_now, TARGET + 0.01, plan.T - elapsed)
    assert warm.success and cold.success
    assert warm.iterations < cold.iterations


def test_unreachable_target_fails_within_the_caps(arm):
    capped = FixedTimeMPC(arm, MPCConfig(max_iter=30))
    result = capped.solve(X0, np.array([0.0, 3.5]), 0.5)
    assert not result.success
    assert result.iterations <= 30


@pytest.mark.parametrize("backend", sorted(BACKENDS))
def test_every_backend_refuses_a_plan_after_its_time_cap(arm, backend):
    """A cap of 1 us is always exceeded: the plan is refused, and IPOPT, which has a time
    option of its own, stops at its first check instead of running on."""
    capped = FixedTimeMPC(arm, MPCConfig(max_time_s=1e-6), backend)
    result = capped.solve(X0, TARGET, 0.8, q_goal=arm.ik_nearest(TARGET).q)
    assert not result.success and "time cap" in result.status, result.status
    if BACKENDS[backend].plugin == "ipopt":
        assert result.iterations <= 1


@pytest.mark.parametrize("backend", ["sqp-qrqp", "ipopt"])
def test_the_time_cap_counts_cpu_time_not_the_wall_clock(arm, backend, monkeypatch):
    """A solve the operating system sets aside for a second (here: a wall clock that jumps
    by 1 s at every reading) is not refused by a 0.25 s cap: the cap counts the solving
    thread's CPU time, so a loaded machine does not change a campaign's records.  The
    wall time is still what the solve reports."""
    import itertools
    import time

    mpc = FixedTimeMPC(arm, MPCConfig(), backend)
    q_goal = arm.ik_nearest(TARGET).q
    mpc.solve(X0, TARGET, 0.8, q_goal=q_goal)  # built and warmed before the clock is bent
    ticks, real = itertools.count(), time.perf_counter
    monkeypatch.setattr(time, "perf_counter", lambda: real() + next(ticks))
    result = mpc.solve(X0, TARGET, 0.8, q_goal=q_goal)
    assert result.success, result.status
    assert result.solve_time_s >= 1.0
    assert BACKENDS["ipopt"].options(MPCConfig())["ipopt"]["max_cpu_time"] == MPCConfig().max_time_s


def test_a_plan_is_not_overwritten_by_the_next_solve(arm, mpc):
    """The solver's output buffers are reused; each result must own its arrays."""
    first = mpc.solve(X0, TARGET, 0.8, q_goal=arm.ik_nearest(TARGET).q)
    kept = {name: getattr(first, name).copy() for name in ("w", "lam_g", "lam_x")}
    other = mpc.solve(X0, TARGET - 0.3, 0.6, q_goal=arm.ik_nearest(TARGET - 0.3).q)
    assert other.success and not np.allclose(other.w, kept["w"])
    for name, value in kept.items():
        np.testing.assert_array_equal(getattr(first, name), value, err_msg=name)


def test_invalid_data_gives_a_failed_result(mpc):
    x0_inf = X0.copy()
    x0_inf[3] = np.inf
    for args in [(X0, np.array([np.nan, 1.0]), 0.5), (X0, TARGET, -1.0), (x0_inf, TARGET, 0.5)]:
        result = mpc.solve(*args)
        assert not result.success and "invalid problem data" in result.status


def test_unknown_backend_is_a_clear_error(arm):
    with pytest.raises(ValueError, match="unknown MPC back-end"):
        FixedTimeMPC(arm, backend="nope")
    assert "ipopt" in BACKENDS


def test_free_time_mpc_handles_an_in_plane_throw(arm):
    # a ball flying in the arm's plane: y = 0 always, x from 3 towards the arm, z a parabola
    coeffs = [3.0, -3.0, 0.0, 0.0, 1.0, 3.0, -9.81]
    free = FreeTimeMPC(arm)
    out = free.solve(X0, coeffs, T_guess=0.6, q_goal=arm.ik_nearest(np.array([1.2, 1.04])).q)
    assert out.result.success, out.result.status
    T = out.T
    ball_xz = np.array([3.0 - 3.0 * T, 1.0 + 3.0 * T - 0.5 * 9.81 * T**2])
    np.testing.assert_allclose(arm.fk(out.result.X[-1, :3]), ball_xz, atol=1e-5)


def test_free_time_mpc_in_plane_leaves_the_plane_equality_out(arm):
    """A ball in the plane whose fitted y is noise: y = 4 mm + 0.03 t never reaches 0 ahead,
    so with the plane equality the solve fails; with in_plane=True it meets the ball in x
    and z, at the T the exact in-plane ball (y = 0) gives."""
    noisy = [3.0, -3.0, 0.004, 0.03, 1.0, 3.0, -9.81]
    exact = [3.0, -3.0, 0.0, 0.0, 1.0, 3.0, -9.81]
    free = FreeTimeMPC(arm)
    q_goal = arm.ik_nearest(np.array([1.2, 1.04])).q
    pinned = free.solve(X0, noisy, T_guess=0.6, q_goal=q_goal)
    assert not pinned.result.success
    met = free.solve(X0, noisy, T_guess=0.6, q_goal=q_goal, in_plane=True)
    assert met.result.success, met.result.status
    T = met.T
    np.testing.assert_allclose(arm.fk(met.result.X[-1, :3]), [3.0 - 3.0 * T, 1.0 + 3.0 * T - 4.905 * T**2], atol=1e-6)
    assert T == pytest.approx(free.solve(X0, exact, T_guess=0.6, q_goal=q_goal).T, abs=1e-6)
    assert free._nlps[False].n_g - free._nlps[True].n_g == 1


def test_duals_of_another_problem_are_not_used_as_a_warm_start(arm):
    """The in-plane free-time NLP has as many constraints as the fixed-time one, but one
    variable more: a fixed-time plan passed as ``previous`` to a back-end that warm-starts
    its duals must have them dropped, not copied into buffers of another size."""
    fixed = FixedTimeMPC(arm, backend="sqp-rti").solve(X0, np.array([1.2, 1.04]), 0.6)
    free = FreeTimeMPC(arm, backend="sqp-rti")
    assert fixed.lam_g.shape == (free._build(in_plane=True).n_g,)  # the case the shapes meet
    out = free.solve(X0, [3.0, -3.0, 0.004, 0.03, 1.0, 3.0, -9.81], 0.6, in_plane=True, previous=fixed)
    assert out.result.iterations >= 1


def test_free_time_mpc_warm_starts_and_checks_its_terminal_error(arm):
    """A warm start from its own solution converges sooner, to the same T; a solve stopped
    before it reaches the ball records how far from it the end effector ends."""
    coeffs = [3.0, -3.0, 0.0, 0.0, 1.0, 3.0, -9.81]
    free = FreeTimeMPC(arm)
    cold = free.solve(X0, coeffs, T_guess=0.6, q_goal=arm.ik_nearest(np.array([1.2, 1.04])).q)
    assert cold.result.success and cold.result.terminal_error < 1e-6
    warm = free.solve(X0, coeffs, T_guess=cold.T, warm_start=cold.result.w[:-1], previous=cold.result)
    assert warm.result.success and warm.T == pytest.approx(cold.T, abs=1e-6)
    assert warm.result.iterations < cold.result.iterations
    capped = FreeTimeMPC(arm, MPCConfig(max_iter=2))
    short = capped.solve(X0, coeffs, T_guess=0.6, q_goal=arm.ik_nearest(np.array([1.2, 1.04])).q)
    assert not short.result.success and short.result.terminal_error > 1e-5


@pytest.mark.parametrize("backend", ["sqp-qrqp", "opti-ipopt"])
def test_a_solves_wall_time_leaves_out_the_cpu_clocks_reading(arm, backend, monkeypatch):
    """Reading the thread's CPU time is a system call, at which a loaded machine may set the
    process aside for milliseconds; the solve's reported wall time starts after it and ends
    before the closing one, so such a wait (here a 0.2 s sleep in each reading) is not
    charged to the solver."""
    import time

    mpc = FixedTimeMPC(arm, MPCConfig(), backend)
    q_goal = arm.ik_nearest(TARGET).q
    mpc.solve(X0, TARGET, 0.8, q_goal=q_goal)  # built and warmed first
    real = time.thread_time

    def slow_cpu_clock() -> float:
        time.sleep(0.2)
        return real()

    monkeypatch.setattr(time, "thread_time", slow_cpu_clock)
    result = mpc.solve(X0, TARGET, 0.8, q_goal=q_goal)
    assert result.success, result.status
    assert result.solve_time_s < 0.15
