"""The loop's hot path computes in plain floats where NumPy on 3-vectors cost more than the
arithmetic: each of those paths gives the NumPy formula's numbers to the bit (the golden test
checks the loop as a whole; these say which piece broke).  Speed itself is measured by
``bench``, never here."""

from __future__ import annotations

import numpy as np
import pytest

from lesson_lib.core import dynamics
from lesson_lib.core.ballistics import AirDrag, BallState
from lesson_lib.core.dynamics import Reference, reachable_boxes
from lesson_lib.estimation.kalman import KalmanEstimator
from lesson_lib.mpc.plans import MPCResult
from lesson_lib.world.motors import TorqueController
from lesson_lib.world.sim import World, pb


def test_reachable_boxes_in_floats_are_the_arrays_numbers(arm, rng, monkeypatch):
    """Few horizons are stepped in plain floats; many as arrays: the same boxes, bit for bit."""
    cases = []
    for _ in range(300):
        q = rng.uniform(arm.q_lower, arm.q_upper)
        qdot = rng.uniform(-arm.qdot_max, arm.qdot_max) * rng.integers(0, 2)  # at rest, or moving
        cases.append((q, qdot, rng.uniform(0.02, 2.5, size=rng.integers(1, dynamics.FEW_HORIZONS + 1))))
    in_floats = [reachable_boxes(arm, q, qdot, T, 20) for q, qdot, T in cases]
    monkeypatch.setattr(dynamics, "FEW_HORIZONS", 0)  # every call as arrays
    for (q, qdot, T), boxes in zip(cases, in_floats, strict=True):
        np.testing.assert_array_equal(boxes, reachable_boxes(arm, q, qdot, T, 20))


def _plan(rng: np.random.Generator, N: int = 20) -> MPCResult:
    X, U = rng.normal(size=(N + 1, 6)), rng.normal(size=(N, 3))
    return MPCResult(True, "", X, U, 0.7, 5, 0.0, "test", np.zeros(1), np.zeros(1), np.zeros(1))


def test_plan_queries_in_floats_are_the_models_numbers(rng):
    """position_list and reference_at give q_k + qdot_k tau + u_k tau^2 / 2, qdot_k + u_k tau
    and u_k, as ``state_at`` (NumPy) does, exactly, inside the horizon and clamped outside it."""
    plan = _plan(rng)
    for t in np.concatenate([rng.uniform(-0.1, 0.8, 200), [0.0, plan.dt, 0.7]]):
        x = plan.state_at(t)
        assert plan.position_list(float(t)) == x[:3].tolist()
        np.testing.assert_array_equal(plan.position_at(float(t)), x[:3])
        q, qdot, u = plan.reference_at(float(t))
        np.testing.assert_array_equal(np.concatenate([q, qdot]), x)
        np.testing.assert_array_equal(u, plan.control_at(t))


@pytest.mark.parametrize("feedforward", [True, False])
def test_torque_command_in_floats_is_the_formula(arm, world, rng, feedforward):
    """tau = ID(q, qdot, qddot_r + Kp e + Kd e') (or M0 (Kp e + Kd e')), clipped to the
    efforts, and whether any was clipped: the NumPy formula's numbers exactly."""
    servo = TorqueController(arm, world.inverse_dynamics, feedforward=feedforward)
    saturated = 0
    for _ in range(200):
        q, qdot = rng.uniform(arm.q_lower, arm.q_upper), rng.normal(0, 0.5, 3)
        scale = rng.choice([0.01, 1.0])  # small errors within the efforts, large ones beyond
        ref = Reference(
            q + rng.normal(0, 0.3 * scale, 3), qdot + rng.normal(0, 2.0 * scale, 3), rng.normal(0, 20.0 * scale, 3)
        )
        e, e_dot = ref.q - q, ref.qdot - qdot
        if feedforward:
            tau = world.inverse_dynamics(q, qdot, ref.qddot + servo.Kp * e + servo.Kd * e_dot)
        else:
            tau = servo.M0 * (servo.Kp * e + servo.Kd * e_dot)
        sent = servo.command(ref, q, qdot)
        np.testing.assert_array_equal(sent.tau, np.minimum(np.maximum(tau, -servo.effort), servo.effort))
        assert sent.saturated == bool((np.abs(tau) > servo.effort).any())
        saturated += sent.saturated
    assert 0 < saturated < 200  # both branches of the clip were exercised


