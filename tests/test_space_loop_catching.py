"""Catching in space (lesson 12): the cup meets the ball moving with a fraction of its
velocity (velocity matching), the arm brakes to rest with every joint stopping together
(within its limits, the cup and the links above the table), and a throw the fourth
session's arm left ``loose`` in the cup is caught."""

from __future__ import annotations

import dataclasses

import numpy as np
import pybullet as pb
import pytest

from lesson_lib.campaign.space_campaign import throw_seed
from lesson_lib.control.space_follow import braking_reference, braking_time
from lesson_lib.core.panda import PANDA_BASE_POSITION, PANDA_THROWS, panda_chain, panda_cup_urdf
from lesson_lib.loop.space_config import SpaceLoopConfig
from lesson_lib.loop.space_loop import SpaceLoop
from lesson_lib.mpc.space_arm import panda_model
from lesson_lib.mpc.space_config import SpaceMPCConfig
from lesson_lib.mpc.space_feasibility import all_knowing_check
from lesson_lib.mpc.space_meeting import BallisticFlight
from lesson_lib.mpc.space_mpc import SpaceFixedTimeMPC
from lesson_lib.mpc.space_ocp import CUP_BACK_CORNERS, LINK_HEIGHT_LINKS, link_height_function, stop_pose

CONFIG = SpaceMPCConfig()
# the OCP of the fourth session: no velocity matching, no upright stop
NO_MATCHING = dataclasses.replace(CONFIG, match_weight=0.0, upright_weight=0.0)
LOOSE_BEFORE = 111  # PANDA_THROWS seed 0: 'loose' in the fourth session (0.25 m/s in the cup at the end)


@pytest.fixture(scope="module")
def arm():
    return panda_model()


@pytest.fixture(scope="module")
def meeting(arm):
    """The all-knowing meeting of throw 0 (seed 0) from the start pose: (p, v_ball, T)."""
    throw = PANDA_THROWS.throw(0, 0)
    mpc = SpaceFixedTimeMPC(arm.chain, arm.boxes, CONFIG, backend="fatrop")
    check = all_knowing_check(mpc, arm, throw.p, throw.v)
    assert check.feasible
    T, flight = check.choice.t_meet, BallisticFlight(np.asarray(throw.p), np.asarray(throw.v))
    return flight.position(T), flight.velocity(T), T


def cup_velocity(arm, plan) -> np.ndarray:
    """J(q_N) qdot_N from the chain's own Jacobian (its first three rows)."""
    return arm.chain.jacobian(plan.q[-1])[:3] @ plan.qdot[-1]


def test_the_cup_meets_the_ball_moving_with_it(arm, meeting):
    """With velocity matching the cup's velocity at T, evaluated afresh by the chain's
    Jacobian, is within 5 cm/s of alpha v_ball when the weight is large and alpha small (the
    target within the joints' reach: 0.1 of 6.4 m/s); without it the cup arrives nearly at
    rest, 0.3 m/s or more off the target; the default weight takes the impact speed
    |v_ball - v_cup| down by at least 1 m/s."""
    p, v, T = meeting
    q0, rest = arm.q_start, np.zeros(7)
    strong = dataclasses.replace(CONFIG, match_fraction=0.1, match_weight=50.0)
    matched = SpaceFixedTimeMPC(arm.chain, arm.boxes, strong, backend="fatrop").solve(q0, rest, p, v, T)
    unmatched = SpaceFixedTimeMPC(arm.chain, arm.boxes, NO_MATCHING, backend="fatrop").solve(q0, rest, p, v, T)
    default = SpaceFixedTimeMPC(arm.chain, arm.boxes, CONFIG, backend="fatrop").solve(q0, rest, p, v, T)
    assert matched.success and unmatched.success and default.success
    assert np.linalg.norm(cup_velocity(arm, matched) - 0.1 * v) < 0.05
    assert np.linalg.norm(cup_velocity(arm, unmatched) - 0.1 * v) > 0.3
    impact = [np.linalg.norm(v - cup_velocity(arm, plan)) for plan in (unmatched, default)]
    assert impact[1] < impact[0] - 1.0


def test_the_plan_can_stop_within_the_limits_above_the_table(arm, meeting):
    """The meeting plan ends with |qdot_Ni| <= a_i s_b and its stop pose q_N + qdot_N s_b / 2
    inside the joints' boxes, the cup's opening, its back plate's corners and the links above
    their heights (evaluated by the chain, not the OCP); the velocity bound is active on a
    joint (the matching asks for more than the braking allows)."""
    p, v, T = meeting
    plan = SpaceFixedTimeMPC(arm.chain, arm.boxes, CONFIG, backend="fatrop").solve(arm.q_start, np.zeros(7), p, v, T)
    b, eps = arm.boxes, 1e-6
    v_stop = np.minimum(b.qdot_max, b.qddot_max * CONFIG.brake_s)
    assert plan.success and np.all(np.abs(plan.qdot[-1]) <= v_stop + eps)
    assert np.abs(plan.qdot[-1]).max() > 0.5
    q_stop = np.asarray(stop_pose(np.concatenate([plan.q[-1], plan.qdot[-1]]), 7, CONFIG.brake_s)).reshape(-1)
    assert np.all(q_stop >= b.q_min - eps) and np.all(q_stop <= b.q_max + eps)
    pose = arm.chain.pose(q_stop)
    corners = [pose[2, 3] + pose[2, :3] @ np.array(c) for c in CUP_BACK_CORNERS]
    assert pose[2, 3] >= CONFIG.cup_min_height_m - eps and min(corners) >= CONFIG.cup_back_min_height_m - eps
    links = [panda_chain(name).position(q_stop[: panda_chain(name).dof])[2] for name in LINK_HEIGHT_LINKS]
    assert min(links) >= CONFIG.link_min_height_m - eps


