"""The PyBullet world: the arm, the ball, stepping, state reads and motor commands.
Lesson 06.

Two of PyBullet's defaults matter here (lesson 02 measures both):
* every body is damped (linear and angular damping 0.04); the ball's damping is set to zero
  so that it flies ballistically, as lesson 02 measures;
* the integrator is semi-implicit Euler at dt = 1/240 s, which ``ballistics`` models.
The ball's collisions are off, so it flies through the arm and the miss can be measured
(``catching`` turns them on, for the arm with a catcher).
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from time import perf_counter

import numpy as np

from lesson_lib.core.ballistics import GRAVITY, PHYSICS_DT, BallForce, BallState
from lesson_lib.core.robot import BALL_URDF, END_EFFECTOR_LINK, JOINT_NAMES, ArmModel, urdf_path
from lesson_lib.world.motors import MOTORS


@contextlib.contextmanager
def _quiet_stderr() -> Iterator[None]:
    """Silence file descriptor 2 (PyBullet prints its build banner from C, which
    ``sys.stderr`` redirection cannot catch).  Descriptor 2 itself, not
    ``sys.stderr.fileno()``: in a Jupyter kernel the latter is a copy of the terminal's."""
    fd = 2
    try:
        saved = os.dup(fd)
    except OSError:  # no real descriptor 2: nothing to silence
        yield
        return
    try:
        with open(os.devnull, "w") as devnull:
            sys.stderr.flush()
            os.dup2(devnull.fileno(), fd)
            yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


with _quiet_stderr():
    import pybullet as pb


Vector3 = tuple[float, float, float]  # a position or joint vector as PyBullet returns it


def _float_list(v: Sequence[float] | np.ndarray) -> list[float]:
    """A vector as the list of floats PyBullet takes: a list or tuple of Python floats as it
    is (a list of the same floats), anything else through NumPy."""
    if type(v) is list or type(v) is tuple:
        return list(v)
    return np.asarray(v, dtype=float).tolist()


IDEAL_MOTOR_FORCE = 500.0  # the write-up's velocity motors: N (slider) or N m, never reached


def _acceleration_floats(force: BallForce) -> Callable[[Sequence[float]], Sequence[float]]:
    """A force's acceleration as three floats: its own ``acceleration_floats`` (``AirDrag``'s),
    else its ``acceleration`` made plain floats."""
    floats = getattr(force, "acceleration_floats", None)
    if floats is not None:
        return floats
    return lambda v: np.asarray(force.acceleration(v), dtype=float).tolist()