def test_kalman_update_drops_what_it_dropped():
    """A non-finite, overflowing or malformed observation is dropped and counted; the rest are kept."""
    kf = KalmanEstimator()
    bad = [np.array([np.nan, 0.0, 0.0]), np.array([0.0, np.inf, 0.0]), np.array([1e308, 1e308, 0.0]), np.zeros(2)]
    for k, p in enumerate(bad):
        assert kf.update(0.01 * k, p) is False
    assert kf.update(float("nan"), np.zeros(3)) is False
    assert kf.update(0.1, [1.0, 2.0, 3.0]) is True
    assert (kf.n_dropped, kf.n_observations) == (5, 1)


def test_a_drag_world_pushes_where_the_ball_is(arm):
    """The drag force acts at the ball's position; the world reuses the position the loop read
    after the last step (and only that).  Reading it or not before a step gives the same
    flight and spin, to the bit; and ``physics_s`` counts the time inside PyBullet's step, step by step."""
    throw = BallState(np.array([3.0, 2.5, 1.0]), np.array([-4.0, -2.0, 5.0]))
    flights = []
    for read_first in (True, False):
        with World(arm, forces=[AirDrag()]) as world:
            world.reset(np.zeros(3), throw)
            before = world.physics_s
            flight = []
            for k in range(100):
                if read_first and k % 2 == 0:  # a step with, then one without a read before it
                    world.ball_position()
                world.step()
                # a force off the ball's centre would spin it
                _, spin = pb.getBaseVelocity(world.ball, physicsClientId=world.client)
                _, turn = pb.getBasePositionAndOrientation(world.ball, physicsClientId=world.client)
                flight.append(np.concatenate([world.ball_state().p, world.ball_state().v, spin, turn]))
            assert world.physics_s > before
        flights.append(np.array(flight))
    np.testing.assert_array_equal(flights[0], flights[1])
    with World(arm) as vacuum:  # and drag did push: the flight is not the vacuum's
        vacuum.reset(np.zeros(3), throw)
        for _ in range(100):
            vacuum.step()
        assert np.abs(vacuum.ball_state().p - flights[0][-1, :3]).max() > 1e-3


def test_within_bounds_is_the_stacked_comparison(arm, rng):
    """``within_bounds`` (one joint's array at a time) gives np.all((q >= lower) & (q <= upper),
    axis=-1) on the stacked joints, for a grid with NaN (out of the links' reach) and values
    exactly on a bound, per-joint bounds and per-row bounds alike; and so ik_grid's mask."""
    from lesson_lib.core.robot import within_bounds

    q = rng.uniform(arm.q_lower - 0.5, arm.q_upper + 0.5, size=(16, 101, 3))
    q[rng.random((16, 101, 3)) < 0.1] = np.nan
    q[0, :3] = arm.q_lower  # on the bounds: inside
    q[1, :3] = arm.q_upper
    with np.errstate(invalid="ignore"):
        stacked = np.all((q >= arm.q_lower) & (q <= arm.q_upper), axis=-1)
    np.testing.assert_array_equal(within_bounds(q.transpose(2, 0, 1), arm.q_lower, arm.q_upper), stacked)
    assert 0 < stacked.sum() < stacked.size
    boxes = rng.uniform(-1.0, 1.0, size=(16, 3, 2))
    boxes.sort(axis=2)
    with np.errstate(invalid="ignore"):
        stacked = np.all((q >= boxes[:, None, :, 0]) & (q <= boxes[:, None, :, 1]), axis=2)
    lower, upper = boxes[:, :, 0].T[:, :, None], boxes[:, :, 1].T[:, :, None]
    np.testing.assert_array_equal(within_bounds(q.transpose(2, 0, 1), lower, upper), stacked)
    targets = np.column_stack([rng.uniform(-2.5, 2.5, 16), rng.uniform(-0.5, 2.5, 16)])
    ik, ok = arm.ik_grid(targets, q[..., 0])
    with np.errstate(invalid="ignore"):
        np.testing.assert_array_equal(ok, np.all((ik >= arm.q_lower - 1e-9) & (ik <= arm.q_upper + 1e-9), axis=-1))
    assert 0 < ok.sum() < ok.size