def test_the_joints_brake_together_along_their_velocity():
    """Uniform braking from qdot_N: every joint at rest at the same s_b, each velocity a
    positive multiple of qdot_N on the way (the direction kept), the stop at q_N + qdot_N s_b
    / 2, the deceleration within a_i; a joint too fast to stop in s_b at its limit stretches
    the stop for all (never beyond a_i)."""
    a = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
    q_N, qdot_N = np.zeros(7), np.array([1.0, -2.0, 0.5, 0.0, 2.5, -1.0, 0.2])
    for s in (0.05, 0.15, 0.25):
        ref = braking_reference(q_N, qdot_N, a, s, 0.3)
        assert np.allclose(ref.qdot, qdot_N * (1 - s / 0.3), atol=1e-12)
        assert np.all(np.abs(ref.qddot) <= a + 1e-12)
    end = braking_reference(q_N, qdot_N, a, 0.3, 0.3)
    assert np.allclose(end.q, qdot_N * 0.15, atol=1e-12) and np.all(end.qdot == 0.0)
    assert np.allclose(braking_reference(q_N, qdot_N, a, 1.0, 0.3).q, end.q, atol=1e-12)
    fast = np.array([0.0, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # joint 2 needs 0.4 s at 7.5 rad/s^2
    assert braking_time(fast, a, 0.3) == pytest.approx(0.4)
    assert np.abs(braking_reference(q_N, fast, a, 0.1, 0.3).qddot).max() == pytest.approx(7.5)


def test_the_link_heights_are_pybullets():
    """The elbow's, wrist's and flange's origin heights from the chain's product of transforms
    equal PyBullet's link frames (getLinkState's state[4], single precision: 1e-6 m) at random
    joint vectors inside the boxes."""
    heights = link_height_function(panda_chain())
    client = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(str(panda_cup_urdf()), list(PANDA_BASE_POSITION), useFixedBase=True, physicsClientId=client)
        count = pb.getNumJoints(body, physicsClientId=client)
        infos = [pb.getJointInfo(body, j, physicsClientId=client) for j in range(count)]
        links = {info[12].decode(): info[0] for info in infos}
        moving = [info[0] for info in infos if info[2] == pb.JOINT_REVOLUTE]
        boxes = panda_model().boxes
        rng = np.random.default_rng(3)
        for _ in range(20):
            q = rng.uniform(boxes.q_min, boxes.q_max)
            for j, value in zip(moving, q, strict=True):
                pb.resetJointState(body, j, value, physicsClientId=client)
            states = [pb.getLinkState(body, links[name], 0, 1, physicsClientId=client) for name in LINK_HEIGHT_LINKS]
            truth = [state[4][2] for state in states]
            assert np.allclose(np.asarray(heights(q)).reshape(-1), truth, atol=1e-6)
    finally:
        pb.disconnect(client)


def test_a_raised_link_height_keeps_every_link_above_it(arm, meeting):
    """With the links' least height raised to 3 mm over the lowest a link gets in the plan
    (the elbow, wrist or flange), the new plan keeps every link at every node after the first
    above it (here it turns to another null-space motion, 6 mm over the old lowest)."""
    p, v, T = meeting
    heights = link_height_function(arm.chain)
    plan = SpaceFixedTimeMPC(arm.chain, arm.boxes, CONFIG, backend="fatrop").solve(arm.q_start, np.zeros(7), p, v, T)
    lowest = min(float(heights(q).full().min()) for q in plan.q[1:])
    raised = dataclasses.replace(CONFIG, link_min_height_m=lowest + 3e-3)
    high = SpaceFixedTimeMPC(arm.chain, arm.boxes, raised, backend="fatrop").solve(arm.q_start, np.zeros(7), p, v, T)
    assert high.success
    low_now = min(float(heights(q).full().min()) for q in high.q[1:])
    assert low_now >= lowest + 3e-3 - 1e-6


def test_a_throw_left_loose_by_the_fourth_sessions_arm_is_caught():
    """Throw 111 of PANDA_THROWS (seed 0): the fourth session's arm (no matching, each joint
    braking on its own at its limit, only the cup kept above the table) met it and stopped
    with the cup tilted, the ball still rolling on the back plate 0.5 s after the
    meeting (``loose``, 0.25 m/s); now it is caught, and no link touches the table."""
    throw = PANDA_THROWS.throw(0, LOOSE_BEFORE)
    with SpaceLoop(SpaceLoopConfig(catching=True)) as loop:
        ep = loop.run(throw, throw_seed(0, LOOSE_BEFORE), LOOSE_BEFORE, bound=False)
    assert ep.outcome.value == "intercepted" and ep.catch.catch == "caught"
    assert ep.catch.final_speed_mps < 0.01 and ep.arm_in_table_steps == 0
