"""The Panda loop's hot path: each fast path gives its slow meaning's answer, to the bit (the
fingerprint of whole episodes is the loop's check; these say which piece broke).  Speed is
measured by ``bench --arm panda``, never here."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest

from lesson_lib.control.space_flight import drag_steps
from lesson_lib.control.space_follow import PlanFollower, braking_reference
from lesson_lib.core.ballistics import PHYSICS_DT, BallState, step_with_drag
from lesson_lib.core.dynamics import Reference
from lesson_lib.core.panda import PANDA_LIMITS, PANDA_START_POSE, PANDA_THROWS
from lesson_lib.mpc.space_mpc import SpacePlan
from lesson_lib.mpc.space_ocp import pack
from lesson_lib.world.space_motors import PandaTorqueController
from lesson_lib.world.space_world import SpaceWorld

N, DOF = 20, 7


def _plan(rng: np.random.Generator, T: float = 0.62) -> SpacePlan:
    q, qdot, qddot = rng.normal(size=(N + 1, DOF)), rng.normal(size=(N + 1, DOF)), rng.normal(0, 5, (N, DOF))
    return SpacePlan(np.linspace(0.0, T, N + 1), q, qdot, qddot, True, "", "", 0.0, T)


def _times(plan: SpacePlan, rng: np.random.Generator) -> np.ndarray:
    """Times before, inside and after the plan, its nodes, T, and just either side of both."""
    nodes = plan.times
    edges = [0.0, plan.T, np.nextafter(plan.T, 0.0), np.nextafter(plan.T, 1.0), -1e-12, 0.3 * plan.T]
    return np.concatenate([rng.uniform(-0.1, plan.T + 0.1, 300), nodes, nodes + 1e-12, edges])


def test_plan_queries_at_many_times_are_reference_at_numbers(rng):
    """references_at (rows) and position_at give reference_at's (q, qdot, qddot) and q exactly."""
    plan = _plan(rng)
    t = _times(plan, rng)
    q, qdot, qddot = plan.references_at(t)
    for i, ti in enumerate(t):
        ref = plan.reference_at(float(ti))
        np.testing.assert_array_equal(q[i], ref[0])
        np.testing.assert_array_equal(qdot[i], ref[1])
        np.testing.assert_array_equal(qddot[i], ref[2])
        np.testing.assert_array_equal(plan.position_at(float(ti)), ref[0])


@pytest.mark.parametrize("elapsed", [0.0, 0.05, 0.4, 0.9])
def test_shifted_is_the_plan_sampled_at_the_new_nodes(rng, elapsed):
    """shifted(elapsed, q0, qdot0, T): the states reference_at gives at elapsed + the new
    nodes (the first replaced by (q0, qdot0)) and its accelerations at the intervals'
    middles, packed; to the bit (a warm start that moved would move the solves)."""
    plan = _plan(rng)
    q0, qdot0, T = rng.normal(size=DOF), rng.normal(size=DOF), 0.47
    t_nodes = elapsed + np.linspace(0.0, T, N + 1)
    X = np.array([np.concatenate(plan.reference_at(t)[:2]) for t in t_nodes])
    X[0] = np.concatenate([q0, qdot0])
    U = np.array([plan.reference_at(t + 0.5 * T / N)[2] for t in t_nodes[:-1]])
    np.testing.assert_array_equal(plan.shifted(elapsed, q0, qdot0, T), pack(X, U))


def test_the_followers_velocity_command_is_the_references(rng):
    """position(t) is reference(t).q (plan, braking after T, at rest after the stop, the hold),
    and the velocity command clip((reference(t + dt).q - q) / dt, -1.1 qdot_max, 1.1 qdot_max)."""
    dt = 1.0 / 240.0
    follower = PlanFollower(np.array(PANDA_START_POSE), PANDA_LIMITS.qdot_max, PANDA_LIMITS.qddot_max, dt, 0.3)
    v_max = 1.1 * np.asarray(PANDA_LIMITS.qdot_max)
    checked = 0
    for plan_kind in ("hold", "slow", "fast"):  # "fast": its end speeds need more than brake_s to stop
        if plan_kind == "hold":
            follower.hold(rng.normal(size=DOF))
        else:
            plan = _plan(rng)
            plan.qdot[-1] *= 1.0 if plan_kind == "slow" else 40.0
            follower.follow(plan, 0.25)
        for t in np.concatenate([rng.uniform(0.0, 2.5, 400), [0.25, 0.25 + 0.62, 0.25 + 0.62 + 0.3]]):
            q = rng.normal(size=DOF) * rng.choice([0.001, 1.0])
            ref = follower.reference(float(t))
            np.testing.assert_array_equal(follower.position(float(t)), ref.q)
            expected = np.clip((follower.reference(float(t) + dt).q - q) / dt, -v_max, v_max)
            np.testing.assert_array_equal(follower.velocity_command(float(t), q), expected)
            checked += 1
    t = 0.25 + plan.T + 0.1
    braking = braking_reference(plan.q[-1], plan.qdot[-1], follower.a_max, t - 0.25 - plan.T, 0.3)
    np.testing.assert_array_equal(follower.position(t), braking.q)
    assert checked > 1200