def test_fit_position_at_one_time_is_the_arrays_numbers(rng):
    """A fit's position at one float time (the estimators' per-cycle queries, in plain floats)
    is its position computed as arrays, bit for bit, before, at and after the fit's times."""
    from lesson_lib.estimation.fit import TrajectoryFit

    for _ in range(300):
        fit = TrajectoryFit(rng.normal(size=2), rng.normal(size=2), rng.normal(size=3) * [1, 3, 10], 0.0, 5, 0.3)
        for t in [*rng.uniform(-1.0, 2.0, 5), 0.0, -0.0]:
            one = fit.position(float(t))
            assert one.shape == (3,)
            np.testing.assert_array_equal(one, fit.position(np.array([t]))[0])


def test_read_state_is_the_separate_reads(arm):
    """``World.read_state`` (the loop's one call per step) gives what ``joint_state``,
    ``ball_position`` and ``ee_position`` read, to the bit, along a moving arm and ball."""
    throw = BallState(np.array([3.0, 2.5, 1.0]), np.array([-4.0, -2.0, 5.0]))
    with World(arm) as world:
        world.reset(np.array([0.1, 0.4, -0.6]), throw, qdot=np.array([0.3, -1.0, 2.0]))
        for _ in range(50):
            world.command(np.array([0.5, -2.0, 3.0]))
            world.step()
            q, qdot, ball, ee = world.read_state()
            q_arr, qdot_arr = world.joint_state()
            np.testing.assert_array_equal(np.array(q), q_arr)
            np.testing.assert_array_equal(np.array(qdot), qdot_arr)
            np.testing.assert_array_equal(np.array(ball), world.ball_position())
            np.testing.assert_array_equal(np.array(ee), world.ee_position())
        assert np.abs(np.array(q) - [0.1, 0.4, -0.6]).max() > 0.1  # the arm did move


def test_clipped_deadbeat_is_numpys_clip(rng):
    """The velocity command in plain floats is np.clip((q_next - q) / dt, -v_max, v_max),
    bit for bit, inside the limits and clipped at both ends."""
    from lesson_lib.control.interceptor import clipped_deadbeat

    v_max = np.array([1.1, 2.2, 3.3])
    clipped = 0
    for _ in range(300):
        q = rng.normal(size=3)
        q_next = q + rng.normal(size=3) * rng.choice([1e-3, 1e-2])  # within the limits, or beyond
        dt = 1.0 / 240.0
        expected = np.clip((q_next - q) / dt, -v_max, v_max)
        got = clipped_deadbeat(q_next.tolist(), q.tolist(), dt, v_max.tolist())
        np.testing.assert_array_equal(np.array(got), expected)
        clipped += bool(np.any(np.abs(expected) == v_max))
    assert 0 < clipped < 300  # both branches were exercised


def _series(ep) -> list[np.ndarray]:
    return [np.asarray(getattr(ep, name), dtype=float) for name in ("t", "q", "qdot", "qdot_cmd", "tau", "ee", "ball")]