class World:
    """One PyBullet DIRECT simulation with the arm and the ball."""

    def __init__(
        self,
        arm: ArmModel,
        dt: float = PHYSICS_DT,
        max_force: float = IDEAL_MOTOR_FORCE,
        forces: Sequence[BallForce] = (),
        motors: str = "velocity",
        catching: bool = False,
    ):
        """``forces``: what pushes the ball besides gravity (``BallForce``: ``AirDrag()``, say),
        each acceleration at the velocity at the start of a step applied as the force m a
        before it (none: vacuum, the write-up's world).  ``motors``: ``"velocity"`` (the write-up's ideal servos,
        ``command``) or ``"torque"`` (the motors give the torques of ``apply_torques``, and
        nothing else moves the joints).  ``catching``: the ball collides (with the catcher of
        ``robot.CATCHER_URDF``, the only part of the arm with collision shapes) instead of
        flying through the arm."""
        if motors not in MOTORS:
            raise ValueError(f"World motors = {motors!r}; choose one of {', '.join(MOTORS)}")
        self.arm, self.dt, self.max_force, self.motors = arm, dt, max_force, motors
        self.forces = tuple(forces)
        with _quiet_stderr():
            self.client = pb.connect(pb.DIRECT)
        c = self.client
        pb.setGravity(*GRAVITY, physicsClientId=c)
        pb.setTimeStep(dt, physicsClientId=c)
        self.robot = pb.loadURDF(str(arm.urdf), useFixedBase=True, physicsClientId=c)
        names = {
            pb.getJointInfo(self.robot, j, physicsClientId=c)[1].decode(): j
            for j in range(pb.getNumJoints(self.robot, physicsClientId=c))
        }
        links = {
            pb.getJointInfo(self.robot, j, physicsClientId=c)[12].decode(): j
            for j in range(pb.getNumJoints(self.robot, physicsClientId=c))
        }
        self.joints = [names[n] for n in JOINT_NAMES]
        self.ee_link = links[END_EFFECTOR_LINK]
        for j in range(-1, pb.getNumJoints(self.robot, physicsClientId=c)):
            pb.changeDynamics(self.robot, j, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0, physicsClientId=c)
        self.ball = pb.loadURDF(str(urdf_path(BALL_URDF)), basePosition=[0, 5, 1], physicsClientId=c)
        pb.changeDynamics(self.ball, -1, linearDamping=0.0, angularDamping=0.0, physicsClientId=c)
        if not catching:  # the miss is measured, so the ball flies through the end effector
            pb.setCollisionFilterGroupMask(self.ball, -1, 0, 0, physicsClientId=c)
        self.catching = catching
        self.ghost: int | None = None
        if catching:  # a twin that never collides: the flight the ball would have had, for the miss
            self.ghost = pb.loadURDF(str(urdf_path(BALL_URDF)), basePosition=[0, 5, 1], physicsClientId=c)
            pb.changeDynamics(self.ghost, -1, linearDamping=0.0, angularDamping=0.0, physicsClientId=c)
            pb.setCollisionFilterGroupMask(self.ghost, -1, 0, 0, physicsClientId=c)
        self.ball_mass = float(pb.getDynamicsInfo(self.ball, -1, physicsClientId=c)[0])
        self._prepare_stepping(max_force)

    def _prepare_stepping(self, max_force: float) -> None:
        """What ``step``, ``reset`` and ``command`` keep between calls, for any arm's world
        (``SpaceWorld`` builds its bodies its own way and then calls this too): set once the
        robot, its joints, the ball (and its ghost) and the forces are in place."""
        accelerations = [_acceleration_floats(f) for f in self.forces]
        self._acceleration = accelerations[0] if accelerations else None  # the first force's (the others' added)
        self._more_accelerations = accelerations[1:]
        # the ball, and its twin that collides with nothing in a catching world
        self._balls = (self.ball,) if self.ghost is None else (self.ball, self.ghost)
        self._max_forces = [float(max_force)] * len(self.joints)  # the velocity motors' forces, sent with each target
        self._velocity_target: list[float] | None = None  # what the velocity motors hold (None: not known)
        self._positions: dict[int, tuple[float, float, float]] = {}  # bodies' positions read since the last step
        self.physics_s = 0.0  # wall-clock seconds spent inside PyBullet's stepSimulation (for ``bench``)
        self.time = 0.0
        self.steps = 0

    # --------------------------------------------------------------- set-up
    def reset(self, q: np.ndarray, ball: BallState, qdot: np.ndarray | None = None) -> None:
        """Put the arm at q (at rest unless qdot is given) and the ball at its state; t = 0."""
        qdot = np.zeros(3) if qdot is None else qdot
        c = self.client
        for j, qj, vj in zip(self.joints, q, qdot, strict=False):
            pb.resetJointState(self.robot, j, float(qj), float(vj), physicsClientId=c)
        for body in self._balls:
            pb.resetBasePositionAndOrientation(body, ball.p.tolist(), [0, 0, 0, 1], physicsClientId=c)
            pb.resetBaseVelocity(body, ball.v.tolist(), [0, 0, 0], physicsClientId=c)
        self._velocity_target = None  # send the first command whatever it is
        if self.motors == "torque":  # PyBullet's velocity motors hold every joint unless switched off
            pb.setJointMotorControlArray(
                self.robot, self.joints, pb.VELOCITY_CONTROL, forces=[0.0] * len(self.joints), physicsClientId=c
            )
            self.apply_torques(np.zeros(len(self.joints)))
        else:
            self.command(qdot)
        if self.catching:  # the contacts PyBullet reports are the last step's: refresh them for the new state
            pb.performCollisionDetection(physicsClientId=c)
        self._positions = {}
        self.time, self.steps = 0.0, 0

    # --------------------------------------------------------------- stepping
    def step(self) -> None:
        c = self.client
        if self.forces:  # F = m a, from the velocity at the start of the step
            m = self.ball_mass
            for body in self._balls:
                v = pb.getBaseVelocity(body, physicsClientId=c)[0]
                ax, ay, az = self._acceleration(v)
                for more in self._more_accelerations:  # a sum, element by element (as NumPy's a + b)
                    bx, by, bz = more(v)
                    ax, ay, az = ax + bx, ay + by, az + bz
                force = [m * ax, m * ay, m * az]  # m a, element by element (as NumPy's m * a)
                position = self._positions.get(body) or pb.getBasePositionAndOrientation(body, physicsClientId=c)[0]
                pb.applyExternalForce(body, -1, force, position, pb.WORLD_FRAME, physicsClientId=c)
        start = perf_counter()
        pb.stepSimulation(physicsClientId=c)
        self.physics_s += perf_counter() - start
        self._positions = {}  # what was read before this step is no longer the state
        self.steps += 1
        self.time = self.steps * self.dt

    # --------------------------------------------------------------- reads
    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions and velocities (q, qdot) as the simulator has them."""
        states = pb.getJointStates(self.robot, self.joints, physicsClientId=self.client)  # one read for all joints
        if len(states) == 3:  # the planar arm (slider, shoulder, elbow): unpacked, the hot path's cheapest read
            (q0, v0, *_), (q1, v1, *_), (q2, v2, *_) = states
            return np.array((q0, q1, q2)), np.array((v0, v1, v2))
        return np.array([s[0] for s in states]), np.array([s[1] for s in states])  # any other arm (the Panda's 7)

    def read_state(self, late_ee: bool = False) -> tuple[Vector3, Vector3, Vector3, Vector3]:
        """(q, qdot, ball position, end-effector position) as the simulator has them now, as
        plain tuples of floats, for the planar arm's three joints: ``joint_state``,
        ``ball_position`` and ``ee_position`` in three PyBullet calls, in that order, without
        an array each (the loop reads them after every physics step).  ``late_ee``: the end
        effector as it was one step ago instead, the link frame the last step started from
        (PyBullet's, kept without forward kinematics: half the cost of the read, and to the
        bit the end effector ``read_state`` gave before that step)."""
        c = self.client
        (q0, v0, *_), (q1, v1, *_), (q2, v2, *_) = pb.getJointStates(self.robot, self.joints, physicsClientId=c)
        ball = self._positions[self.ball] = pb.getBasePositionAndOrientation(self.ball, physicsClientId=c)[0]
        ee = pb.getLinkState(self.robot, self.ee_link, computeForwardKinematics=not late_ee, physicsClientId=c)[4]
        return (q0, q1, q2), (v0, v1, v2), ball, ee

    def ee_floats(self, late: bool = False) -> Vector3:
        """The end effector's position now as PyBullet's tuple (``late``: one step ago, as in
        ``read_state``)."""
        c = self.client
        return pb.getLinkState(self.robot, self.ee_link, computeForwardKinematics=not late, physicsClientId=c)[4]

    def ball_state(self) -> BallState:
        """The ball's true state (the controller never sees this; observations do)."""
        p, _ = pb.getBasePositionAndOrientation(self.ball, physicsClientId=self.client)
        v, _ = pb.getBaseVelocity(self.ball, physicsClientId=self.client)
        return BallState(np.array(p), np.array(v))

    def ball_position(self) -> np.ndarray:
        """The ball's true position (a cheaper ``ball_state().p``)."""
        return np.array(self._position(self.ball))

    def ghost_position(self) -> np.ndarray:
        """Where the ball would be had it touched nothing (catching worlds; else the ball)."""
        return np.array(self._position(self.ball if self.ghost is None else self.ghost))

    def _position(self, body: int) -> tuple[float, float, float]:
        """A body's position as PyBullet has it now, noted for ``step``: the next step's force
        acts there, and one read per step is enough (the loop reads the ball after each)."""
        position = self._positions[body] = pb.getBasePositionAndOrientation(body, physicsClientId=self.client)[0]
        return position

    def ball_velocity(self) -> np.ndarray:
        """The ball's true velocity (m/s)."""
        return np.array(pb.getBaseVelocity(self.ball, physicsClientId=self.client)[0])

    def ee_velocity(self) -> np.ndarray:
        """World velocity of the end-effector link frame (m/s), by the simulator."""
        state = pb.getLinkState(
            self.robot,
            self.ee_link,
            computeLinkVelocity=True,
            computeForwardKinematics=True,
            physicsClientId=self.client,
        )
        return np.array(state[6])

    def ball_touches_arm(self) -> bool:
        """Whether the ball is in contact with the arm (its catcher) after the last step."""
        return bool(pb.getContactPoints(self.ball, self.robot, physicsClientId=self.client))

    def ee_position(self) -> np.ndarray:
        """World position of the end-effector link frame, by the simulator's kinematics."""
        state = pb.getLinkState(self.robot, self.ee_link, computeForwardKinematics=True, physicsClientId=self.client)
        return np.array(state[4])

    # --------------------------------------------------------------- motors
    def command(self, qdot_target: np.ndarray) -> None:
        """Velocity control: each joint motor drives its velocity to qdot_target during the
        next step (within ``max_force``), so the joint moves by qdot_target dt."""
        self.command_floats(np.asarray(qdot_target, dtype=float).tolist())

    def command_floats(self, qdot_target: list[float]) -> None:
        """``command`` for a target already in plain floats (the loop's per-step call).  The
        motors keep their target from step to step, so a target equal to the one they hold
        is not sent again (a held pose asks for the same velocities step after step)."""
        if qdot_target == self._velocity_target:
            return
        self._velocity_target = list(qdot_target)
        pb.setJointMotorControlArray(
            self.robot,
            self.joints,
            pb.VELOCITY_CONTROL,
            targetVelocities=qdot_target,
            forces=self._max_forces,
            physicsClientId=self.client,
        )

    def apply_torques(self, tau: np.ndarray) -> None:
        """Torque control: the motors give these torques (N for the slider, N m) during the
        next step; the caller limits them."""
        self.apply_torques_floats(np.asarray(tau, dtype=float).tolist())

    def apply_torques_floats(self, tau: list[float]) -> None:
        """``apply_torques`` for torques already in plain floats (the loop's per-step call)."""
        self._velocity_target = None  # a velocity command after this is sent whatever it is
        pb.setJointMotorControlArray(
            self.robot, self.joints, pb.TORQUE_CONTROL, forces=tau, physicsClientId=self.client
        )

    def inverse_dynamics(self, q: np.ndarray, qdot: np.ndarray, qddot: np.ndarray) -> np.ndarray:
        """tau = M(q) qddot + c(q, qdot) + g(q): the joint torques that give the acceleration
        qddot at (q, qdot), from the URDF's inertias and the world's gravity (PyBullet's
        recursive Newton-Euler; the arm's state in the simulation is not touched)."""
        return np.array(self.inverse_dynamics_floats(q, qdot, qddot))

    def inverse_dynamics_floats(
        self, q: Sequence[float] | np.ndarray, qdot: Sequence[float] | np.ndarray, qddot: Sequence[float] | np.ndarray
    ) -> list[float]:
        """``inverse_dynamics`` in plain floats (the torque motors' per-step call): the same
        torques, from lists or tuples of floats as they are (arrays become lists first)."""
        return pb.calculateInverseDynamics(
            self.robot, _float_list(q), _float_list(qdot), _float_list(qddot), physicsClientId=self.client
        )

    def deadbeat_velocity(self, q_next: np.ndarray) -> np.ndarray:
        """The velocity that lands each joint on q_next at the end of the next step:
        qdot = (q_next - q) / dt, from the measured q."""
        q, _ = self.joint_state()
        return (np.asarray(q_next, dtype=float) - q) / self.dt

    def close(self) -> None:
        if self.client is not None and pb.isConnected(self.client):
            pb.disconnect(self.client)
        self.client = None

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass
