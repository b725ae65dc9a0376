"""The PyBullet world of lesson 12: the Panda with its cup on a table, the floor, the ball.

Like the planar world (``sim``): a DIRECT simulation at 240 Hz, the ball undamped, the
velocity motors (the write-up's ideal servos) or torque motors (the torques the caller gives,
nothing else moving the joints).  What is new:

* the arm is ``urdf/panda_cup.urdf`` (its meshes from the installed pybullet_data, through
  ``core.panda.panda_cup_urdf``) with its base on the table, at ``PANDA_BASE_POSITION``;
* the table (``core.panda.PANDA_TABLE``) is a static box and the floor a plane at z = 0;
  the arm does not collide with them (the velocity motors would push through and the torque
  motors fight them), but ``arm_touches_table`` says when a link reaches into them, for the
  referee;
* without catching the ball collides with nothing (the miss is measured on its flight); with
  catching it collides with the cup, the arm's links, the table and the floor, and a twin
  that collides with nothing flies on, for the miss.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lesson_lib.core.ballistics import GRAVITY, PHYSICS_DT, BallForce, BallState
from lesson_lib.core.panda import (
    CUP_OPENING_LINK,
    PANDA_BASE_POSITION,
    PANDA_JOINT_NAMES,
    PANDA_TABLE,
    Table,
    panda_cup_urdf,
)
from lesson_lib.core.robot import BALL_URDF, urdf_path
from lesson_lib.world.sim import IDEAL_MOTOR_FORCE, World, pb

SPACE_MOTORS = ("velocity", "torque")


class SpaceWorld(World):
    """One PyBullet DIRECT simulation with the Panda, its table, the floor and the ball.

    It is the planar ``World`` (stepping with the ball's forces, the state reads, both kinds of
    motors, inverse dynamics) built around another arm: its end effector is the cup's opening."""

    def __init__(
        self,
        dt: float = PHYSICS_DT,
        motors: str = "velocity",
        catching: bool = False,
        forces: Sequence[BallForce] = (),
        table: Table = PANDA_TABLE,
        max_force: float = IDEAL_MOTOR_FORCE,
    ):
        if motors not in SPACE_MOTORS:
            raise ValueError(f"SpaceWorld motors = {motors!r}; choose one of {', '.join(SPACE_MOTORS)}")
        self.dt, self.motors, self.catching, self.table = dt, motors, catching, table
        self.forces = tuple(forces)
        self.client = pb.connect(pb.DIRECT)
        c = self.client
        pb.setGravity(*GRAVITY, physicsClientId=c)
        pb.setTimeStep(dt, physicsClientId=c)
        self.robot = pb.loadURDF(
            str(panda_cup_urdf()),
            basePosition=list(PANDA_BASE_POSITION),
            useFixedBase=True,
            flags=pb.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=c,
        )
        infos = [
            pb.getJointInfo(self.robot, j, physicsClientId=c)
            for j in range(pb.getNumJoints(self.robot, physicsClientId=c))
        ]
        names = {info[1].decode(): info[0] for info in infos}
        links = {info[12].decode(): info[0] for info in infos}
        self.joints = [names[n] for n in PANDA_JOINT_NAMES]
        self.cup_link = self.ee_link = links[CUP_OPENING_LINK]
        for j in range(-1, len(infos)):
            pb.changeDynamics(self.robot, j, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0, physicsClientId=c)
        self.table_body = self._static_box(table.centre, table.half_extents)
        plane = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=c)
        self.floor = pb.createMultiBody(0, plane, -1, [0.0, 0.0, 0.0], physicsClientId=c)
        for body in (self.table_body, self.floor):  # the arm stands on the table: they never push each other
            for link in range(-1, len(infos)):
                pb.setCollisionFilterPair(self.robot, body, link, -1, 0, physicsClientId=c)
        self.ball = self._ball()
        self.ghost: int | None = None
        if catching:
            self.ghost = self._ball()
            pb.setCollisionFilterGroupMask(self.ghost, -1, 0, 0, physicsClientId=c)
        else:
            pb.setCollisionFilterGroupMask(self.ball, -1, 0, 0, physicsClientId=c)
        self.ball_mass = float(pb.getDynamicsInfo(self.ball, -1, physicsClientId=c)[0])
        self._prepare_stepping(max_force)

    def _static_box(self, centre: Sequence[float], half: Sequence[float]) -> int:
        c = self.client
        shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=list(half), physicsClientId=c)
        look = pb.createVisualShape(
            pb.GEOM_BOX, halfExtents=list(half), rgbaColor=[0.6, 0.45, 0.3, 1], physicsClientId=c
        )
        return pb.createMultiBody(0, shape, look, list(centre), physicsClientId=c)

    def _ball(self) -> int:
        c = self.client
        body = pb.loadURDF(str(urdf_path(BALL_URDF)), basePosition=[0, 5, 1], physicsClientId=c)
        pb.changeDynamics(body, -1, linearDamping=0.0, angularDamping=0.0, physicsClientId=c)
        return body

    @property
    def dof(self) -> int:
        return len(self.joints)

    def reset(self, q: np.ndarray, ball: BallState, qdot: np.ndarray | None = None) -> None:
        """The arm at q (at rest unless qdot is given), the ball in its state; t = 0."""
        super().reset(q, ball, np.zeros(self.dof) if qdot is None else np.asarray(qdot, dtype=float))

    def cup_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The cup's opening: its centre (world, m) and its rotation (3x3; column 2 points out)."""
        state = pb.getLinkState(self.robot, self.cup_link, computeForwardKinematics=True, physicsClientId=self.client)
        return np.array(state[4]), np.array(pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)

    def cup_velocity(self) -> np.ndarray:
        """The world velocity of the cup's opening (m/s)."""
        return self.ee_velocity()

    def ball_touches_cup(self) -> bool:
        """The ball touches the arm after the last step (its cup or any link)."""
        return self.ball_touches_arm()

    def ball_touches_ground(self) -> bool:
        """The ball touches the table or the floor after the last step."""
        c = self.client
        return bool(pb.getContactPoints(self.ball, self.table_body, physicsClientId=c)) or bool(
            pb.getContactPoints(self.ball, self.floor, physicsClientId=c)
        )

    def arm_touches_table(self) -> bool:
        """A link of the arm (other than the base standing on it) reaches into the table or the floor."""
        c = self.client
        for body in (self.table_body, self.floor):
            for point in pb.getClosestPoints(self.robot, body, 0.0, physicsClientId=c):
                if point[3] >= 1:  # link index on the robot: panda_link0 (-1) stands on the table
                    return True
        return False