@pytest.mark.parametrize("feedforward", [True, False])
def test_the_torque_drive_in_floats_sends_what_the_hooked_servo_sends(arm, feedforward):
    """The torque drive goes from the plan to the motors in plain floats, unless
    ``servo.command`` is replaced (lesson 10 records the tracking error through it), when the
    reference travels as arrays: both give the same episode, every step's torque to the bit,
    and the hook was called once per step."""
    from dataclasses import replace

    from lesson_lib.core.scenarios import DEMO_THROW
    from lesson_lib.loop import InterceptionLoop
    from lesson_lib.loop.config import LoopConfig, real_world, with_policy
    from lesson_lib.world.motors import TorqueMotors

    config = real_world(with_policy(LoopConfig(), "early"), measured_latency=False)
    config = replace(config, motors=TorqueMotors(feedforward=feedforward))
    with InterceptionLoop(arm, config) as loop:
        in_floats = loop.run(DEMO_THROW, seed=3)
        calls, command = [], loop.drive.servo.command

        def hooked(ref, q, qdot):
            calls.append(ref)
            return command(ref, q, qdot)

        loop.drive.servo.command = hooked
        through_hook = loop.run(DEMO_THROW, seed=3)
    assert len(calls) == len(through_hook.tau) > 100 and isinstance(calls[0], Reference)
    assert in_floats.plans and in_floats.n_saturated_steps == through_hook.n_saturated_steps
    for a, b in zip(_series(in_floats), _series(through_hook), strict=True):
        np.testing.assert_array_equal(a, b)


def test_drag_in_floats_is_the_arrays_numbers(arm, rng):
    """The world pushes the ball with ``AirDrag``'s acceleration in plain floats; a force that
    gives only ``acceleration``, as an array from NumPy's -k sqrt(sum(v v)) v, is applied as
    its floats: the same numbers (to the bit) and the same flight."""
    from lesson_lib.core.ballistics import DRAG_K, drag_acceleration

    def numpy_drag(v):
        v = np.asarray(v, dtype=float)
        return (-DRAG_K * np.sqrt(np.sum(v * v))) * v

    for v in rng.normal(0.0, 8.0, size=(500, 3)):
        np.testing.assert_array_equal(drag_acceleration(v), numpy_drag(v))

    class ArrayDrag:  # a BallForce with no float path of its own
        def acceleration(self, v):
            return numpy_drag(v)

    throw = BallState(np.array([3.0, 2.5, 1.0]), np.array([-4.0, -2.0, 5.0]))
    flights = []
    for force in (AirDrag(), ArrayDrag()):
        with World(arm, forces=[force]) as world:
            world.reset(np.zeros(3), throw)
            flight = []
            for _ in range(150):
                world.step()
                state = world.ball_state()
                flight.append(np.concatenate([state.p, state.v]))
        flights.append(np.array(flight))
    np.testing.assert_array_equal(flights[0], flights[1])


@pytest.mark.parametrize(
    "throw",
    [
        BallState(np.array([3.8, 3.2, 1.0]), np.array([-4.0, -4.2, 4.6])),  # reached (or nearly)
        BallState(np.array([4.0, 3.0, 1.5]), np.array([-4.0, 2.0, 5.0])),  # never crosses: runs to t_max
        BallState(np.array([3.82, 2.12, 1.02]), np.array([-4.01, -3.92, 4.17])),  # skipped, not in time
    ],
)
def test_the_end_effector_read_late_is_the_one_read_each_step(arm, throw):
    """The loop reads each step's end effector one step late (PyBullet's link frame as the
    next step found it, without forward kinematics), and at once only where the ball crosses
    and when the throw ends: the episode is the one a fresh read after every step gives,
    every series and the true crossing to the bit; and a throw cut short by an error still
    has one end effector per step."""
    from lesson_lib.loop import InterceptionLoop
    from lesson_lib.loop.config import LoopConfig

    with InterceptionLoop(arm, LoopConfig()) as loop:
        late = loop.run(throw, seed=5)
        loop._record_late = loop._record  # the read after every step, with forward kinematics
        fresh = loop.run(throw, seed=5)
    assert len(late.ee) == len(late.t) > 100
    for a, b in zip(_series(late), _series(fresh), strict=True):
        np.testing.assert_array_equal(a, b)
    assert (late.crossing is None) == (fresh.crossing is None)
    if late.crossing is not None:
        np.testing.assert_array_equal(late.crossing.ee, fresh.crossing.ee)
        assert late.crossing.miss == fresh.crossing.miss
    assert late.to_record().ee_at_crossing == fresh.to_record().ee_at_crossing