@pytest.fixture(scope="module")
def panda_world():
    world = SpaceWorld()
    yield world
    world.close()


def _set_joints(world: SpaceWorld, q: np.ndarray) -> None:
    for j, qj in zip(world.joints, q, strict=True):
        pb.resetJointState(world.robot, j, float(qj), 0.0, physicsClientId=world.client)


def test_the_table_test_asks_pybullet_only_when_a_link_may_be_near(panda_world, rng, monkeypatch):
    """arm_touches_table_at(q) is arm_touches_table() at every pose of random sweeps through
    the joints' boxes (in small steps, as the arm moves, and in jumps), in and out of the
    table and the floor; and it asked PyBullet at fewer than half of them."""
    world = panda_world
    world.reset(np.array(PANDA_START_POSE), PANDA_THROWS.throw(0, 0))
    queries = []
    closest = pb.getClosestPoints

    def counted(*args, **kwargs):
        queries.append(args)
        return closest(*args, **kwargs)

    monkeypatch.setattr(pb, "getClosestPoints", counted)
    lo, hi = np.array(PANDA_LIMITS.q_min), np.array(PANDA_LIMITS.q_max)
    q, answers, asked = np.array(PANDA_START_POSE), [], []
    # slowly down into the table (the shoulder bent, the elbow folded: test_space_world) and
    # back, then random sweeps
    bent = np.array([0.0, 0.8, 0.0, -2.5, 0.0, 2.0, 0.0])
    sweeps = [(bent, 300), (np.array(PANDA_START_POSE), 300)]
    for _ in range(24):
        target = np.array(PANDA_START_POSE) + rng.uniform(-1.0, 1.0, DOF) * rng.choice([0.3, 1.5])
        sweeps.append((np.clip(target, lo, hi), int(rng.choice([1, 40, 120]))))
    for target, steps in sweeps:
        for s in np.linspace(0.0, 1.0, steps + 1)[1:]:
            pose = q + s * (target - q)
            _set_joints(world, pose)
            before = len(queries)
            fast = world.arm_touches_table_at(pose)
            asked.append(len(queries) > before)
            assert fast == world.arm_touches_table(), pose
            answers.append(fast)
        q = target
    answers, asked = np.array(answers), np.array(asked)
    assert answers.any() and not answers.all(), "the sweeps must go both into the table and clear of it"
    assert asked[answers].all()  # a touch is always the exact test's
    assert asked[~answers].mean() < 0.5, asked[~answers].mean()  # clear of the table it mostly did not ask


def test_the_reach_bounds_every_links_motion(panda_world, rng):
    """_link_reach's promise: from q_a to q_b no point of link i moves further than
    sum_j |qb_j - qa_j| R_ji.  The points: each link's frame and the points of its collision
    shapes nearest to six far spheres around the arm (its extremes), carried in the link's
    frame from q_a to q_b."""
    world = panda_world
    lo, hi = np.array(PANDA_LIMITS.q_min), np.array(PANDA_LIMITS.q_max)
    c = world.client
    probe_shape = pb.createCollisionShape(pb.GEOM_SPHERE, radius=0.01, physicsClientId=c)
    probes = [
        pb.createMultiBody(0, probe_shape, -1, list(3.0 * sign * axis), physicsClientId=c)
        for axis in np.eye(3)
        for sign in (1.0, -1.0)
    ]
    links = range(1, world._reach.shape[1] + 1)

    def frames(q: np.ndarray) -> list[tuple]:
        _set_joints(world, q)
        return [pb.getLinkState(world.robot, i, computeForwardKinematics=True, physicsClientId=c)[4:6] for i in links]

    def surface(q: np.ndarray) -> list[list[tuple]]:
        """Each link's extreme points at q, in the link's own frame (the frame's origin too)."""
        out = []
        for i, (pos, orn) in zip(links, frames(q), strict=True):
            inverse = pb.invertTransform(pos, orn)
            points = [(0.0, 0.0, 0.0)]
            for probe in probes:
                for point in pb.getClosestPoints(world.robot, probe, 10.0, linkIndexA=i, physicsClientId=c):
                    points.append(pb.multiplyTransforms(*inverse, point[5], (0, 0, 0, 1))[0])
            out.append(points)
        return out

    worst, n_points = 0.0, 0
    try:
        for _ in range(150):
            qa = rng.uniform(lo, hi)
            qb = np.clip(qa + rng.normal(0, 0.2, DOF), lo, hi)
            bound = np.abs(qb - qa) @ world._reach
            local, at_a, at_b = surface(qa), frames(qa), frames(qb)
            for i, points in enumerate(local):
                for p in points:
                    a = np.array(pb.multiplyTransforms(*at_a[i], p, (0, 0, 0, 1))[0])
                    b = np.array(pb.multiplyTransforms(*at_b[i], p, (0, 0, 0, 1))[0])
                    moved = float(np.linalg.norm(b - a))
                    assert moved <= bound[i], (i, moved, bound[i])
                    worst = max(worst, moved / bound[i])
                    n_points += 1
    finally:
        for probe in probes:
            pb.removeBody(probe, physicsClientId=c)
    assert n_points > 150 * 7 * 5  # the links with shapes, each with its extremes
    assert worst > 0.5  # the bound is not vacuous: some point moves more than half of it


