"""The catching MPC and the arm that follows it (lesson 11): the cup on the crossing
and moving with the ball there, at rest at the end of the braking phase, every limit held;
the controller plays the braking phase after the crossing; the judge's contact speed is the
one before the impact; and how the judge names the ways a ball gets away."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from lesson_lib.core.scenarios import DEMO_THROW, START_POSE
from lesson_lib.loop.config import LoopConfig, with_policy
from lesson_lib.mpc.catching import CatchingMPC
from lesson_lib.mpc.config import MPCConfig
from lesson_lib.mpc.fixed_time import FixedTimeMPC
from lesson_lib.world.catch_judge import CatchConfig, CatchJudge

X0 = np.concatenate([START_POSE, np.zeros(3)])
TARGET = np.array([0.0, 1.5746])  # the demo throw's crossing
V_BALL = np.array([-4.0, 5.0 - 9.81])  # the ball's in-plane velocity there (m/s)
T = 0.85  # s to go after the write-up's 0.15 s of watching


def cup_velocity(arm, x: np.ndarray) -> np.ndarray:
    return arm.jacobian(x[:3]) @ x[3:]


def within_limits(arm, X: np.ndarray, U: np.ndarray, tol: float = 1e-6) -> bool:
    q, qdot = X[1:, :3], X[1:, 3:]
    return bool(
        np.all(q >= arm.q_lower - tol)
        and np.all(q <= arm.q_upper + tol)
        and np.all(np.abs(qdot) <= arm.qdot_max + tol)
        and np.all(np.abs(U) <= arm.qddot_max + tol)
    )


@pytest.fixture(scope="module")
def goal(arm):
    return arm.ik_nearest(TARGET).q


@pytest.mark.parametrize("backend", ["fatrop", "ipopt"])
def test_the_cup_meets_the_ball_moving_with_it_then_stops(arm, goal, backend):
    plan = CatchingMPC(arm, MPCConfig(), backend).solve(X0, TARGET, T, V_BALL, q_goal=goal)
    assert plan.success, plan.status
    assert plan.terminal_error < 1e-5
    after = plan.after
    assert after is not None and after.T == pytest.approx(MPCConfig().catch_brake_time_s)
    np.testing.assert_allclose(after.X[0], plan.X[-1])  # braking starts where the crossing is
    np.testing.assert_allclose(after.X[-1, 3:], 0.0, atol=1e-9)  # and ends at rest
    assert within_limits(arm, plan.X, plan.U) and within_limits(arm, after.X, after.U)
    # the interception MPC's cup is nearly at rest at the crossing; the catching MPC's moves
    # with the ball, as far as the limits let it (not all the way: this ball is at 6.3 m/s)
    plain = FixedTimeMPC(arm, MPCConfig(), backend).solve(X0, TARGET, T, q_goal=goal)
    mismatch_plain = np.linalg.norm(cup_velocity(arm, plain.X[-1]) - V_BALL)
    mismatch = np.linalg.norm(cup_velocity(arm, plan.X[-1]) - V_BALL)
    assert mismatch < mismatch_plain - 1.0, (mismatch, mismatch_plain)


def test_a_heavier_matching_weight_matches_more_closely(arm, goal):
    light = CatchingMPC(arm, MPCConfig(catch_matching_weight=0.3), "ipopt").solve(X0, TARGET, T, V_BALL, q_goal=goal)
    heavy = CatchingMPC(arm, MPCConfig(catch_matching_weight=30.0), "ipopt").solve(X0, TARGET, T, V_BALL, q_goal=goal)
    assert light.success and heavy.success
    m_light = np.linalg.norm(cup_velocity(arm, light.X[-1]) - V_BALL)
    m_heavy = np.linalg.norm(cup_velocity(arm, heavy.X[-1]) - V_BALL)
    assert m_heavy < m_light - 0.5, (m_heavy, m_light)


def test_the_constraint_matches_exactly_when_the_arm_can(arm, goal):
    """A slow ball (1 m/s across x, 0.5 m/s down): the hard equality holds to the solver's
    tolerance."""
    slow = np.array([-1.0, -0.5])
    plan = CatchingMPC(arm, MPCConfig(), "ipopt", matching="constraint").solve(X0, TARGET, T, slow, q_goal=goal)
    assert plan.success, plan.status
    np.testing.assert_allclose(cup_velocity(arm, plan.X[-1]), slow, atol=1e-6)
    np.testing.assert_allclose(plan.after.X[-1, 3:], 0.0, atol=1e-9)


def test_the_constraint_fails_where_the_limits_forbid_it(arm, goal):
    """The demo ball's 6.3 m/s cannot be matched and then braked within the joint limits:
    the equality makes the problem infeasible, and the solve says so."""
    plan = CatchingMPC(arm, MPCConfig(), "ipopt", matching="constraint").solve(X0, TARGET, T, V_BALL, q_goal=goal)
    assert not plan.success


def test_bad_problem_data_gives_a_failed_plan_that_says_why(arm):
    plan = CatchingMPC(arm, MPCConfig(), "fatrop").solve(X0, TARGET, T, np.array([np.nan, 0.0]))
    assert not plan.success and "invalid problem data" in plan.status
    with pytest.raises(ValueError, match="matching must be one of"):
        CatchingMPC(arm, MPCConfig(), "fatrop", matching="exact")


def test_the_arm_brakes_after_the_crossing_and_the_ball_is_caught():
    """The demo throw, caught: the cup crosses moving closer to the ball's velocity than the
    interception's does (which, nearly at rest, even moves up while the ball falls), follows
    the braking phase, and is at rest by the end of it."""
    from lesson_lib.loop import InterceptionLoop

    early = with_policy(LoopConfig(catching=CatchConfig()), "early")
    with InterceptionLoop(config=early) as loop:
        ep = loop.run(DEMO_THROW, seed=0)
        arm = loop.arm
    with InterceptionLoop(config=replace(early, catching=CatchConfig("off"))) as loop:
        off = loop.run(DEMO_THROW, seed=0)
    t = np.array(ep.t)
    k = int(np.argmin(np.abs(t - ep.crossing.t)))
    v_ball = ((np.array(ep.ball[k + 1]) - np.array(ep.ball[k - 1])) / (t[k + 1] - t[k - 1]))[[0, 2]]
    mismatch = np.linalg.norm(arm.jacobian(ep.q[k]) @ ep.qdot[k] - v_ball)
    mismatch_off = np.linalg.norm(arm.jacobian(off.q[k]) @ off.qdot[k] - v_ball)
    assert mismatch < mismatch_off - 1.0, (mismatch, mismatch_off)
    assert t[-1] >= ep.crossing.t + MPCConfig().catch_brake_time_s  # the episode outlasts the braking
    assert np.all(np.abs(ep.qdot[-1]) < 0.05), ep.qdot[-1]
    assert np.linalg.norm(ep.qdot[k]) > 1.0  # and it was moving at the crossing
    assert ep.catch.catch == "caught"


def _watched(judge: CatchJudge, steps: list[tuple[np.ndarray, bool, np.ndarray]]) -> None:
    """Feed the judge steps of (ball relative to the opening, touching, relative velocity),
    the cup at the origin, unturned; judging starts at the first step."""
    for i, (r, touching, v) in enumerate(steps):
        rel = judge.track(v, np.zeros(3))
        judge.start(i / 240, 0.0, touching)
        judge.watch(i / 240, r, np.zeros(3), 0.0, touching, rel)


def test_the_contact_speed_is_the_one_before_the_impact():
    judge = CatchJudge()
    inside = np.array([0.0, -0.05, 0.0])
    _watched(
        judge,
        [
            (inside, False, np.array([3.0, -2.0, -4.0])),  # flying in: 5 m/s in the plane
            (inside, True, np.array([0.1, 0.1, 0.2])),  # the simulator has already resolved the impact
            (inside, True, np.zeros(3)),
        ],
    )
    verdict = judge.judge()
    assert verdict.contact_speed_mps == pytest.approx(5.0)
    assert verdict.catch == "caught" and verdict.final_speed_mps == 0.0


@pytest.mark.parametrize(
    "exit_velocity, expected",
    [
        (np.array([0.2, 1.0, 0.1]), "bounced_out"),  # out through the opening, across the plane
        (np.array([2.0, 0.3, -1.0]), "thrown_out_while_braking"),  # carried out within the plane
    ],
)
def test_the_judge_tells_how_a_ball_got_away(exit_velocity, expected):
    judge = CatchJudge()
    inside, outside = np.array([0.0, -0.05, 0.0]), np.array([0.0, 0.02, 0.0])
    _watched(judge, [(inside, True, np.zeros(3)), (outside, False, exit_velocity)])
    assert judge.judge().catch == expected


def test_a_ball_still_rolling_in_the_cup_is_loose_not_caught():
    judge = CatchJudge()
    inside = np.array([0.0, -0.05, 0.0])
    _watched(judge, [(inside, True, np.zeros(3)), (inside, True, np.array([0.3, 0.0, 0.0]))])
    assert judge.judge().catch == "loose"


def test_cli_catches_prints_the_three_ways_on_the_same_throws(tmp_path):
    import json
    import subprocess
    import sys

    out = tmp_path / "rows.json"
    proc = subprocess.run(
        [sys.executable, "-m", "lesson_lib", "catches", "--n", "6", "--seed", "1", "--quiet", "--json", str(out)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("| matching ") == 3
    rows = json.loads(out.read_text())
    assert [r["label"].split(" (")[0] for r in rows] == [
        "matching off",
        "matching as a cost",
        "matching as a constraint",
    ]
    for r in rows:
        assert r["caught"] <= r["attempted"] <= 6 and r["intercepted"] <= r["attempted"]
        assert r["caught"] == r["catches"].get("caught", 0)