def test_a_throw_cut_short_keeps_one_end_effector_per_step(arm):
    """An error mid-throw (here the controller's, at step 40) ends the throw with an end
    effector for every step written down, the last one the arm's pose then."""
    from lesson_lib.loop import InterceptionLoop
    from lesson_lib.loop.config import LoopConfig

    with InterceptionLoop(arm, LoopConfig()) as loop:
        step = loop.controller.step

        def failing(t, q, qdot):
            if loop.controller.step_index == 40:
                raise RuntimeError("a controller that breaks")
            step(t, q, qdot)

        loop.controller.step = failing
        ep = loop.run(BallState(np.array([3.8, 3.2, 1.0]), np.array([-4.0, -4.2, 4.6])), seed=5)
        assert ep.outcome.value == "error" and len(ep.t) == len(ep.ee) == 41
        np.testing.assert_array_equal(ep.ee[-1], loop.world.ee_position())


def test_a_velocity_target_held_is_not_sent_again_and_nothing_changes(arm, rng):
    """The velocity motors keep their target, so the world does not send one equal to what
    they hold: commands that repeat, change in one joint only, or come back to an old value
    move the arm exactly as sending every one of them to PyBullet does."""
    targets = []
    for _ in range(60):
        target = rng.normal(0.0, 1.0, 3).tolist()
        for _ in range(int(rng.integers(1, 4))):  # held for a few steps
            targets.append(list(target))
        target[int(rng.integers(0, 3))] += 0.5  # then one joint changes
        targets.append(target)
    paths = []
    for send_all in (False, True):
        with World(arm) as world:
            world.reset(np.array([0.1, 0.2, -0.3]), BallState(np.zeros(3), np.zeros(3)))
            path = []
            for target in targets:
                if send_all:
                    pb.setJointMotorControlArray(
                        world.robot,
                        world.joints,
                        pb.VELOCITY_CONTROL,
                        targetVelocities=target,
                        forces=world._max_forces,
                        physicsClientId=world.client,
                    )
                else:
                    world.command_floats(target)
                world.step()
                q, qdot, _, _ = world.read_state()
                path.append(q + qdot)
        paths.append(np.array(path))
    np.testing.assert_array_equal(paths[0], paths[1])
    assert np.abs(np.diff(paths[0][:, 3:], axis=0)).max() > 0.1  # the arm did follow the changes


def test_a_servo_whose_command_is_overridden_is_called(arm):
    """A subclass of the torque servo that overrides ``command`` is called by the drive, every
    step (the plain-float path is only for ``TorqueController.command`` itself)."""
    from lesson_lib.core.scenarios import DEMO_THROW
    from lesson_lib.loop import InterceptionLoop
    from lesson_lib.loop.config import LoopConfig
    from lesson_lib.world.motors import TorqueMotors

    calls = []

    class Counting(TorqueController):
        def command(self, ref, q, qdot):
            calls.append(ref)
            return super().command(ref, q, qdot)

    with InterceptionLoop(arm, LoopConfig(motors=TorqueMotors())) as loop:
        servo = loop.drive.servo
        loop.drive.servo = Counting(arm, servo.inverse_dynamics, q_nominal=np.array(LoopConfig().q_start))
        ep = loop.run(DEMO_THROW, seed=0)
    assert len(calls) == len(ep.tau) > 100