def test_the_cup_and_the_ghost_reads_are_the_full_reads(panda_world):
    """cup_position() is cup_pose()'s centre; without catching the ghost is the ball."""
    world = panda_world
    world.reset(np.array(PANDA_START_POSE), BallState(np.array([3.0, 0.2, 1.1]), np.array([-4.0, 0.0, 2.0])))
    world.command(np.full(DOF, 0.4))
    for _ in range(5):
        world.step()
        np.testing.assert_array_equal(world.cup_position(), world.cup_pose()[0])
        assert world.ghost is None
        np.testing.assert_array_equal(world.ghost_position(), world.ball_position())


def test_a_drag_flight_in_floats_is_step_with_drags(rng):
    """drag_steps gives the positions and velocities step_with_drag's NumPy steps give, to the
    bit, over whole flights (a DragFlight is 721 of them) from states slow and fast."""
    for _ in range(40):
        s0 = np.concatenate([rng.normal(0, 2, 3), rng.normal(0, 1, 3) * rng.choice([0.01, 1.0, 8.0])])
        k = float(rng.uniform(0.0, 0.1))
        P, V = drag_steps(s0, k, PHYSICS_DT, 721)
        p, v = s0[None, :3], s0[None, 3:]
        expected_P, expected_V = [p[0]], [v[0]]
        for _ in range(720):
            p, v = step_with_drag(p, v, PHYSICS_DT, k)
            expected_P.append(p[0])
            expected_V.append(v[0])
        np.testing.assert_array_equal(P, np.array(expected_P))
        np.testing.assert_array_equal(V, np.array(expected_V))


@pytest.mark.parametrize("feedforward", [True, False])
def test_the_panda_torques_in_floats_are_the_commands(panda_world, rng, feedforward):
    """torques(ref, q, qdot) gives command's clipped torques and its "any clipped", to the bit
    (with the world's inverse dynamics in floats and with the array one alone)."""
    world = panda_world
    q0 = np.array(PANDA_START_POSE)
    fast = PandaTorqueController(
        world.inverse_dynamics, q0, feedforward, inverse_dynamics_floats=world.inverse_dynamics_floats
    )
    arrays_only = PandaTorqueController(world.inverse_dynamics, q0, feedforward)
    lo, hi = np.array(PANDA_LIMITS.q_min), np.array(PANDA_LIMITS.q_max)
    saturated = 0
    for _ in range(300):
        q, qdot = rng.uniform(lo, hi), rng.normal(0, 1.0, DOF)
        scale = rng.choice([0.01, 1.0])  # small errors within the efforts, large ones beyond
        ref = Reference(
            q + rng.normal(0, 0.3 * scale, DOF), qdot + rng.normal(0, 2.0 * scale, DOF), rng.normal(0, 20 * scale, DOF)
        )
        sent = fast.command(ref, q, qdot)
        for servo in (fast, arrays_only):
            tau, clipped = servo.torques(ref, q, qdot)
            assert tau == sent.tau.tolist() and clipped == sent.saturated
        saturated += sent.saturated
    assert 0 < saturated < 300  # both branches of the clip were exercised


def test_the_cups_state_in_one_read_is_its_pose_and_velocity():
    """cup_state() is (cup_pose(), cup_velocity()) to the bit, in a catching world moving."""
    world = SpaceWorld(catching=True)
    try:
        world.reset(np.array(PANDA_START_POSE), BallState(np.array([3.0, 0.2, 1.1]), np.array([-4.0, 0.0, 2.0])))
        world.command(np.array([0.4, -0.3, 0.5, 0.2, -0.6, 0.3, 0.8]))
        for _ in range(5):
            world.step()
            centre, rotation, velocity = world.cup_state()
            pose = world.cup_pose()
            np.testing.assert_array_equal(centre, pose[0])
            np.testing.assert_array_equal(rotation, pose[1])
            np.testing.assert_array_equal(velocity, world.cup_velocity())
            assert np.linalg.norm(velocity) > 0.1
    finally:
        world.close()
