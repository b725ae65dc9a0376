"""The catcher (lesson 11): the arm with a cup on its flange is the same arm,
PyBullet reads the cup's contact parameters from the URDF, and those parameters do what the
URDF's comment says: a ball thrown straight in stays in, one aimed at the rim bounces off."""

from __future__ import annotations

import numpy as np
import pytest

from lesson_lib.core.ballistics import BallState
from lesson_lib.core.robot import CATCHER_URDF, load_arm, urdf_path
from lesson_lib.core.scenarios import START_POSE
from lesson_lib.world.catch_judge import CATCHES, CatchConfig
from lesson_lib.world.sim import World, pb

INNER_HALF_WIDTH = 0.10  # m, inside the lip
DEPTH = 0.15  # m, the back plate behind the plane


@pytest.fixture(scope="module")
def catcher_arm():
    return load_arm(urdf_path(CATCHER_URDF))


def test_the_catcher_arm_is_the_course_arm(arm, catcher_arm):
    assert catcher_arm == arm  # link lengths, base, plane and limits (the URDF path aside)


def test_pybullet_reads_the_contact_parameters(catcher_arm):
    with World(catcher_arm, catching=True) as world:
        c = world.client
        cup = pb.getNumJoints(world.robot, physicsClientId=c) - 1
        cup_info = pb.getDynamicsInfo(world.robot, cup, physicsClientId=c)
        ball_info = pb.getDynamicsInfo(world.ball, -1, physicsClientId=c)
    # friction, restitution, rolling and spinning friction
    assert (cup_info[1], cup_info[5], cup_info[6], cup_info[7]) == pytest.approx((0.8, 0.1, 0.05, 0.05))
    assert (ball_info[1], ball_info[5], ball_info[6], ball_info[7]) == pytest.approx((0.6, 0.75, 0.05, 0.05))


def throw_into_cup(arm, speed: float, offset_xz: tuple[float, float]) -> np.ndarray:
    """The arm held at the start pose; a ball thrown along -y from 0.3 m in front of the
    opening so that it reaches the plane at ``offset_xz`` from the opening's centre at
    ``speed``; returns the ball's position relative to the opening 0.8 s later."""
    with World(arm, catching=True) as world:
        q = np.array(START_POSE)
        world.reset(q, BallState(np.array([0.0, 5.0, 1.0]), np.zeros(3)))
        opening = world.ee_position()
        T = 0.3 / speed
        p0 = opening + np.array([offset_xz[0], 0.3, offset_xz[1]])
        v0 = np.array([0.0, -speed, 0.5 * 9.81 * T])  # so that gravity brings it back to the height in T
        pb.resetBasePositionAndOrientation(world.ball, p0.tolist(), [0, 0, 0, 1], physicsClientId=world.client)
        pb.resetBaseVelocity(world.ball, v0.tolist(), [0, 0, 0], physicsClientId=world.client)
        for _ in range(int(round((T + 0.8) * 240))):
            world.command(np.zeros(3))  # the joints hold still
            world.step()
        return world.ball_position() - opening


def inside(rel: np.ndarray) -> bool:
    """Inside the cup held at the start pose, whose square is turned by q1 + q2 in the plane."""
    angle = START_POSE[1] + START_POSE[2]
    c, s = np.cos(angle), np.sin(angle)
    u, w = c * rel[0] + s * rel[2], -s * rel[0] + c * rel[2]
    return bool(-DEPTH < rel[1] < 0.0 and abs(u) < INNER_HALF_WIDTH and abs(w) < INNER_HALF_WIDTH)


@pytest.mark.parametrize("speed", [3.0, 5.0])
@pytest.mark.parametrize("offset", [(0.0, 0.0), (0.06, 0.0), (0.0, 0.06), (0.0, -0.06), (-0.04, 0.04)])
def test_a_ball_thrown_straight_in_stays_in(catcher_arm, speed, offset):
    rel = throw_into_cup(catcher_arm, speed, offset)
    assert inside(rel), rel


@pytest.mark.parametrize("speed", [3.0, 5.0])
def test_a_ball_aimed_at_the_rim_bounces_off(catcher_arm, speed):
    angle = START_POSE[1] + START_POSE[2]  # the lip's middle, 0.105 m out along the cup's own axis
    rel = throw_into_cup(catcher_arm, speed, (0.105 * np.cos(angle), 0.105 * np.sin(angle)))
    assert not inside(rel) and rel[1] > 0.0, rel  # back out in front of the plane


def test_without_catching_the_ball_flies_through(catcher_arm):
    """The interception's world: collisions off, the ball passes the cup as if it were not there."""
    with World(catcher_arm) as world:
        world.reset(np.array(START_POSE), BallState(np.array([0.0, 5.0, 1.0]), np.zeros(3)))
        opening = world.ee_position()
        pb.resetBasePositionAndOrientation(
            world.ball, (opening + [0.0, 0.3, 0.0]).tolist(), [0, 0, 0, 1], physicsClientId=world.client
        )
        pb.resetBaseVelocity(world.ball, [0.0, -3.0, 0.0], [0, 0, 0], physicsClientId=world.client)
        for _ in range(60):
            world.command(np.zeros(3))
            world.step()
        assert world.ball_position()[1] - opening[1] < -0.3


