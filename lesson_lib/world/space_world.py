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
#: how far the table's clearance query looks (m), and the room the motion bound must leave
#: (m) before the exact test is asked again (PyBullet's distances err by far less)
CLEARANCE_REACH_M = 0.3
CLEARANCE_SLACK_M = 0.01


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
        self._reach = self._link_reach(infos)
        self._reach_most = self._reach.max(axis=1)  # per joint, over the links
        self._clear_q: np.ndarray | None = None  # the joints when the links' clearances were measured
        self._clear_d, self._clear_least = np.zeros(0), 0.0

    def _link_reach(self, infos: list) -> np.ndarray:
        """R (joints x links >= 1): R_ji bounds the distance from joint j's axis to any point of
        link i's collision shapes (0 when j does not move i), so that from q_a to q_b no point
        of link i moves further than sum_j |qb_j - qa_j| R_ji.  R_ji = r_i + the link frames'
        distances along the chain from joint j to link i (each fixed in its parent's frame),
        r_i the farthest corner of the link's bounding box (PyBullet's, with its margin) from
        the link's frame, measured at the pose the arm is in now."""
        c = self.client
        n_links = len(infos)
        origin = {-1: np.array(pb.getBasePositionAndOrientation(self.robot, physicsClientId=c)[0])}
        for link in range(n_links):
            state = pb.getLinkState(self.robot, link, computeForwardKinematics=True, physicsClientId=c)
            origin[link] = np.array(state[4])
        parent = {info[0]: info[16] for info in infos}
        reach = np.zeros((len(self.joints), n_links - 1))
        for i in range(1, n_links):
            lo, hi = (np.array(v) for v in pb.getAABB(self.robot, i, physicsClientId=c))
            corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
            radius = float(np.max(np.linalg.norm(corners - origin[i], axis=1)))
            along, link = radius, i
            while link >= 0:  # up the chain: joint ``link`` moves link i
                if link in self.joints:
                    reach[self.joints.index(link), i - 1] = along
                along += float(np.linalg.norm(origin[link] - origin[parent[link]]))
                link = parent[link]
        return reach * (1.0 + 1e-6) + 1e-6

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
        self._clear_q = None

    def cup_position(self) -> np.ndarray:
        """``cup_pose()``'s centre alone (the loop's per-step read when nobody judges a catch)."""
        state = pb.getLinkState(self.robot, self.cup_link, computeForwardKinematics=True, physicsClientId=self.client)
        return np.array(state[4])

    def cup_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The cup's opening: its centre (world, m) and its rotation (3x3; column 2 points out)."""
        state = pb.getLinkState(self.robot, self.cup_link, computeForwardKinematics=True, physicsClientId=self.client)
        return np.array(state[4]), np.array(pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)

    def cup_velocity(self) -> np.ndarray:
        """The world velocity of the cup's opening (m/s)."""
        return self.ee_velocity()

    def cup_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``cup_pose()`` and ``cup_velocity()`` in one read of PyBullet (the loop's per-step
        read with a catch judge): the same numbers."""
        c = self.client
        state = pb.getLinkState(
            self.robot, self.cup_link, computeLinkVelocity=True, computeForwardKinematics=True, physicsClientId=c
        )
        rotation = np.array(pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        return np.array(state[4]), rotation, np.array(state[6])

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

    def arm_touches_table_at(self, q: np.ndarray) -> bool:
        """``arm_touches_table()``, the same answer, for the arm at joints q (the loop's
        per-step test): PyBullet is asked only when the arm may have come near.  A query out
        to ``CLEARANCE_REACH_M`` measures each link's clearance d_i from the table and the
        floor; while sum_j |q_j - q_j(then)| R_ji (``_link_reach``: how far any point of link i
        can have moved since) stays under d_i - ``CLEARANCE_SLACK_M`` for every link, no link
        can touch them, and the answer is no.  Within the slack: the exact test."""
        q = np.asarray(q, dtype=float)
        if self._clear_q is not None:
            moved = np.abs(q - self._clear_q)
            # first the bound of the link that may move most against the nearest link's room
            # (one dot product, enough nearly always), then link by link
            if float(moved @ self._reach_most) < self._clear_least or (moved @ self._reach < self._clear_d).all():
                return False
        c = self.client
        d = np.full(self._reach.shape[1], CLEARANCE_REACH_M)
        for body in (self.table_body, self.floor):
            for point in pb.getClosestPoints(self.robot, body, CLEARANCE_REACH_M, physicsClientId=c):
                if point[3] >= 1:
                    d[point[3] - 1] = min(d[point[3] - 1], point[8])
        if bool(np.all(d > CLEARANCE_SLACK_M)):
            self._clear_q, self._clear_d = q.copy(), d - CLEARANCE_SLACK_M
            self._clear_least = float(self._clear_d.min())
            return False
        self._clear_q = None
        return self.arm_touches_table()