def test_a_catching_episode_measures_the_miss_as_ever_and_judges_the_catch():
    """The demo throw with the catcher and the interception's own MPC (``CatchConfig("off")``):
    the ball's flight to the crossing is the world's without contact (the miss is measured on
    the ball's twin), the miss within a few micrometres of it (the cup's 0.3 kg on the flange
    changes the tracking that little), and the judge, from the simulator, saw the ball hit
    the cup at several m/s in the plane: the arm met it nearly at rest."""
    from dataclasses import replace

    from lesson_lib.core.scenarios import DEMO_THROW
    from lesson_lib.loop import InterceptionLoop
    from lesson_lib.loop.config import LoopConfig, with_policy

    early = with_policy(LoopConfig(), "early")
    with InterceptionLoop(config=early) as loop:
        plain = loop.run(DEMO_THROW, seed=0)
    with InterceptionLoop(config=replace(early, catching=CatchConfig("off"))) as loop:
        caught = loop.run(DEMO_THROW, seed=0)
    assert caught.outcome == plain.outcome and caught.miss_m == pytest.approx(plain.miss_m, abs=2e-5)
    assert caught.crossing.t == pytest.approx(plain.crossing.t, abs=1e-9)
    np.testing.assert_allclose(caught.crossing.ball, plain.crossing.ball, atol=1e-9)
    record = caught.to_record()
    assert record.catch in CATCHES and record.catch_contact_speed_mps > 4.0  # the ball's 6.3 m/s, less a little
    assert plain.to_record().catch is None and plain.to_record().catch_contact_speed_mps is None
    assert caught.t[-1] >= caught.crossing.t + 0.5  # the episode ran on for the judge


def test_a_second_throw_is_judged_as_if_it_were_the_first():
    """World.reset refreshes the contacts PyBullet reports: the last throw's ball, left
    lying in the cup, must not count as a contact at t = 0 of the next (it once did, and
    the judge started watching at the throw's start, saw no catch and called it rim)."""
    from lesson_lib.core.scenarios import DEMO_THROW
    from lesson_lib.loop import InterceptionLoop
    from lesson_lib.loop.config import LoopConfig, with_policy

    config = with_policy(LoopConfig(catching=CatchConfig()), "early")
    with InterceptionLoop(config=config) as loop:
        first = loop.run(DEMO_THROW, seed=0)
        again = loop.run(DEMO_THROW, seed=0)
    assert first.catch.catch == "caught"
    assert again.catch == first.catch and again.miss_m == first.miss_m


def test_the_judge_sees_inside_the_rotated_cup():
    from lesson_lib.world.catch_judge import inside_cup

    opening = np.array([0.5, 0.0, 1.5])
    assert inside_cup(opening + [0.0, -0.05, 0.0], opening, 0.7)
    assert not inside_cup(opening + [0.0, 0.01, 0.0], opening, 0.7)  # in front of the opening
    assert not inside_cup(opening + [0.0, -0.16, 0.0], opening, 0.7)  # behind the back plate
    corner = opening + np.array([0.09, -0.05, 0.09])  # inside the square when it is not turned
    assert inside_cup(corner, opening, 0.0) and not inside_cup(corner, opening, np.pi / 4)


def speed_after_landing(arm, rolling: float, after_s: float) -> float:
    """A ball thrown into the held cup at 5 m/s across the plane and 1 m/s within it, with
    the cup's and the ball's rolling and spinning friction set to ``rolling``: its speed
    ``after_s`` after it reaches the plane."""
    with World(arm, catching=True) as world:
        world.reset(np.array(START_POSE), BallState(np.array([0.0, 5.0, 1.0]), np.zeros(3)))
        c = world.client
        cup = pb.getNumJoints(world.robot, physicsClientId=c) - 1
        for body, link in ((world.robot, cup), (world.ball, -1)):
            pb.changeDynamics(body, link, rollingFriction=rolling, spinningFriction=rolling, physicsClientId=c)
        T = 0.3 / 5.0
        p0 = world.ee_position() + np.array([0.05, 0.3, 0.0])
        pb.resetBasePositionAndOrientation(world.ball, p0.tolist(), [0, 0, 0, 1], physicsClientId=c)
        pb.resetBaseVelocity(world.ball, [1.0, -5.0, 0.5 * 9.81 * T], [0, 0, 0], physicsClientId=c)
        for _ in range(int(round((T + after_s) * 240))):
            world.command(np.zeros(3))
            world.step()
        return float(np.linalg.norm(world.ball_velocity()))


def test_the_foams_rolling_friction_brings_the_ball_to_rest(catcher_arm):
    """Why the cup and the ball have rolling friction: with the URDF's 0.05 a ball that
    landed in the cup is at rest 0.65 s later; with none it still rolls along the wall at
    0.2 m/s then (it stops only in the corner, 0.15 s later)."""
    assert speed_after_landing(catcher_arm, 0.05, 0.65) < 0.02
    assert speed_after_landing(catcher_arm, 0.0, 0.65) > 0.1
